"""Scan matching: each frame's depth placed where it agrees with the frames before it.

A model that takes odometry places frame t where the motion from frame t-1 says (``geometry.place_step``).
The motion carries an error of a few per cent of its size, which between free poses is 5 to 15 cm and several
degrees a step, and every lifted point of the frame moves with it. ``ScanMatcher`` corrects the foot point and
heading of each placed frame by a search around them: the frame's depth points above the floor (walls,
obstacle, objects), seen from above, are turned into the room by each candidate pose, and each candidate costs
the summed distance from its points to the nearest point of the earlier frames (a distance transform of their
top-down occupancy raster), each capped at ``CAP``, so the part of the frame the earlier ones never saw costs
the same wherever it lands and does not pull. The best candidate of a coarse grid is refined on a finer one,
and kept only where ``MIN_OVERLAP`` of the points then lie within half the cap of an earlier one. Height and
tilt stay the pose head's.

It has no weights: the depth and the poses decide. ``model.scene_map.register`` turns it on for a model with
odometry, a decision rule like ``pose_sigma`` (``activescene.evaluate.calibrate.set_decoding``).
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F
from scipy.ndimage import distance_transform_edt

from activescene.models.geometry import HEIGHT, POSITION, TILT, ego_points, ego_to_world, heading_of

HALF = 3.25
"""Metres: the raster covers the room (walls at 3 m) and a margin."""
CELL = 0.025
"""Metres: the raster's cell."""
CAP = 0.08
"""Metres: a point farther than this from every earlier point costs this much."""
MIN_OVERLAP = 0.7
"""A frame is moved only where at least this share of its points lies near an earlier one once moved: with less
overlap (two free poses facing each other see different faces of the same objects) the match is not trusted."""
FLOOR = 0.03
"""Metres: points lower than this are the floor, which tells nothing about the foot point or heading."""
LEVELS = (  # (metres, degrees) per step, steps each side: a coarse grid, then a fine one around its best
    (0.04, 2.0, 4),
    (0.01, 0.5, 3),
)


def _offsets(step_m: float, step_deg: float, n: int, device) -> torch.Tensor:
    """(K, 3) candidate (dx, dy, dheading) on a grid of ``2 n + 1`` steps each way."""
    r = torch.arange(-n, n + 1, device=device, dtype=torch.float32)
    dx, dy, dh = torch.meshgrid(r * step_m, r * step_m, r * math.radians(step_deg), indexing="ij")
    return torch.stack([dx.flatten(), dy.flatten(), dh.flatten()], -1)


def _moved(pose: torch.Tensor, offsets: torch.Tensor) -> torch.Tensor:
    """Poses (B, P) moved by room-frame offsets (B, K, 3) of foot point and heading -> (B, K, P)."""
    heading = heading_of(pose)[:, None] + offsets[..., 2]
    out = pose[:, None].expand(-1, offsets.shape[1], -1).clone()
    out[..., 0], out[..., 1] = torch.cos(heading), torch.sin(heading)
    out[..., POSITION] = pose[:, None, POSITION] + offsets[..., :2]
    return out


class ScanMatcher:
    """Scan matching of B clips' frames, one frame at a time in order (``refine(depth, pose)``): it keeps the
    top-down raster of every frame it has placed.

    ``rays`` (H, W, 2): the camera ray of every pixel (``geometry.camera_rays(H, 1, fov)``); every pixel's point
    joins the raster (so a wall is a line, not a row of dots), every ``stride``-th pixel each way is matched.
    """

    def __init__(self, batch: int, rays: torch.Tensor, stride: int = 4) -> None:
        self.B, self.rays, self.stride = batch, rays, stride
        self.G = int(round(2 * HALF / CELL))
        self.counts = rays.new_zeros(batch, self.G * self.G)
        self.frames = 0

    def _points(self, depth: torch.Tensor, pose: torch.Tensor, stride: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
        """A frame's ego xy (B, N, 2) at every ``stride``-th pixel of ``depth`` (B, H, W) and which are kept
        (B, N): a hit above the floor."""
        o = stride // 2
        depth, rays = depth[:, o::stride, o::stride], self.rays[o::stride, o::stride]
        ego = ego_points(depth, rays, pose[:, TILT, None, None], pose[:, HEIGHT, None, None])
        ego = ego.reshape(self.B, -1, 3)
        keep = (depth.reshape(self.B, -1) > 0) & (ego[..., 2] > FLOOR)
        return ego[..., :2], keep

    def _distance(self) -> torch.Tensor:
        """(B, 1, G, G): metres from each cell to the nearest cell an earlier frame's point fell in, capped at
        ``CAP`` (SciPy's exact Euclidean distance transform, on the CPU)."""
        empty = (self.counts == 0).view(self.B, self.G, self.G).cpu().numpy()
        out = np.stack([distance_transform_edt(e) * CELL if not e.all() else np.full(e.shape, CAP) for e in empty])
        return torch.from_numpy(np.minimum(out, CAP)).to(self.rays)[:, None]

    def _add(self, xy: torch.Tensor, keep: torch.Tensor) -> None:
        cell = ((xy + HALF) / CELL).floor().long()
        inside = keep & (cell >= 0).all(-1) & (cell < self.G).all(-1)
        index = (cell[..., 1] * self.G + cell[..., 0]).clamp(0, self.G * self.G - 1)
        self.counts.scatter_add_(1, index, inside.to(self.counts.dtype))

    def refine(self, depth: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
        """The next frame, of ``depth`` (B, H, W) metres (0: no hit), placed at ``pose`` (B, POSE_SIZE) -> the
        pose whose points best meet the earlier frames' (foot point and heading moved; the first frame, or one
        that overlaps the earlier ones too little, as it is); the frame's points then join the raster."""
        ego, keep = self._points(depth, pose, self.stride)
        if self.frames > 0:
            distance = self._distance()
            kept = keep.to(pose.dtype)
            best = torch.zeros(self.B, 3, device=pose.device, dtype=pose.dtype)
            for step_m, step_deg, n in LEVELS:
                offsets = best[:, None] + _offsets(step_m, step_deg, n, pose.device)[None]  # (B, K, 3)
                world = ego_to_world(ego[:, None], _moved(pose, offsets)[:, :, None])  # (B, K, N, 2)
                # grid_sample's (x, y) in [-1, 1]: the raster's columns are x, its rows y; off it costs CAP.
                far = F.grid_sample(distance, world / HALF, align_corners=False, padding_mode="border")[:, 0]
                cost = (far * kept[:, None]).sum(-1)
                pick = cost.argmin(-1)
                best = offsets[torch.arange(self.B), pick]
            near = (far[torch.arange(self.B), pick] < 0.5 * CAP).to(pose.dtype)  # at the best pose
            overlap = (near * kept).sum(-1) / kept.sum(-1).clamp(min=1)
            best = torch.where((overlap >= MIN_OVERLAP)[:, None], best, torch.zeros_like(best))
            pose = _moved(pose, best[:, None])[:, 0]
        ego, keep = self._points(depth, pose)
        self._add(ego_to_world(ego, pose[:, None]), keep)
        self.frames += 1
        return pose
