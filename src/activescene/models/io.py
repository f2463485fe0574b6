"""Model checkpoints without the training stage: ``model.json`` (the ModelConfig) beside ``model.safetensors``.

Anything that only needs a trained model (the active-vision environment, the
query API, evaluation) loads it from here, the one way weights are loaded;
``train.checkpoint`` writes the same files, and the training state, into
``RUN/checkpoint/``. ``checksums.json``, written last, holds the SHA-256 of
every file of the folder: a flipped byte, a truncated or a missing file is
refused with a ``CheckpointError`` that names it.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from activescene.config import from_dict, to_dict
from activescene.data.shards import sha256_file
from activescene.devices import resolve_device
from activescene.errors import CheckpointError, ConfigError
from activescene.models.config import ModelConfig
from activescene.models.model import SceneModel, build_model

CHECKSUMS = "checksums.json"
WEIGHTS, CONFIG = "model.safetensors", "model.json"
PLAN_FILE = "plan.json"
"""A model's best open-loop plan of moves, searched on a val part (``activescene search-plan``), beside its
weights; ``evaluate-active`` scores it as the ``open-loop`` policy."""
FOLDERS = ("checkpoint", "checkpoint.tmp", "checkpoint.old")
"""A run's checkpoint and the two folders of its swap (``activescene.train.checkpoint.save_checkpoint``)."""


def find_checkpoint(run: Path | str, required: tuple[str, ...] = (), warn: bool = False) -> tuple[Path, int] | None:
    """The newest complete, verified checkpoint of a run folder and its step; None if it has none.

    Looks at ``checkpoint`` and at the two folders of an interrupted swap. When a checkpoint folder exists but
    none is complete and intact, raises the ``CheckpointError`` of the first; with ``warn``, a damaged folder
    passed over for an intact one is named on stderr (nothing is moved or deleted here).
    """
    run = Path(run)
    found, errors = [], []
    for rank, name in enumerate(FOLDERS):
        folder = run / name
        if not folder.exists():
            continue
        if not (folder / CHECKSUMS).exists():
            # The swap renames only complete folders into place, so a "checkpoint" without checksums was
            # written before checksums existed: it is loaded (unchecked, with a warning by load_model_weights).
            if name == "checkpoint" and all((folder / f).exists() for f in (WEIGHTS, CONFIG, *required)):
                found.append((_legacy_step(folder), -rank, folder))
            elif name == "checkpoint":
                errors.append(f"{folder}: incomplete checkpoint ({CHECKSUMS} and some files are missing)")
            continue
        try:
            verify_files(folder, (WEIGHTS, CONFIG, *required))
            step = int(json.loads((folder / CHECKSUMS).read_text()).get("step", 0))  # a saved model: no step
        except CheckpointError as exc:
            errors.append(str(exc))
            continue
        found.append((step, -rank, folder))
    if found:
        step, _, folder = max(found)
        if warn:
            for error in errors:
                print(f"warning: passed over a damaged checkpoint ({error}); loading {folder} (step {step})",
                      file=sys.stderr)  # fmt: skip
        return folder, step
    if errors:
        raise CheckpointError(errors[0])
    return None


def _legacy_step(folder: Path) -> int:
    try:
        return int(torch.load(folder / "state.pt", weights_only=True)["step"])
    except Exception:  # noqa: BLE001 - no readable state: a model folder without a step
        return 0


def bundled_path(name: str) -> Path:
    """The folder of a model bundled with the package (``activescene bundle``): ``models/bundled/NAME``."""
    return Path(__file__).parent / "bundled" / name


def resolve(path: Path | str) -> Path:
    """A folder, or the name of a bundled model (``"cpu-small"``) when no such folder exists."""
    name = str(path)
    if not Path(path).exists() and "/" not in name and name not in ("", ".", "..") and bundled_path(name).is_dir():
        return bundled_path(name)
    return Path(path)


def model_folder(path: Path | str) -> Path:
    """A model folder (weights beside ``model.json``: a bundled model, a ``checkpoint/``), a run folder, or a
    bundled model's name -> the folder to load weights from (a run's newest complete checkpoint)."""
    path = resolve(path)
    if not path.is_dir():
        raise ConfigError(f"{path}: no such run or model folder")
    if (path / WEIGHTS).exists() or (path / CHECKSUMS).exists():
        return path
    found = find_checkpoint(path)
    return path / "checkpoint" if found is None else found[0]


def write_checksums(folder: Path, files: tuple[str, ...], step: int | None = None) -> None:
    record = {"sha256": {name: sha256_file(folder / name) for name in files}}
    if step is not None:
        record["step"] = step
    (folder / CHECKSUMS).write_text(json.dumps(record, indent=1) + "\n")


