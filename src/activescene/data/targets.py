"""What a clip is scored on, from a scene's JSON and masks along a trajectory of views: the objects' labels, every
stream's targets in the ego frame of each frame's view, the pixels' classes and depths, the camera's pose, and the
agent's own motion between frames (odometry, with the error a robot's has); and the frames as the network sees
them (``frames_to_input``)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from activescene.data.spec import DEPTH_SCALE
from activescene.errors import DatasetError
from activescene.scene.world import COLORS, MASK_OBSTACLE, World, world_of

STACK_ALONE, STACK_HAS_BELOW, STACK_HAS_ABOVE = 0, 1, 2
NO_COLOR = len(COLORS)
"""The neighbour's colour where there is none; its shape is then the world's shape count (``no_shape``)."""


def no_shape(world: World) -> int:
    """The neighbour shape label that means "none" (one past the world's shapes: 5 in the thesis's world)."""
    return world.num_shapes


def background_labels(num_classes: int) -> tuple[int, int, int]:
    """The per-pixel labels beyond a world's object classes (``pixel_labels``): floor and walls, the obstacle, open
    sky (35, 36, 37 in the thesis's world); ``num_classes + 3`` labels in all."""
    return num_classes, num_classes + 1, num_classes + 2


def depth_to_input(depth: np.ndarray, scale: float = DEPTH_SCALE) -> np.ndarray:
    """Depth (metres) squashed to [0, 1) as the network sees it: tanh(scale * depth)."""
    return np.tanh(scale * depth)


def frames_to_input(rgb: np.ndarray, depth: np.ndarray, depth_scale: float = DEPTH_SCALE) -> np.ndarray:
    """(T, H, W, 3) uint8 and (T, H, W) float32 to the network input (T, 4, H, W) float32."""
    x = np.empty((rgb.shape[0], 4, *rgb.shape[1:3]), np.float32)
    x[:, :3] = rgb.transpose(0, 3, 1, 2) / np.float32(255.0)
    x[:, 3] = depth_to_input(depth, depth_scale)
    return x


def ego_from_world(base_to_world: np.ndarray, points: np.ndarray) -> np.ndarray:
    """World points (N, 3) in the ego frame given by the (4, 4) ``base_to_world``."""
    R, t = base_to_world[:3, :3], base_to_world[:3, 3]
    return (points - t) @ R


def object_labels(meta: dict[str, Any], max_objects: int) -> dict[str, np.ndarray]:
    """``valid``, ``color`` and ``shape`` (N = max_objects,) of the scene's objects, padding not ``valid``: what
    the enumerate stream is scored on."""
    objects = meta["objects"]
    if len(objects) > max_objects:
        raise DatasetError(
            f"scene {meta['id']}: {len(objects)} objects, more than the model's max_objects={max_objects}"
        )
    out = {
        "valid": np.zeros(max_objects, bool),
        "color": np.zeros(max_objects, np.int64),
        "shape": np.zeros(max_objects, np.int64),
    }
    shapes = world_of(meta).shape_names
    for k, obj in enumerate(objects):
        out["valid"][k] = True
        out["color"][k] = COLORS.index(obj["color"])
        out["shape"][k] = shapes.index(obj["shape"])
    return out


def clip_targets(
    meta: dict[str, Any], mask: np.ndarray, views: np.ndarray, max_objects: int, rng: np.random.Generator
) -> dict[str, np.ndarray]:
    """Targets of every stream for the views of a clip, objects padded to ``max_objects``.

    Per object (N = max_objects, padding has ``valid`` False): ``color`` and
    ``shape`` indices, ``stack`` (0 alone, 1 has an object below, 2 above),
    ``neighbour_color``/``neighbour_shape`` of the object above or below (7 / the
    world's shape count, 5 in the thesis's = none). Per step and object: ``position`` (T, N, 3), the reference point
    in the ego frame of that step's view; ``pixel`` (T, N, 2), one pixel of the
    object in that view drawn at random, as (u / W, v / H) of its centre, with
    ``pixel_valid`` (T, N) False where the object is not in view; ``yaw`` (T, N), the object's yaw in the ego
    frame of that step's view (radians, the angle of its local x axis from the ego x axis) and ``yaw_period``
    (N,) the turn that brings its shape onto itself (radians; 0 for a shape with no yaw to ask about,
    ``world.YAW_SYMMETRY_DEG``, the scene's world's).
    """
    objects = meta["objects"]
    scene_world = world_of(meta)
    shapes, symmetry = scene_world.shape_names, scene_world.symmetry
    n = len(objects)
    T, N = len(views), max_objects
    H, W = mask.shape[1:]
    by_id = {o["id"]: o for o in objects}
    out = {
        **object_labels(meta, max_objects),
        "stack": np.zeros(N, np.int64),
        "neighbour_color": np.full(N, NO_COLOR, np.int64),
        "neighbour_shape": np.full(N, no_shape(scene_world), np.int64),
        "position": np.zeros((T, N, 3), np.float32),
        "pixel": np.zeros((T, N, 2), np.float32),
        "pixel_valid": np.zeros((T, N), bool),
        "yaw": np.zeros((T, N), np.float32),
        "yaw_period": np.zeros(N, np.float32),
    }
    for k, obj in enumerate(objects):
        period = symmetry[obj["shape"]]
        out["yaw_period"][k] = 0.0 if period is None else math.radians(period)
    world_yaw = np.array([o["yaw"] for o in objects], dtype=np.float64)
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
            out["neighbour_shape"][k] = shapes.index(by_id[other]["shape"])
    ids = np.array([o["id"] for o in objects])
    for t, v in enumerate(views):
        base = np.asarray(meta["views"][v]["base_to_world"])
        out["position"][t, :n] = ego_from_world(base, world)
        out["yaw"][t, :n] = world_yaw - math.atan2(base[1, 0], base[0, 0])  # the base frame is level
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

    0..34 the object's class (``shape_idx * 7 + color_idx``; the scene's world's classes), then the
    ``background_labels``: floor and walls, the obstacle, and rays that hit nothing (depth 0). Nothing new is
    rendered.
    """
    room, obstacle, sky = background_labels(world_of(meta).num_classes)
    lut = np.full(256, room, np.uint8)
    lut[MASK_OBSTACLE] = obstacle
    for obj in meta["objects"]:
        lut[obj["id"]] = obj["class"]
    labels = lut[mask]
    labels[(mask == 0) & (depth <= 0)] = sky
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


def odometry(
    meta: dict[str, Any], views: np.ndarray, rng: np.random.Generator | None = None, noise: float = ODOMETRY_NOISE
) -> np.ndarray:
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
