"""The gate before any learning: does the choice of view matter on a lattice part? (docs/active.md)

For every episode the exact privileged oracle tries all 7^(frames - 1) move sequences on the stored views and
keeps the best; the baselines choose each move from what they have seen (``activescene.active.explore``), and
the open-loop plan is the one fixed sequence with the best mean on the same episodes (so it is, if anything,
flattered). Everything is scored by the perfect reader of ``activescene.active.tasks``. The gate passes when

- ``seek``: the best baseline's success after ``seek_frames`` frames is at most ``SEEK_BASELINE_MAX`` while the
  oracle's is at least ``SEEK_ORACLE_MIN``;
- ``census``: the oracle's recall after ``census_frames`` frames exceeds the best open-loop plan's by at least
  ``CENSUS_GAP_MIN``.
"""

from __future__ import annotations

import itertools
import sys
from dataclasses import asdict, dataclass, field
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
    spl,
)
from activescene.errors import ConfigError
from activescene.evaluate.metrics import paired_difference, summarize
from activescene.protocol import MAX_EPISODES
from activescene.scene.lattice import LATTICE_MOVES, lattice_camera, move_distances, move_table

SEEK_BASELINE_MAX = 0.60
SEEK_ORACLE_MIN = 0.95
CENSUS_GAP_MIN = 0.25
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


def load_scenes(part: Path | str, scenes: int, recognition: Recognition, keep_frames: bool,
                progress: bool = False) -> tuple[list[LatticeScene], RayTable]:  # fmt: skip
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
    part = Path(part)
    if not part.exists():
        raise ConfigError(f"{flag} {part}: no such folder")
    if not (part / "manifest.json").exists():
        raise ConfigError(f"{flag} {part}: not a part (no manifest.json); name one lattice part, e.g. "
                          "data/cluttered/cluttered/val")  # fmt: skip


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


def run_baseline(policy: str, scene: LatticeScene, rays: RayTable, table: np.ndarray, distances: np.ndarray,
                 start: int, frames: int, recognition: Recognition, colour: str | None,
                 seed: int) -> tuple[list[int], list[int]]:  # fmt: skip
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


def gate(part: Path | str, task: str, episodes: int = 2000, frames: int | None = None,
         recognition: Recognition | None = None, seed: int = 0, progress: bool = False) -> dict[str, Any]:  # fmt: skip
    """Score the oracle, the open-loop plan and every baseline on ``episodes`` episodes of a lattice part."""
    recognition = recognition or Recognition()
    frames = checked_frames(task, episodes, frames)
    check_one_part(part)
    scenes, rays = load_scenes(part, episodes, recognition, keep_frames=task == "seek", progress=progress)
    table = move_table(lattice_camera(scenes[0].meta))
    distances = move_distances(table)
    seqs = sequences(frames)
    eps, starts = task_episodes(task, [s.meta for s in scenes], episodes, seed)
    curves: dict[str, np.ndarray] = {}
    all_seq = np.empty((episodes, len(seqs), frames))  # every sequence's curve per episode (oracle, plan)
    for i, (s, start) in enumerate(starts):
        all_seq[i] = sequence_curves(task, eps[i], scenes[s].recognised, paths(table, start, seqs))
    final = sequence_scores(all_seq)
    curves["oracle"] = all_seq[np.arange(episodes), final.argmax(axis=1)]
    plan = int(final.mean(axis=0).argmax())
    curves["open-loop"] = all_seq[:, plan]
    names = list(BASELINES) + (["query"] if task == "seek" else [])
    extra: dict[str, Any] = {"plan": [LATTICE_MOVES[m] for m in seqs[plan]]}
    spls: dict[str, list[float]] = {}
    for name in names:
        rows, spl_rows = [], []
        for i, (s, start) in enumerate(starts):
            colour = eps[i].colour if task == "seek" else None
            views, moves = run_baseline(name, scenes[s], rays, table, distances, start, frames, recognition,
                                        colour, seed * 100003 + i)  # fmt: skip
            rows.append(reader_curve(task, eps[i], scenes[s].recognised, views))
            if task == "seek":
                spl_rows.append(spl(eps[i], scenes[s].recognised, distances, views, moves))
        curves[name] = np.array(rows)
        if spl_rows:
            spls[name] = spl_rows
        if progress:
            print(f"  {task} {name}: {curves[name][:, -1].mean():.3f} after frame {frames}", file=sys.stderr)
    return _summary(task, frames, curves, spls, extra, eps, scenes, recognition, part, distances)


