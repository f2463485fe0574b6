"""``activescene verify``: re-read every shard and check it against its records.

Checks, per shard: it exists, its size and SHA-256 match the manifest (and,
on a mismatch, which members differ from the sidecar's per-member hashes);
per sample: every member decodes, the JSON follows scene-v1, arrays have the
camera's shape, mask ids are the scene's, each view's ``pixels`` equals the
mask, and the scene ids are the ones the shard should hold. Every problem is
reported with the file and scene it concerns.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from activescene.data.codec import decode_sample
from activescene.data.read import find_manifests, load_manifest
from activescene.data.shards import iter_shard, sha256_bytes, sha256_file
from activescene.errors import ActivesceneError
from activescene.scene.sample import scene_id
from activescene.scene.types import validate_scene_dict


@dataclass
class VerifyReport:
    shards: int = 0
    scenes: int = 0
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems


def check_record(record, where: str) -> list[str]:
    """Schema and array consistency of one decoded sample."""
    meta = record.meta
    try:
        validate_scene_dict(meta)
    except ActivesceneError as exc:
        return [f"{where}: {exc}"]
    cam = meta["camera"]
    views = meta.get("views")
    V = cam.get("num_views", len(views or []))
    shape = (V, cam["height"], cam["width"])
    problems = []
    if record.mask.shape != shape or record.rgb.shape != (*shape, 3) or record.depth.shape != shape:
        problems.append(
            f"{where}: arrays {record.rgb.shape}/{record.depth.shape}/{record.mask.shape} do not fit camera {shape}"
        )
        return problems
    if not isinstance(views, list) or len(views) != V:
        return [f"{where}: 'views' must list {V} views"]
    ids = {o["id"] for o in meta["objects"]}
    present = set(np.unique(record.mask).tolist()) - {0, 255}
    if not present <= ids:
        problems.append(f"{where}: mask holds ids {sorted(present - ids)} that are no object of the scene")
    if meta["obstacle"] is None and (record.mask == 255).any():
        problems.append(f"{where}: mask shows an obstacle in a scene without one")
    counts = np.stack([np.bincount(m.reshape(-1), minlength=256) for m in record.mask])
    for v, view in enumerate(views):
        for obj in view.get("objects", []):
            found = counts[v, obj["id"]]
            if found != obj.get("pixels"):
                problems.append(f"{where}: view {v} object {obj['id']}: 'pixels' {obj.get('pixels')}, mask has {found}")
                break
    if (record.depth < 0).any() or not np.isfinite(record.depth).all():
        problems.append(f"{where}: depth has negative or non-finite values")
    return problems


def verify_shard(
    shard: Path, expected_ids: list[str] | None = None, report: VerifyReport | None = None
) -> VerifyReport:
    report = report or VerifyReport()
    report.shards += 1
    sidecar_path = shard.with_suffix(".json")
    sidecar = json.loads(sidecar_path.read_text()) if sidecar_path.exists() else None
    member_hashes = {s["key"]: s["members"] for s in sidecar["samples"]} if sidecar else {}
    seen = []
    try:
        for key, files in iter_shard(shard):
            seen.append(key)
            where = f"{shard} scene {key}"
            bad = [
                ext
                for ext, blob in files.items()
                if key in member_hashes and member_hashes[key].get(ext) not in (None, sha256_bytes(blob))
            ]
            if bad:
                report.problems.append(f"{where}: checksum mismatch in {', '.join(key + '.' + b for b in bad)}")
            try:
                record = decode_sample(key, files, source=str(shard))
            except ActivesceneError as exc:
                report.problems.append(str(exc))
                continue
            report.scenes += 1
            report.problems.extend(check_record(record, where))
    except ActivesceneError as exc:
        report.problems.append(str(exc))
    if expected_ids is not None and seen != expected_ids:
        missing = [k for k in expected_ids if k not in seen]
        extra = [k for k in seen if k not in expected_ids]
        detail = (f" missing {missing[:5]}" if missing else "") + (f" unexpected {extra[:5]}" if extra else "")
        report.problems.append(
            f"{shard}: holds {len(seen)} scenes, expected {len(expected_ids)};{detail or ' out of order'}"
        )
    return report


def verify(path: Path | str) -> VerifyReport:
    """Verify a dataset folder (every manifest below it) or a single shard."""
    path = Path(path)
    report = VerifyReport()
    if path.is_file():
        return verify_shard(path, report=report)
    manifests = find_manifests(path)
    if not manifests:
        report.problems.append(f"{path}: no manifest.json here or below")
        return report
    for manifest_path in manifests:
        try:
            manifest = load_manifest(manifest_path)
        except ActivesceneError as exc:
            report.problems.append(str(exc))
            continue
        folder = manifest_path.parent
        if not manifest.get("complete", False):
            report.problems.append(
                f"{manifest_path}: incomplete, {len(manifest['shards'])} of {manifest.get('num_shards')} shards; "
                "rerun the same generate command to finish it"
            )
        listed = {e["file"] for e in manifest["shards"]}
        for orphan in sorted(folder.glob("shard-*.tar")):
            if orphan.name not in listed:
                report.problems.append(f"{orphan}: shard not listed in {manifest_path}")
        for entry in manifest["shards"]:
            shard = folder / entry["file"]
            if not shard.exists():
                report.problems.append(f"{shard}: listed in {manifest_path} but missing")
                continue
            size = shard.stat().st_size
            if size != entry["bytes"]:
                report.problems.append(f"{shard}: {size} bytes, manifest says {entry['bytes']} (truncated?)")
            elif sha256_file(shard) != entry["sha256"]:
                report.problems.append(f"{shard}: SHA-256 differs from {manifest_path}")
            first = entry["first_index"]
            expected = [scene_id(manifest["split"], manifest["part"], i) for i in range(first, first + entry["count"])]
            verify_shard(shard, expected, report)
    return report
