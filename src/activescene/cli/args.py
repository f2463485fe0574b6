"""What every verb shares: argument types that fail with the value named, and the dataset options of
``generate`` and ``generate-suite``."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from activescene.errors import ConfigError


def _whole_number(text: str, low: int, refusal: str) -> int:
    """``text`` as an integer of at least ``low``, or argparse's error: ``refusal`` (with the value) below it."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < low:
        raise argparse.ArgumentTypeError(f"{refusal}, got {value}")
    return value


def positive_int(text: str) -> int:
    """An argparse type: an integer of at least 1."""
    return _whole_number(text, 1, "must be at least 1")


MAX_BOOTSTRAP = 100_000
"""The most bootstrap resamples an interval takes (``--bootstrap``): 1,000 is the protocol's; far more only
allocates (a resample is a row of every scene's score)."""


def bootstrap_count(text: str) -> int:
    """An argparse type: bootstrap resamples, 1 to ``MAX_BOOTSTRAP``."""
    value = _whole_number(text, 1, "must be at least 1")
    if value > MAX_BOOTSTRAP:
        raise argparse.ArgumentTypeError(f"at most {MAX_BOOTSTRAP:,}, got {value}")
    return value


def int_between(low: int, high: int):
    """An argparse type: a whole number in ``low``..``high``, refused with the range when parsed, not after the
    work it would bound has started."""

    def parse(text: str) -> int:
        value = _whole_number(text, low, f"must be {low} to {high}")
        if value > high:
            raise argparse.ArgumentTypeError(f"must be {low} to {high}, got {value}")
        return value

    return parse


def refuse_inside_inputs(out, flag: str = "--out", data=(), models=()) -> None:
    """A ``ConfigError`` when the output ``out`` lies in what the command reads (a data part or root, a model's
    checkpoint or a model folder), in any data part, or in the package's bundled models, where a file written
    would be swept away by the next checkpoint swap, taken for a scene part or shipped with a model. A run
    folder itself may hold outputs (``RUN/eval``)."""
    from activescene.data.read import find_manifests
    from activescene.models.io import BUNDLED, FOLDERS

    if out is None:
        return
    protected = [(BUNDLED, "the package's bundled models")]
    parts = [Path(d) for d in data if d is not None]  # a part, or a root of parts (a folder of no part is no data)
    protected += [(d, "the data it reads") for d in parts if d.is_dir() and find_manifests(d)]
    for m in models:
        folder = Path(m)
        if (folder / FOLDERS[0]).is_dir():  # a run: its checkpoint folders, each replaced whole at a save
            protected += [(folder / name, "the run's checkpoint, replaced whole at its next save") for name in FOLDERS]
        elif folder.is_dir():
            protected.append((folder, "the model folder it reads"))
    where = Path(out).resolve()
    part = next((p for p in (where, *where.parents) if (p / "manifest.json").is_file()), None)
    if part is not None:  # any data part, read or not: a file there is taken for a part's, and verify cannot tell
        protected.append((part, "a data part"))
    for path, what in protected:
        path = path.resolve()
        if where == path or path in where.parents:
            raise ConfigError(f"{flag} {out}: inside {path} ({what}); write the output elsewhere")


