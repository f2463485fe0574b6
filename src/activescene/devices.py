"""One way to name a device, for every API call, config field and CLI ``--device``.

``resolve_device`` takes ``"auto"`` (CUDA when present, else MPS when present, else the CPU), ``"cpu"``
(or ``"cpu:0"``), ``"cuda"``, ``"cuda:N"``, ``"mps"`` or a ``torch.device``, and returns the
``torch.device`` to use. A malformed name, or a device this machine does not have, is refused with a
one-line ``ConfigError`` that names the value, before any weights are read.
"""

from __future__ import annotations

import re

import torch

from activescene.errors import ConfigError

EXPECTED = "cpu, cuda or cuda:N (also auto, mps and cpu:0)"
"""What a device may be called, as the error messages say it."""

_NAME = re.compile(r"(cpu|cuda|mps)(?::(\d+))?")


def parse_device(device: str | torch.device, field: str | None = None) -> torch.device | None:
    """The device a name spells (None for ``"auto"``), checking only the spelling, not this machine.

    ``field`` (e.g. ``"train.device"``) makes the message read as a config field's:
    ``FIELD: expected ..., got VALUE``; without it, ``device VALUE: expected ...``.
    """
    if isinstance(device, torch.device):
        kind, index = device.type, device.index
    elif isinstance(device, str) and device == "auto":
        return None
    else:
        match = _NAME.fullmatch(device) if isinstance(device, str) else None
        if match is None:
            raise ConfigError(_malformed(device, field))
        kind, index = match[1], None if match[2] is None else int(match[2])
    if kind not in ("cpu", "cuda", "mps"):
        raise ConfigError(_malformed(device, field))
    if kind == "cpu" and index not in (None, 0):
        raise ConfigError(_message(device, field, "torch has one CPU device, cpu (or cpu:0)"))
    if kind == "mps" and index not in (None, 0):
        raise ConfigError(_message(device, field, "there is one MPS device, mps"))
    # A CPU or MPS tensor's device has no index: cpu:0 is cpu, so that devices compare equal.
    return torch.device(kind) if kind != "cuda" else torch.device("cuda", index)


def resolve_device(device: str | torch.device = "auto", field: str | None = None) -> torch.device:
    """The ``torch.device`` to run on, refused (``ConfigError``, one line) when malformed or not on this machine.

    ``"auto"`` picks CUDA when present, else MPS when present, else the CPU. ``field`` names the config
    field the value came from (``"train.device"``) for the message; see ``parse_device``.
    """
    dev = parse_device(device, field)
    if dev is None:
        if torch.cuda.is_available():
            return torch.device("cuda")
        return torch.device("mps") if _mps_available() else torch.device("cpu")
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            problem = "no CUDA device on this machine (torch.cuda.is_available() is False); use 'cpu' or 'auto'"
            raise ConfigError(_message(device, field, problem))
        count = torch.cuda.device_count()
        if dev.index is not None and dev.index >= count:
            have = "1 CUDA device (cuda:0)" if count == 1 else f"{count} CUDA devices (cuda:0 to cuda:{count - 1})"
            raise ConfigError(_message(device, field, f"this machine has {have}; use one of those, 'cpu' or 'auto'"))
    if dev.type == "mps" and not _mps_available():
        problem = "no MPS device on this machine (torch.backends.mps.is_available() is False); use 'cpu' or 'auto'"
        raise ConfigError(_message(device, field, problem))
    return dev


def _mps_available() -> bool:
    mps = getattr(torch.backends, "mps", None)
    return bool(mps is not None and mps.is_available())


def _shown(device: object) -> str:
    return repr(str(device)) if isinstance(device, torch.device) else repr(device)


def _malformed(device: object, field: str | None) -> str:
    if field is not None:  # the form of every config field's error: "train.optimizer: expected ..., got 'x'"
        return f"{field}: expected auto, cpu or cuda (also cuda:N, mps and cpu:0), got {_shown(device)}"
    return f"device {_shown(device)}: expected {EXPECTED}"


def _message(device: object, field: str | None, problem: str) -> str:
    if field is not None:
        return f"{field}: {device}, but {problem}"
    return f"device {_shown(device)}: {problem}"