def verify_files(folder: Path, required: tuple[str, ...] = (WEIGHTS, CONFIG)) -> None:
    """Check every file ``checksums.json`` lists (and the ``required`` ones) against its SHA-256."""
    try:
        listed = json.loads((folder / CHECKSUMS).read_text())["sha256"]
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise CheckpointError(f"{folder / CHECKSUMS}: unreadable ({exc})") from exc
    for name in sorted(set(listed) | set(required)):
        path = folder / name
        if name not in listed:
            raise CheckpointError(f"{path}: not listed in {CHECKSUMS}")
        if not path.exists():
            raise CheckpointError(f"{path}: missing from the checkpoint")
        if sha256_file(path) != listed[name]:
            raise CheckpointError(f"{path}: does not match its SHA-256 in {CHECKSUMS} (corrupt or truncated)")


def save_model(model: SceneModel, folder: Path | str, extra: tuple[str, ...] = (), step: int | None = None) -> None:
    """Weights and config into ``folder``, then the checksums of those and of the ``extra`` files there."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    save_file({k: v.contiguous() for k, v in model.state_dict().items()}, folder / WEIGHTS)
    (folder / CONFIG).write_text(json.dumps(to_dict(model.config), indent=1) + "\n")
    write_checksums(folder, (WEIGHTS, CONFIG, *extra), step)


def read_model_config(folder: Path) -> ModelConfig:
    try:
        data = json.loads((folder / CONFIG).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{folder / CONFIG}: unreadable model config ({exc})") from exc
    try:
        return from_dict(ModelConfig, data)
    except ConfigError as exc:
        raise CheckpointError(f"{folder / CONFIG}: {exc}") from exc


def load_state_dict(folder: Path, device: str | torch.device = "cpu") -> dict[str, torch.Tensor]:
    """The verified weights of a model folder, on ``device`` (any name ``activescene.devices`` takes)."""
    device = resolve_device(device)  # an absent or malformed device is a device error, not "unreadable weights"
    try:
        return load_file(folder / WEIGHTS, device=str(device))
    except (SafetensorError, OSError) as exc:
        raise CheckpointError(f"{folder / WEIGHTS}: unreadable weights ({exc})") from exc


def load_model_weights(
    path: Path | str, device: str | torch.device = "cpu", trust_unverified: bool = False
) -> SceneModel:
    """The model saved in a run folder (or model folder), verified against its checksums, in eval mode.

    ``device``: ``cpu``, ``cpu:0``, ``cuda``, ``cuda:N``, ``mps``, ``auto`` or a ``torch.device``, checked
    (``activescene.devices.resolve_device``) before anything is read. A folder without ``checksums.json``
    (deleted, or written before checksums) cannot be checked and is refused, unless ``trust_unverified``,
    which loads it with a warning.
    """
    device = resolve_device(device)
    folder = model_folder(path)
    if not (folder / WEIGHTS).exists():
        raise ConfigError(f"{path}: no checkpoint ({folder / WEIGHTS} is missing); train first or pick another run")
    if (folder / CHECKSUMS).exists():
        verify_files(folder)
    elif not trust_unverified:
        raise CheckpointError(f"{folder}: no {CHECKSUMS}, so its weights cannot be checked (deleted, or written "
                              "before checksums); refused, pass trust_unverified=True to load it anyway")  # fmt: skip
    else:
        print(f"warning: {folder} has no {CHECKSUMS}; loading its weights unchecked (trust_unverified)",
              file=sys.stderr)  # fmt: skip
    model = build_model(read_model_config(folder))
    try:
        model.load_state_dict(load_state_dict(folder, device))
    except RuntimeError as exc:
        lines = [line.strip() for line in str(exc).splitlines()[1:] if line.strip()]
        detail = lines[0] if lines else str(exc)
        raise CheckpointError(
            f"{folder / WEIGHTS}: does not fit the model its model.json builds ({detail}); written by another "
            "version of activescene?"
        ) from exc
    return model.to(device).eval()


def load_trained(
    run: Path | str, device: str | torch.device = "cpu", trust_unverified: bool = False
) -> tuple[SceneModel, int]:
    """The model of a run folder's newest complete checkpoint (or of a model folder) and its step; a damaged
    newer checkpoint passed over is named in a warning. ``trust_unverified``: as ``load_model_weights``."""
    device = resolve_device(device)
    run = resolve(run)
    if not run.is_dir():
        raise ConfigError(f"{run}: no such run or model folder")
    found = None if (run / WEIGHTS).exists() else find_checkpoint(run, warn=True)
    if found is None:
        return load_model_weights(run, device, trust_unverified), _saved_step(run)
    folder, step = found
    return load_model_weights(folder, device, trust_unverified), step


def _saved_step(folder: Path) -> int:
    try:
        return int(json.loads((folder / CHECKSUMS).read_text()).get("step", 0))
    except (OSError, json.JSONDecodeError, TypeError, ValueError):
        return 0
