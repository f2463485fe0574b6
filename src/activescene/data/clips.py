"""Clips for training and evaluation: trajectories over the views, frames and per-step targets.

A clip is T frames of one scene along a trajectory over its V views (random
start, moves drawn from an action set; ``walk`` or ``sweep``), with every stream's targets in the
ego frame of each step's view (docs/data.md). ``ClipDataset`` is map-style
with random access into the tar shards (member offsets read once from the
tar headers); the item key is ``(scene, clip_seed)``, so a clip is a pure
function of its key. ``StepBatchSampler`` draws the global batch of training
step s from (seed, s) alone and hands each rank its slice: batches are the
same for any number of loader workers, the ranks see disjoint clips, and a
resumed run continues with exactly the batches it would have seen.
``evaluation_clip`` is the fixed protocol of docs/evaluation.md: 18 frames along
+2 from a start drawn from (seed, scene index), the same for every model.
"""

from __future__ import annotations

import io
import math
import os
import tarfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset, Sampler

from activescene.data.codec import SceneRecord, decode_sample
from activescene.data.read import check_sample, list_shards, read_checked
from activescene.data.sensor import SensorNoise, parse_sensor
from activescene.data.spec import InputSpec
from activescene.errors import ConfigError, DatasetError
from activescene.protocol import EVAL_FRAMES, EVAL_STEP
from activescene.scene.world import COLORS, MASK_OBSTACLE, NUM_CLASSES, SHAPES

ACTIONS = (-5, -2, -1, 0, 1, 2, 5)
"""Moves along the ring of views (docs/active.md)."""

STACK_ALONE, STACK_HAS_BELOW, STACK_HAS_ABOVE = 0, 1, 2
NO_COLOR, NO_SHAPE = len(COLORS), len(SHAPES)
SEG_ROOM, SEG_OBSTACLE, SEG_SKY = NUM_CLASSES, NUM_CLASSES + 1, NUM_CLASSES + 2
"""Per-pixel labels beyond the 35 object classes (``pixel_labels``): floor and walls, the obstacle, open sky."""
SEG_LABELS = NUM_CLASSES + 3
PER_STEP_KEYS = (
    "frames",
    "views",
    "position",
    "pixel",
    "pixel_valid",
    "pixel_depth",
    "seg",
    "azimuth",
    "heading",
    "camera_x",
    "camera_y",
    "camera_height",
    "tilt",
    "odometry",
)
"""Clip arrays with a step axis after the batch axis (B, T, ...); the rest are per scene (B, ...)."""


def depth_to_input(depth: np.ndarray, scale: float = 0.2) -> np.ndarray:
    """Depth (metres) squashed to [0, 1) as the network sees it: tanh(scale * depth)."""
    return np.tanh(scale * depth)


def frames_to_input(rgb: np.ndarray, depth: np.ndarray, depth_scale: float = 0.2) -> np.ndarray:
    """(T, H, W, 3) uint8 and (T, H, W) float32 to the network input (T, 4, H, W) float32."""
    x = np.empty((rgb.shape[0], 4, *rgb.shape[1:3]), np.float32)
    x[:, :3] = rgb.transpose(0, 3, 1, 2) / np.float32(255.0)
    x[:, 3] = depth_to_input(depth, depth_scale)
    return x


TRAJECTORIES = ("walk", "sweep", "lattice")
"""Kinds of training trajectory (``trajectory``, ``train.trajectory``); ``lattice``: a robot's random walk on a
lattice rig's moves (``scene.lattice.lattice_walk``), for the cluttered split."""


def trajectory(
    num_views: int, length: int, rng: np.random.Generator, moves: tuple[int, ...] = ACTIONS, kind: str = "walk"
) -> np.ndarray:
    """(length,) view indices: a uniform start, then each move drawn uniformly from ``moves``.

    ``walk`` (the thesis's) keeps each move's sign, so a clip wanders back and forth near its start.
    ``sweep`` draws the moves the same way but gives them all one sign, drawn once per clip: the clip
    circles one way (either way), as the evaluation's +2 clip does, and objects hidden from the current
    view have usually been seen earlier in it - the case a memory is for.
    """
    if kind not in TRAJECTORIES:
        raise ValueError(f"trajectory kind: expected {' or '.join(TRAJECTORIES)}, got {kind!r}")
    start = int(rng.integers(num_views))
    drawn = rng.choice(np.asarray(moves), size=length - 1) if length > 1 else np.zeros(0, int)
    if kind == "sweep":
        drawn = np.abs(drawn) * (1 if rng.integers(2) else -1)
    return (start + np.concatenate([[0], np.cumsum(drawn)])) % num_views


