"""The demo: a fresh scene, a trained model watching it, and what the model answers about it.

``run_demo`` samples and renders a scene nobody has seen (its seed drawn fresh,
or given), lets the model perceive an 18-frame +2 trajectory (the evaluation's
clip), asks it the questions of ``activescene.query`` and writes one picture:
the frames seen, the true top-down map beside the objects the model lists
(moved from the last view's ego frame into the room with that view's true pose,
for the picture only), and the answers beside the truth.
"""

from __future__ import annotations

import dataclasses
import secrets
import textwrap
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from activescene.data.codec import SceneRecord
from activescene.data.config import DatasetConfig
from activescene.data.generate import render_scene
from activescene.data.show import marker, mosaic, png_path, save_figure, top_down
from activescene.errors import ConfigError
from activescene.protocol import EVAL_FRAMES, EVAL_STRIDE
from activescene.query import Model, Scene, SceneObject, ego_to_room
from activescene.render.base import make_renderer
from activescene.scene.world import COLOR_RGB, OBJECT_SIZE, WORLDS

TRAJECTORY = (EVAL_FRAMES, EVAL_STRIDE)
"""Frames and stride of the clip the model watches: the evaluation protocol's."""


def fresh_scene(
    resolution: int, seed: int | None = None, split: str = "occluded", world: str = "thesis"
) -> SceneRecord:
    """Sample and render one scene of ``split`` at ``resolution`` from ``seed`` (drawn fresh when None), its
    objects drawn from the preset ``world``."""
    seed = secrets.randbelow(2**31) if seed is None else seed
    base = DatasetConfig()
    camera = dataclasses.replace(base.scene.camera, width=resolution, height=resolution)
    config = dataclasses.replace(base, scene=dataclasses.replace(base.scene, camera=camera, world=world))
    renderer = make_renderer(config.render)
    try:
        scene, meta, out = render_scene(config, seed, split, "test", 0, renderer)
    finally:
        renderer.close()
    return SceneRecord(scene.id, meta, out.rgb, out.depth, out.mask, source=f"seed {seed}")


def trajectory_views(record: SceneRecord, start: int = 0) -> list[int]:
    frames, stride = TRAJECTORY
    V = record.rgb.shape[0]
    return [(start + stride * i) % V for i in range(frames)]


@dataclass
class DemoResult:
    picture: Path
    answers: list[str]
    objects: list[SceneObject]


def _xyz(p) -> str:
    return f"({p[0]:+.2f}, {p[1]:+.2f}, {p[2]:+.2f}) m"


def _questions(scene: Scene, record: SceneRecord, base: np.ndarray) -> list[str]:
    """The answers, each beside the truth from the scene JSON."""
    objects = record.meta["objects"]
    truth = {(o["shape"], o["color"]): o for o in objects}
    by_id = {o["id"]: o for o in objects}
    listed = scene.objects()
    lines, named = ["What is there?"], set()
    for o in listed:
        verdict = "again" if (o.shape, o.colour) in named else "right" if (o.shape, o.colour) in truth else "wrong"
        named.add((o.shape, o.colour))
        lines.append(f"  a {o.name} ({o.confidence:.2f}; {verdict})")
    missed = [
        f"{o['color']} {o['shape'].replace('_', ' ')}"
        for o in objects
        if (o["shape"], o["color"]) not in {(x.shape, x.colour) for x in listed}
    ]
    lines.append(f"  {len(listed)} listed, {len(objects)} there" + (f"; missed: {', '.join(missed)}" if missed else ""))
    lines.append("What is stacked?")
    found = [(o, b) for o in listed if (b := scene.below(o)) is not None]
    for o, b in found:
        real = truth.get((o.shape, o.colour))
        under = by_id[real["below"]] if real and real["below"] is not None else None
        verdict = "right" if under and (under["shape"], under["color"]) == (b.shape, b.colour) else "wrong"
        lines.append(f"  the {o.name} stands on the {b.name} ({b.confidence:.2f}; {verdict})")
    if not found:
        lines.append("  nothing, says the model")
    stacks = [
        f"{a['color']} {a['shape']} on {by_id[a['below']]['color']} {by_id[a['below']]['shape']}"
        for a in objects
        if a["below"] is not None
    ]
    lines.append("  truth: " + (", ".join(stacks).replace("_", " ") or "no stacks"))
    red = next((o for o in objects if o["color"] == "red"), None)
    red_listed = next((o for o in listed if o.colour == "red"), None)
    if red is not None:
        where = scene.position_of(red["shape"], "red")
        ego = (np.linalg.inv(base) @ np.array([*red["position"], 1.0]))[:3]
        lines.append(f"Where is the red {red['shape'].replace('_', ' ')}?")
        if where is None:
            lines.append(f"  the model lists no such object; truth {_xyz(ego)}")
        else:
            off = np.linalg.norm(ego - where.position)
            lines.append(f"  at {_xyz(where.position)}; truth {_xyz(ego)}, off by {off:.2f} m")
    elif red_listed is not None:
        lines.append(f"Where is the {red_listed.name}? at {_xyz(red_listed.position)}; the scene holds no red object")
    else:
        lines.append("Where is the red object? the model lists none, and the scene holds none")
    for obj in objects[:2]:
        ego = (np.linalg.inv(base) @ np.array([*obj["position"], 1.0]))[:3]
        answer = scene.class_at(tuple(ego))
        lines.append(f"What is at {_xyz(ego)}?")
        if answer is None:  # true positions lie where objects can stand, so this is not expected
            lines.append("  nothing, says the model (wrong)")
            continue
        verdict = "right" if (answer.shape, answer.colour) == (obj["shape"], obj["color"]) else "wrong"
        lines.append(f"  a {answer.colour} {answer.shape.replace('_', ' ')} ({answer.confidence:.2f}; {verdict})")
    return lines


