"""The lattice tasks' machinery (docs/active.md): a part's scenes with their recognition tables and scans, the
episodes of a task, every move sequence of a budget and the views it visits, the perfect reader's curves, and
the non-learning planners (``run_baseline``: random, frontier, information gain and, for seek, the query-aware
heuristic), each choosing its next move from what it has seen (``activescene.active.explore``). The gate
(``activescene.evaluate.gate``), the lattice evaluation (``activescene.evaluate.lattice``), the learned view
scorer (``activescene.active.greedy``) and the environments read their episodes through this.
"""

from __future__ import annotations

import itertools
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from activescene.active.explore import (
    ColourBlobs,
    RayTable,
    frontier_gain,
    information_gain,
    viewing_views,
)
from activescene.active.tasks import (
    DEFAULT_FRAMES,
    Recognition,
    census_recall,
    census_starts,
    check_budget,
    seek_episodes,
    seek_success,
)
from activescene.errors import ConfigError
from activescene.protocol import MAX_EPISODES
from activescene.scene.lattice import LATTICE_MOVES, lattice_camera

BASELINES = ("random", "frontier", "info-gain")
"""Baselines that are not told the query; ``seek`` adds ``query`` (the query-aware heuristic)."""


@dataclass
class LatticeScene:
    """What the gate needs of one stored lattice scene: its JSON, recognition table, scans and frames."""

    meta: dict
    recognised: np.ndarray  # (V, N) bool
    scans: np.ndarray  # (V, C)
    rgb: np.ndarray | None  # (V, H, W, 3), kept for seek's colour blobs
    depth: np.ndarray | None


def load_scenes(
    part: Path | str, scenes: int, recognition: Recognition, keep_frames: bool, progress: bool = False
) -> tuple[list[LatticeScene], RayTable]:
    """The first ``scenes`` scenes of a lattice part, with their recognition tables and scans."""
    from activescene.data.read import read_scenes

    out: list[LatticeScene] = []
    rays = None
    for record in read_scenes(part):
        if rays is None:
            lattice_camera(record.meta)
            rays = RayTable.build(record.meta)
        frames = (record.rgb, record.depth) if keep_frames else (None, None)
        out.append(LatticeScene(record.meta, recognition.table(record.meta), rays.scans(record.depth), *frames))
        if progress and len(out) % 100 == 0:
            print(f"  read {len(out)} scenes", file=sys.stderr)
        if len(out) == scenes:
            break
    if rays is None:
        raise ConfigError(f"{part}: no scenes")
    return out, rays


def check_one_part(part: Path | str, flag: str = "--data") -> None:
    """The gate and the lattice evaluation read one part (its ``manifest.json``), never a root of several;
    ``flag`` names the argument in the refusal."""
    from activescene.active.frame_model import one_part

    one_part(part, flag, "data/cluttered/cluttered/val")


def checked_frames(task: str, episodes: int, frames: int | None) -> int:
    """``frames`` (default the task's, ``tasks.DEFAULT_FRAMES``) once the task, the episode count and the budget
    are checked."""
    if task not in DEFAULT_FRAMES:
        raise ConfigError(f"--task: expected seek or census, got {task!r}")
    if not 1 <= episodes <= MAX_EPISODES:
        raise ConfigError(f"--episodes: expected 1 to {MAX_EPISODES}, got {episodes}")
    frames = frames or DEFAULT_FRAMES[task]
    check_budget(frames)
    return frames


def task_episodes(task: str, metas: list[dict], episodes: int, seed: int) -> tuple[list[Any], list[tuple[int, int]]]:
    """(episodes, (scene, start view) of each): ``SeekEpisode`` for seek, the (scene, start) pairs for census."""
    if task == "seek":
        eps = seek_episodes(metas, episodes, seed)
        return eps, [(e.scene, e.start) for e in eps]
    starts = census_starts(metas, episodes, seed)
    return starts, starts


def reader_curve(task: str, episode: Any, recognised: np.ndarray, views: list[int]) -> np.ndarray:
    """(frames,) the perfect reader's success (seek) or recall (census) after each frame along ``views``."""
    return seek_success(recognised, episode, views) if task == "seek" else census_recall(recognised, views)


