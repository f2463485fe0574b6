"""Seek and census on a lattice part, scored by a model's own answers (``evaluate-active --task``; docs/active.md).

Every policy runs the same episodes (``active.tasks.seek_episodes`` / ``census_starts``: the gate's). Its moves
come from what it has seen (``active.lattice.run_baseline``: the depth scans at its lattice pose, the frames'
colours), never from the model; the model watches the views the policy takes, through the query API, told the
agent's motion with its own odometry error, and after every frame it answers:

- ``seek``: ``position_of(shape, colour)`` (None: not there), in the latest view's ego frame; success = the
  right presence answer and, if present, within ``SEEK_RADIUS`` of the target (``tasks.answer_success``: where
  the object is relative to the robot, not through the model's estimate of the robot's place in the room).
  SPL weighs each success by the fewest moves from the start to a pose that recognises the target (the
  recognition rule, ``active.tasks.Recognition``) over the moves taken to the first success;
- ``census``: recall of its listing (``objects()``) against the room's classes, and its precision.

The policies: ``greedy`` (the learned view scorer of ``active.greedy``, where the model carries one for the task; it
reads the model's answers as it goes), ``random``, ``frontier``, ``info-gain``, ``query`` (seek) and
``plan:M1,M2,...`` (a fixed sequence of ``scene.lattice.LATTICE_MOVES`` names: the gate's open-loop plan, searched
on val, is one), and ``oracle-reader``, the path the gate's oracle takes (the best sequence for the perfect reader,
so it reads the truth), scored here by the model. The result has ``evaluate-active``'s layout: per policy ``mean``,
``low``, ``high`` per frame, ``reference_minus`` (paired, against ``reference``), ``spl`` (with its paired
``reference_minus``) and ``first_success`` (seek), ``precision`` (census), ``reader`` (the perfect reader's curve on
the same views: how much of what the views show the model's answers keep), the moves it took and every episode's
views, moves, curve and (seek) SPL.
"""

from __future__ import annotations

import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from activescene.active.lattice import (
    BASELINES,
    LatticeScene,
    check_one_part,
    checked_frames,
    load_scenes,
    paths,
    reader_curve,
    run_baseline,
    sequence_curves,
    sequence_scores,
    sequences,
    task_episodes,
)
from activescene.active.tasks import Recognition, SeekEpisode, answer_success, first_success, seek_answer, spl
from activescene.data.targets import odometry
from activescene.errors import ConfigError
from activescene.evaluate.metrics import bootstrap_interval, paired_difference
from activescene.scene.lattice import LATTICE_MOVES, lattice_camera, move_distances, move_table
from activescene.scene.world import class_index

ORACLE = "oracle-reader"
GREEDY = "greedy"


def lattice_policies(task: str, names: tuple[str, ...] | None, learned: bool = False) -> list[str]:
    """The policies of a lattice evaluation, checked (default: the learned ``greedy`` where the model has one,
    every baseline and the oracle's path)."""
    known = (*BASELINES, "query", ORACLE, *([GREEDY] if learned else []))
    if names is None:
        return [*([GREEDY] if learned else []), *BASELINES, *(["query"] if task == "seek" else []), ORACLE]
    for name in names:
        if name.startswith("plan:"):
            moves = name[5:].split(",")
            if not all(m in LATTICE_MOVES for m in moves):
                raise ConfigError(f"--policies {name}: the moves of a lattice plan are {', '.join(LATTICE_MOVES)}")
        elif name == GREEDY and not learned:
            raise ConfigError(
                f"--policies {GREEDY}: this model carries no learned {task} policy (train one with "
                f"activescene train-greedy MODEL --task {task}; docs/active.md)"
            )
        elif name not in known or (name == "query" and task != "seek"):
            takes = ", ".join(n for n in known if task == "seek" or n != "query")
            raise ConfigError(f"--policies {name}: on a lattice part, {task} takes {takes} or plan:M1,M2,...")
    return list(names)


def perceive(model, scene: LatticeScene, views: list[int], rng: np.random.Generator):
    """The query API's scene after each of ``views`` (yielded frame by frame), told the agent's motion with the
    model's own odometry error."""
    odo = model.config.scene_map.odometry
    motions = odometry(scene.meta, np.asarray(views), rng, model.config.motion_noise()) if odo else None
    seen = model.observe()
    for k, v in enumerate(views):
        seen.perceive(scene.rgb[v], scene.depth[v], None if motions is None else motions[k])
        yield seen


