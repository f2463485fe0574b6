"""Exploration as a robot planner does it on the pose lattice: a top-down occupancy grid from the depth frames,
and the classic choices of where to look next (docs/active.md, "Seek and census").

Each frame's depth image becomes a laser scan (as ROS's ``depthimage_to_laserscan`` does): per image column, the
horizontal distance to the nearest point above the floor. Cells along each column's ray up to that point are
free, the cell there occupied, and everything else stays unknown. The planners read only this grid, the frames
and the robot's own lattice pose, never the scene's truth:

- ``frontier``: the move whose next view sees the most frontier cells (free cells next to unknown ones);
- ``info-gain``: the move whose next view sees the most unknown cells, each ray stopping at an occupied cell and
  each unknown cell counting less the more unknown cells lie before it on its ray (what lies behind an
  occluder is worth less than what lies in the open);
- ``query``: for a ``seek`` query, the nearest place where the query's colour was seen but never large enough to
  be recognised; the move that brings the robot fewest moves from a view that looks at it from close by, with
  nothing known in between; with no such place, ``frontier``.

The sets of cells each view's rays cross are the same for every scene (``RayTable``); one grid is a flat array.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from activescene.scene.camera import intrinsics
from activescene.scene.world import COLORS, ROOM_HALF_EXTENT

CELL = 0.1
"""Side of an occupancy cell, metres."""
RANGE = 4.0
"""Farthest a ray is followed, metres."""
STEP = 0.05
"""Spacing of the samples along a ray, metres."""
FLOOR = 0.03
"""Points below this height are floor."""
UNKNOWN, FREE, OCCUPIED = 0, 1, 2
DECAY = 0.9
"""``info-gain``: the weight of an unknown cell is this to the power of the unknown cells before it on its ray."""
BLOB_CELL = 0.2
"""``query``: side of the cells the query's colour is collected in, metres."""


@dataclass
class RayTable:
    """The grid cells that every lattice view's scan rays cross, and the pose of each view."""

    feet: np.ndarray  # (V, 2) foot points
    headings: np.ndarray  # (V,) radians
    angles: np.ndarray  # (C,) each scan column's angle off the heading (left positive), radians
    cells: np.ndarray  # (V, C, S) flat grid index of each sample, -1 outside the room
    grid: int  # cells along a side
    columns: np.ndarray  # (C,) the image column of each ray
    height: float  # camera height
    f: float  # focal length in pixels

    @classmethod
    def build(cls, meta: dict, columns: int = 32) -> RayTable:
        cam = meta["camera"]
        W = cam["width"]
        K = intrinsics(W, cam["height"], cam["fov_deg"])
        cols = (np.arange(columns) * W) // columns + (W // columns) // 2
        angles = -np.arctan(((cols + 0.5) - K[0, 2]) / K[0, 0])  # image right is heading minus
        feet = np.array([np.asarray(v["cam_to_world"])[:2, 3] for v in meta["views"]])
        poses = np.asarray(cam["poses"], np.float64)
        headings = np.radians(poses[:, 3])
        grid = int(round(2 * ROOM_HALF_EXTENT / CELL))
        s = np.arange(1, int(RANGE / STEP) + 1) * STEP
        direction = headings[:, None] + angles[None, :]  # (V, C)
        x = feet[:, 0, None, None] + np.cos(direction)[..., None] * s
        y = feet[:, 1, None, None] + np.sin(direction)[..., None] * s
        cells = _cell_index(x, y, grid)
        return cls(feet, headings, angles, cells, grid, cols, float(poses[0, 2]), float(K[0, 0]))

    def scans(self, depth: np.ndarray) -> np.ndarray:
        """(V, C) the horizontal distance to the nearest point above the floor in each ray's column (inf: none
        within ``RANGE``), from a scene's (V, H, W) depth frames."""
        V, H, _ = depth.shape
        d = depth[:, :, self.columns]  # (V, H, C)
        ry = ((np.arange(H) + 0.5) - H / 2.0) / self.f  # planar depth d: height = h - ry d
        rx = ((self.columns + 0.5) - depth.shape[2] / 2.0) / self.f
        height = self.height - ry[None, :, None] * d
        across = d * np.sqrt(1.0 + rx[None, None, :] ** 2)  # horizontal distance along the column's ray
        solid = (d > 0) & (height > FLOOR)
        scan = np.where(solid, across, np.inf).min(axis=1)
        return np.where(scan <= RANGE, scan, np.inf)

    def observe(self, grid: np.ndarray, view: int, scan: np.ndarray) -> None:
        """Write one view's scan (C,) into a flat occupancy grid (in place)."""
        s = (np.arange(self.cells.shape[2]) + 1) * STEP
        cells = self.cells[view]
        free = (s[None, :] < scan[:, None] - STEP) & (cells >= 0)
        grid[cells[free]] = np.maximum(grid[cells[free]], FREE)
        hit_index = np.clip(np.ceil(np.where(np.isfinite(scan), scan, 0.0) / STEP).astype(np.int64) - 1, 0, len(s) - 1)
        hit = np.isfinite(scan)
        hit_cells = cells[np.arange(len(scan)), hit_index][hit]
        grid[hit_cells[hit_cells >= 0]] = OCCUPIED

    def visible(self, grid: np.ndarray, view: int) -> tuple[np.ndarray, np.ndarray]:
        """The samples of ``view``'s rays that its camera would see on ``grid``: (cells, unknown cells before each
        along its ray), every ray cut at its first occupied cell."""
        cells = self.cells[view]
        state = np.where(cells >= 0, grid[np.maximum(cells, 0)], OCCUPIED)  # the room's edge stops a ray
        blocked = np.cumsum(state == OCCUPIED, axis=1) > 0
        unknown_before = np.cumsum(state == UNKNOWN, axis=1) - (state == UNKNOWN)
        keep = ~blocked
        return cells[keep], unknown_before[keep]


