"""``activescene verify``: re-read every shard and check it against its records.

Checks, per shard: it exists, its size and SHA-256 match the manifest (and,
on a mismatch, which members differ from the sidecar's per-member hashes);
per sample: every member decodes, the JSON follows scene-v1, arrays have the
camera's shape, mask ids are the scene's, each view's ``pixels`` equals the
mask, and the scene ids are the ones the shard should hold. Per part: the
manifest's counts agree (``num_shards`` from ``num_scenes`` and
``scenes_per_shard``, each entry's first index and count, every shard listed
when it is marked complete, no shard on disk that it does not list), and every
scene is the one its base seed and config make (its seed from
``scene_seed(base_seed, split, part, index)``, its generator's base seed,
version and config the manifest's), so that fan-out jobs started with other
arguments are found. Every problem is reported with the file and scene it
concerns.
"""

from __future__ import annotations

import contextlib
import functools
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from activescene.config import from_dict, to_dict
from activescene.data.codec import decode_sample
from activescene.data.config import DatasetConfig
from activescene.data.manifest import first_difference, identity_difference
from activescene.data.read import find_manifests, load_manifest, load_sidecar, manifest_problems
from activescene.data.shards import iter_shard, sha256_bytes, sha256_file
from activescene.errors import ActivesceneError, ConfigError
from activescene.render.appearance import AppearanceConfig, draw
from activescene.scene.sample import scene_id, scene_seed
from activescene.scene.types import validate_scene_dict
from activescene.scene.world import THESIS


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
    if meta["obstacle"] is None and not meta.get("occluders") and (record.mask == 255).any():
        problems.append(f"{where}: mask shows an obstacle in a scene without one")
    counts = np.stack([np.bincount(m.reshape(-1), minlength=256) for m in record.mask])
    for v, view in enumerate(views):
        objects = view.get("objects", []) if isinstance(view, dict) else None
        well_formed = isinstance(objects, list) and all(
            isinstance(o, dict) and isinstance(o.get("id"), int) and 0 <= o["id"] < 256 for o in objects
        )
        if not well_formed:  # a damaged JSON that still parses (its checksum mismatch is reported too)
            problems.append(f"{where}: view {v}: 'objects' must list objects with an integer 'id' in 0..255")
            break
        for obj in objects:
            found = counts[v, obj["id"]]
            if found != obj.get("pixels"):
                problems.append(f"{where}: view {v} object {obj['id']}: 'pixels' {obj.get('pixels')}, mask has {found}")
                break
    if (record.depth < 0).any() or not np.isfinite(record.depth).all():
        problems.append(f"{where}: depth has negative or non-finite values")
    return problems


def verify_shard(
    shard: Path,
    expected_ids: list[str] | None = None,
    report: VerifyReport | None = None,
    camera: dict | None = None,
    made_with: dict | None = None,
) -> VerifyReport:
    """Check one shard against its sidecar (scenes, members, hashes, count), each sample's content, and, with
    ``camera`` (the manifest's camera config), the scenes' camera against the manifest's; with ``made_with``
    (``Job.identity()`` of the manifest), each scene's split, part, seed and generator (base seed, version,
    config) against it."""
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
            if made_with is not None:
                report.problems.extend(_check_origin(record.meta, made_with, where))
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
        return [
            f"{where}: camera {mine[0]} x {mine[1]}, {mine[2]} views; the manifest says "
            f"{listed[0]} x {listed[1]}, {listed[2]} views"
        ]
    return []


