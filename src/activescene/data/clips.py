"""Clips for training and evaluation: trajectories over the views, and the clip of a scene along one.

A clip is T frames of one scene along a trajectory over its V views (random
start, moves drawn from an action set; ``walk`` or ``sweep``), with every stream's targets in the
ego frame of each frame's view (``data.targets``; docs/data.md). ``ClipDataset`` is map-style
with random access into the tar shards (``data.index.SceneIndex``: member offsets read once from the
tar headers); the item key is ``(scene, clip_seed)``, so a clip is a pure
function of its key. ``UpdateBatchSampler`` draws the global batch of training
update s from (seed, s) alone and hands each rank its slice: batches are the
same for any number of loader workers, the ranks see disjoint clips, and a
resumed run continues with exactly the batches it would have seen.
``evaluation_clip`` is the fixed protocol of docs/evaluation.md: 18 frames along
+2 from a start drawn from (seed, scene index), the same for every model.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset, Sampler

from activescene.data.codec import SceneRecord
from activescene.data.index import SceneIndex
from activescene.data.sensor import SensorNoise, parse_sensor
from activescene.data.spec import DEPTH_SCALE, InputSpec
from activescene.data.targets import clip_targets, frames_to_input, odometry, pixel_depths, pixel_labels, view_poses
from activescene.errors import ConfigError, DatasetError
from activescene.protocol import EVAL_FRAMES, EVAL_STRIDE
from activescene.scene.types import refuse_repeated_classes

ACTIONS = (-5, -2, -1, 0, 1, 2, 5)
"""Moves along the ring of views (docs/active.md)."""

PER_FRAME_KEYS = (
    "frames",
    "views",
    "position",
    "pixel",
    "pixel_valid",
    "pixel_depth",
    "yaw",
    "seg",
    "azimuth",
    "heading",
    "camera_x",
    "camera_y",
    "camera_height",
    "tilt",
    "odometry",
)
"""Clip arrays with a frame axis after the batch axis (B, T, ...); the rest are per scene (B, ...)."""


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


def fixed_trajectory(num_views: int, length: int, start: int, stride: int) -> np.ndarray:
    return (start + stride * np.arange(length)) % num_views


def make_clip(
    record: SceneRecord,
    views: np.ndarray,
    max_objects: int,
    rng: np.random.Generator,
    depth_scale: float = DEPTH_SCALE,
    sensor: SensorNoise | None = None,
    odometry_noise: float = 0.0,
) -> dict[str, np.ndarray]:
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


class ClipDataset(Dataset):
    """Map-style clips: item ``(scene, clip_seed)`` is a pure function of that pair.

    ``length`` frames per clip; ``fixed_stride`` (e.g. 2) gives the evaluation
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
        fixed_stride: int | None = None,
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
        self.fixed_stride = fixed_stride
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
            # On a lattice a move along the view indices means nothing: the evaluation's clips walk it too
            from activescene.scene.lattice import lattice_walk

            views = lattice_walk(self._moves_of(record.meta), self.length, rng)
        elif self.fixed_stride is None:
            views = trajectory(V, self.length, rng, self.moves, self.trajectory)
        else:
            views = fixed_trajectory(V, self.length, int(rng.integers(V)), self.fixed_stride)
        spec = self.spec
        refuse_repeated_classes(record.meta, "this model (model.max_per_class)", spec.max_per_class)
        other = spec.world_differences(record.meta)  # every scene, not the first alone: a part may mix worlds
        if other:
            raise DatasetError(f"scene {record.key}: the data do not fit the model's input: {other[0]}")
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


class UpdateBatchSampler(Sampler):
    """Batches of ``(scene, clip_seed)`` for training updates ``start .. total - 1``; update s depends on (seed, s)
    only.

    The global batch of an update is split over ``world_size`` ranks; this rank
    gets every ``world_size``-th item starting at ``rank``.
    """

    def __init__(
        self,
        num_scenes: int,
        global_batch: int,
        total_updates: int,
        seed: int,
        start: int = 0,
        rank: int = 0,
        world_size: int = 1,
    ) -> None:
        if global_batch % world_size:
            raise ValueError(f"batch size {global_batch} must be divisible by the {world_size} ranks")
        self.num_scenes, self.global_batch, self.total = num_scenes, global_batch, total_updates
        self.seed, self.start, self.rank, self.world = seed, start, rank, world_size

    def batch(self, update: int) -> list[tuple[int, int]]:
        rng = np.random.default_rng([self.seed, update])
        scenes = rng.integers(self.num_scenes, size=self.global_batch)
        seeds = rng.integers(2**63, size=self.global_batch)
        return [(int(a), int(b)) for a, b in zip(scenes, seeds, strict=True)][self.rank :: self.world]

    def __iter__(self):
        for update in range(self.start, self.total):
            yield self.batch(update)

    def __len__(self) -> int:
        return max(0, self.total - self.start)


def evaluation_items(num_scenes: int, seed: int = 0) -> list[tuple[int, int]]:
    """The fixed clip keys of an evaluation: one per scene, seeded by (seed, scene)."""
    # int() before the shift: NumPy 1 refuses uint64 >> int (the values are the same under NumPy 2).
    return [
        (i, int(np.random.SeedSequence([seed, i]).generate_state(2, np.uint32).view(np.uint64)[0]) >> 1)
        for i in range(num_scenes)
    ]


def evaluation_dataset(
    path: Path | str, max_objects: int, spec: InputSpec | None = None, sensor: SensorNoise | str | None = None
) -> ClipDataset:
    """docs/evaluation.md clips: ``EVAL_FRAMES`` frames along ``EVAL_STRIDE`` from a seeded start (on a lattice
    rig: a seeded walk on its moves, ``scene.lattice.lattice_walk``), for a model of input ``spec``
    (``ModelConfig.input_spec()``, checked against the part; None: any), seen through the ``sensor`` camera model
    (None: clean)."""
    return ClipDataset(path, EVAL_FRAMES, max_objects, fixed_stride=EVAL_STRIDE, spec=spec, sensor=sensor)


def collate(items: list[dict[str, np.ndarray]]) -> dict[str, torch.Tensor]:
    """Stack clips into a batch: each array gains a leading batch axis."""
    return {k: torch.from_numpy(np.stack([it[k] for it in items])) for k in items[0]}