def run_demo(model: Model, out: Path | str, seed: int | None = None, rerun: Path | str | None = None) -> DemoResult:
    """Render a fresh scene, let ``model`` watch it, write the picture to ``out`` (a .png) and return it; with
    ``rerun``, also the 3D recording of what the model saw and believed (``activescene.viewer``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    world = model.config.world
    if world != WORLDS.get(world.name):
        raise ConfigError(
            f"demo: the model names world {world.name!r}, of a catalogue; the demo draws scenes of a preset world "
            f"({', '.join(WORLDS)}): evaluate it on data of its catalogue instead"
        )
    record = fresh_scene(model.config.resolution, seed, world=world.name)
    views = trajectory_views(record)
    if rerun is not None:
        from activescene.viewer import record_scene

        record_scene(record, rerun, views, model)
    scene = model.observe().perceive_record(record, views)
    base = np.asarray(record.meta["views"][views[-1]]["base_to_world"])
    answers = _questions(scene, record, base)
    listed = scene.objects()

    fig = plt.figure(figsize=(16, 10))
    grid = fig.add_gridspec(2, 3, height_ratios=[1, 2])
    strip = fig.add_subplot(grid[0, :])
    strip.imshow(mosaic(record.rgb[views], cols=9))
    strip.set_title(f"the {len(views)} frames the model watched (views {views[0]}, {views[1]}, ... +2 each)")
    strip.axis("off")
    ax = fig.add_subplot(grid[1, 0])
    top_down(ax, record.meta)
    ax.set_title("the scene, from above (truth)")
    ax = fig.add_subplot(grid[1, 1])
    top_down(ax, record.meta, faint=True)
    for obj in listed:
        x, y, z = ego_to_room(base, obj.position)
        if z > 0.5 * OBJECT_SIZE:  # on top of another: drawn offset, as the truth's map draws stacks
            x, y = x + 0.07, y + 0.07
        ax.plot(x, y, marker(obj.shape), color=COLOR_RGB[obj.colour], mec="white", mew=2, ms=12)
        ax.annotate(
            f"{obj.confidence:.2f}", (x, y), xytext=(7, -10), textcoords="offset points", color="white", fontsize=8
        )
    x, y = np.asarray(record.meta["views"][views[-1]]["cam_to_world"])[:2, 3]
    ax.plot(x, y, "*", color="yellow", ms=16, mec="black")
    ax.set_title("what the model lists (confidences), last camera *")
    text = fig.add_subplot(grid[1, 2])
    text.axis("off")
    wrapped = [part for line in answers for part in textwrap.wrap(line, 62, subsequent_indent="    ") or [""]]
    text.text(-0.05, 1, "\n".join(wrapped), va="top", family="monospace", fontsize=8.5)
    text.set_title(f"questions and answers ({model.source}, step {model.step})")
    fig.tight_layout()
    path = png_path(out)
    save_figure(fig, path, dpi=90)
    return DemoResult(path, answers, listed)
