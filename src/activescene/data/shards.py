"""Tar shards in the WebDataset convention, written atomically and bit-reproducibly.

A member ``KEY.EXT`` belongs to sample ``KEY`` (the name up to the first dot).
Members carry fixed metadata (mtime 0, uid/gid 0, mode 0644, plain ustar
headers) so that the same samples always give the same bytes. A shard is
written to a hidden temporary file in the same folder, flushed to disk and
renamed into place, so a reader never finds a half-written shard.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import socket
import tarfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from activescene.errors import DatasetError


def sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def temporary_path(path: Path) -> Path:
    """Hidden and unique per writer: host and process id (fan-out may share one folder across machines)."""
    return path.with_name(f".{path.name}.tmp.{socket.gethostname()}.{os.getpid()}")


def dead_temporaries(path: Path) -> list[Path]:
    """Temporary files of ``path`` left by processes of this host that no longer run (a kill -9)."""
    stale = []
    for tmp in path.parent.glob(f".{path.name}.tmp.{socket.gethostname()}.*"):
        pid = tmp.name.rsplit(".", 1)[-1]
        if pid.isdigit() and not _running(int(pid)):
            stale.append(tmp)
    return stale


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see either the old or the new file."""
    tmp = temporary_path(path)
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        if exc.filename is None:  # a write or fsync names no file: name the one it was for
            raise OSError(exc.errno, exc.strerror, str(path)) from exc
        raise
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_json(path: Path, data: Any) -> None:
    atomic_write_bytes(path, (json.dumps(data, indent=1) + "\n").encode())


def atomic_write_text(path: Path, text: str) -> None:
    """``path.write_text(text)`` written whole, then renamed: a reader or a full disk never leaves half a file,
    and a symbolic link at ``path`` is replaced, not written through."""
    atomic_write_bytes(path, text.encode("utf-8"))


def tar_bytes(samples: list[tuple[str, dict[str, bytes]]]) -> bytes:
    """A deterministic tar of ``(key, {extension: bytes})`` samples, in order."""
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w", format=tarfile.USTAR_FORMAT) as tar:
        for key, files in samples:
            if "." in key or "/" in key:
                raise ValueError(f"sample key {key!r} may not contain '.' or '/'")
            for ext, data in files.items():
                info = tarfile.TarInfo(f"{key}.{ext}")
                info.size = len(data)
                info.mtime = 0
                info.mode = 0o644
                info.uid = info.gid = 0
                info.uname = info.gname = ""
                tar.addfile(info, io.BytesIO(data))
    return buffer.getvalue()


def write_shard(path: Path, samples: list[tuple[str, dict[str, bytes]]]) -> dict[str, Any]:
    """Atomically write a shard; returns its checksum record (for the sidecar/manifest)."""
    data = tar_bytes(samples)
    atomic_write_bytes(path, data)
    return {
        "file": path.name,
        "bytes": len(data),
        "sha256": sha256_bytes(data),
        "samples": [
            {"key": key, "members": {ext: sha256_bytes(blob) for ext, blob in files.items()}} for key, files in samples
        ],
    }


def iter_shard(path: Path, data: bytes | None = None) -> Iterator[tuple[str, dict[str, bytes]]]:
    """Samples ``(key, {extension: bytes})`` of a shard, in file order (from ``data``, the shard's bytes, when
    given; ``path`` then only names it).

    A truncated or unreadable shard raises ``DatasetError`` naming the shard
    and the last sample read intact.
    """
    last = None
    try:
        source = {"name": path} if data is None else {"fileobj": io.BytesIO(data)}
        with tarfile.open(mode="r:", **source) as tar:
            key, files = None, {}
            for member in tar:
                if not member.isfile():
                    continue
                name = member.name.rsplit("/", 1)[-1]
                k, _, ext = name.partition(".")
                if k != key:
                    if key is not None:
                        yield key, files
                        last = key
                    key, files = k, {}
                handle = tar.extractfile(member)
                data = handle.read() if handle else b""
                if len(data) != member.size:
                    raise DatasetError(f"{path}: member {name} is truncated")
                files[ext] = data
            if key is not None:
                yield key, files
    except (tarfile.TarError, EOFError, OSError) as exc:
        after = f" after sample {last}" if last else ""
        raise DatasetError(f"{path}: unreadable or truncated shard{after} ({exc})") from exc
