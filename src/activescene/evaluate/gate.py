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

import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from activescene.active.lattice import (
    BASELINES,
    check_one_part,
    checked_frames,
    load_scenes,
    paths,
    reader_curve,
    run_baseline,
    sequence_curves,
    sequence_scores,
    sequences,
    task_episodes,
)
from activescene.active.tasks import DEFAULT_FRAMES, Recognition, spl
from activescene.evaluate.metrics import paired_difference, summarize
from activescene.scene.lattice import LATTICE_MOVES, lattice_camera, move_distances, move_table

SEEK_BASELINE_MAX = 0.60
SEEK_ORACLE_MIN = 0.95
CENSUS_GAP_MIN = 0.25


def gate(
    part: Path | str,
    task: str,
    episodes: int = 2000,
    frames: int | None = None,
    recognition: Recognition | None = None,
    seed: int = 0,
    progress: bool = False,
) -> dict[str, Any]:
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
            views, moves = run_baseline(
                name, scenes[s], rays, table, distances, start, frames, recognition, colour, seed * 100003 + i
            )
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
        "part": str(part),
        "task": task,
        "frames": frames,
        "episodes": len(ones),
        "scenes": len(scenes),
        "resolution": scenes[0].meta["camera"]["width"],
        "recognition": asdict(recognition),
        "policies": policies,
        "best_baseline": best,
        **extra,
        "oracle_minus_best": paired_difference((curves["oracle"][:, -1], ones), (curves[best][:, -1], ones)),
        "oracle_minus_open_loop": paired_difference(
            (curves["oracle"][:, -1], ones), (curves["open-loop"][:, -1], ones)
        ),
    }
    if task == "seek":
        present = np.array([e.present for e in eps])
        result["present_share"] = float(present.mean())
        reach = np.array(
            [
                distances[e.start, np.flatnonzero(scenes[e.scene].recognised[:, e.target])].min()
                if e.present and scenes[e.scene].recognised[:, e.target].any()
                else -1
                for e in eps
            ]
        )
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
    lines = [
        f"{result['task']} on {result['part']} ({result.get('resolution', '?')} px), {result['episodes']} "
        f"episodes, {k} frames (recognition: {result['recognition']}, made for 64 px)",
        "",
        "| policy | "
        + " | ".join(f"frame {f}" for f in range(1, k + 1))
        + " | 95% interval at the last |"
        + (" SPL |" if result["task"] == "seek" else ""),
        "|---|" + "---|" * (k + 1) + ("---|" if result["task"] == "seek" else ""),
    ]
    for name, p in result["policies"].items():
        row = f"| {name} | " + " | ".join(f"{v:.3f}" for v in p["mean"])
        row += f" | [{p['final']['low']:.3f}, {p['final']['high']:.3f}] |"
        if result["task"] == "seek":
            row += f" {p['spl']['value']:.3f} |" if "spl" in p else " - |"
        lines.append(row)
    d, o = result["oracle_minus_best"], result["oracle_minus_open_loop"]
    lines += [
        "",
        f"best baseline: {result['best_baseline']}; oracle minus it {d['value']:+.3f} "
        f"[{d['low']:+.3f}, {d['high']:+.3f}]; oracle minus open-loop {o['value']:+.3f} "
        f"[{o['low']:+.3f}, {o['high']:+.3f}]; gate ({result['rule']}): "
        f"{'passed' if result['passed'] else 'FAILED'}",
    ]
    return lines


def write_gate(result: dict[str, Any], out: Path | str, name: str | None = None) -> list[Path]:
    """``NAME.json``, ``NAME.md`` and ``NAME.png`` (each policy's curve with its intervals) of one gate result in
    ``out``; ``name`` defaults to ``gate-TASK``. Each file is written whole, then renamed."""
    from activescene.data.shards import atomic_write_bytes, atomic_write_json
    from activescene.locks import make_folder, refuse_folders
    from activescene.plots import curves_png

    out = make_folder(out)
    default = DEFAULT_FRAMES[result["task"]]
    name = name or f"gate-{result['task']}" + ("" if result["frames"] == default else f"-{result['frames']}")
    paths = [out / f"{name}.json", out / f"{name}.md", out / f"{name}.png"]
    refuse_folders(paths)  # before any file is rewritten
    atomic_write_json(paths[0], result)
    atomic_write_bytes(paths[1], ("\n".join(gate_lines(result)) + "\n").encode())
    verdict = "passed" if result["passed"] else "failed"
    png = curves_png(
        result["policies"],
        result["frames"],
        "success" if result["task"] == "seek" else "recall",
        f"{result['task']} gate, {result['episodes']} episodes, perfect reader: {verdict}",
        ylim=(0, 1),
        size=(7, 4.5),
        dpi=110,
    )
    atomic_write_bytes(paths[2], png)
    return paths
