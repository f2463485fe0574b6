"""Checkpoints: weights in safetensors, the rest of the training state beside them, every file checksummed.

``RUN/checkpoint/`` holds ``model.safetensors`` (the plain model's weights, never a DDP wrapper's),
``model.json`` (its ModelConfig), ``state.pt`` (optimizer, schedule, step and RNG: plain tensors and
numbers, loaded with ``weights_only=True``) and, written last, ``checksums.json`` (the SHA-256 of each
of them and the step). ``RUN/config.json`` holds the full config.

A checkpoint is written to ``checkpoint.tmp`` and swapped into place through ``checkpoint.old``; a kill at
any moment leaves at least one complete, verified copy among the three folders, and ``find_checkpoint``
(``activescene.models.io``) takes the newest of them. A file that does not match its checksum, a truncated
or a missing one, is refused with one line (``CheckpointError``), never loaded; so is a checkpoint without
``checksums.json``. A corrupt newest checkpoint is named in a warning, with the older one it falls back to, and kept as
``checkpoint.corrupt`` (or ``checkpoint.tmp.corrupt``, ...) rather than deleted.
"""

from __future__ import annotations

import contextlib
import json
import pickle
import shutil
import sys
from pathlib import Path
from typing import Any

import torch

from activescene.config import from_dict
from activescene.errors import CheckpointError, ConfigError, disk_error
from activescene.models.io import (
    CHECKSUMS,
    CONFIG,
    FOLDERS,
    WEIGHTS,
    find_checkpoint,
    load_state_dict,
    save_model,
    verify_files,
)
from activescene.models.model import SceneModel
from activescene.train.config import RunConfig, dump_run_config

STATE = "state.pt"


def clear(path: Path) -> None:
    """Remove a scratch name of the swap (``checkpoint.tmp``, ``checkpoint.old``): a folder with what is in it, or
    a file or a symbolic link itself, never what a link points to (``shutil.rmtree`` refuses links, and a write
    into the name would follow it)."""
    if path.is_symlink() or path.is_file():
        path.unlink()
    elif path.exists():
        shutil.rmtree(path)


def save_checkpoint(run: Path, model: SceneModel, optimizer, scheduler, step: int, elapsed_s: float = 0.0) -> Path:
    """Write the checkpoint of ``step`` (and the run's wall-clock seconds so far, ``elapsed_s``) and swap it in."""
    final, tmp, old = (run / name for name in FOLDERS)
    clear(tmp)
    tmp.mkdir(parents=True)
    state = {
        "step": step,
        "optimizer": optimizer.state_dict(),
        "scheduler": scheduler.state_dict(),
        # Data and clips come from generators seeded by (seed, step); torch's RNG is the only global one.
        "torch_rng": torch.get_rng_state(),
        "elapsed_s": float(elapsed_s),
    }
    try:
        torch.save(state, tmp / STATE)
        save_model(model, tmp, extra=(STATE,), step=step)  # checksums.json last: its presence means complete
    except Exception as exc:  # torch: RuntimeError; safetensors: its own error
        shutil.rmtree(tmp, ignore_errors=True)  # the last whole checkpoint stays as it was
        raise disk_error(exc, tmp) from exc
    clear(old)
    if final.exists() or final.is_symlink():
        final.rename(old)
    tmp.rename(final)
    clear(old)
    return final


def write_config(run: Path, config: RunConfig) -> None:
    run.mkdir(parents=True, exist_ok=True)
    (run / "config.json").write_text(json.dumps(dump_run_config(config), indent=1) + "\n")