def path_arg(text: str) -> Path:
    """An argparse type: a path, never empty (``''`` would be the current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a path, got an empty one")
    return Path(text)


def nonempty(text: str) -> str:
    """An argparse type: a name, never empty."""
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a name, got an empty one")
    return text


def count_int(text: str) -> int:
    """An argparse type: an integer of at least 0."""
    return _whole_number(text, 0, "must not be negative")


def device_name(text: str):
    """An argparse type: any device ``activescene.devices.resolve_device`` takes (``cpu``, ``cpu:0``, ``cuda``,
    ``cuda:N``, ``mps``, ``auto``) -> its ``torch.device``, refused when malformed or not on this machine."""
    from activescene.devices import resolve_device

    try:
        return resolve_device(text)
    except ConfigError as exc:  # argparse would hide a ValueError's message behind "invalid value"
        raise argparse.ArgumentTypeError(str(exc)) from None


DEVICE_HELP = "cpu (default), cuda, cuda:N, mps or auto (CUDA, else MPS, else the CPU)"


def dataset_config(args: argparse.Namespace, split: str | None = None):
    """The dataset config of ``--config`` and the options; ``split`` cluttered takes the lattice rig (and its
    number of views) unless ``--rig`` or ``--views`` say otherwise."""
    from activescene.data.config import DatasetConfig
    from activescene.data.generate import load_config_file

    early = {} if args.max_per_class is None else {"max_per_class": args.max_per_class}  # bounds the file's counts
    if args.world is not None and args.catalogue is not None:
        raise ConfigError("--world and --catalogue both name the world; give one (a catalogue may list built-ins)")
    if args.world is not None:
        early["world"] = args.world
    if args.catalogue is not None:
        early["catalogue"] = str(Path(args.catalogue).expanduser().resolve())
    config = load_config_file(args.config, early) if args.config else DatasetConfig()
    camera = config.scene.camera
    if args.resolution is not None:
        camera = dataclasses.replace(camera, width=args.resolution, height=args.resolution)
    rig = args.rig or ("lattice" if split == "cluttered" and camera.rig == "ring" else None)
    if rig is not None:
        camera = dataclasses.replace(camera, rig=rig)
    if args.views is not None:
        camera = dataclasses.replace(camera, views=args.views)
    elif camera.rig == "lattice":
        camera = dataclasses.replace(camera, views=camera.lattice_views)
    scene = dataclasses.replace(config.scene, camera=camera)
    if args.walls is not None:
        scene = dataclasses.replace(scene, walls=args.walls)
    if args.max_per_class is not None:
        scene = dataclasses.replace(scene, max_per_class=args.max_per_class)
    if args.world is not None or args.catalogue is not None:
        scene = dataclasses.replace(scene, **{k: early[k] for k in ("world", "catalogue") if k in early})
    changes = {"backend": args.renderer, "samples": args.samples, "denoise": args.denoise}
    if args.appearance is not None:
        from activescene.render.appearance import PRESETS

        changes["appearance"] = PRESETS[args.appearance]
    render = dataclasses.replace(config.render, **{k: v for k, v in changes.items() if v is not None})
    if render.backend != "blender" and (args.samples is not None or args.denoise):
        flag = "--samples" if args.samples is not None else "--denoise"
        raise ConfigError(
            f"{flag}: a Cycles setting, which the {render.backend} renderer has no use for; add --renderer blender"
        )
    spp = config.scenes_per_shard if args.scenes_per_shard is None else args.scenes_per_shard
    config = dataclasses.replace(config, scene=scene, render=render, scenes_per_shard=spp)
    config.validate()
    return config


def add_dataset_options(p: argparse.ArgumentParser) -> None:
    from activescene.render.appearance import PRESETS
    from activescene.render.base import RENDERERS  # the backends' registry: its names are the choices
    from activescene.scene.config import RIGS
    from activescene.scene.world import WALLS, WORLDS

    p.add_argument("--out", required=True, type=path_arg, help="dataset root; parts go to OUT/SPLIT/PART/")
    p.add_argument("--config", type=path_arg, help="YAML/JSON file overriding DatasetConfig defaults")
    p.add_argument("--resolution", type=positive_int, help="image width and height in pixels (default 128)")
    p.add_argument("--views", type=positive_int, help="views per scene (default 36)")
    p.add_argument(
        "--rig",
        choices=list(RIGS),
        help="where the views stand: ring (default, the thesis's), free "
        "(every view its own pose), path (a smooth drive around the room) or lattice (a grid of foot "
        "points x headings; the cluttered split's default); docs/world.md",
    )
    p.add_argument(
        "--walls", choices=list(WALLS), help="coloured (default, four colours: the thesis's) or uniform (all one grey)"
    )
    p.add_argument(
        "--max-per-class",
        type=positive_int,
        help="most objects of one class in a scene, 1 (default, "
        "the thesis's: every class at most once) to 3 (scene.max_per_class; docs/world.md)",
    )
    p.add_argument(
        "--world",
        choices=list(WORLDS),
        help="the shapes objects are drawn from: thesis (default, its five) or extended (and a sphere, a "
        "torus and a pyramid; scene.world; docs/world.md)",
    )
    p.add_argument(
        "--catalogue",
        type=path_arg,
        help="a catalogue file of the world's shapes, built-in or meshes (scene.catalogue; docs/world.md)",
    )
    p.add_argument(
        "--renderer",
        choices=list(RENDERERS),
        help="rendering backend: opengl (default, fast), raycast (exact, slow), blender (Cycles; needs the extra)",
    )
    p.add_argument(
        "--appearance",
        choices=list(PRESETS),
        help="the look: plain (default; the config's "
        "render.appearance) or randomised (every scene its own light, shadows, reflections, exposure, "
        "albedo and noise, the bundled cpu-small's training data; opengl; docs/renderers.md)",
    )
    p.add_argument("--samples", type=positive_int, help="Cycles samples per pixel (blender; default 16)")
    p.add_argument("--denoise", action="store_true", default=None, help="denoise Cycles' colour (blender)")
    p.add_argument("--scenes-per-shard", type=positive_int, help="scenes per tar shard (default 100)")
    p.add_argument("--workers", type=positive_int, default=1, help="rendering processes (default 1)")
    p.add_argument("--seed", type=count_int, default=0, help="base seed of the dataset (default 0)")
    p.add_argument("--shards", help="only these shards: '0-9,12' or 'I/N' (every shard k with k %% N == I)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
