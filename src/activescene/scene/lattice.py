"""Moves on the pose lattice (``camera.rig: lattice``, docs/world.md).

A lattice view stands on one foot point of a square grid and faces one of ``H`` evenly spaced headings
(``sample.lattice_poses``: view ``p * H + h``). A robot on it has seven moves: stay, one grid step forward,
back, to its left or right (along its heading or across it: a diagonal step when it faces a diagonal), or a
turn of one heading to the left or right. A step that would leave the grid leaves the robot where it is. The
lattice is the same for every scene, so the moves are one table (``move_table``) and the shortest number of
moves between any two views another (``move_distances``).
"""

from __future__ import annotations

import numpy as np

from activescene.errors import ConfigError
from activescene.scene.config import CameraConfig

WALK_MOVES = (1, 2, 3, 4, 5, 6)
"""The moves a training clip's walk on the lattice draws from, uniformly (every one but ``stay``)."""

LATTICE_MOVES = ("stay", "forward", "back", "left", "right", "turn_left", "turn_right")
"""The seven moves of a lattice robot, in the order of every action index."""


def _grid_step(heading: np.ndarray, headings: int) -> tuple[np.ndarray, np.ndarray]:
    """Grid offsets (di, dj) of a unit step along heading indices ``heading``: x (columns) and y (rows)."""
    angle = heading * 2.0 * np.pi / headings
    return np.rint(np.cos(angle)).astype(int), np.rint(np.sin(angle)).astype(int)


def move_table(cam: CameraConfig) -> np.ndarray:
    """(V, 7) int64: the view each of ``LATTICE_MOVES`` leads to from each view of a lattice rig."""
    if cam.rig != "lattice":
        raise ConfigError(f"camera.rig: moves are defined on the lattice rig, not on {cam.rig!r}")
    n, H = cam.lattice_points, cam.lattice_headings
    views = np.arange(cam.lattice_views)
    point, heading = views // H, views % H
    row, col = point // n, point % n
    table = np.empty((len(views), len(LATTICE_MOVES)), np.int64)
    quarter = H // 4  # headings to a right angle (``lattice_headings`` is a multiple of 4)
    turns = {"turn_left": 1, "turn_right": -1}
    directions = {"forward": 0, "left": quarter, "back": 2 * quarter, "right": -quarter}
    for m, name in enumerate(LATTICE_MOVES):
        if name == "stay":
            table[:, m] = views
        elif name in turns:
            table[:, m] = point * H + (heading + turns[name]) % H
        else:
            dx, dy = _grid_step((heading + directions[name]) % H, H)
            r2, c2 = row + dy, col + dx
            inside = (r2 >= 0) & (r2 < n) & (c2 >= 0) & (c2 < n)
            table[:, m] = np.where(inside, (r2 * n + c2) * H + heading, views)
    return table


def move_distances(table: np.ndarray) -> np.ndarray:
    """(V, V) int64: the fewest moves from each view to each other (breadth-first search over ``table``)."""
    V = len(table)
    dist = np.full((V, V), -1, np.int64)
    for start in range(V):
        dist[start, start] = 0
        frontier = [start]
        d = 0
        while frontier:
            d += 1
            nxt = np.unique(table[frontier].ravel())
            nxt = nxt[dist[start, nxt] < 0]
            dist[start, nxt] = d
            frontier = nxt.tolist()
    return dist


def lattice_camera(meta: dict) -> CameraConfig:
    """The lattice rig a scene JSON was made with (its generator's camera config); a scene of another rig is a
    ``ConfigError`` naming it."""
    cam = (meta.get("generator") or {}).get("config", {}).get("scene", {}).get("camera", {})
    if meta["camera"].get("rig") != "lattice":
        raise ConfigError(
            f"scene {meta['id']}: moves on the lattice need a lattice rig, this scene's rig is "
            f"{meta['camera'].get('rig', 'ring')!r} (generate --split cluttered)"
        )
    fields = {k: cam[k] for k in ("lattice_points", "lattice_spacing", "lattice_headings", "views") if k in cam}
    return CameraConfig(rig="lattice", **fields)


def lattice_walk(table: np.ndarray, length: int, rng: np.random.Generator) -> np.ndarray:
    """(length,) views of a random walk on the lattice: a uniform start, then moves drawn uniformly from
    ``WALK_MOVES`` (a step off the grid stays put, as the move table says)."""
    views = np.empty(length, np.int64)
    views[0] = rng.integers(len(table))
    moves = rng.choice(np.asarray(WALK_MOVES), size=length - 1)
    for k, move in enumerate(moves):
        views[k + 1] = table[views[k], move]
    return views
