"""Camera and map geometry shared by the ``scene_map`` encoder, its streams and the view scorer.

Frames (camera x right, y down, z forward) to the ego frame (x right, y forward, z up, origin on the floor
under the camera) and the room frame (docs/world.md), the pose part of a map embedding, and the map grid's
cell indexing and splatting. Nothing here is a layer: these are the functions the layers share.
"""

from __future__ import annotations

import math

import torch

MAX_TILT = 0.5
"""Radians: the tilt head's range (tilts are drawn within 12.5 degrees, 0.22 rad)."""
POSE_SIZE = 3
"""cos and sin of the estimated azimuth, then the estimated tilt (radians): the embedding's last numbers."""


def depth_from_input(x: torch.Tensor, depth_scale: float) -> torch.Tensor:
    """The depth channel tanh(scale * d) back to metres (0 stays 0: no hit)."""
    return torch.atanh(x.clamp(0.0, 1.0 - 1e-6)) / depth_scale


def ego_points(depth: torch.Tensor, rays: torch.Tensor, tilt: torch.Tensor, mount_height: float) -> torch.Tensor:
    """Planar depth (...) along camera rays (..., 2) = ((u - cx) / f, (v - cy) / f), with the camera tilted by
    ``tilt`` (...) radians about its x axis (positive looks up) -> ego xyz (..., 3); the three broadcast.

    Camera axes x right, y down, z forward; the ego frame has x right, y forward, z up, origin on the floor
    under the camera (docs/world.md).
    """
    X, Y, Z = rays[..., 0] * depth, rays[..., 1] * depth, depth
    c, s = torch.cos(tilt), torch.sin(tilt)
    return torch.stack([X, Y * s + Z * c, mount_height - Y * c + Z * s], -1)


def ego_to_world(xy: torch.Tensor, pose: torch.Tensor, radius: float) -> torch.Tensor:
    """Ego-frame xy (..., 2) to room xy with a pose (..., 2) = (cos, sin) of the azimuth (broadcast).

    The camera stands at radius * (cos, sin) and looks at the room's centre: ego x is (-sin, cos), ego y
    (-cos, -sin) in the room.
    """
    c, s = pose[..., 0], pose[..., 1]
    x, y = xy[..., 0], xy[..., 1]
    return torch.stack([radius * c - x * s - y * c, radius * s + x * c - y * s], -1)


def world_to_ego(xy: torch.Tensor, pose: torch.Tensor, radius: float) -> torch.Tensor:
    """The inverse of ``ego_to_world``."""
    c, s = pose[..., 0], pose[..., 1]
    dx, dy = xy[..., 0] - radius * c, xy[..., 1] - radius * s
    return torch.stack([-s * dx + c * dy, -c * dx - s * dy], -1)


def camera_rays(size: int, stride: int, fov_deg: float, device=None) -> torch.Tensor:
    """(size // stride, size // stride, 2) rays through pixel (stride * i + stride // 2, ...)'s centre."""
    f = (size / 2.0) / math.tan(math.radians(fov_deg) / 2.0)
    centres = torch.arange(size // stride, device=device, dtype=torch.float32) * stride + stride // 2 + 0.5
    r = (centres - size / 2.0) / f
    return torch.stack(torch.meshgrid(r, r, indexing="xy"), -1)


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
