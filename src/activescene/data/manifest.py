"""A part's folder as ``generate`` keeps it: its shards' names (``Job``), what made it (``Job.identity``, in the
manifest and every sidecar, refused when another run's differs), the manifest rebuilt from the sidecars
(``write_manifest``), which shards are done (their sidecar and SHA-256 agree) and which files are strangers."""

from __future__ import annotations

import contextlib
import json
import os
import socket
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from activescene.config import from_dict, to_dict
from activescene.data.config import DatasetConfig
from activescene.data.shards import _running, atomic_write_json, sha256_file
from activescene.errors import ConfigError, DatasetError
from activescene.scene.sample import scene_id
from activescene.scene.world import THESIS
from activescene.version import __version__

MANIFEST_SCHEMA = "activescene/dataset-v1"


def part_dir(root: Path | str, split: str, part: str) -> Path:
    return Path(root) / split / part


def shard_name(split: str, part: str, k: int) -> str:
    """``occluded-train-000000.tar``: split and part in the name, so that parts pooled in one folder do not
    collide."""
    return f"{split}-{part}-{k:06d}.tar"


@dataclass(frozen=True)
class Job:
    root: Path
    split: str
    part: str
    num_scenes: int
    base_seed: int
    config: DatasetConfig

    @property
    def folder(self) -> Path:
        return part_dir(self.root, self.split, self.part)

    @property
    def num_shards(self) -> int:
        return -(-self.num_scenes // self.config.scenes_per_shard)

    def shard_path(self, k: int) -> Path:
        """Shard k of this part."""
        return self.folder / shard_name(self.split, self.part, k)

    def shard_indices(self, k: int) -> range:
        n = self.config.scenes_per_shard
        return range(k * n, min(self.num_scenes, (k + 1) * n))

    def identity(self) -> dict[str, Any]:
        """What made the part: its arguments, and outside the thesis's world the world itself (every shape's
        name, symmetry and mesh hash), so a resumed run after a catalogue or a mesh changed is refused, not
        mixed into the part."""
        world = self.config.scene.resolved_world()
        return {
            "schema": MANIFEST_SCHEMA,
            "split": self.split,
            "part": self.part,
            "num_scenes": self.num_scenes,
            "base_seed": self.base_seed,
            "version": __version__,
            "config": to_dict(self.config),
            **({"world": world.to_dict()} if world != THESIS else {}),  # the thesis's manifests as they were
        }


def check_identity(job: Job) -> None:
    """Refuse to write into a folder made with other arguments, naming the first field that differs. A
    manifest with no finished shard is replaced only when the run that wrote it is gone (a run that failed
    before its first shard): a fan-out job (``--shards I/N``) still rendering its first shard has written
    nothing else yet, and a second job started beside it with other arguments must not take the folder over."""
    manifest = job.folder / "manifest.json"
    if not manifest.exists():
        return
    if manifest.is_dir():
        raise DatasetError(f"{manifest}: a folder where the part's manifest should be; move it aside")
    try:
        old = json.loads(manifest.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{manifest}: unreadable manifest ({exc}); move the folder aside") from exc
    if not isinstance(old, dict):
        raise DatasetError(f"{manifest}: not an activescene manifest; move the folder aside")
    where = identity_difference(old, job.identity())
    if where is None:
        return
    if not old.get("shards") and not any(
        job.shard_path(k).with_suffix(".json").exists() for k in range(job.num_shards)
    ):
        writer = old.get("started_by")
        if not writer_alive(writer):
            return
        raise DatasetError(
            f"{job.folder}: another generate job (process {writer.get('pid')} on {writer.get('host')}) is writing "
            f"this part with a different '{where[0]}' ({where[1]!r:.200} instead of {where[2]!r:.200}); start "
            f"every --shards job with the same arguments, or use another --out (if that job is gone, delete {manifest})"
        )
    raise DatasetError(
        f"{job.folder} holds a dataset made with a different '{where[0]}' "
        f"({where[1]!r:.200} instead of {where[2]!r:.200}); use another --out or the same arguments"
    )


def identity_difference(old: Any, mine: dict[str, Any]) -> tuple[str, Any, Any] | None:
    """The first field (dotted path, old value, ``mine``'s value) where a manifest's or a sidecar's record of
    what made a part (``Job.identity``) differs from ``mine``; None when they agree."""
    if not isinstance(old, dict):
        return ("identity", old, mine)
    old = dict(old)
    if isinstance(old.get("config"), dict):
        # Fields added to the config since that dataset was made take their defaults, which it was made with.
        with contextlib.suppress(ConfigError):  # a field this version does not know: reported below
            old["config"] = to_dict(from_dict(DatasetConfig, old["config"]))
    for key, value in mine.items():
        if old.get(key) != value:
            return first_difference(old.get(key), value, key)
    return None


def writer_alive(writer: Any) -> bool:
    """Whether the generate run recorded in an empty manifest's ``started_by`` may still be running: a
    process of this host that runs, or one of another host (which cannot be told from here)."""
    if not isinstance(writer, dict) or not isinstance(writer.get("pid"), int):
        return False  # written before runs recorded themselves: replaced, as it always was
    if writer.get("host") != socket.gethostname():
        return True
    return writer["pid"] != os.getpid() and _running(writer["pid"])


def first_difference(a: Any, b: Any, path: str) -> tuple[str, Any, Any]:
    """The dotted path of the first leaf where nested dicts ``a`` and ``b`` differ, and both values there."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            if a.get(key) != b.get(key):
                return first_difference(a.get(key), b.get(key), f"{path}.{key}")
    return path, a, b


def write_manifest(job: Job, started: bool = False) -> dict[str, Any]:
    """Rebuild ``manifest.json`` from the sidecars present now. A sidecar written by a job with other
    arguments (a fan-out job on another machine, where the folder's locks may not reach) is refused.
    ``started``: the manifest of a run that has no shard yet, which records the run (``started_by``)."""
    shards = []
    mine = job.identity()
    for k in range(job.num_shards):
        sidecar = job.shard_path(k).with_suffix(".json")
        if sidecar.exists():
            try:
                record = json.loads(sidecar.read_text())
            except json.JSONDecodeError as exc:
                raise DatasetError(
                    f"{sidecar}: unreadable sidecar ({exc}); delete it and its shard to redo them"
                ) from exc
            where = identity_difference(record["identity"], mine) if "identity" in record else None
            if where is not None:
                raise DatasetError(
                    f"{sidecar}: written by a generate job with a different '{where[0]}' ({where[1]!r:.200} "
                    f"instead of {where[2]!r:.200}); start every --shards job with the same arguments"
                )
            shards.append(
                {
                    "file": record["file"],
                    "first_index": record["first_index"],
                    "count": len(record["samples"]),
                    "bytes": record["bytes"],
                    "sha256": record["sha256"],
                }
            )
    done = sum(s["count"] for s in shards)
    manifest = {
        **job.identity(),
        "scenes_per_shard": job.config.scenes_per_shard,
        "num_shards": job.num_shards,
        "complete": len(shards) == job.num_shards,
        "scenes_written": done,
        "bytes": sum(s["bytes"] for s in shards),
        "shards": shards,
    }
    if started and not shards:
        manifest["started_by"] = {"host": socket.gethostname(), "pid": os.getpid()}
    atomic_write_json(job.folder / "manifest.json", manifest)
    return manifest


def shard_done(job: Job, k: int) -> bool:
    """Shard k is done when its sidecar exists and the shard has the size and SHA-256 the sidecar records (a
    truncated, damaged or replaced shard is made again: it is a pure function of its index). A folder where
    the shard or its sidecar should be is refused, never removed."""
    tar = job.shard_path(k)
    sidecar = tar.with_suffix(".json")
    for path in (tar, sidecar):
        if path.is_dir():
            raise DatasetError(f"{path}: a folder where a shard's file should be; move it aside and rerun")
    if not (tar.exists() and sidecar.exists()):
        return False
    try:
        record = json.loads(sidecar.read_text())
        size, digest = record["bytes"], record["sha256"]
        keys = [s["key"] for s in record["samples"]]
        placed = (record.get("first_index"), record.get("file"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError):
        size = digest = keys = placed = None
    if size != tar.stat().st_size or digest != sha256_file(tar):
        print(f"{tar}: does not match its sidecar {sidecar.name}; making it again", file=sys.stderr)
        sidecar.unlink()
        return False
    expected = [scene_id(job.split, job.part, i) for i in job.shard_indices(k)]
    where = (job.shard_indices(k).start, tar.name)
    if keys != expected or placed != where:  # another shard's scenes or record under this name: made again
        print(
            f"{tar}: its sidecar does not record shard {k} (scenes {expected[0]}..{expected[-1]}, first index "
            f"{where[0]}); making it again",
            file=sys.stderr,
        )
        sidecar.unlink()
        return False
    return True


def strangers(job: Job) -> list[Path]:
    """Shards in the part's folder that are no shard of it (an orphan ``verify`` reports): never removed."""
    own = {job.shard_path(k).name for k in range(job.num_shards)}
    return sorted(p for p in job.folder.glob("*.tar") if p.name not in own)


def load_manifest_dict(folder: Path) -> dict[str, Any]:
    try:
        data = json.loads((folder / "manifest.json").read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return {}
    return data if isinstance(data, dict) else {}
