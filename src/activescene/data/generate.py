"""Generate a dataset split/part: sample, render, annotate, encode, write shards.

Layout of ``ROOT/SPLIT/PART/``:

- ``shard-KKKKKK.tar``: scenes [K * n, (K + 1) * n) of the part, n = scenes per shard;
- ``shard-KKKKKK.json``: that shard's sidecar (sizes and SHA-256 of the shard and
  of every member), written after the shard: a shard counts as done only
  when its sidecar exists;
- ``manifest.json``: config, counts and every finished shard's checksum,
  rebuilt from the sidecars at the end of each run.

Work is sharded by index: ``shards`` selects which shards a process makes,
so any scheduler can fan a part out over workers or machines, and because a
scene is a pure function of (base seed, split, part, index), any shard can be
regenerated alone, bit for bit. A rerun with the same arguments skips the
shards that are done; an interrupted run loses at most the shards in flight.
"""

from __future__ import annotations

import os
import socket
import sys
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from activescene.config import from_dict, read_config_file, to_dict
from activescene.data.codec import encode_sample
from activescene.data.config import DatasetConfig
from activescene.data.manifest import (
    Job,
    check_identity,
    load_manifest_dict,
    shard_done,
    strangers,
    write_manifest,
    writer_alive,
)
from activescene.data.shards import atomic_write_json, dead_temporaries, write_shard
from activescene.data.workers import RenderWorkers
from activescene.errors import ConfigError
from activescene.locks import folder_lock, manifest_lock
from activescene.render.annotate import view_annotations
from activescene.render.appearance import dress
from activescene.render.base import Renderer, RenderOutput, make_renderer, require_backend
from activescene.scene.sample import sample_scene
from activescene.scene.types import PARTS, SPLITS, Scene
from activescene.version import __version__

MAX_SCENES = 10_000_000
"""Most scenes in one part (about 1.8 TB at 64 px): a bound checked before any work, so that a typo in
--scenes is an error, not an exhausted memory."""


def generator_info(config: DatasetConfig, base_seed: int) -> dict[str, Any]:
    """The ``generator`` entry of every scene: what decides its bytes."""
    return {
        "version": __version__,
        "base_seed": base_seed,
        "config": {"scene": to_dict(config.scene), "render": to_dict(config.render), "png_level": config.png_level},
    }


def render_scene(
    config: DatasetConfig, base_seed: int, split: str, part: str, index: int, renderer: Renderer
) -> tuple[Scene, dict[str, Any], RenderOutput]:
    """Sample and render one scene; returns the scene, its full scene-v1 dict and the arrays."""
    scene = sample_scene(config.scene, base_seed, split, part, index, generator_info(config, base_seed))
    scene = dress(scene, config.render.appearance)  # the plain look: unchanged
    out = renderer.render(scene)
    meta = scene.to_dict()
    meta["views"] = view_annotations(scene, out)
    return scene, meta, out


def scene_files(
    config: DatasetConfig, base_seed: int, split: str, part: str, index: int, renderer: Renderer
) -> tuple[str, dict[str, bytes]]:
    """The sample ``(key, files)`` of one scene, exactly as stored in its shard."""
    scene, meta, out = render_scene(config, base_seed, split, part, index, renderer)
    return scene.id, encode_sample(meta, out.rgb, out.depth, out.mask, config.png_level)


def parse_shards(spec: str | None, num_shards: int) -> list[int]:
    """Shard numbers from ``"0-9,12"`` (ranges and items) or ``"I/N"`` (every shard k with k % N == I).

    ``None`` means all. ``I/N`` lets N identical jobs of a scheduler's array
    split a part between them without coordination.
    """
    if spec is None:
        return list(range(num_shards))
    if "/" in spec:
        try:
            i, n = (int(x) for x in spec.split("/"))
        except ValueError as exc:
            raise ConfigError(f"--shards: cannot read {spec!r}; use I/N, e.g. 0/4") from exc
        if not 0 <= i < n:
            raise ConfigError(f"--shards: {spec!r} needs 0 <= I < N")
        return [k for k in range(num_shards) if k % n == i]
    picked: set[int] = set()
    for item in spec.split(","):
        item = item.strip()
        try:
            lo, hi = (int(x) for x in item.split("-", 1)) if "-" in item else (int(item), int(item))
        except ValueError as exc:
            raise ConfigError(f"--shards: cannot read {item!r}; use e.g. '0-9,12'") from exc
        if hi < lo:
            raise ConfigError(f"--shards: range {item!r} runs backwards; write {hi}-{lo}")
        picked.update(range(lo, hi + 1))
    if not picked:
        raise ConfigError(f"--shards: {spec!r} selects no shard")
    bad = sorted(k for k in picked if not 0 <= k < num_shards)
    if bad:
        raise ConfigError(f"--shards: {bad} outside 0..{num_shards - 1} ({num_shards} shards)")
    return sorted(picked)


