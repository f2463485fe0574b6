"""Camera and map geometry shared by the ``scene_map`` encoder, its streams and the view scorer.

Frames (camera x right, y down, z forward) to the ego frame (x right, y forward, z up, origin on the floor
under the camera) and the room frame (docs/world.md), the pose part of a map embedding, and the map grid's
cell indexing and splatting. Nothing here is a layer: these are the functions the layers share.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch

from activescene.scene.camera import intrinsics

MAX_TILT = 0.5
"""Radians: the tilt head's range (tilts are drawn within 12.5 degrees, 0.22 rad)."""
POSE_FIELDS = ("cos_heading", "sin_heading", "x", "y", "height", "tilt")
"""The pose part of a map embedding, its last ``POSE_SIZE`` numbers: the camera's heading (the horizontal
direction it faces, as a unit vector in the room frame), its foot point on the floor (room metres), its height
above it and its tilt (radians, positive looks up). Every rig's pose has this form; a ring model fills it from
its azimuth (``ring_pose``)."""
POSE_SIZE = len(POSE_FIELDS)
HEADING, POSITION, HEIGHT, TILT = slice(0, 2), slice(2, 4), 4, 5
"""Where each part of a pose lies in its last axis."""


def ring_pose(azimuth: torch.Tensor, tilt: torch.Tensor, radius: float, height: float) -> torch.Tensor:
    """A camera on a ring: ``azimuth`` (..., 2) = (cos, sin) of where it stands, looking at the room's centre
    from ``radius`` at ``height``, tilted by ``tilt`` (...) -> a pose (..., POSE_SIZE)."""
    c, s = azimuth[..., 0], azimuth[..., 1]
    return torch.stack([-c, -s, radius * c, radius * s, torch.full_like(c, height), tilt], -1)


def true_pose(targets: dict) -> torch.Tensor:
    """The pose (..., POSE_SIZE) of the views whose camera targets ``targets`` holds (``data.targets.view_poses``:
    ``heading``, ``camera_x``, ``camera_y``, ``camera_height``, ``tilt``; arrays or tensors of one shape): what a
    perfect pose head would estimate. For tests and ablations; no model reads it."""
    part = {k: torch.as_tensor(targets[k]) for k in ("heading", "camera_x", "camera_y", "camera_height", "tilt")}
    h = part["heading"]
    return torch.stack(
        [torch.cos(h), torch.sin(h), part["camera_x"], part["camera_y"], part["camera_height"], part["tilt"]], -1
    )


def azimuth_of(pose: torch.Tensor) -> torch.Tensor:
    """Where the camera stands about the room's centre (...,) radians, from poses (..., POSE_SIZE): the angle of
    its foot point (on a ring, the direction it looks from)."""
    return torch.atan2(pose[..., 3], pose[..., 2])


def heading_of(pose: torch.Tensor) -> torch.Tensor:
    """The direction the camera faces (...,) radians counter-clockwise from the room's +x."""
    return torch.atan2(pose[..., 1], pose[..., 0])


