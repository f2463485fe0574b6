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
from activescene.scene.types import SPLITS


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
        problems, entries = manifest_problems(manifest_path, manifest)
        if problems:
            raise DatasetError(f"{problems[0]}; run `activescene verify`")
        for entry in entries:
            shard = manifest_path.parent / entry["file"]
            if not shard.exists():
                raise DatasetError(f"{shard}: listed in {manifest_path} but missing")
            if shard.stat().st_size != entry["bytes"]:
                raise DatasetError(
                    f"{shard}: {shard.stat().st_size} bytes on disk, {entry['bytes']} in {manifest_path}; "
                    "truncated? run `activescene verify`"
                )
            sidecar = load_sidecar(shard)
            if sidecar.get("sha256") != entry["sha256"]:
                raise DatasetError(
                    f"{shard}: its sidecar's SHA-256 is not the one {manifest_path} lists (a shard of another "
                    "run?); run `activescene verify`"
                )
            made = sidecar.get("identity")  # what made the shard (sidecars since fan-out checks), as the manifest
            other = next((k for k in MADE_WITH if isinstance(made, dict) and made.get(k) != manifest.get(k)), None)
            if other is not None:
                raise DatasetError(
                    f"{shard}: made with {other} {made[other]!r:.100}, {manifest_path} says "
                    f"{manifest.get(other)!r:.100} (jobs started with other arguments?); run `activescene verify`"
                )
            shards.append(shard)
    return shards


MANIFEST_ENTRY = {"file": str, "first_index": int, "count": int, "bytes": int, "sha256": str}
"""Every ``shards`` entry of a manifest: the shard's name, its first scene index and count, its size and SHA-256."""
MANIFEST_COUNTS = ("num_scenes", "scenes_per_shard", "num_shards")
MADE_WITH = ("split", "part", "num_scenes", "base_seed", "version")
"""The fields of a sidecar's ``identity`` a reader checks against the manifest (``verify`` checks the config)."""