def seek_answers(
    model, scene: LatticeScene, episode: SeekEpisode, views: list[int], rng, answers: list | None = None
) -> np.ndarray:
    """(len(views),) the model's seek success after each frame; ``answers``: a list that gets each frame's answer
    on the floor plan ((x, y) in the room, placed by the view's true pose; None: not there)."""
    from activescene.query import ego_to_room

    out = []
    for seen, v in zip(perceive(model, scene, views, rng), views, strict=True):
        answer = seek_answer(seen, episode.shape, episode.colour)
        out.append(answer_success(answer, scene.meta, episode.target, v))
        if answers is not None:
            where = None if answer is None else ego_to_room(scene.meta["views"][v]["base_to_world"], answer)[:2]
            answers.append(None if where is None else [round(float(c), 3) for c in where])
    return np.array(out)


def census_answers(model, scene: LatticeScene, views: list[int], rng) -> tuple[np.ndarray, np.ndarray]:
    """(recall, precision) of the model's listing after each frame, by class."""
    truth = {o["class"] for o in scene.meta["objects"]}
    recall, precision = [], []
    for seen in perceive(model, scene, views, rng):
        listed = {class_index(o.shape, o.colour) for o in seen.objects()}
        recall.append(len(listed & truth) / len(truth))
        precision.append(len(listed & truth) / len(listed) if listed else 1.0)
    return np.array(recall), np.array(precision)


def _oracle_path(task, episode, scene, table, start, seqs) -> list[int]:
    visited = paths(table, start, seqs)
    return visited[int(sequence_scores(sequence_curves(task, episode, scene.recognised, visited)).argmax())].tolist()


def _path(policy, task, episode, scene, rays, table, distances, start, frames, seqs, recognition, seed, learned=None):
    """(views, moves) a policy takes in one episode; ``learned``: (model, scorer, noise seed) for ``greedy``."""
    if policy == GREEDY:
        from activescene.active.greedy import run_episode

        model, scorer, noise = learned
        watch, _ = run_episode(model, scorer, scene, rays, table, distances, episode, frames, recognition, noise)
        return watch.views, watch.moves
    if policy == ORACLE:
        views = _oracle_path(task, episode, scene, table, start, seqs)
        moves = [int(np.flatnonzero(table[a] == b)[0]) for a, b in zip(views[:-1], views[1:], strict=True)]
        return views, moves
    if policy.startswith("plan:"):
        moves = [LATTICE_MOVES.index(m) for m in policy[5:].split(",")]
        views = [start]
        for m in moves:
            views.append(int(table[views[-1], m]))
        return views, moves
    colour = episode.colour if task == "seek" else None
    return run_baseline(policy, scene, rays, table, distances, start, frames, recognition, colour, seed)


