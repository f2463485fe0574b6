"""A trained scene_map model with the current view's depth kept in its embedding, so that pixel -> class is read
at each queried pixel's surface point (``model.scene_map.view_depth``; docs/experiments.md, section 7).

    .venv/bin/python scripts/with_view_depth.py cpu-small --view-depth 64 --out runs/cpu-small-surface
    .venv/bin/activescene evaluate runs/cpu-small-surface --data data/cpu-small/occluded/val --part val

No weight is trained: every tensor is the source model's but the ray read-out's of its pixel -> class stream,
which in this mode has none (it reads through the position -> class stream), so every other stream answers
exactly as the source does (tests/test_scene_map.py). Writes ``OUT/checkpoint/`` (weights, model.json,
checksums; the source's step) and the source's open-loop plan (``plan.json``) if it has one, which
``activescene evaluate`` and ``activescene bundle`` take as a run. An existing ``OUT/checkpoint`` is refused.
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import sys
from pathlib import Path

from activescene.errors import ActivesceneError, ConfigError
from activescene.locks import make_folder
from activescene.models import build_model
from activescene.models.io import PLAN_FILE, load, resolve, save_model


def with_view_depth(source: str | Path, side: int):
    """(the model, its step, the folder its weights came from): ``source``'s weights under ``view_depth = side``."""
    if side < 1:
        raise ConfigError(f"--view-depth {side}: must be positive (the pixels a side of the kept depth)")
    loaded = load(source)
    config = loaded.model.config
    if config.encoder != "scene_map":
        raise ConfigError(f"{source}: a {config.encoder} model has no map to read pixels from; use a scene_map one")
    config = dataclasses.replace(config, scene_map=dataclasses.replace(config.scene_map, view_depth=side))
    config.validate()
    model = build_model(config)
    own = model.state_dict()
    dropped = [k for k in loaded.model.state_dict() if k not in own]
    if any(not k.startswith("streams.pixel_to_class.") for k in dropped):
        raise ConfigError(f"{source}: tensors {dropped[:3]} have no place in the model with view_depth")
    model.load_state_dict({k: v for k, v in loaded.model.state_dict().items() if k in own})
    return model.eval(), loaded.step, loaded.folder


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", help="a bundled model or a run folder (a scene_map model)")
    parser.add_argument("--view-depth", type=int, required=True, help="pixels a side of the kept depth (e.g. 64)")
    parser.add_argument("--out", type=Path, required=True, help="run folder to write (OUT/checkpoint/)")
    args = parser.parse_args()
    try:
        if (args.out / "checkpoint").exists():
            raise ConfigError(f"--out {args.out}: already holds a checkpoint; name a new folder")
        model, step, folder = with_view_depth(args.model, args.view_depth)
        out = make_folder(args.out)
        save_model(model, out / "checkpoint", step=step)
    except ActivesceneError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for plan in (folder / PLAN_FILE, resolve(args.model) / PLAN_FILE):
        if plan.exists():
            shutil.copyfile(plan, out / PLAN_FILE)
            break
    print(f"wrote {out / 'checkpoint'}: {args.model} with model.scene_map.view_depth {args.view_depth} "
          f"(embedding {model.embedding_size} numbers, step {step})")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