def manifest_problems(path: Path, manifest: dict) -> tuple[list[str], list[dict]]:
    """What is wrong with a part's manifest on its own (without its shards), and its well-formed entries.

    Every entry needs its checksums (``MANIFEST_ENTRY``); the counts must agree (``num_shards`` is
    ``num_scenes`` over ``scenes_per_shard``, each entry holds the scenes its first index gives, none twice);
    and a part marked ``complete`` must list every shard and scene, so that a removed entry is an error, not
    fewer scenes. An unfinished part (``complete`` false, as ``generate`` leaves one it has not finished) may
    list fewer; its ``scenes_written`` must still be what it lists."""
    problems, entries = [], []
    for i, entry in enumerate(manifest["shards"]):
        wrong = [k for k, kind in MANIFEST_ENTRY.items() if not isinstance(entry, dict) or not _is(entry.get(k), kind)]
        if wrong:
            problems.append(f"{path}: shards[{i}] lacks or mistypes {wrong}")
        elif not _plain_shard_name(entry["file"]):
            problems.append(
                f"{path}: shards[{i}] names {entry['file']!r:.200}; a shard is a plain .tar name inside "
                "its part's folder (no folders, no absolute path)"
            )
        else:
            entries.append(entry)
    wrong = [k for k in MANIFEST_COUNTS if not _is(manifest.get(k), int) or manifest[k] < 1]
    if wrong:
        problems.append(f"{path}: lacks or mistypes {wrong} (positive integers); not an activescene manifest")
        return problems, entries
    n, per, num_shards = (manifest[k] for k in MANIFEST_COUNTS)
    config = manifest.get("config")
    if isinstance(config, dict) and "scenes_per_shard" in config and config["scenes_per_shard"] != per:
        problems.append(f"{path}: scenes_per_shard {per}, its config says {config['scenes_per_shard']}")
    if num_shards != -(-n // per):
        problems.append(f"{path}: num_shards {num_shards}, but {n} scenes at {per} per shard make {-(-n // per)}")
    seen: set[int] = set()
    for entry in entries:
        first, count = entry["first_index"], entry["count"]
        if first % per or not 0 <= first < n:
            problems.append(
                f"{path}: {entry['file']} starts at scene {first}, not at a shard of {n} scenes, {per} per shard"
            )
        elif first in seen:
            problems.append(f"{path}: {entry['file']}: shard {first // per} is listed twice")
        elif count != min(per, n - first):
            problems.append(
                f"{path}: {entry['file']} holds {count} scenes, shard {first // per} of {n} scenes at "
                f"{per} per shard holds {min(per, n - first)}"
            )
        seen.add(first)
    listed = sum(e["count"] for e in entries)
    if manifest.get("complete", False) and (len(entries) < num_shards or listed < n):
        problems.append(
            f"{path}: marked complete, but lists {len(entries)} of the {num_shards} shards ({listed} of {n} "
            "scenes) its num_scenes implies (a removed entry?); rerun the same generate command to rebuild it"
        )
    elif not manifest.get("complete", False) and len(entries) == num_shards and listed == n and not problems:
        problems.append(f"{path}: lists every shard of its {n} scenes but is marked incomplete")
    written = manifest.get("scenes_written")
    if written is not None and written != listed:
        problems.append(f"{path}: scenes_written {written}, its shards list {listed} scenes (a removed entry?)")
    return problems, entries


def _plain_shard_name(name: str) -> bool:
    """A manifest's shard names a file of its own folder: ``NAME.tar``, no separator, no ``..``."""
    return (
        name.endswith(".tar")
        and name not in (".tar", "..tar")
        and "/" not in name
        and "\\" not in name
        and "\0" not in name
        and not name.startswith(".")
    )


def _is(value, kind: type) -> bool:
    return isinstance(value, kind) and not (kind is int and isinstance(value, bool))


def find_manifests(folder: Path) -> list[Path]:
    """The folder's own manifest.json, or else every manifest below it, sorted."""
    own = folder / "manifest.json"
    return [own] if own.exists() else sorted(folder.rglob("manifest.json"))


def load_manifest(path: Path) -> dict:
    try:
        manifest = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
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
        raise DatasetError(
            f"{shard}: its SHA-256 differs from its sidecar's{_first_damage(shard, data, sidecar)}; "
            "corrupt shard, run `activescene verify`"
        )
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
        for split in SPLITS:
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


PART_ROLES = {
    "train": "train on the train parts",
    "val": "validate and choose on the val parts",
    "test": "the test parts are read once, for the final tables",
}


def check_part(path: Path | str, allowed: tuple[str, ...], what: str, allow_incomplete: bool = False) -> dict:
    """The manifest of ``path`` if it is one finished part whose ``part`` is in ``allowed``; else a one-line
    ``DatasetError`` that starts with ``what`` (the field or argument that named the path). A dataset root
    (every part below it, test included) is refused: a consumer names the parts it reads."""
    path = Path(path)
    if not path.exists():
        raise DatasetError(f"{what}: {path}: no such file or folder")
    if not (path / "manifest.json").is_file():
        root = path.is_dir() and any(path.glob("*/*/manifest.json"))
        kind = "a dataset root" if root else "not a dataset part"
        example = path / "occluded" / allowed[0] if root else f"data/cpu-small/occluded/{allowed[0]}"
        raise DatasetError(f"{what}: {path} is {kind} (no manifest.json in it); name the part, e.g. {example}")
    manifest = load_manifest(path / "manifest.json")
    part = manifest.get("part")
    if part not in allowed:
        raise DatasetError(
            f"{what}: {path} is a {part} part; expected {' or '.join(allowed)} ({PART_ROLES.get(allowed[0], '')})"
        )
    if not manifest.get("complete", False) and not allow_incomplete:
        written, total = manifest.get("scenes_written"), manifest.get("num_scenes")
        raise DatasetError(
            f"{what}: {path} is incomplete ({written} of {total} scenes); finish it with the same generate command"
        )
    return manifest