def sequence_curves(task: str, episode: Any, recognised: np.ndarray, visited: np.ndarray) -> np.ndarray:
    """(S, frames) ``reader_curve`` of every path ``visited`` (S, frames) at once."""
    if task == "census":
        return np.logical_or.accumulate(recognised[visited], axis=1).mean(axis=2)
    if episode.target is None:
        return np.ones(visited.shape)
    return np.maximum.accumulate(recognised[visited, episode.target], axis=1).astype(np.float64)


def sequence_scores(curves: np.ndarray) -> np.ndarray:
    """What the oracle and the open-loop plan maximise over sequences (..., S, frames): the last frame's figure,
    ties going to the earlier success."""
    return curves[..., -1] + 1e-3 * curves.sum(axis=-1)


def sequences(frames: int) -> np.ndarray:
    """(7^(frames - 1), frames - 1) every move sequence of a budget."""
    check_budget(frames)
    every = list(itertools.product(range(len(LATTICE_MOVES)), repeat=frames - 1))
    return np.array(every, np.int64).reshape(len(every), frames - 1)


def paths(table: np.ndarray, start: int, seqs: np.ndarray) -> np.ndarray:
    """(S, frames) the views each sequence visits from ``start``."""
    out = np.empty((len(seqs), seqs.shape[1] + 1), np.int64)
    out[:, 0] = start
    for k in range(seqs.shape[1]):
        out[:, k + 1] = table[out[:, k], seqs[:, k]]
    return out


@dataclass
class Agent:
    """A baseline's state in one episode: where it has been and what its grid holds."""

    rays: RayTable
    scene: LatticeScene
    table: np.ndarray
    distances: np.ndarray
    view: int
    grid: np.ndarray = field(init=False)
    blobs: ColourBlobs | None = None
    rng: np.random.Generator | None = None

    def __post_init__(self) -> None:
        self.grid = np.zeros(self.rays.grid**2, np.int8)

    def observe(self, view: int) -> None:
        self.view = view
        self.rays.observe(self.grid, view, self.scene.scans[view])
        if self.blobs is not None:
            self.blobs.observe(view, self.scene.rgb[view], self.scene.depth[view])


def choose(policy: str, agent: Agent, recognition: Recognition) -> int:
    """The next move of a baseline (index into ``LATTICE_MOVES``)."""
    nxt = agent.table[agent.view]
    if policy == "random":
        return int(agent.rng.integers(len(nxt)))
    if policy == "query":
        target = _query_target(agent, recognition)
        if target is not None:
            return target
        policy = "frontier"
    gain = frontier_gain if policy == "frontier" else information_gain
    scores = np.array([gain(agent.rays, agent.grid, int(v)) if v != agent.view else -1.0 for v in nxt])
    return int(np.argmax(scores))


def _query_target(agent: Agent, recognition: Recognition) -> int | None:
    """The move towards the nearest view that looks closely at an unresolved blob of the query's colour."""
    reach = _recognition_reach(agent.rays.f, recognition.min_pixels)
    best: tuple[int, int] | None = None
    for point in agent.blobs.unresolved(recognition.min_pixels):
        goals = viewing_views(agent.rays, agent.grid, point, reach, np.radians(35.0))
        if len(goals) == 0:
            continue
        nxt = agent.table[agent.view]
        steps = agent.distances[nxt][:, goals].min(axis=1)  # moves left after each candidate move
        move = int(np.argmin(steps))
        if best is None or steps[move] < best[0]:
            best = (int(steps[move]), move)
    return None if best is None else best[1]


def _recognition_reach(f: float, min_pixels: int) -> float:
    """How far a 0.2 m object can be and still cover about ``min_pixels`` pixels (its silhouette ~0.8 of its
    bounding square)."""
    return 0.2 * f * float(np.sqrt(0.8 / max(min_pixels, 1)))


def run_baseline(
    policy: str,
    scene: LatticeScene,
    rays: RayTable,
    table: np.ndarray,
    distances: np.ndarray,
    start: int,
    frames: int,
    recognition: Recognition,
    colour: str | None,
    seed: int,
) -> tuple[list[int], list[int]]:
    """(views, moves) of one baseline episode of ``frames`` frames."""
    blobs = ColourBlobs(rays, colour) if policy == "query" else None
    agent = Agent(rays, scene, table, distances, start, blobs=blobs, rng=np.random.default_rng(seed))
    agent.observe(start)
    views, moves = [start], []
    for _ in range(frames - 1):
        move = choose(policy, agent, recognition)
        moves.append(move)
        agent.observe(int(table[agent.view, move]))
        views.append(agent.view)
    return views, moves