def evaluate_lattice(
    model,
    data: Path | str,
    task: str,
    episodes: int = 1000,
    frames: int | None = None,
    policies: tuple[str, ...] | None = None,
    seed: int = 0,
    resamples: int = 1000,
    reference: str | None = None,
    recognition: Recognition | None = None,
    progress: bool = False,
    scorer=None,
) -> dict[str, Any]:
    """Score ``policies`` on ``episodes`` ``task`` episodes of the lattice part ``data`` by ``model``'s answers
    (a query-API ``Model``). ``reference``: the policy every other is compared with, paired (default
    ``info-gain``). ``scorer``: the task's learned policy (``active.greedy``), run as ``greedy``."""
    frames = checked_frames(task, episodes, frames)
    names = lattice_policies(task, policies, learned=scorer is not None)
    for name in names:
        if name.startswith("plan:") and len(name[5:].split(",")) != frames - 1:
            raise ConfigError(
                f"--policies {name}: {len(name[5:].split(','))} moves, but {frames} frames take {frames - 1}"
            )
    reference = reference or ("info-gain" if "info-gain" in names else None)
    if reference is not None and reference not in names:
        raise ConfigError(f"--reference {reference!r}: not one of the policies evaluated ({', '.join(names)})")
    recognition = recognition or Recognition()
    check_one_part(data)
    model.config.input_spec().check_part(data)  # images, field of view, a ring pose head: refused before any work
    scenes, rays = load_scenes(data, episodes, recognition, keep_frames=True)
    table = move_table(lattice_camera(scenes[0].meta))
    distances, seqs = move_distances(table), sequences(frames)
    eps, starts = task_episodes(task, [s.meta for s in scenes], episodes, seed)
    runs = {
        n: {"curve": [], "reader": [], "views": [], "moves": [], "spl": [], "first": [], "precision": [], "answers": []}
        for n in names
    }
    for i, (e, (s, start)) in enumerate(zip(eps, starts, strict=True)):
        scene = scenes[s]
        for name in names:
            views, moves = _path(
                name,
                task,
                e,
                scene,
                rays,
                table,
                distances,
                start,
                frames,
                seqs,
                recognition,
                seed * 100003 + i,
                (model, scorer, [seed, i, 17]),
            )
            rng = np.random.default_rng([seed, i, 17])  # every policy's odometry errors drawn alike
            run = runs[name]
            run["reader"].append(reader_curve(task, e, scene.recognised, views))
            if task == "seek":
                answers: list = []
                curve = seek_answers(model, scene, e, views, rng, answers if i < PICTURES else None)
                run["answers"].append(answers)
                run["spl"].append(spl(e, scene.recognised, distances, views, moves, curve))
                run["first"].append(first_success(curve) or 0)
            else:
                curve, precision = census_answers(model, scene, views, rng)
                run["precision"].append(precision)
            run["curve"].append(curve)
            run["views"].append(views)
            run["moves"].append(moves)
        if progress and (i + 1) % 50 == 0:
            print(f"  {task}: {i + 1}/{episodes} episodes", file=sys.stderr)
    summary = {}
    ones = np.ones(episodes)
    for name in names:
        run = runs[name]
        curve = np.array(run["curve"])
        bands = [bootstrap_interval(curve[:, f], ones, resamples, seed) for f in range(frames)]
        taken = np.bincount(np.array(run["moves"], np.int64).ravel(), minlength=len(LATTICE_MOVES))
        entry: dict[str, Any] = {
            "mean": curve.mean(0).tolist(),
            "low": [b[0] for b in bands],
            "high": [b[1] for b in bands],
            "reader": np.mean(run["reader"], axis=0).tolist(),
            "distinct_views": float(np.mean([len(set(v)) for v in run["views"]])),
            "moves": dict(zip(LATTICE_MOVES, (taken / max(1, taken.sum())).tolist(), strict=True)),
            "travel": float(np.mean([sum(m != 0 for m in ms) for ms in run["moves"]])),
            "uses_truth": name == ORACLE,
            "episodes_success": curve.round(3).tolist(),
            "episodes_views": run["views"],
        }
        entry["episodes_moves"] = run["moves"]
        if task == "seek":
            value = np.array(run["spl"])
            entry["spl"] = {
                "value": float(value.mean()),
                **dict(zip(("low", "high"), bootstrap_interval(value, ones, resamples, seed), strict=True)),
            }
            entry["episodes_spl"] = value.round(4).tolist()
            if reference is not None and name != reference:  # SPL paired too: the same episodes, the same draws
                d = paired_difference((np.array(runs[reference]["spl"]), ones), (value, ones), resamples, seed)
                entry["spl"]["reference_minus"] = {k: d[k] for k in ("value", "low", "high")}
            found = np.array(run["first"])
            entry["first_success"] = float(found[found > 0].mean()) if (found > 0).any() else None
        else:
            entry["precision"] = np.mean(run["precision"], axis=0).tolist()
        if reference is not None and name != reference:
            ref = np.array(runs[reference]["curve"])
            diffs = [paired_difference((ref[:, f], ones), (curve[:, f], ones), resamples, seed) for f in range(frames)]
            entry["reference_minus"] = {k: [d[k] for d in diffs] for k in ("value", "low", "high")}
        summary[name] = entry
    pictures = [
        _picture(task, eps[i], scenes[starts[i][0]].meta, {n: runs[n] for n in names}, i)
        for i in range(min(PICTURES, episodes))
    ]
    return {
        "run": getattr(model, "source", "?"),
        "data": str(data),
        "rig": "lattice",
        "task": task,
        "episodes": episodes,
        "frames": frames,
        "seed": seed,
        "reference": reference,
        "recognition": asdict(recognition),
        "policies": summary,
        "pictures": pictures,
    }