def turn_about_centre(pose: torch.Tensor, angles: torch.Tensor) -> torch.Tensor:
    """Poses (B, POSE_SIZE) moved around the room's centre by ``angles`` (A,) radians, as a camera on a ring
    moves: foot point and heading both turn, height and tilt stay -> (B, A, POSE_SIZE)."""
    c, s = torch.cos(angles)[None], torch.sin(angles)[None]  # (1, A)

    def turn(v: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x, y = v[:, 0, None], v[:, 1, None]
        return c * x - s * y, s * x + c * y

    hx, hy = turn(pose[:, HEADING])
    px, py = turn(pose[:, POSITION])
    rest = pose[:, None, HEIGHT:].expand(-1, angles.shape[0], -1)
    return torch.cat([torch.stack([hx, hy, px, py], -1), rest], -1)


MOTION_SIZE = 3
"""The agent's own motion between two frames (odometry): the new foot point in the old view's ego frame (x
right, y forward, metres) and the change of heading (radians, counter-clockwise)."""


def compose(pose: torch.Tensor, motion: torch.Tensor) -> torch.Tensor:
    """Poses (..., POSE_SIZE) moved by ``motion`` (..., MOTION_SIZE) in their own ego frames -> the heading and
    foot point after it, (..., 4); height and tilt are not part of a motion."""
    step = ego_to_world(motion[..., :2], torch.cat([pose[..., HEADING], torch.zeros_like(pose[..., POSITION])], -1))
    heading = torch.atan2(pose[..., 1], pose[..., 0]) + motion[..., 2]
    return torch.cat([torch.cos(heading)[..., None], torch.sin(heading)[..., None], pose[..., POSITION] + step], -1)


def place_step(
    previous: tuple[torch.Tensor, torch.Tensor] | None,
    motion: torch.Tensor,
    estimate: torch.Tensor,
    noise: float = 0.0,
    sigma: tuple[float, ...] = (),
) -> tuple[torch.Tensor, torch.Tensor]:
    """Where a frame is placed, given the last frame's (pose (N, POSE_SIZE), variance (N, 2)) or None for the
    first, the motion into it (N, MOTION_SIZE) and the pose head's estimate for it (N, POSE_SIZE) -> its pose
    and variance. Height and tilt are always the estimate's.

    The first frame is placed by its estimate. Without ``sigma``, every later one by dead reckoning: the last
    pose moved by the motion, the estimate not read. With ``sigma`` = (degrees, metres), the error of the
    estimate's heading and foot point, by a Kalman filter (one variance for the heading, one for each axis of
    the foot point): the motion's error is ``noise`` times its size (``data.targets.ODOMETRY_NOISE``) plus the
    step turned by the heading's error, and the dead-reckoned pose is pulled towards the estimate by the gain.
    A short move leans on the motion, a long one (free poses) on the estimate, and the drift stays bounded.
    """
    if previous is None:
        start = (math.radians(sigma[0]) ** 2, sigma[1] ** 2) if sigma else (0.0, 0.0)
        return estimate, estimate.new_tensor(start).expand(estimate.shape[0], 2)
    pose, variance = previous
    predicted = compose(pose, motion)
    if not sigma:
        return torch.cat([predicted, estimate[:, HEIGHT:]], -1), variance
    step = motion[:, :2].norm(dim=-1)
    turn_var = variance[:, 0] + (noise * motion[:, 2]) ** 2
    place_var = variance[:, 1] + 0.5 * (noise * step) ** 2 + 0.5 * step**2 * variance[:, 0]
    turn_gain = turn_var / (turn_var + math.radians(sigma[0]) ** 2)
    place_gain = place_var / (place_var + sigma[1] ** 2)
    heading = heading_of(predicted)
    off = torch.remainder(heading_of(estimate) - heading + math.pi, 2 * math.pi) - math.pi
    heading = heading + turn_gain * off
    position = predicted[:, 2:4] + place_gain[:, None] * (estimate[:, POSITION] - predicted[:, 2:4])
    pose = torch.cat([torch.cos(heading)[:, None], torch.sin(heading)[:, None], position, estimate[:, HEIGHT:]], -1)
    return pose, torch.stack([(1 - turn_gain) * turn_var, (1 - place_gain) * place_var], -1)


def track_poses(
    estimates: torch.Tensor,
    motion: torch.Tensor,
    noise: float = 0.0,
    sigma: tuple[float, ...] = (),
    refine: Callable[[int, torch.Tensor], torch.Tensor] | None = None,
) -> torch.Tensor:
    """Per-frame pose estimates (B, T, POSE_SIZE) and the motion into each frame (B, T, MOTION_SIZE; the first
    frame's is not read) -> the poses the frames are placed with (B, T, POSE_SIZE), ``place_step`` frame by
    frame: without ``sigma``, pure dead reckoning from the first frame's estimate (the map is consistent in
    whatever frame the first view fixes, even in a room that does not tell where the camera stands); with it,
    corrected by every frame's estimate. ``refine(t, pose)``: frame t's placed pose moved again (scan matching,
    ``registration.ScanMatcher``)."""
    state, out = None, []
    for t in range(estimates.shape[1]):
        state = place_step(state, motion[:, t], estimates[:, t], noise, sigma)
        if refine is not None:
            state = (refine(t, state[0]), state[1])
        out.append(state[0])
    return torch.stack(out, 1)


def depth_from_input(x: torch.Tensor, depth_scale: float) -> torch.Tensor:
    """The depth channel tanh(scale * d) back to metres (0 stays 0: no hit)."""
    return torch.atanh(x.clamp(0.0, 1.0 - 1e-6)) / depth_scale


def ego_points(depth: torch.Tensor, rays: torch.Tensor, tilt: torch.Tensor, height) -> torch.Tensor:
    """Planar depth (...) along camera rays (..., 2) = ((u - cx) / f, (v - cy) / f), with the camera tilted by
    ``tilt`` (...) radians about its x axis (positive looks up) and ``height`` (metres, a number or (...)) above
    the floor -> ego xyz (..., 3); all broadcast.

    Camera axes x right, y down, z forward; the ego frame has x right, y forward, z up, origin on the floor
    under the camera (docs/world.md).
    """
    X, Y, Z = rays[..., 0] * depth, rays[..., 1] * depth, depth
    c, s = torch.cos(tilt), torch.sin(tilt)
    return torch.stack([X, Y * s + Z * c, height - Y * c + Z * s], -1)


def ego_to_world(xy: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
    """Ego-frame xy (..., 2) to room xy with poses (..., POSE_SIZE) (broadcast; only heading and foot point
    are read). Ego y is the heading h, ego x the direction to its right, (sin h, -cos h)."""
    ch, sh, px, py = pose[..., 0], pose[..., 1], pose[..., 2], pose[..., 3]
    x, y = xy[..., 0], xy[..., 1]
    return torch.stack([px + x * sh + y * ch, py - x * ch + y * sh], -1)


def world_to_ego(xy: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
    """The inverse of ``ego_to_world``."""
    ch, sh = pose[..., 0], pose[..., 1]
    dx, dy = xy[..., 0] - pose[..., 2], xy[..., 1] - pose[..., 3]
    return torch.stack([dx * sh - dy * ch, dx * ch + dy * sh], -1)


def camera_rays(size: int, stride: int, fov_deg: float, device=None) -> torch.Tensor:
    """(size // stride, size // stride, 2) rays ((u - cx) / f, (v - cy) / f) through pixel (stride * i + stride // 2,
    ...)'s centre, with the renderers' pinhole (``scene.camera.intrinsics``)."""
    K = intrinsics(size, size, fov_deg)
    centres = torch.arange(size // stride, device=device, dtype=torch.float32) * stride + stride // 2 + 0.5
    rx, ry = (centres - float(K[0, 2])) / float(K[0, 0]), (centres - float(K[1, 2])) / float(K[1, 1])
    return torch.stack(torch.meshgrid(rx, ry, indexing="xy"), -1)


def tan_half_fov(fov_deg: float) -> float:
    """tan(fov / 2) = cx / f of the renderers' pinhole (``scene.camera.intrinsics``, which scales with the frame)."""
    K = intrinsics(2, 2, fov_deg)
    return float(K[0, 2]) / float(K[0, 0])


def cell_index(cells: torch.Tensor, level: torch.Tensor, keep: torch.Tensor, size: int, levels: int) -> torch.Tensor:
    """The flat grid cell (frame, level, y, x) of every point, -1 where dropped.

    cells (N, P, 2): continuous cell coordinates (x, y), cell k's centre at k; level (N, P) int; keep (N, P)
    bool. Points outside the grid are dropped too.
    """
    N, P = keep.shape
    ix, iy = cells[..., 0].round().long(), cells[..., 1].round().long()
    keep = keep & (ix >= 0) & (ix < size) & (iy >= 0) & (iy < size)
    frame = torch.arange(N, device=cells.device)[:, None]
    return torch.where(keep, ((frame * levels + level) * size + iy) * size + ix, -1)


def splat(values: torch.Tensor, index: torch.Tensor, cells: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Sum point values (M, C) into ``cells`` grid cells by their flat ``index`` (M,): (cells, C) sums and
    (cells,) point counts."""
    sums = values.new_zeros(cells, values.shape[1]).index_add_(0, index, values)
    counts = values.new_zeros(cells).index_add_(0, index, values.new_ones(index.shape))
    return sums, counts