def _summary(task, frames, curves, spls, extra, eps, scenes, recognition, part, distances) -> dict[str, Any]:
    ones = np.ones(len(next(iter(curves.values()))))
    policies = {}
    for name, c in curves.items():
        frames_ = [summarize(c[:, k], ones) for k in range(c.shape[1])]
        policies[name] = {
            "mean": c.mean(axis=0).tolist(),
            "low": [f["low"] for f in frames_],
            "high": [f["high"] for f in frames_],
            "final": frames_[-1],
            "uses_truth": name == "oracle",
            **({"spl": summarize(np.array(spls[name]), ones)} if name in spls else {}),
        }
    baselines = [n for n in curves if n not in ("oracle", "open-loop")] + ["open-loop"]
    best = max(baselines, key=lambda n: curves[n][:, -1].mean())
    result: dict[str, Any] = {
        "part": str(part), "task": task, "frames": frames, "episodes": len(ones), "scenes": len(scenes),
        "resolution": scenes[0].meta["camera"]["width"],
        "recognition": asdict(recognition), "policies": policies, "best_baseline": best, **extra,
        "oracle_minus_best": paired_difference((curves["oracle"][:, -1], ones), (curves[best][:, -1], ones)),
        "oracle_minus_open_loop": paired_difference((curves["oracle"][:, -1], ones),
                                                    (curves["open-loop"][:, -1], ones)),
    }  # fmt: skip
    if task == "seek":
        present = np.array([e.present for e in eps])
        result["present_share"] = float(present.mean())
        reach = np.array([
            distances[e.start, np.flatnonzero(scenes[e.scene].recognised[:, e.target])].min()
            if e.present and scenes[e.scene].recognised[:, e.target].any() else -1 for e in eps
        ])  # fmt: skip
        result["recognisable_anywhere"] = float((reach[present] >= 0).mean())
        result["moves_to_recognise"] = {str(k): int((reach[present] == k).sum()) for k in range(-1, 8)}
        oracle, base = curves["oracle"][:, -1].mean(), curves[best][:, -1].mean()
        result["passed"] = bool(base <= SEEK_BASELINE_MAX and oracle >= SEEK_ORACLE_MIN)
        result["rule"] = f"best baseline <= {SEEK_BASELINE_MAX} and oracle >= {SEEK_ORACLE_MIN} after frame {frames}"
    else:
        gap = curves["oracle"][:, -1].mean() - curves["open-loop"][:, -1].mean()
        result["passed"] = bool(gap >= CENSUS_GAP_MIN)
        result["rule"] = f"oracle - open-loop recall >= {CENSUS_GAP_MIN} after frame {frames}"
    return result


def gate_lines(result: dict[str, Any]) -> list[str]:
    """A markdown table of one gate result."""
    k = result["frames"]
    lines = [f"{result['task']} on {result['part']} ({result.get('resolution', '?')} px), {result['episodes']} "
             f"episodes, {k} frames (recognition: {result['recognition']}, made for 64 px)", "",
             "| policy | " + " | ".join(f"frame {f}" for f in range(1, k + 1)) + " | 95% interval at the last |"
             + (" SPL |" if result["task"] == "seek" else ""),
             "|---|" + "---|" * (k + 1) + ("---|" if result["task"] == "seek" else "")]  # fmt: skip
    for name, p in result["policies"].items():
        row = f"| {name} | " + " | ".join(f"{v:.3f}" for v in p["mean"])
        row += f" | [{p['final']['low']:.3f}, {p['final']['high']:.3f}] |"
        if result["task"] == "seek":
            row += f" {p['spl']['value']:.3f} |" if "spl" in p else " - |"
        lines.append(row)
    d, o = result["oracle_minus_best"], result["oracle_minus_open_loop"]
    lines += ["", f"best baseline: {result['best_baseline']}; oracle minus it {d['value']:+.3f} "
              f"[{d['low']:+.3f}, {d['high']:+.3f}]; oracle minus open-loop {o['value']:+.3f} "
              f"[{o['low']:+.3f}, {o['high']:+.3f}]; gate ({result['rule']}): "
              f"{'passed' if result['passed'] else 'FAILED'}"]  # fmt: skip
    return lines


def write_gate(result: dict[str, Any], out: Path | str, name: str | None = None) -> list[Path]:
    """``NAME.json``, ``NAME.md`` and ``NAME.png`` (each policy's curve with its intervals) of one gate result in
    ``out``; ``name`` defaults to ``gate-TASK``. Each file is written whole, then renamed."""
    from activescene.data.shards import atomic_write_bytes, atomic_write_json
    from activescene.locks import make_folder
    from activescene.plots import curves_png

    out = make_folder(out)
    default = DEFAULT_FRAMES[result["task"]]
    name = name or f"gate-{result['task']}" + ("" if result["frames"] == default else f"-{result['frames']}")
    paths = [out / f"{name}.json", out / f"{name}.md", out / f"{name}.png"]
    atomic_write_json(paths[0], result)
    atomic_write_bytes(paths[1], ("\n".join(gate_lines(result)) + "\n").encode())
    verdict = "passed" if result["passed"] else "failed"
    png = curves_png(result["policies"], result["frames"], "success" if result["task"] == "seek" else "recall",
                     f"{result['task']} gate, {result['episodes']} episodes, perfect reader: {verdict}", ylim=(0, 1),
                     size=(7, 4.5), dpi=110)  # fmt: skip
    atomic_write_bytes(paths[2], png)
    return paths