def read_config(run: Path) -> RunConfig:
    path = Path(run) / "config.json"
    if not path.exists():
        raise ConfigError(f"{run}: no config.json; is this a training run folder?")
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: not valid JSON ({exc})") from exc
    try:
        return from_dict(RunConfig, data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from exc


def _corrupt_folders(run: Path, used: Path, required: tuple[str, ...] = ()) -> list[tuple[Path, str]]:
    """The checkpoint folders of ``run`` other than ``used`` that hold a damaged checkpoint, and why: one with
    ``checksums.json`` whose files do not match it, or a ``checkpoint`` without it (only complete folders are
    renamed into place). A ``checkpoint.tmp`` or ``.old`` without it is a save cut short, not a checkpoint."""
    bad = []
    for name in FOLDERS:
        folder = run / name
        if folder == used or not folder.is_dir() or (name != "checkpoint" and folder.is_symlink()):
            continue
        if not (folder / CHECKSUMS).exists():
            if name == "checkpoint":
                bad.append((folder, f"no {CHECKSUMS}"))
            continue
        try:
            verify_files(folder, (WEIGHTS, CONFIG, *required))
        except CheckpointError as exc:
            reason = str(exc).removeprefix(str(folder)).lstrip("/: ") or str(exc)
            with contextlib.suppress(OSError, ValueError, KeyError, TypeError):
                reason = f"step {int(json.loads((folder / CHECKSUMS).read_text())['step'])}: {reason}"
            bad.append((folder, reason))
    return bad


def _set_aside(folder: Path) -> Path:
    """Rename ``folder`` to ``NAME.corrupt`` (``NAME.corrupt.2``, ... when taken): kept, never deleted."""
    target = folder.with_name(folder.name + ".corrupt")
    n = 1
    while target.exists():
        n += 1
        target = folder.with_name(f"{folder.name}.corrupt.{n}")
    folder.rename(target)
    return target


def resume_point(run: Path | str) -> tuple[Path, int]:
    """The checkpoint a resumed run continues from and its step: the newest complete, verified one of the
    run's checkpoint folders (one without ``checksums.json`` is damaged, never used)."""
    run = Path(run)
    found = find_checkpoint(run, required=(STATE,))
    if found is None:
        raise ConfigError(f"{run}: nothing to resume, no checkpoint in it yet")
    return found


def _load_state(path: Path) -> dict[str, Any]:
    try:
        return torch.load(path, weights_only=True)
    except pickle.UnpicklingError as exc:
        raise CheckpointError(
            f"{path}: refused, it holds more than plain tensors and numbers (unsafe to load)"
        ) from exc
    except Exception as exc:  # noqa: BLE001 - a truncated or damaged file: not a usable state
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise CheckpointError(f"{path}: unreadable training state ({type(exc).__name__}: {first})") from exc


def load_training_state(run: Path, model: SceneModel, optimizer, scheduler) -> tuple[int, float]:
    """Restore everything a resumed run needs; returns the step to continue from and the run's wall-clock
    seconds up to it.

    A checkpoint found in the folders of an interrupted swap is moved into place first. A damaged
    checkpoint folder beside the one used (a corrupt newest checkpoint) is named in a warning and kept as
    ``NAME.corrupt``, never deleted.
    """
    folder, step = resume_point(run)
    for bad, reason in _corrupt_folders(run, folder, (STATE,)):
        kept = _set_aside(bad)
        print(
            f"warning: {bad} is corrupt ({reason}); resuming from {folder} (step {step}) instead; the corrupt "
            f"one is kept as {kept}",
            file=sys.stderr,
        )
    final = run / "checkpoint"
    if folder != final:
        shutil.rmtree(final, ignore_errors=True)
        folder.rename(final)
        folder = final
    for name in FOLDERS[1:]:
        clear(run / name)
    model.load_state_dict(load_state_dict(folder))
    state = _load_state(folder / STATE)
    optimizer.load_state_dict(state["optimizer"])
    scheduler.load_state_dict(state["scheduler"])
    torch.set_rng_state(state["torch_rng"])
    if int(state["step"]) != step:
        raise CheckpointError(f"{folder}: {STATE} is of step {state['step']}, {CHECKSUMS} of step {step}")
    return step, float(state.get("elapsed_s", 0.0))