def fixed_trajectory(num_views: int, length: int, start: int, step: int) -> np.ndarray:
    return (start + step * np.arange(length)) % num_views


def ego_from_world(base_to_world: np.ndarray, points: np.ndarray) -> np.ndarray:
    """World points (N, 3) in the ego frame given by the (4, 4) ``base_to_world``."""
    R, t = base_to_world[:3, :3], base_to_world[:3, 3]
    return (points - t) @ R


def object_labels(meta: dict[str, Any], max_objects: int) -> dict[str, np.ndarray]:
    """``valid``, ``color`` and ``shape`` (N = max_objects,) of the scene's objects, padding not ``valid``: what
    the enumerate stream is scored on."""
    objects = meta["objects"]
    if len(objects) > max_objects:
        raise DatasetError(f"scene {meta['id']}: {len(objects)} objects, more than the model's max_objects="
                           f"{max_objects}")  # fmt: skip
    out = {"valid": np.zeros(max_objects, bool), "color": np.zeros(max_objects, np.int64),
           "shape": np.zeros(max_objects, np.int64)}  # fmt: skip
    for k, obj in enumerate(objects):
        out["valid"][k] = True
        out["color"][k] = COLORS.index(obj["color"])
        out["shape"][k] = SHAPES.index(obj["shape"])
    return out


