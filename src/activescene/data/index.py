"""Random access to the scenes of dataset paths (``SceneIndex``): the member offsets of every tar shard, read
once from its headers after the shard is checked against its sidecar, and each member checked again on read."""

from __future__ import annotations

import io
import os
import tarfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from activescene.data.codec import SceneRecord, decode_sample
from activescene.data.read import check_sample, list_shards, read_checked
from activescene.errors import ConfigError, DatasetError


@dataclass(frozen=True)
class _Entry:
    shard: Path
    key: str
    members: dict[str, tuple[int, int]]  # extension -> (offset, size)
    hashes: dict[str, str]  # extension -> SHA-256 from the sidecar


class SceneIndex:
    """Random access to every scene under a dataset path, through tar member offsets.

    ``cache=True`` keeps every scene decoded in memory after its first read (read-only arrays; about 1.2 MB a
    scene at 64 px, so 0.6 GB for a 500-scene part), for loops that visit the same scenes again and again, such
    as reinforcement learning over a part: a read then costs nothing instead of the PNG and JSON decoding
    (about 9 ms a 64-px scene). ``preload()`` reads them all at once."""

    def __init__(self, paths: list[Path | str] | Path | str, cache: bool = False) -> None:
        if not isinstance(cache, bool):
            raise ConfigError(f"cache (cache_scenes): expected true or false, got {cache!r}")
        paths = [paths] if isinstance(paths, str | Path) else list(paths)
        self.entries: list[_Entry] = []
        self.first: dict[str, int] = {}
        """Index of the first scene of each dataset path."""
        for path in paths:
            self.first[str(path)] = len(self.entries)
            for shard in list_shards(path):
                self.entries.extend(_index_shard(shard))
        if not self.entries:
            raise DatasetError(f"no scenes under {', '.join(str(p) for p in paths)}")
        self._files: dict[Path, Any] = {}
        self._pid = os.getpid()
        self._cache: dict[int, SceneRecord] | None = {} if cache else None

    def __len__(self) -> int:
        return len(self.entries)

    def read(self, i: int) -> SceneRecord:
        if self._cache is None:
            return self._read(i)
        record = self._cache.get(i)
        if record is None:
            record = self._read(i)
            for array in (record.rgb, record.depth, record.mask):
                array.setflags(write=False)  # shared by every later read
            self._cache[i] = record
        return record

    def preload(self, progress: Callable[[int, int], None] | None = None) -> None:
        """Read every scene into the cache (``cache=True``); ``progress(done, total)`` after each."""
        if self._cache is None:
            raise ConfigError(
                "preload() keeps the scenes in memory: make the index with cache=True (an "
                "environment with cache_scenes=True)"
            )
        for i in range(len(self)):
            self.read(i)
            if progress is not None:
                progress(i + 1, len(self))

    def close(self) -> None:
        """Close the shard files kept open for reading (a later read opens them again)."""
        for handle in self._files.values():
            handle.close()
        self._files = {}

    def _read(self, i: int) -> SceneRecord:
        if os.getpid() != self._pid:  # a DataLoader worker: open its own handles
            self._files, self._pid = {}, os.getpid()
        entry = self.entries[i]
        handle = self._files.get(entry.shard)
        if handle is None:
            handle = self._files[entry.shard] = open(entry.shard, "rb")  # noqa: SIM115 - kept open for reuse
        files = {}
        for ext, (offset, size) in entry.members.items():
            handle.seek(offset)
            files[ext] = handle.read(size)
        check_sample(entry.shard, {"key": entry.key, "members": entry.hashes}, entry.key, files)
        return decode_sample(entry.key, files, source=str(entry.shard))

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_files": {}, "_cache": None if self._cache is None else {}}  # each its own


def _index_shard(shard: Path) -> list[_Entry]:
    """Member offsets from the tar headers of a shard whose SHA-256 is its sidecar's, with the same scenes in
    the same order and the same members as the sidecar lists; each later read is checked against the member's
    SHA-256 again, so a shard damaged after the index was built is refused too."""
    data, samples = read_checked(shard)  # the whole shard against its SHA-256, once
    entries: dict[str, dict[str, tuple[int, int]]] = {}
    try:
        with tarfile.open(fileobj=io.BytesIO(data), mode="r:") as tar:
            for member in tar:
                if member.isfile():
                    key, _, ext = member.name.rsplit("/", 1)[-1].partition(".")
                    entries.setdefault(key, {})[ext] = (member.offset_data, member.size)
    except (tarfile.TarError, OSError) as exc:
        raise DatasetError(f"{shard}: unreadable shard ({exc}); run `activescene verify`") from exc
    listed = [(s["key"], sorted(s["members"])) for s in samples]
    found = [(key, sorted(members)) for key, members in entries.items()]
    if found != listed:
        bad = next(
            (i for i, (a, b) in enumerate(zip(found, listed, strict=False)) if a != b), min(len(found), len(listed))
        )
        raise DatasetError(
            f"{shard}: its tar headers list {len(found)} scenes, its sidecar {len(listed)} (first difference at scene "
            f"{bad}); corrupt shard, run `activescene verify`"
        )
    return [_Entry(shard, key, entries[key], s["members"]) for (key, _), s in zip(found, samples, strict=True)]
