"""Reading datasets: ``read_scenes(path)`` is the API every later stage uses.

``path`` may be one shard (``.tar``), a split/part folder (with its
``manifest.json``), or any folder above such folders (every manifest below
it, in sorted order). Shards listed in a manifest but missing, and shards
whose size disagrees with the manifest, are reported, never skipped.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

from activescene.data.codec import SceneRecord, decode_sample
from activescene.data.shards import iter_shard
from activescene.errors import DatasetError


def list_shards(path: Path | str) -> list[Path]:
    """Every shard a dataset path stands for, in reading order."""
    path = Path(path)
    if not path.exists():
        raise DatasetError(f"{path}: no such file or folder")
    if path.is_file():
        if not path.name.endswith(".tar"):
            raise DatasetError(f"{path}: not a .tar shard")
        return [path]
    manifests = find_manifests(path)
    if not manifests:
        raise DatasetError(f"{path}: no manifest.json here or below; is this a dataset folder?")
    shards = []
    for manifest_path in manifests:
        manifest = load_manifest(manifest_path)
        for entry in manifest["shards"]:
            shard = manifest_path.parent / entry["file"]
            if not shard.exists():
                raise DatasetError(f"{shard}: listed in {manifest_path} but missing")
            if shard.stat().st_size != entry["bytes"]:
                raise DatasetError(
                    f"{shard}: {shard.stat().st_size} bytes on disk, {entry['bytes']} in {manifest_path}; "
                    "truncated? run `activescene verify`"
                )
            shards.append(shard)
    return shards


def find_manifests(folder: Path) -> list[Path]:
    """The folder's own manifest.json, or else every manifest below it, sorted."""
    own = folder / "manifest.json"
    return [own] if own.exists() else sorted(folder.rglob("manifest.json"))


def load_manifest(path: Path) -> dict:
    try:
        manifest = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{path}: unreadable manifest ({exc})") from exc
    if not isinstance(manifest, dict) or "shards" not in manifest:
        raise DatasetError(f"{path}: not an activescene manifest (no 'shards')")
    return manifest


def read_scenes(path: Path | str) -> Iterator[SceneRecord]:
    """Yield every scene under ``path`` as a ``SceneRecord`` (``.meta``, ``.rgb``, ``.depth``, ``.mask``)."""
    for shard in list_shards(path):
        for key, files in iter_shard(shard):
            yield decode_sample(key, files, source=str(shard))


def read_scene(path: Path | str, scene_id: str) -> SceneRecord:
    """The one scene with id ``scene_id`` under ``path``."""
    for shard in list_shards(path):
        for key, files in iter_shard(shard):
            if key == scene_id:
                return decode_sample(key, files, source=str(shard))
    raise DatasetError(f"{path}: no scene with id {scene_id!r}")