PICTURES = 6
"""Episodes drawn from above in ``paths.png`` (the first ones)."""


def _picture(task: str, episode: Any, meta: dict, runs: dict, i: int) -> dict[str, Any]:
    """What ``paths.png`` draws of episode ``i``: the room's objects and occluders, the query and target (seek),
    and each policy's poses (x, y, heading in degrees) and answers."""
    poses = meta["camera"]["poses"]
    out: dict[str, Any] = {
        "scene": meta["id"],
        "objects": [{"shape": o["shape"], "color": o["color"], "position": o["position"][:2]} for o in meta["objects"]],
        "occluders": [o for o in meta.get("occluders", [])],
        "policies": {
            n: {
                "poses": [[poses[v][0], poses[v][1], poses[v][3]] for v in r["views"][i]],
                "success": [float(c) for c in r["curve"][i]],
                **({"answers": r["answers"][i]} if task == "seek" else {}),
            }
            for n, r in runs.items()
        },
    }
    if task == "seek":
        out["query"] = [episode.shape, episode.colour]
        out["target"] = episode.target
    return out


def write_lattice_report(result: dict[str, Any], out: Path | str) -> dict[str, Path]:
    """``evaluate-active``'s files (``active.json``, ``.csv``, ``.png``, ``.md``) for a lattice result, and
    ``paths.png``: the first episodes from above."""
    from activescene.evaluate.active_report import write_active_report

    paths = write_active_report(result, out, table_lines=lattice_report(result))
    if result.get("pictures"):
        paths["paths"] = write_path_pictures(result, Path(out) / "paths.png")
    return paths