def generate(
    root: Path | str,
    split: str,
    part: str,
    num_scenes: int,
    config: DatasetConfig | None = None,
    base_seed: int = 0,
    workers: int = 1,
    shards: Sequence[int] | str | None = None,
    progress: bool = True,
    lp_threads: int | None = None,
) -> dict[str, Any]:
    """Generate (or resume) ``root/split/part``; returns the manifest written at the end.

    ``workers`` processes render in parallel, each with its own GL context;
    ``lp_threads`` sets llvmpipe's threads per worker (default: 1 when
    ``workers > 1``). Config errors are raised before any file is written.
    """
    job, selected = plan_part(root, split, part, num_scenes, config, base_seed, workers, shards, check_existing=False)
    # Fan-out jobs (--shards) share the folder; a plain run writes every shard and must be alone in it.
    with folder_lock(job.folder, "dataset part", shared=shards is not None):
        try:
            return _generate_locked(job, selected, workers, lp_threads, progress)
        except BaseException:
            with manifest_lock(job.folder):  # a part that failed before its first shard leaves nothing behind
                _remove_empty_manifest(job)
            raise


def plan_part(
    root: Path | str,
    split: str,
    part: str,
    num_scenes: int,
    config: DatasetConfig | None = None,
    base_seed: int = 0,
    workers: int = 1,
    shards: Sequence[int] | str | None = None,
    what: str = "--scenes",
    check_existing: bool = True,
) -> tuple[Job, list[int]]:
    """Every check ``generate`` makes before it writes (arguments, the backend, the shard selection, a folder
    made with other arguments), writing nothing: ``generate-suite`` runs it for every part before the first.
    ``what`` names the argument that gave ``num_scenes``; ``check_existing=False`` leaves the folder's own check
    to the writer, under its lock (so a busy folder is reported as busy). Returns the job and its shards."""
    config = config or DatasetConfig()
    config.validate()
    if split not in SPLITS:
        raise ConfigError(f"--split: unknown split {split!r}; expected one of {SPLITS}")
    if part not in PARTS:
        raise ConfigError(f"--part: unknown part {part!r}; expected one of {PARTS}")
    if not 1 <= num_scenes <= MAX_SCENES:
        raise ConfigError(f"{what}: need 1..{MAX_SCENES:,} scenes in one part, got {num_scenes:,}")
    if workers < 1:
        raise ConfigError(f"--workers: need at least 1 worker, got {workers}")
    if base_seed < 0:
        raise ConfigError(f"--seed: must be non-negative, got {base_seed}")
    from activescene.scene.catalogue import check_meshes
    from activescene.scene.sample import check_split_rig
    from activescene.scene.world import OBJECT_SIZE

    check_split_rig(split, config.scene.camera.rig)  # before any folder or bar
    if split == "cluttered":
        config.scene.check_clutter_world()
    check_meshes(config.scene.resolved_world(), OBJECT_SIZE)
    require_backend(config.render)
    job = Job(Path(root), split, part, num_scenes, base_seed, config)
    if shards is None or isinstance(shards, str):
        selected = parse_shards(shards, job.num_shards)
    else:
        selected = parse_shards(",".join(str(k) for k in shards), job.num_shards)
    if check_existing:
        check_identity(job)  # read only here; checked again under the lock when writing
    return job, selected