def _check_origin(meta: dict, made_with: dict, where: str) -> list[str]:
    """The scene is the one the manifest's base seed, split, part and config give at its index."""
    split, part, base_seed = made_with["split"], made_with["part"], made_with["base_seed"]
    if (meta.get("split"), meta.get("part")) != (split, part):
        return [f"{where}: a scene of {meta.get('split')}/{meta.get('part')}, the manifest's part is {split}/{part}"]
    index = meta.get("index")
    if not isinstance(index, int) or index < 0 or meta.get("id") != scene_id(split, part, index):
        return [f"{where}: index {index!r} does not give its id {meta.get('id')!r}"]
    problems = []
    generator = meta.get("generator") if isinstance(meta.get("generator"), dict) else {}
    if meta.get("seed") != scene_seed(base_seed, split, part, index):
        made = generator.get("base_seed")
        problems.append(
            f"{where}: seed {meta.get('seed')} is not the one the manifest's base_seed {base_seed} "
            f"gives index {index} (made with base_seed {made}?)"
        )
    elif generator.get("base_seed") != base_seed:
        problems.append(f"{where}: generator base_seed {generator.get('base_seed')!r}, the manifest's is {base_seed}")
    if made_with["version"] is not None and generator.get("version") != made_with["version"]:
        problems.append(
            f"{where}: made by activescene {generator.get('version')!r}, the manifest says {made_with['version']!r}"
        )
    world = meta.get("world")
    if world != made_with.get("world"):
        names = (
            [x.get("name") for x in (world or THESIS.to_dict())["shapes"]] if isinstance(world or {}, dict) else world
        )
        problems.append(
            f"{where}: its world ({str(names)[:120]}) is not the one the manifest records; a catalogue or a mesh "
            "changed between shards?"
        )
    mine = _generator_config(generator.get("config"), made_with["config"]["scenes_per_shard"])
    listed = {k: made_with["config"][k] for k in ("scene", "render", "png_level")}
    if mine != listed:
        key, a, b = first_difference(mine, listed, "config")
        problems.append(f"{where}: made with {key} = {a!r:.200}, the manifest says {b!r:.200}")
    elif not problems:
        problems.extend(_check_appearance(meta, listed["render"], where))
    return problems


def _check_appearance(meta: dict, render: dict, where: str) -> list[str]:
    """The scene's ``appearance`` is the one its seed draws from the manifest's ``render.appearance`` (a pure
    function of both), or absent for the plain look: a look edited into or out of a scene is reported."""
    look = render.get("appearance") if isinstance(render, dict) else None
    try:
        config = from_dict(AppearanceConfig, look, "render.appearance")
    except ConfigError as exc:
        return [f"{where}: the manifest's {exc}"]
    stored = meta.get("appearance")
    if not config.randomised:
        return [] if stored is None else [f"{where}: has an appearance, but the manifest's look is plain"]
    objects = meta.get("objects")
    if stored is None or not isinstance(objects, list):
        return [f"{where}: has no appearance, but the manifest's render.appearance is randomised"]
    expected = draw(config, meta["seed"], len(objects)).to_dict()
    if isinstance(stored, dict) and "noise" in stored:  # a part written when the renderer stored the noise
        expected["noise"] = expected.pop("pixel_noise")
    if stored != expected:
        key, a, b = first_difference(stored, expected, "appearance")
        return [f"{where}: {key} = {a!r:.80}, its seed draws {b!r:.80} from the manifest's render.appearance"]
    return []


@functools.lru_cache(maxsize=64)
def _normalized(text: str, scenes_per_shard: int) -> str:
    """A scene's generator config with the defaults of fields it predates filled in (as the manifest's)."""
    config = json.loads(text)
    if not isinstance(config, dict):
        return json.dumps(config)
    with contextlib.suppress(ConfigError, TypeError):
        full = to_dict(from_dict(DatasetConfig, {**config, "scenes_per_shard": scenes_per_shard}))
        config = {k: full[k] for k in ("scene", "render", "png_level")}
    return json.dumps(config)


def _generator_config(config, scenes_per_shard: int):
    return json.loads(_normalized(json.dumps(config, sort_keys=True), scenes_per_shard))


def _without_catalogue(manifest: dict) -> dict:
    """The manifest's config with its ``scene.catalogue`` left out when the manifest records the world it made
    (``world``): the part is checked against that record, so a catalogue moved or deleted since does not make
    intact data fail (its fields' defaults are filled in against the thesis's world)."""
    config = manifest["config"]
    scene = config.get("scene") if isinstance(config, dict) else None
    if "world" not in manifest or not isinstance(scene, dict) or scene.get("catalogue") is None:
        return config
    return {**config, "scene": {k: v for k, v in scene.items() if k != "catalogue"}}


