"""Reading datasets: ``read_scenes(path)`` is the API every later stage uses.

``path`` may be one shard (``.tar``), a split/part folder (with its
``manifest.json``), or any folder above such folders (every manifest below
it, in sorted order). Shards listed in a manifest but missing, and shards
whose size disagrees with the manifest, are reported, never skipped.

Every read is checked against the shard's sidecar (``*.json`` beside it): the
scenes must come in the sidecar's order, with its members, each with its
SHA-256, and as many as it lists. A flipped byte anywhere in a member, or in a
tar header (which ``tarfile`` may take for the end of the archive), is a
``DatasetError`` naming the shard and the scene, never changed data.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

from activescene.data.codec import SceneRecord, decode_sample
from activescene.data.shards import iter_shard, sha256_bytes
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
            if not isinstance(entry, dict) or not isinstance(entry.get("file"), str) or "bytes" not in entry:
                raise DatasetError(
                    f"{manifest_path}: a 'shards' entry lacks 'file' or 'bytes'; run `activescene verify`"
                )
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
    if not isinstance(manifest, dict) or not isinstance(manifest.get("shards"), list):
        raise DatasetError(f"{path}: not an activescene manifest (no 'shards' list)")
    return manifest


def load_sidecar(shard: Path) -> dict:
    """The sidecar of ``shard`` (``KEY -> member hashes`` of every sample, in order), checked for form."""
    path = Path(shard).with_suffix(".json")
    if not path.exists():
        raise DatasetError(f"{shard}: its sidecar {path.name} is missing, so its contents cannot be checked")
    try:
        sidecar = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{path}: unreadable sidecar ({exc})") from exc
    samples = sidecar.get("samples") if isinstance(sidecar, dict) else None
    if not isinstance(samples, list) or not all(
        isinstance(s, dict) and isinstance(s.get("key"), str) and isinstance(s.get("members"), dict) for s in samples
    ):
        raise DatasetError(f"{path}: not a shard sidecar (needs 'samples': a list of keys and member hashes)")
    return sidecar


def check_sample(shard: Path, expected: dict, key: str, files: dict[str, bytes]) -> None:
    """Refuse a sample that is not the sidecar's ``expected`` one, byte for byte."""
    if key != expected["key"]:
        raise DatasetError(f"{shard}: scene {key} stands where its sidecar lists {expected['key']}; corrupt shard")
    members = expected["members"]
    if set(files) != set(members):
        raise DatasetError(
            f"{shard} scene {key}: members {sorted(files)}, its sidecar lists {sorted(members)}; corrupt shard"
        )
    for ext, blob in files.items():
        if sha256_bytes(blob) != members[ext]:
            raise DatasetError(
                f"{shard} scene {key}: {key}.{ext} differs from its SHA-256 in the sidecar; corrupt shard"
            )


def read_checked(shard: Path) -> tuple[bytes, list[dict]]:
    """The bytes of ``shard``, refused unless their SHA-256 is the sidecar's (which covers the tar headers and
    padding as well as the members), and the sidecar's samples. On a mismatch the error names the first
    damaged scene where one can be told."""
    sidecar = load_sidecar(shard)
    data = Path(shard).read_bytes()
    if sha256_bytes(data) != sidecar.get("sha256"):
        raise DatasetError(f"{shard}: its SHA-256 differs from its sidecar's{_first_damage(shard, data, sidecar)}; "
                           "corrupt shard, run `activescene verify`")  # fmt: skip
    return data, sidecar["samples"]


def _first_damage(shard: Path, data: bytes, sidecar: dict) -> str:
    try:
        for i, (key, files) in enumerate(iter_shard(shard, data)):
            check_sample(shard, sidecar["samples"][i], key, files)
    except (DatasetError, IndexError) as exc:
        return f" ({str(exc).removeprefix(str(shard)).strip(' :')})"
    return " (in a tar header or padding)"


def iter_checked(shard: Path) -> Iterator[tuple[str, dict[str, bytes]]]:
    """``iter_shard`` of bytes whose SHA-256 is the sidecar's, with every sample's key and members checked
    against the sidecar, and their number too."""
    data, samples = read_checked(shard)
    n = 0
    for key, files in iter_shard(shard, data):
        if n == len(samples):
            raise DatasetError(f"{shard}: scene {key} is beyond the {len(samples)} its sidecar lists; corrupt shard")
        if key != samples[n]["key"] or set(files) != set(samples[n]["members"]):
            check_sample(shard, samples[n], key, files)  # raises, naming what differs
        n += 1
        yield key, files
    if n != len(samples):
        raise DatasetError(
            f"{shard}: {n} scenes read, its sidecar lists {len(samples)} (a truncated shard or a corrupt tar "
            "header); run `activescene verify`"
        )


def read_scenes(path: Path | str) -> Iterator[SceneRecord]:
    """Yield every scene under ``path`` as a ``SceneRecord`` (``.meta``, ``.rgb``, ``.depth``, ``.mask``)."""
    for shard in list_shards(path):
        for key, files in iter_checked(shard):
            yield decode_sample(key, files, source=str(shard))


def read_scene(path: Path | str, scene_id: str) -> SceneRecord:
    """The one scene with id ``scene_id`` under ``path``."""
    for shard in list_shards(path):
        for key, files in iter_checked(shard):
            if key == scene_id:
                return decode_sample(key, files, source=str(shard))
    raise DatasetError(f"{path}: no scene with id {scene_id!r}")


def evaluation_parts(data: Path | str, part: str = "test", allow_incomplete: bool = False) -> dict[str, Path]:
    """{split: folder} of the parts a model is evaluated on, under a dataset root (``SPLIT/PART``) or one part.

    Evaluation reads held-out scenes only: a train part is refused, and so is an incomplete part (a run of
    ``generate`` that has not finished) unless ``allow_incomplete``.
    """
    data = Path(data)
    if not data.exists():
        raise DatasetError(f"{data}: no such folder")
    if (data / "manifest.json").exists():
        manifest = load_manifest(data / "manifest.json")
        found = {manifest.get("split", data.parent.name): (data, manifest)}
    else:
        found = {}
        for split in ("clear", "occluded"):
            if (data / split / part / "manifest.json").exists():
                found[split] = (data / split / part, load_manifest(data / split / part / "manifest.json"))
        if not found:
            raise DatasetError(f"{data}: no {part} part here (expected SPLIT/{part}/manifest.json or a manifest.json)")
    for folder, manifest in found.values():
        if manifest.get("part") == "train":
            raise DatasetError(f"{folder}: a train part; evaluate on held-out scenes (a test or val part)")
        if not manifest.get("complete", False) and not allow_incomplete:
            raise DatasetError(
                f"{folder}: incomplete ({manifest.get('scenes_written')} of {manifest.get('num_scenes')} scenes); "
                "finish it with the same generate command, or pass --allow-incomplete"
            )
    return {split: folder for split, (folder, _) in found.items()}
