"""Exceptions shared by every stage.

Each error names the file, field or value at fault so that a user can fix the
input without reading a traceback.
"""

from __future__ import annotations

from pathlib import Path


class ActivesceneError(Exception):
    """Base class of every error this package raises on bad input."""


class ConfigError(ActivesceneError, ValueError):
    """A configuration value is missing, unknown or impossible."""


class SceneValidationError(ActivesceneError, ValueError):
    """A scene description does not follow the ``activescene/scene-v1`` schema."""


class DatasetError(ActivesceneError):
    """A dataset folder or shard is missing, corrupt or inconsistent."""


class CheckpointError(ActivesceneError):
    """A checkpoint or model folder is missing a file, or a file does not match its checksum."""


def disk_error(exc: BaseException, where: Path) -> BaseException:
    """torch and safetensors report a full disk as a RuntimeError (or their own error) naming no errno: as an
    ``OSError(ENOSPC)`` naming ``where``, so the command says "disk full" in one line; anything else as it was."""
    import errno

    if isinstance(exc, OSError) and exc.errno is not None:
        return exc
    text = str(exc).lower()
    if "no space left" in text or "enospc" in text or "file write failed" in text:
        return OSError(errno.ENOSPC, "No space left on device", str(where))
    if "quota" in text:
        return OSError(errno.EDQUOT, "Disk quota exceeded", str(where))
    if "unexpected pos" in text and _nearly_full(where):  # torch's zip writer after a short write: no errno kept
        return OSError(errno.ENOSPC, "No space left on device", str(where))
    return exc


def _nearly_full(where: Path, margin: int = 64 * 2**20) -> bool:
    """Whether the file system holding ``where`` (or its nearest existing parent) has under ``margin`` bytes free."""
    import shutil

    path = Path(where)
    while not path.exists() and path != path.parent:
        path = path.parent
    try:
        return shutil.disk_usage(path).free < margin
    except OSError:
        return False