def _made_with(manifest_path: Path, manifest: dict) -> tuple[dict | None, str | None]:
    """What the manifest says made its scenes (split, part, base seed, version, the config completed with the
    defaults of fields it predates), or None and why it cannot be read."""
    try:
        config = to_dict(from_dict(DatasetConfig, _without_catalogue(manifest)))
    except (ConfigError, TypeError) as exc:
        return None, f"{manifest_path}: config: {exc}"
    catalogue = (manifest["config"].get("scene") or {}).get("catalogue")
    if catalogue is not None:
        config["scene"]["catalogue"] = catalogue  # as recorded: the part's world is the manifest's own record
    seed = manifest.get("base_seed")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        return None, f"{manifest_path}: base_seed {seed!r} is not a seed (a non-negative integer)"
    keys = ("split", "part", "base_seed", "version")
    return {**{k: manifest.get(k) for k in keys}, "config": config, "world": manifest.get("world")}, None


def verify(path: Path | str, progress: bool = False) -> VerifyReport:
    """Verify a dataset folder (every manifest below it) or a single shard; ``progress``: a bar (shards, rate,
    ETA) per part."""
    from activescene.progress import bar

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
        fields = [k for k in ("split", "part", "num_shards", "num_scenes", "base_seed", "config") if k not in manifest]
        if fields:
            report.problems.append(f"{manifest_path}: lacks {fields}; not an activescene manifest")
            continue
        if not manifest.get("complete", False):
            report.problems.append(
                f"{manifest_path}: incomplete, {len(manifest['shards'])} of {manifest.get('num_shards')} shards; "
                "rerun the same generate command to finish it"
            )
        problems, entries = manifest_problems(manifest_path, manifest)
        report.problems.extend(problems)
        made_with, problem = _made_with(manifest_path, manifest)
        if problem:
            report.problems.append(problem)
        listed = {e["file"] for e in entries}
        for orphan in sorted(folder.glob("*.tar")):
            if orphan.name not in listed:
                report.problems.append(
                    f"{orphan}: shard not listed in {manifest_path} (a removed entry, or a shard of another run?); "
                    "move it away if it is no shard of this part, else rerun the same generate command to rebuild "
                    "the manifest"
                )
        camera = manifest["config"].get("scene", {}).get("camera") if isinstance(manifest["config"], dict) else None
        if not isinstance(camera, dict):
            report.problems.append(f"{manifest_path}: config lacks scene.camera")
            camera = None
        shown = bar(len(entries), f"verify {folder.parent.name}/{folder.name}", progress, "shard")
        for entry in entries:
            shown.update()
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
                where = None
                if made_with is not None and "identity" in sidecar:
                    where = identity_difference(sidecar["identity"], _identity(manifest, made_with))
                if where is not None:
                    report.problems.append(
                        f"{shard.with_suffix('.json')}: made with {where[0]} = {where[1]!r:.200}, "
                        f"{manifest_path} says {where[2]!r:.200}"
                    )
            except ActivesceneError:
                pass  # reported by verify_shard
            first = entry["first_index"]
            expected = [scene_id(manifest["split"], manifest["part"], i) for i in range(first, first + entry["count"])]
            verify_shard(shard, expected, report, camera, made_with)
        shown.close()
    return report


def _identity(manifest: dict, made_with: dict) -> dict:
    """The manifest's ``Job.identity()``, as the sidecars of its shards record it."""
    return {
        "schema": manifest.get("schema"),
        "split": manifest["split"],
        "part": manifest["part"],
        "num_scenes": manifest["num_scenes"],
        "base_seed": made_with["base_seed"],
        "version": made_with["version"],
        "config": made_with["config"],
        **({"world": manifest["world"]} if "world" in manifest else {}),
    }