def _cell_index(x: np.ndarray, y: np.ndarray, grid: int) -> np.ndarray:
    i = np.floor((y + ROOM_HALF_EXTENT) / CELL).astype(np.int64)
    j = np.floor((x + ROOM_HALF_EXTENT) / CELL).astype(np.int64)
    inside = (i >= 0) & (i < grid) & (j >= 0) & (j < grid)
    return np.where(inside, i * grid + j, -1)


def frontier_cells(grid: np.ndarray, side: int) -> np.ndarray:
    """(side * side,) bool: free cells with an unknown 4-neighbour."""
    g = grid.reshape(side, side)
    unknown = np.pad(g == UNKNOWN, 1, constant_values=False)
    near = unknown[:-2, 1:-1] | unknown[2:, 1:-1] | unknown[1:-1, :-2] | unknown[1:-1, 2:]
    return ((g == FREE) & near).ravel()


def frontier_gain(rays: RayTable, grid: np.ndarray, view: int) -> float:
    cells, _ = rays.visible(grid, view)
    return float(frontier_cells(grid, rays.grid)[np.unique(cells)].sum())


def information_gain(rays: RayTable, grid: np.ndarray, view: int) -> float:
    cells, before = rays.visible(grid, view)
    unknown = grid[cells] == UNKNOWN
    weight = np.zeros(grid.size)
    np.maximum.at(weight, cells[unknown], DECAY ** before[unknown])
    return float(weight.sum())


def colour_labels(rgb: np.ndarray) -> np.ndarray:
    """(..., ) int: the palette colour (index into ``world.COLORS``) each sRGB pixel (..., 3) uint8 looks like, by
    hue for saturated pixels and by brightness for grey ones (shading changes brightness, not hue)."""
    c = rgb.astype(np.float32) / 255.0
    top, low = c.max(-1), c.min(-1)
    chroma = top - low
    saturation = np.where(top > 0, chroma / np.maximum(top, 1e-6), 0.0)
    r, g, b = c[..., 0], c[..., 1], c[..., 2]
    safe = np.maximum(chroma, 1e-6)
    hue = np.where(top == r, ((g - b) / safe) % 6.0, np.where(top == g, (b - r) / safe + 2.0, (r - g) / safe + 4.0))
    hue = hue * 60.0  # degrees
    chromatic = {"red": 0.0, "yellow": 60.0, "green": 120.0, "blue": 240.0, "purple": 300.0}
    names = list(chromatic)
    centres = np.array(list(chromatic.values()))
    dist = np.abs((hue[..., None] - centres + 180.0) % 360.0 - 180.0)
    label = np.array([COLORS.index(n) for n in names])[dist.argmin(-1)]
    grey = np.where(top > 0.6, COLORS.index("white"), COLORS.index("grey"))
    return np.where(saturation > 0.45, label, grey)


