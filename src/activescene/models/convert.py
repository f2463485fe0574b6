"""Models made from a trained one without training: ``with_view_depth`` keeps the current view's depth in a
``scene_map`` model's embedding, so that pixel -> class is read at each queried pixel's surface point
(``model.scene_map.view_depth``; docs/experiments.md, section 7). ``activescene convert MODEL --view-depth 64
--out RUN`` writes it as a run that ``evaluate``, ``calibrate`` and ``bundle`` take; every bundled model was
made so."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

from activescene.errors import ConfigError
from activescene.models.io import PLAN_FILE, load, resolve, save_model
from activescene.models.model import SceneModel, build_model


def with_view_depth(source: str | Path, side: int) -> tuple[SceneModel, int, Path]:
    """(the model, its step, the folder its weights came from): ``source``'s weights under ``view_depth = side``.
    No weight is trained: every tensor is the source's but the ray read-out's of its pixel -> class stream, which
    in this mode has none (it reads through the position -> class stream), so every other stream answers exactly
    as the source does."""
    if isinstance(side, bool) or not isinstance(side, int) or side < 1:
        raise ConfigError(f"--view-depth {side!r}: a whole number >= 1 (the pixels a side of the kept depth)")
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


def write_view_depth_run(source: str | Path, side: int, out: str | Path) -> tuple[Path, SceneModel, int]:
    """``with_view_depth`` written as the run ``out`` (``OUT/checkpoint/``: weights, model.json, checksums, the
    source's step; the source's open-loop plan ``plan.json`` beside it if it has one). An existing
    ``OUT/checkpoint`` is refused before any work."""
    from activescene.locks import make_folder

    out = Path(out)
    if (out / "checkpoint").exists():
        raise ConfigError(f"--out {out}: already holds a checkpoint; name a new folder")
    make_folder(out, create=False, what="--out")  # before the model loads
    model, step, folder = with_view_depth(source, side)
    out = make_folder(out)
    save_model(model, out / "checkpoint", step=step)
    for plan in (folder / PLAN_FILE, resolve(source) / PLAN_FILE):
        if plan.exists():
            shutil.copyfile(plan, out / PLAN_FILE)
            break
    return out / "checkpoint", model, step