def _generate_locked(job: Job, selected: list[int], workers: int, lp_threads: int | None, progress: bool) -> dict:
    with manifest_lock(job.folder):
        check_identity(job)
        current = load_manifest_dict(job.folder)
        if not current.get("shards") and not writer_alive(current.get("started_by")):
            write_manifest(job, started=True)  # a live fan-out sibling's record is left as it is
    todo = [k for k in selected if not shard_done(job, k)]
    # Temporaries left by writers of this host that are gone (kill -9); a live writer's are never touched.
    for k in todo:
        for path in (job.shard_path(k), job.shard_path(k).with_suffix(".json")):
            for stale in dead_temporaries(path):
                stale.unlink(missing_ok=True)
    for stale in dead_temporaries(job.folder / "manifest.json"):
        stale.unlink(missing_ok=True)
    indices = [i for k in todo for i in job.shard_indices(k)]
    skipped = sum(len(job.shard_indices(k)) for k in selected) - len(indices)
    bar = _progress(len(indices), f"{job.split}/{job.part}", progress, skipped)
    start = time.perf_counter()
    try:
        for k, samples in _run(job, todo, workers, lp_threads, bar):
            record = write_shard(job.shard_path(k), samples)
            record["first_index"] = job.shard_indices(k).start
            record["identity"] = job.identity()  # what made it: checked by every later manifest rebuild
            atomic_write_json(job.shard_path(k).with_suffix(".json"), record)
            with manifest_lock(job.folder):
                write_manifest(job)  # readers see every finished shard, even mid-run
    finally:
        if bar is not None:
            bar.close()
    with manifest_lock(job.folder):
        manifest = write_manifest(job)
    manifest["_elapsed_s"] = time.perf_counter() - start
    manifest["_strangers"] = [str(p) for p in strangers(job)]
    manifest["_generated"] = len(indices)
    return manifest


def _remove_empty_manifest(job: Job) -> None:
    """Remove the manifest this run started if no shard is done (a run refused because another job holds the
    part leaves that job's manifest alone)."""
    writer = load_manifest_dict(job.folder).get("started_by")
    mine = isinstance(writer, dict) and (writer.get("host"), writer.get("pid")) == (socket.gethostname(), os.getpid())
    if mine and not any(job.shard_path(k).with_suffix(".json").exists() for k in range(job.num_shards)):
        (job.folder / "manifest.json").unlink(missing_ok=True)


def _run(job: Job, todo: list[int], workers: int, lp_threads: int | None, bar) -> Iterable[tuple[int, list]]:
    """Yield ``(shard, samples)`` in shard order as each shard's scenes are ready."""
    indices = [i for k in todo for i in job.shard_indices(k)]
    if not indices:
        return
    if workers == 1:
        if lp_threads:
            os.environ["LP_NUM_THREADS"] = str(lp_threads)
        renderer = make_renderer(job.config.render)
        results: Iterable = (scene_files(job.config, job.base_seed, job.split, job.part, i, renderer) for i in indices)
        pool = None
    else:
        pool = RenderWorkers(job, workers, lp_threads or 1)
        results = pool.imap(indices)
    try:
        stream = iter(results)
        for k in todo:
            samples = []
            for _ in job.shard_indices(k):
                samples.append(next(stream))
                if bar is not None:
                    bar.update(1)
            yield k, samples
    finally:
        if pool is not None:
            pool.close()
        else:
            renderer.close()


def _progress(total: int, label: str, enabled: bool, skipped: int):
    if not enabled or total == 0:
        if enabled and skipped:
            print(f"{label}: all {skipped} scenes already done", file=sys.stderr)
        return None
    from tqdm import tqdm

    note = f" ({skipped} done before)" if skipped else ""
    return tqdm(total=total, desc=f"{label}{note}", unit="scene", file=sys.stderr, smoothing=0.1)


def load_config_file(path: Path | str, scene: dict[str, Any] | None = None) -> DatasetConfig:
    """A ``DatasetConfig`` from a YAML or JSON file of overrides, with ``scene`` fields (a command's flags) over
    the file's before it is checked, so a flag can make the file's values possible."""
    data = read_config_file(path)
    catalogue = (data.get("scene") or {}).get("catalogue") if isinstance(data.get("scene"), dict) else None
    if isinstance(catalogue, str) and catalogue and not Path(catalogue).expanduser().is_absolute():
        # a catalogue named in a config file lies beside the file, as its meshes lie beside the catalogue
        data = {**data, "scene": {**data["scene"], "catalogue": str((Path(path).parent / catalogue).resolve())}}
    if scene:
        if not isinstance(data.get("scene", {}), dict):
            raise ConfigError(f"{path}: scene: expected a mapping of fields, got {type(data['scene']).__name__}")
        data = {**data, "scene": {**data.get("scene", {}), **scene}}
    try:
        return from_dict(DatasetConfig, data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from exc