def write_path_pictures(result: dict[str, Any], path: Path) -> Path:
    """The rooms of ``result['pictures']`` from above, one panel per episode: the occluders (grey), every
    object (its colour; the seek target ringed), each policy's poses joined in order with an arrow for the
    heading, and for seek the model's answers (crosses; a policy's last answer larger), the panel's title
    saying which policies succeeded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    from activescene.data.show import save_figure
    from activescene.scene.types import rectangle_corners
    from activescene.scene.world import ROOM_HALF_EXTENT

    pictures = result["pictures"]
    cols = min(3, len(pictures))
    rows = -(-len(pictures) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 5.2 * rows), squeeze=False)
    palette = plt.get_cmap("tab10")
    marker = {"cube": "s", "hollow_cube": "D", "diamond": "d", "cone": "^", "cylinder": "o"}
    named = {"grey": "0.55", "white": "0.92", "yellow": "gold"}
    for ax, pic in zip(axes.ravel(), pictures, strict=False):
        e = ROOM_HALF_EXTENT
        for box in pic["occluders"]:
            corners = rectangle_corners(box["center"], box["size"][0], box["size"][1], box["yaw"])
            ax.add_patch(Polygon(corners, color="0.75", zorder=1))
        target = pic.get("target")
        for n, o in sorted(enumerate(pic["objects"]), key=lambda item: item[0] == target):  # the target on top
            x, y = o["position"]
            big = n == target
            ax.scatter(
                [x],
                [y],
                marker=marker.get(o["shape"], "o"),
                s=90 if big else 60,
                zorder=4 if big else 3,
                color=named.get(o["color"], o["color"]),
                edgecolors="k",
                linewidths=0.6,
            )
            if n == target:
                ax.scatter([x], [y], s=420, facecolors="none", edgecolors="k", linewidths=1.5, zorder=4)
        good = []
        for k, (name, run) in enumerate(pic["policies"].items()):
            c = palette(k % 10)
            p = np.asarray(run["poses"], dtype=float)
            jitter = (k - len(pic["policies"]) / 2) * 0.03  # side by side where paths share poses
            ax.plot(p[:, 0] + jitter, p[:, 1] + jitter, "-", color=c, lw=1.4, zorder=2, label=name)
            h = np.radians(p[:, 2])
            ax.quiver(
                p[:, 0] + jitter, p[:, 1] + jitter, np.cos(h), np.sin(h), color=c, scale=28, width=0.005, zorder=2
            )
            for f, a in enumerate(run.get("answers", [])):
                if a is not None:
                    ax.scatter([a[0]], [a[1]], marker="x", color=c, s=90 if f == len(p) - 1 else 25, zorder=5)
            if run["success"] and run["success"][-1] >= 0.5 and "query" in pic:
                good.append(name)
        if "query" in pic:
            q = " ".join(reversed(pic["query"]))
            ax.set_title(
                f"{pic['scene']}: seek {q}"
                + ("" if pic.get("target") is not None else " (absent)")
                + f"\nright: {', '.join(good) or 'none'}",
                fontsize=8,
            )
        else:
            recall = ", ".join(f"{n} {r['success'][-1]:.2f}" for n, r in pic["policies"].items())
            ax.set_title(f"{pic['scene']}: census\nrecall: {recall}", fontsize=7)
        seen = [o["position"] for o in pic["objects"]] + [q[:2] for r in pic["policies"].values() for q in r["poses"]]
        reach = min(e + 0.1, float(np.abs(np.asarray(seen, dtype=float)).max()) + 0.4)  # the lattice, not the walls
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-reach, reach)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
    for ax in axes.ravel()[len(pictures) :]:
        ax.axis("off")
    handles, labels = axes.ravel()[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(7, len(labels)), fontsize=8)
    fig.tight_layout(rect=(0, 0.05, 1, 1), h_pad=2.5)
    save_figure(fig, path, dpi=110, bbox_inches="tight")
    return path


def lattice_report(result: dict[str, Any]) -> list[str]:
    """Markdown: each policy's curve, its interval and paired difference at the last frame, SPL (seek) or
    precision (census), travel and commonest moves."""
    from activescene.evaluate.active_report import commonest

    task, k, ref = result["task"], result["frames"], result.get("reference")
    what = "success (seek)" if task == "seek" else "recall (census)"
    lines = [
        f"{what} after each frame by the model's own answers ({result['run']}), {result['episodes']} episodes "
        f"on `{result['data']}` (the same episodes for every policy; 95% bootstrap intervals"
        + (f"; paired differences to {ref})." if ref else ")."),
        "",
    ]
    extra = f"SPL (minus {ref}, paired) | frames to the first success" if task == "seek" else "precision"
    extra = extra.replace(f" (minus {ref}, paired)", "") if not ref else extra
    head = "| policy | " + " | ".join(f"frame {f}" for f in range(1, k + 1)) + f" | 95% interval at {k} |"
    head += (f" minus {ref} at {k} |" if ref else "") + f" {extra} | perfect reader at {k} | moves made | commonest |"
    lines += [
        head,
        "|---|" + "---|" * (k + 1) + ("---|" if ref else "") + "---|---|---|---|" + ("---|" if task == "seek" else ""),
    ]
    for name, s in result["policies"].items():
        row = f"| {name}{' (reads the truth)' if s.get('uses_truth') else ''} | "
        row += " | ".join(f"{v:.3f}" for v in s["mean"]) + f" | [{s['low'][-1]:.3f}, {s['high'][-1]:.3f}] |"
        if ref:
            d = s.get("reference_minus")
            row += (
                f" {_signed(-d['value'][-1])} [{_signed(-d['high'][-1])}, {_signed(-d['low'][-1])}] |" if d else " - |"
            )
        if task == "seek":
            first = s.get("first_success")
            d = s["spl"].get("reference_minus")  # the paired SPL difference, in results written since it was kept
            paired = f" ({_signed(-d['value'])} [{_signed(-d['high'])}, {_signed(-d['low'])}])" if d else ""
            row += f" {s['spl']['value']:.3f}{paired} | {'-' if first is None else f'{first:.2f}'} |"
        else:
            row += f" {s['precision'][-1]:.3f} |"
        row += f" {s['reader'][-1]:.3f} | {s['travel']:.2f} | {commonest(s['moves'])} |"
        lines.append(row)
    return lines


def _signed(value: float) -> str:
    """``+0.123``; never ``-0.000``."""
    return f"{value + 0.0:+.3f}" if abs(value) >= 5e-4 else "+0.000"