def clip_targets(
    meta: dict[str, Any], mask: np.ndarray, views: np.ndarray, max_objects: int, rng: np.random.Generator
) -> dict[str, np.ndarray]:
    """Targets of every stream for the views of a clip, objects padded to ``max_objects``.

    Per object (N = max_objects, padding has ``valid`` False): ``color`` and
    ``shape`` indices, ``stack`` (0 alone, 1 has an object below, 2 above),
    ``neighbour_color``/``neighbour_shape`` of the object above or below (7 / 5
    = none). Per step and object: ``position`` (T, N, 3), the reference point
    in the ego frame of that step's view; ``pixel`` (T, N, 2), one pixel of the
    object in that view drawn at random, as (u / W, v / H) of its centre, with
    ``pixel_valid`` (T, N) False where the object is not in view.
    """
    objects = meta["objects"]
    n = len(objects)
    T, N = len(views), max_objects
    H, W = mask.shape[1:]
    by_id = {o["id"]: o for o in objects}
    out = {
        **object_labels(meta, max_objects),
        "stack": np.zeros(N, np.int64),
        "neighbour_color": np.full(N, NO_COLOR, np.int64),
        "neighbour_shape": np.full(N, NO_SHAPE, np.int64),
        "position": np.zeros((T, N, 3), np.float32),
        "pixel": np.zeros((T, N, 2), np.float32),
        "pixel_valid": np.zeros((T, N), bool),
    }
    world = np.array([o["position"] for o in objects], dtype=np.float64)
    for k, obj in enumerate(objects):
        other = obj["below"] if obj["below"] is not None else obj["above"]
        out["stack"][k] = (
            STACK_HAS_BELOW
            if obj["below"] is not None
            else STACK_HAS_ABOVE
            if obj["above"] is not None
            else STACK_ALONE
        )
        if other is not None:
            out["neighbour_color"][k] = COLORS.index(by_id[other]["color"])
            out["neighbour_shape"][k] = SHAPES.index(by_id[other]["shape"])
    ids = np.array([o["id"] for o in objects])
    for t, v in enumerate(views):
        base = np.asarray(meta["views"][v]["base_to_world"])
        out["position"][t, :n] = ego_from_world(base, world)
        # Every object's pixels in row-major order at once: a stable sort groups the flat mask by id.
        flat = mask[v].ravel()
        order = np.argsort(flat, kind="stable")
        grouped = flat[order]
        first = np.searchsorted(grouped, ids)
        counts = np.searchsorted(grouped, ids, side="right") - first
        for k in np.flatnonzero(counts):
            index = order[first[k] + int(rng.integers(counts[k]))]
            out["pixel"][t, k] = ((index % W + 0.5) / W, (index // W + 0.5) / H)
            out["pixel_valid"][t, k] = True
    return out


def pixel_depths(depth: np.ndarray, pixel: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """The depth (T, N) float32 of each step's queried pixel (``pixel`` (T, N, 2) as (u / W, v / H) of its
    centre), 0 where ``valid`` is False: the pixel stream's ray read-out learns where its ray stops from it."""
    T, H, W = depth.shape
    cols = np.minimum((pixel[..., 0] * W).astype(np.int64), W - 1)
    rows = np.minimum((pixel[..., 1] * H).astype(np.int64), H - 1)
    return np.where(valid, depth[np.arange(T)[:, None], rows, cols], 0.0).astype(np.float32)


def pixel_labels(meta: dict[str, Any], mask: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """The semantic class of every pixel, (..., H, W) uint8, from the instance mask and the scene JSON.

    0..34 the object's class (``shape_idx * 7 + color_idx``), then ``SEG_ROOM`` (floor and walls),
    ``SEG_OBSTACLE`` and ``SEG_SKY`` (rays that hit nothing: depth 0). Nothing new is rendered.
    """
    lut = np.full(256, SEG_ROOM, np.uint8)
    lut[MASK_OBSTACLE] = SEG_OBSTACLE
    for obj in meta["objects"]:
        lut[obj["id"]] = obj["class"]
    labels = lut[mask]
    labels[(mask == 0) & (depth <= 0)] = SEG_SKY
    return labels


def _ego_frames(meta: dict[str, Any], views: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The views' ego frames (T, 4, 4) float64 (``base_to_world``) and headings (T,) radians: the direction of
    each ego frame's y axis in the room."""
    base = np.asarray([meta["views"][int(v)]["base_to_world"] for v in views], np.float64)
    return base, np.arctan2(base[:, 1, 1], base[:, 0, 1])


def view_poses(meta: dict[str, Any], views: np.ndarray) -> dict[str, np.ndarray]:
    """Training targets of the camera itself, never inputs, for any rig (docs/world.md), each (T,) float32:
    ``azimuth`` (where the camera stands about the room's centre) and ``heading`` (the way it faces), radians;
    ``camera_x``, ``camera_y`` (its foot point) and ``camera_height``, metres; ``tilt``, radians."""
    camera = meta["camera"]
    base, heading = _ego_frames(meta, views)
    if camera.get("rig", "ring") == "ring":
        height = np.full(len(views), camera["mount_height"])
        tilt = np.full(len(views), camera["tilt_deg"])
    else:
        poses = np.asarray(camera["poses"], np.float64)[views]  # camera.POSE_FIELDS
        height, tilt = poses[:, 2], poses[:, 4]
    out = {
        "azimuth": np.radians([meta["views"][int(v)]["azimuth_deg"] for v in views]),
        "heading": heading,
        "camera_x": base[:, 0, 3],
        "camera_y": base[:, 1, 3],
        "camera_height": height,
        "tilt": np.radians(tilt),
    }
    return {k: np.asarray(v, np.float32) for k, v in out.items()}


ODOMETRY_NOISE = 0.05
"""The relative error of the motion a clip tells (``odometry``): each component of a motion is off by a
Gaussian of this share of its size, as wheel odometry errs in proportion to the way driven."""


def odometry(meta: dict[str, Any], views: np.ndarray, rng: np.random.Generator | None = None,
             noise: float = ODOMETRY_NOISE) -> np.ndarray:  # fmt: skip
    """The agent's own motion into each frame, (T, 3) float32 (``models.geometry.MOTION_SIZE``): the new foot
    point in the previous view's ego frame (x right, y forward, metres) and the change of heading (radians);
    zero for the first frame. With ``rng``, each component carries a Gaussian error of ``noise`` times its size
    (the commanded motion as a robot's odometry reports it); without, the true motion."""
    base, heading = _ego_frames(meta, views)
    out = np.zeros((len(views), 3))
    step = base[1:, :2, 3] - base[:-1, :2, 3]  # room frame
    out[1:, 0] = np.einsum("ti,ti->t", step, base[:-1, :2, 0])  # along the previous view's x (right)
    out[1:, 1] = np.einsum("ti,ti->t", step, base[:-1, :2, 1])  # and y (forward)
    out[1:, 2] = (np.diff(heading) + np.pi) % (2 * np.pi) - np.pi
    if rng is not None and noise > 0:
        out = odometry_error(out, rng, noise)
    return out.astype(np.float32)


def odometry_error(motion: np.ndarray, rng: np.random.Generator, noise: float = ODOMETRY_NOISE) -> np.ndarray:
    """``motion`` (..., 3) as a robot's odometry reports it: each component with a Gaussian error of ``noise``
    times its size."""
    return motion + rng.normal(size=motion.shape) * noise * np.abs(motion)


def planar_motion(before: tuple[float, float, float], after: tuple[float, float, float]) -> np.ndarray:
    """(3,) the motion from pose ``before`` to ``after`` (each x, y metres in the room, heading radians), as
    ``odometry`` gives it: the new foot point in the old pose's ego frame (x right, y forward) and the change
    of heading, wrapped into [-pi, pi)."""
    (x0, y0, h0), (x1, y1, h1) = before, after
    dx, dy = x1 - x0, y1 - y0
    right = dx * math.sin(h0) - dy * math.cos(h0)
    forward = dx * math.cos(h0) + dy * math.sin(h0)
    return np.array([right, forward, (h1 - h0 + math.pi) % (2 * math.pi) - math.pi])


def make_clip(
    record: SceneRecord, views: np.ndarray, max_objects: int, rng: np.random.Generator, depth_scale: float = 0.2,
    sensor: SensorNoise | None = None, odometry_noise: float = 0.0,
) -> dict[str, np.ndarray]:  # fmt: skip
    """Network input (T, 4, H, W) and targets of ``record`` along ``views``: the streams' (``clip_targets``),
    the queried pixels' depth ``pixel_depth`` (T, N), every pixel's class ``seg`` (T, H, W) uint8
    (``pixel_labels``) and the camera's (``view_poses``). ``sensor``: the input frames as that camera would
    have seen them (``activescene.data.sensor``; drawn from ``rng`` after the targets); the targets stay true.
    ``odometry`` (T, 3): the motion into each frame (``odometry``), an input for the models that take it
    (``model.scene_map.odometry``), with an error of ``odometry_noise`` (drawn last; 0: the true motion, nothing
    drawn, so a model without odometry sees exactly the clips it always did)."""
    clip = clip_targets(record.meta, record.mask, views, max_objects, rng)
    rgb, depth = record.rgb[views], record.depth[views]
    if sensor is not None:
        rgb, depth = sensor.apply(rgb, depth, record.meta["camera"]["fov_deg"], rng)
    clip["frames"] = frames_to_input(rgb, depth, depth_scale)
    clip["views"] = views.astype(np.int64)
    clip["pixel_depth"] = pixel_depths(record.depth[views], clip["pixel"], clip["pixel_valid"])
    clip["seg"] = pixel_labels(record.meta, record.mask[views], record.depth[views])
    clip.update(view_poses(record.meta, views))
    clip["odometry"] = odometry(record.meta, views, rng, odometry_noise)
    return clip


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
            raise ConfigError("preload() keeps the scenes in memory: make the index with cache=True (an "
                              "environment with cache_scenes=True)")  # fmt: skip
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


class ClipDataset(Dataset):
    """Map-style clips: item ``(scene, clip_seed)`` is a pure function of that pair.

    ``length`` frames per clip; ``fixed_step`` (e.g. 2) gives the evaluation
    trajectory instead of random moves from ``moves`` (a ``trajectory`` of kind
    ``walk`` or ``sweep``); ``all_views`` gives every view in order (for active
    vision, where the moves are chosen online). ``spec``: the input of the model the clips are for
    (``ModelConfig.input_spec()``: depth encoding and odometry error), checked against every path's cameras
    here (``activescene.data.spec``); None: any cameras, depth_scale 0.2, no odometry.
    """

    def __init__(
        self,
        paths: list[Path | str] | Path | str,
        length: int = 9,
        max_objects: int = 10,
        moves: tuple[int, ...] = ACTIONS,
        fixed_step: int | None = None,
        spec: InputSpec | None = None,
        all_views: bool = False,
        trajectory: str = "walk",
        sensor: SensorNoise | str | None = None,
    ) -> None:
        self.sensor = parse_sensor(sensor)
        self.spec = InputSpec() if spec is None else spec
        if not 0.0 <= self.spec.odometry_noise < 1.0:
            raise DatasetError(f"odometry_noise: expected a share in [0, 1), got {self.spec.odometry_noise}")
        if trajectory not in TRAJECTORIES:
            raise DatasetError(f"trajectory: expected {' or '.join(TRAJECTORIES)}, got {trajectory!r}")
        self.index = SceneIndex(paths)
        self.trajectory = trajectory
        self.all_views = all_views
        self.length, self.max_objects, self.moves = length, max_objects, moves
        self.fixed_step = fixed_step
        self._tables: dict[tuple, np.ndarray] = {}  # trajectory lattice: each rig's move table
        starts = [*self.index.first.items(), ("", len(self.index))]
        for (path, first), (_, after) in zip(starts, starts[1:], strict=False):  # every path, before training
            if first == after:
                raise DatasetError(f"{path}: no scenes in it")
            self.spec.check_part(path, lambda first=first: self.index.read(first))

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, item: tuple[int, int]) -> dict[str, np.ndarray]:
        scene, clip_seed = item
        record = self.index.read(scene)
        rng = np.random.default_rng(clip_seed)
        V = record.rgb.shape[0]
        if self.all_views:
            views = np.arange(V)
        elif self.trajectory == "lattice" or record.meta["camera"].get("rig") == "lattice":
            # On a lattice a step along the view indices means nothing: the evaluation's clips walk it too
            from activescene.scene.lattice import lattice_walk

            views = lattice_walk(self._moves_of(record.meta), self.length, rng)
        elif self.fixed_step is None:
            views = trajectory(V, self.length, rng, self.moves, self.trajectory)
        else:
            views = fixed_trajectory(V, self.length, int(rng.integers(V)), self.fixed_step)
        spec = self.spec
        return make_clip(record, views, self.max_objects, rng, spec.depth_scale, self.sensor, spec.odometry_noise)

    def _moves_of(self, meta: dict[str, Any]) -> np.ndarray:
        """The move table of a lattice scene's rig (``scene.lattice.move_table``), kept per rig."""
        from activescene.scene.lattice import lattice_camera, move_table

        try:
            cam = lattice_camera(meta)
        except ConfigError as exc:
            raise DatasetError(f"trajectory lattice: {exc}") from None
        key = (cam.lattice_points, cam.lattice_spacing, cam.lattice_headings)
        if key not in self._tables:
            self._tables[key] = move_table(cam)
        return self._tables[key]


class StepBatchSampler(Sampler):
    """Batches of ``(scene, clip_seed)`` for steps ``start .. total - 1``; step s depends on (seed, s) only.

    The global batch of a step is split over ``world_size`` ranks; this rank
    gets every ``world_size``-th item starting at ``rank``.
    """

    def __init__(
        self, num_scenes: int, global_batch: int, total_steps: int, seed: int, start: int = 0, rank: int = 0,
        world_size: int = 1,
    ) -> None:  # fmt: skip
        if global_batch % world_size:
            raise ValueError(f"batch size {global_batch} must be divisible by the {world_size} ranks")
        self.num_scenes, self.global_batch, self.total = num_scenes, global_batch, total_steps
        self.seed, self.start, self.rank, self.world = seed, start, rank, world_size

    def batch(self, step: int) -> list[tuple[int, int]]:
        rng = np.random.default_rng([self.seed, step])
        scenes = rng.integers(self.num_scenes, size=self.global_batch)
        seeds = rng.integers(2**63, size=self.global_batch)
        return [(int(a), int(b)) for a, b in zip(scenes, seeds, strict=True)][self.rank :: self.world]

    def __iter__(self):
        for step in range(self.start, self.total):
            yield self.batch(step)

    def __len__(self) -> int:
        return max(0, self.total - self.start)


def evaluation_items(num_scenes: int, seed: int = 0) -> list[tuple[int, int]]:
    """The fixed clip keys of an evaluation: one per scene, seeded by (seed, scene)."""
    # int() before the shift: NumPy 1 refuses uint64 >> int (the values are the same under NumPy 2).
    return [(i, int(np.random.SeedSequence([seed, i]).generate_state(2, np.uint32).view(np.uint64)[0]) >> 1)
            for i in range(num_scenes)]  # fmt: skip


def evaluation_dataset(
    path: Path | str, max_objects: int, spec: InputSpec | None = None, sensor: SensorNoise | str | None = None
) -> ClipDataset:
    """docs/evaluation.md clips: ``EVAL_FRAMES`` frames along ``EVAL_STEP`` from a seeded start (on a lattice
    rig: a seeded walk on its moves, ``scene.lattice.lattice_walk``), for a model of input ``spec``
    (``ModelConfig.input_spec()``, checked against the part; None: any), seen through the ``sensor`` camera model
    (None: clean)."""
    return ClipDataset(path, EVAL_FRAMES, max_objects, fixed_step=EVAL_STEP, spec=spec, sensor=sensor)


def collate(items: list[dict[str, np.ndarray]]) -> dict[str, torch.Tensor]:
    """Stack clips into a batch: each array gains a leading batch axis."""
    return {k: torch.from_numpy(np.stack([it[k] for it in items])) for k in items[0]}
