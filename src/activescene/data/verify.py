"""``activescene verify``: re-read every shard and check it against its records.

Checks, per shard: it exists, its size and SHA-256 match the manifest (and,
on a mismatch, which members differ from the sidecar's per-member hashes);
per sample: every member decodes, the JSON follows scene-v1, arrays have the
camera's shape, mask ids are the scene's, each view's ``pixels`` equals the
mask, and the scene ids are the ones the shard should hold. Every problem is
reported with the file and scene it concerns.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from activescene.data.codec import decode_sample
from activescene.data.read import find_manifests, load_manifest, load_sidecar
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
    shard: Path, expected_ids: list[str] | None = None, report: VerifyReport | None = None,
    camera: dict | None = None,
) -> VerifyReport:  # fmt: skip
    """Check one shard against its sidecar (scenes, members, hashes, count), each sample's content, and, with
    ``camera`` (the manifest's camera config), the scenes' camera against the manifest's."""
    report = report or VerifyReport()
    report.shards += 1
    try:
        samples = load_sidecar(shard)["samples"]
    except ActivesceneError as exc:
        report.problems.append(str(exc))
        samples = None
    seen = []
    try:
        for key, files in iter_shard(shard):
            where = f"{shard} scene {key}"
            if samples is not None:
                if len(seen) >= len(samples):
                    report.problems.append(f"{where}: beyond the {len(samples)} scenes its sidecar lists")
                else:
                    expected = samples[len(seen)]
                    hashes = {ext: sha256_bytes(blob) for ext, blob in files.items()}
                    bad = sorted(
                        e for e in set(hashes) | set(expected["members"]) if expected["members"].get(e) != hashes.get(e)
                    )
                    if expected["key"] != key:
                        report.problems.append(f"{where}: the sidecar lists {expected['key']} here")
                    elif bad:
                        report.problems.append(f"{where}: checksum mismatch in {', '.join(key + '.' + b for b in bad)}")
            seen.append(key)
            try:
                record = decode_sample(key, files, source=str(shard))
            except ActivesceneError as exc:
                report.problems.append(str(exc))
                continue
            report.scenes += 1
            report.problems.extend(check_record(record, where))
            if camera is not None:
                report.problems.extend(_check_camera(record.meta, camera, where))
    except ActivesceneError as exc:
        report.problems.append(str(exc))
    if samples is not None and len(seen) != len(samples):
        report.problems.append(f"{shard}: {len(seen)} scenes in the tar, its sidecar lists {len(samples)}")
    if expected_ids is not None and seen != expected_ids:
        missing = [k for k in expected_ids if k not in seen]
        extra = [k for k in seen if k not in expected_ids]
        detail = (f" missing {missing[:5]}" if missing else "") + (f" unexpected {extra[:5]}" if extra else "")
        report.problems.append(
            f"{shard}: holds {len(seen)} scenes, expected {len(expected_ids)};{detail or ' out of order'}"
        )
    return report


def _check_camera(meta: dict, camera: dict, where: str) -> list[str]:
    cam = meta.get("camera", {})
    mine = (cam.get("width"), cam.get("height"), cam.get("num_views", len(meta.get("views") or [])))
    listed = (camera.get("width"), camera.get("height"), camera.get("views"))
    if mine != listed:
        return [f"{where}: camera {mine[0]} x {mine[1]}, {mine[2]} views; the manifest says "
                f"{listed[0]} x {listed[1]}, {listed[2]} views"]  # fmt: skip
    return []


MANIFEST_ENTRY = {"file": str, "first_index": int, "count": int, "bytes": int, "sha256": str}


def verify(path: Path | str) -> VerifyReport:
    """Verify a dataset folder (every manifest below it) or a single shard."""
    path = Path(path)
    report = VerifyReport()
    if path.is_file():
        return verify_shard(path, report=report)
    if not path.exists():
        report.problems.append(f"{path}: no such file or folder")
        return report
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
        fields = [k for k in ("split", "part", "num_shards", "config") if k not in manifest]
        if fields:
            report.problems.append(f"{manifest_path}: lacks {fields}; not an activescene manifest")
            continue
        if not manifest.get("complete", False):
            report.problems.append(
                f"{manifest_path}: incomplete, {len(manifest['shards'])} of {manifest.get('num_shards')} shards; "
                "rerun the same generate command to finish it"
            )
        entries = []
        for i, entry in enumerate(manifest["shards"]):
            wrong = [
                k
                for k, kind in MANIFEST_ENTRY.items()
                if not isinstance(entry, dict) or not isinstance(entry.get(k), kind)
            ]
            if wrong:
                report.problems.append(f"{manifest_path}: shards[{i}] lacks or mistypes {wrong}")
            else:
                entries.append(entry)
        listed = {e["file"] for e in entries}
        for orphan in sorted(folder.glob("*.tar")):
            if orphan.name not in listed:
                report.problems.append(f"{orphan}: shard not listed in {manifest_path}")
        camera = manifest["config"].get("scene", {}).get("camera") if isinstance(manifest["config"], dict) else None
        if not isinstance(camera, dict):
            report.problems.append(f"{manifest_path}: config lacks scene.camera")
            camera = None
        for entry in entries:
            shard = folder / entry["file"]
            if not shard.exists():
                report.problems.append(f"{shard}: listed in {manifest_path} but missing")
                continue
            size = shard.stat().st_size
            if size != entry["bytes"]:
                report.problems.append(f"{shard}: {size} bytes, manifest says {entry['bytes']} (truncated?)")
            elif sha256_file(shard) != entry["sha256"]:
                report.problems.append(f"{shard}: SHA-256 differs from {manifest_path}")
            try:
                sidecar = load_sidecar(shard)
                if (sidecar.get("sha256"), sidecar.get("bytes")) != (entry["sha256"], entry["bytes"]):
                    report.problems.append(
                        f"{shard.with_suffix('.json')}: size or SHA-256 differs from {manifest_path}"
                    )
            except ActivesceneError:
                pass  # reported by verify_shard
            first = entry["first_index"]
            expected = [scene_id(manifest["split"], manifest["part"], i) for i in range(first, first + entry["count"])]
            verify_shard(shard, expected, report, camera)
    return report