class ColourBlobs:
    """Where one colour was seen above the floor, per ``BLOB_CELL`` cell, and the most pixels it had there in any
    one frame."""

    def __init__(self, rays: RayTable, colour: str) -> None:
        self.rays, self.colour = rays, COLORS.index(colour)
        self.side = int(round(2 * ROOM_HALF_EXTENT / BLOB_CELL))
        self.best = np.zeros(self.side * self.side, np.int64)

    def observe(self, view: int, rgb: np.ndarray, depth: np.ndarray) -> None:
        H, W = depth.shape
        f = self.rays.f
        v, u = np.mgrid[0:H, 0:W]
        rx, ry = ((u + 0.5) - W / 2.0) / f, ((v + 0.5) - H / 2.0) / f
        height = self.rays.height - ry * depth
        keep = (depth > 0) & (height > FLOOR) & (colour_labels(rgb) == self.colour)
        h = self.rays.headings[view]
        fwd, right = depth[keep], rx[keep] * depth[keep]
        x = self.rays.feet[view, 0] + fwd * math.cos(h) + right * math.sin(h)
        y = self.rays.feet[view, 1] + fwd * math.sin(h) - right * math.cos(h)
        inside = (np.abs(x) < ROOM_HALF_EXTENT - 0.1) & (np.abs(y) < ROOM_HALF_EXTENT - 0.1)  # not the walls
        i = np.floor((y[inside] + ROOM_HALF_EXTENT) / BLOB_CELL).astype(np.int64)
        j = np.floor((x[inside] + ROOM_HALF_EXTENT) / BLOB_CELL).astype(np.int64)
        counts = np.bincount(i * self.side + j, minlength=self.best.size)
        self.best = np.maximum(self.best, counts)

    def unresolved(self, min_pixels: int) -> np.ndarray:
        """(M, 2) centres of the cells where the colour was seen, but never with ``min_pixels`` pixels."""
        cells = np.flatnonzero((self.best > 0) & (self.best < min_pixels))
        i, j = np.divmod(cells, self.side)
        return np.stack([(j + 0.5) * BLOB_CELL - ROOM_HALF_EXTENT, (i + 0.5) * BLOB_CELL - ROOM_HALF_EXTENT], -1)


def viewing_views(rays: RayTable, grid: np.ndarray, point: np.ndarray, reach: float, half_angle: float) -> np.ndarray:
    """Views that look at ``point`` (2,) from at most ``reach`` metres, within ``half_angle`` of their heading,
    with no occupied cell known in between."""
    along = point[None, :] - rays.feet
    dist = np.hypot(along[:, 0], along[:, 1])
    off = np.abs((np.arctan2(along[:, 1], along[:, 0]) - rays.headings + math.pi) % (2 * math.pi) - math.pi)
    ok = (dist <= reach) & (dist > 0.2) & (off <= half_angle)
    t = np.linspace(0.0, 1.0, 16)[None, :, None]
    short = np.maximum(dist - 0.15, 0.0) / np.maximum(dist, 1e-6)  # stop short of the point's own cell
    samples = rays.feet[:, None, :] + (t * short[:, None, None]) * along[:, None, :]
    cells = _cell_index(samples[..., 0], samples[..., 1], rays.grid)
    clear = ~((cells >= 0) & (grid[np.maximum(cells, 0)] == OCCUPIED)).any(axis=1)
    return np.flatnonzero(ok & clear)
