"""Model checkpoints without the training stage: ``model.json`` (the ModelConfig) beside ``model.safetensors``.

``load`` is the one way a trained model is loaded, from a bundled model's
name, a run folder or a model folder: the query API, evaluation, the
active-vision environments, bundling, training's ``init_from`` and the scripts
all call it. ``train.checkpoint`` writes the same files, and the training
state, into ``RUN/checkpoint/``. ``checksums.json``, written last, holds the
SHA-256 of every file of the folder: a flipped byte, a truncated or a missing
file (``checksums.json`` included) is refused with a ``CheckpointError`` that
names it.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path
from typing import NamedTuple

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file
from torch.overrides import TorchFunctionMode

from activescene.config import from_dict, to_dict
from activescene.data.shards import atomic_write_bytes, sha256_bytes, sha256_file
from activescene.devices import resolve_device
from activescene.errors import ActivesceneError, CheckpointError, ConfigError
from activescene.models.config import ModelConfig
from activescene.models.model import SceneModel, build_model

CHECKSUMS = "checksums.json"
WEIGHTS, CONFIG = "model.safetensors", "model.json"
PLAN_FILE = "plan.json"
"""A model's best open-loop plan of moves, searched on a val part (``activescene search-plan``), beside its
weights; ``evaluate-active`` scores it as the ``open-loop`` policy."""
GREEDY_STEM = "greedy-seek"
"""A learned seek policy beside a model: ``GREEDY_STEM.safetensors`` and ``.json`` (``active.greedy``)."""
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
        if not folder.exists() or (name != "checkpoint" and folder.is_symlink()):
            continue  # the swap never makes a link: one at its scratch names is not a checkpoint of this run
        if not (folder / CHECKSUMS).exists():
            # The swap renames only complete folders into place (checksums written last), so a "checkpoint"
            # without them was damaged; the .tmp or .old of an interrupted swap without them is a save cut short.
            if name == "checkpoint":
                errors.append(f"{folder}: no {CHECKSUMS}, so its files cannot be checked; damaged checkpoint")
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
                print(
                    f"warning: passed over a damaged checkpoint ({error}); loading {folder} (step {step})",
                    file=sys.stderr,
                )
        return folder, step
    if errors:
        raise CheckpointError(errors[0])
    return None


BUNDLED = Path(__file__).parent / "bundled"


def bundled_path(name: str) -> Path:
    """The folder of a model bundled with the package (``activescene bundle``): ``models/bundled/NAME``, or, where
    a ``bundle --force`` was killed between moving the old one aside and the new one in, the old one aside."""
    path, aside = BUNDLED / name, BUNDLED / f".{name}.old"
    return aside if not path.exists() and (aside / CONFIG).exists() else path


# Bundled models that were shipped under another name: load_model of the old name says where it went.
RENAMED = {
    "cpu-small-looks": "cpu-small (the randomised-look model became the default; the thesis's recipe is "
    "cpu-small-plain)"
}


def bundled_names() -> list[str]:
    """The models bundled with the package, by name."""
    names = {p.name for p in BUNDLED.iterdir() if (p / CONFIG).exists() and p.name[:1].isalnum() and "." not in p.name}
    names |= {p.name[1:-4] for p in BUNDLED.glob(".*.old") if (p / CONFIG).exists()}  # kept aside by a killed bundle
    return sorted(names)  # a bundle's work folders (.NAME.new) are no models


def resolve(path: Path | str) -> Path:
    """A folder, or the name of a bundled model (``"cpu-small"``) when no such folder exists; an empty name is
    refused (it would be the working folder)."""
    name = str(path)
    if isinstance(path, str) and not path.strip():
        raise ConfigError("model: an empty name; name a run folder, a model folder or a bundled model (cpu-small)")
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
    atomic_write_bytes(folder / CHECKSUMS, (json.dumps(record, indent=1) + "\n").encode())


def replace_config(folder: Path, config: ModelConfig) -> None:
    """Rewrite a model folder's ``model.json`` (a decision rule changed: no weight) so that a kill at any moment
    leaves a folder that loads: ``checksums.json`` first lists the new file's SHA-256 with the old one as
    ``replacing`` (either is whole), then ``model.json`` is replaced, then the checksums without ``replacing``.
    Every write is whole, then renamed."""
    verify_files(folder)  # the files as they are now are whole (a rewrite cut short included)
    record = json.loads((folder / CHECKSUMS).read_text())
    record.pop("replacing", None)
    text = (json.dumps(to_dict(config), indent=1) + "\n").encode()
    old = sha256_file(folder / CONFIG)  # the file there now, which a kill below may leave in place
    record["sha256"][CONFIG] = sha256_bytes(text)
    atomic_write_bytes(
        folder / CHECKSUMS, (json.dumps({**record, "replacing": {CONFIG: old}}, indent=1) + "\n").encode()
    )
    atomic_write_bytes(folder / CONFIG, text)
    atomic_write_bytes(folder / CHECKSUMS, (json.dumps(record, indent=1) + "\n").encode())


def verify_files(folder: Path, required: tuple[str, ...] = (WEIGHTS, CONFIG)) -> None:
    """Check every file ``checksums.json`` lists (and the ``required`` ones) against its SHA-256 (or, for a file
    whose rewrite a kill cut short, ``replace_config``, the SHA-256 it had before: the old file, whole)."""
    try:
        record = json.loads((folder / CHECKSUMS).read_text())
        listed, before = record["sha256"], record.get("replacing", {})
        if not isinstance(before, dict):
            raise TypeError("'replacing' is not a mapping")
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise CheckpointError(f"{folder / CHECKSUMS}: unreadable ({exc})") from exc
    for name in sorted(set(listed) | set(required)):
        path = folder / name
        if name not in listed:
            raise CheckpointError(f"{path}: not listed in {CHECKSUMS}")
        if not path.exists():
            raise CheckpointError(f"{path}: missing from the checkpoint")
        if sha256_file(path) not in (listed[name], before.get(name)):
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


class Loaded(NamedTuple):
    """What ``load`` gives: the network (eval mode), the training step its weights are from (0 for a model
    folder saved without one) and the folder they were read from."""

    model: SceneModel
    step: int
    folder: Path


def load(source: Path | str, device: str | torch.device = "cpu") -> Loaded:
    """A trained model from a bundled model's name (``"cpu-small"``), a run folder (its newest complete,
    verified checkpoint; a damaged newer one passed over is named in a warning) or a model folder, verified
    against its ``checksums.json``, on ``device``, in eval mode.

    ``device``: ``cpu``, ``cpu:0``, ``cuda``, ``cuda:N``, ``mps``, ``auto`` or a ``torch.device``, checked
    (``activescene.devices.resolve_device``) before anything is read. A folder without ``checksums.json``
    cannot be checked and is refused; so is a name that is neither a folder nor a bundled model (the error
    lists the bundled ones)."""
    device = resolve_device(device)
    path = resolve(source)
    if not path.is_dir():
        if not path.exists() and "/" not in str(source) and str(source) not in ("", ".", ".."):
            renamed = f"; it was renamed {RENAMED[str(source)]}" if str(source) in RENAMED else ""
            raise ConfigError(
                f"'{source}': no such run or model folder, and no bundled model of that name "
                f"(bundled: {', '.join(bundled_names())}){renamed}"
            )
        raise ConfigError(f"{source}: no such run or model folder")
    attempts = 0
    while True:
        before = swap_state(path)
        try:
            return _load_once(source, path, device)
        except (ActivesceneError, OSError):
            # A run whose checkpoint was swapped while it was read (a training run saving beside the reader):
            # the folders changed under the read, so nothing is corrupt; read the last whole checkpoint again.
            attempts += 1
            if attempts == SWAP_RETRIES or swap_state(path) == before:
                raise
            time.sleep(0.05)


SWAP_RETRIES = 5
"""Reads of a run whose checkpoint swap runs beside them (``load``) before an error is believed."""


def swap_state(run: Path) -> tuple:
    """What a checkpoint swap changes in a run folder: which of its folders exist, and each one's
    ``checksums.json`` (its inode and modification time)."""
    state = []
    for name in FOLDERS:
        try:
            stat = (run / name / CHECKSUMS).stat()
            state.append((name, stat.st_ino, stat.st_mtime_ns))
        except OSError:
            state.append((name, (run / name).exists()))
    return tuple(state)


def _load_once(source: Path | str, path: Path, device: torch.device) -> Loaded:
    if (path / WEIGHTS).exists() or (path / CHECKSUMS).exists():
        folder, step = path, None
    else:
        found = find_checkpoint(path, warn=True)
        if found is None:
            raise ConfigError(
                f"{source}: no checkpoint ({path / 'checkpoint' / WEIGHTS} is missing); train first or pick another run"
            )
        folder, step = found
    if not (folder / WEIGHTS).exists():
        raise ConfigError(f"{source}: no checkpoint ({folder / WEIGHTS} is missing); train first or pick another run")
    if not (folder / CHECKSUMS).exists():
        raise CheckpointError(
            f"{folder}: no {CHECKSUMS}, so its weights cannot be checked; refused (a folder "
            "that `activescene train` or `bundle` writes has one)"
        )
    verify_files(folder)
    model = build_checked(folder, read_model_config(folder))
    try:
        model.load_state_dict(load_state_dict(folder, device))
    except RuntimeError as exc:
        lines = [line.strip() for line in str(exc).splitlines()[1:] if line.strip()]
        detail = lines[0] if lines else str(exc)
        raise CheckpointError(
            f"{folder / WEIGHTS}: does not fit the model its model.json builds ({detail}); written by another "
            "version of activescene?"
        ) from exc
    return Loaded(model.to(device).eval(), _saved_step(folder) if step is None else step, folder)


def build_checked(folder: Path, config) -> SceneModel:
    """The model ``folder``'s model.json builds, refused in one line when it does not fit the weights file: each
    width may be within its limit and their product still ask for gigabytes, so the build runs under an
    allocation budget (twice the numbers the file's header lists, and 16 M to spare) and stops before a tensor
    past it is made; a model within it whose numbers differ from the file's is refused before its weights load."""
    have = weight_numbers(folder / WEIGHTS)
    budget = _AllocationBudget(2 * have + 2**24)
    try:
        with budget:
            model = build_model(config)
    except _OverBudgetError:
        raise CheckpointError(
            f"{folder / WEIGHTS}: holds {have:,} numbers, the model its model.json describes at least "
            f"{budget.asked:,}; the two do not belong together (refused before building it)"
        ) from None
    except (ValueError, RuntimeError) as exc:  # torch's modules refuse widths that do not fit each other
        raise CheckpointError(f"{folder / CONFIG}: builds no model ({exc})"[:300]) from exc
    wanted = sum(t.numel() for t in model.state_dict().values())
    if wanted != have:
        raise CheckpointError(
            f"{folder / WEIGHTS}: holds {have:,} numbers, the model its model.json describes {wanted:,}; the two do "
            "not belong together (refused before its weights load)"
        )
    return model


def weight_numbers(path: Path) -> int:
    """How many numbers a safetensors file holds, from its header alone (no tensor is read)."""
    import math

    from safetensors import safe_open

    try:
        with safe_open(str(path), "pt") as f:
            return sum(math.prod(f.get_slice(k).get_shape()) for k in f.keys())  # noqa: SIM118 - no __iter__
    except Exception as exc:  # noqa: BLE001 - safetensors raises its own kinds on a damaged header
        raise CheckpointError(f"{path}: unreadable weights ({type(exc).__name__}: {exc})"[:300]) from exc


class _OverBudgetError(Exception):
    pass


class _AllocationBudget(TorchFunctionMode):
    """Counts the numbers of the tensors torch's factories are asked for while a model is built (thread-local, as
    torch's modes are) and raises ``_OverBudgetError`` before making the one that passes ``budget``."""

    FACTORIES = frozenset({torch.empty, torch.zeros, torch.ones, torch.rand, torch.randn, torch.full})

    def __init__(self, budget: int) -> None:
        super().__init__()
        self.budget, self.asked = budget, 0

    def __torch_function__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        if func in self.FACTORIES:
            size = kwargs.get("size", args[0] if args and not isinstance(args[0], int) else args)  # (2, 3) or 2, 3
            self.asked += math.prod(int(n) for n in size)
            if self.asked > self.budget:
                raise _OverBudgetError
        return func(*args, **kwargs)


def _saved_step(folder: Path) -> int:
    try:
        return int(json.loads((folder / CHECKSUMS).read_text()).get("step", 0))
    except (OSError, json.JSONDecodeError, TypeError, ValueError):
        return 0
