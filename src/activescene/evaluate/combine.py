"""Tables from evaluations already made, and paired differences: ``activescene evaluate --combine`` and
``activescene evaluate --paired``.

``combine_runs``: runs trained in different sessions are evaluated separately (each writes
``RUN/eval/metrics.json``); this joins their scores into one ``metrics.json`` and ``tables.md`` without reading
the test parts again. It refuses runs scored on different folders or parts, and a run whose newest checkpoint
is newer than its evaluation.

``rendering_rows``: one model on two renderings of the same scenes (OpenGL and Cycles, say: the same scene
seeds, another ``--renderer``), paired per scene the same way, so the renderer gap has its own interval.

``paired_rows``: two models that differ by less than the width of their own intervals can still differ
reliably, because both answer the same scenes and the scenes' difficulty is shared. This scores both on the
evaluation's clips (docs/evaluation.md) and resamples the scenes once for both, so the interval is that of
the difference (A minus B; for class_to_position, an error, below zero means A is better: each stream says
which way is better, ``Stream.higher_is_better``, and the table names the better run).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from activescene.errors import ConfigError
from activescene.evaluate.metrics import paired_difference, ratio
from activescene.evaluate.report import write_report
from activescene.evaluate.scoring import score_split
from activescene.models.io import find_checkpoint, load


def scored_on(result: dict[str, Any]) -> dict[str, tuple[str, str]]:
    """{split: (folder, part)} a run's evaluation read."""
    return {split: (scores.get("_data"), scores.get("_part")) for split, scores in result["splits"].items()}


def combine_runs(runs: list[Path | str], out: Path | str) -> tuple[Path, Path]:
    """One ``metrics.json`` and ``tables.md`` in ``out`` from each run's own ``eval/metrics.json``."""
    results = []
    for run in map(Path, runs):
        path = run / "eval" / "metrics.json"
        if not path.is_file():
            raise ConfigError(f"{path}: missing; run activescene evaluate {run} --data ... first")
        try:
            (result,) = json.loads(path.read_text(encoding="utf-8"))["runs"]
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"{path}: not one run's evaluation ({exc})") from exc
        found = find_checkpoint(run)
        if found is not None and found[1] != result["step"]:
            raise ConfigError(
                f"{path}: scores step {result['step']}, the run's newest checkpoint is step "
                f"{found[1]}; evaluate it again"
            )
        if results and scored_on(result) != scored_on(results[0]):
            raise ConfigError(f"{path}: scored on {scored_on(result)}, {runs[0]} on {scored_on(results[0])}")
        results.append(result)
    return write_report(results, out)


def paired_rows(
    a: Path | str,
    b: Path | str,
    data: Path | str,
    scenes: int | None = None,
    resamples: int = 1000,
    seed: int = 0,
    device: str = "cpu",
) -> list[dict[str, Any]]:
    """Per stream: A minus B on the same clips of one part, with the paired 95% interval."""
    from activescene.data.read import check_part

    check_part(data, ("test", "val"), "--data")
    first = score_split(load(a, device).model, data, seed, scenes, device=device)
    second = score_split(load(b, device).model, data, seed, scenes, device=device)
    return [
        {"stream": name, **paired_difference(first[name], second[name], resamples, seed)}
        for name in sorted(set(first) & set(second))
    ]


def same_scenes(a: Path | str, b: Path | str, scenes: int | None = None) -> int:
    """How many scenes two parts share, checked: the first ``scenes`` (default all) of each hold the same objects
    in the same places seen from the same cameras (two renderings of one part), or a ``ConfigError`` naming the
    first that differs."""
    from activescene.data.index import SceneIndex

    first, second = SceneIndex(a), SceneIndex(b)
    n = min(len(first), len(second)) if scenes is None else min(scenes, len(first), len(second))
    for i in range(n):
        x, y = first.read(i).meta, second.read(i).meta
        for key in ("objects", "camera"):
            if x.get(key) != y.get(key):
                raise ConfigError(
                    f"--against {b}: its scene {i} ({y.get('scene_id', i)}) has other {key} than "
                    f"{a}'s; generate it with the same --seed, split, part and scene settings, "
                    "another --renderer"
                )
    first.close()
    second.close()
    return n


def rendering_rows(
    model: Path | str,
    data: Path | str,
    against: Path | str,
    scenes: int | None = None,
    resamples: int = 1000,
    seed: int = 0,
    device: str = "cpu",
) -> list[dict[str, Any]]:
    """Per stream: the model on ``data`` minus on ``against`` (the same scenes rendered otherwise), on the same
    evaluation clips, with the paired 95% interval over the scenes."""
    from activescene.data.read import check_part

    check_part(data, ("test", "val"), "--data")
    check_part(against, ("test", "val"), "--against")
    n = same_scenes(data, against, scenes)
    net = load(model, device).model
    first = score_split(net, data, seed, n, device=device)
    second = score_split(net, against, seed, n, device=device)
    return [
        {
            "stream": name,
            "on_data": ratio(*first[name]),
            "on_against": ratio(*second[name]),
            **paired_difference(first[name], second[name], resamples, seed),
        }
        for name in sorted(set(first) & set(second))
    ]


def paired_table(a: Path | str, b: Path | str, data: Path | str, rows: list[dict[str, Any]]) -> str:
    """The paired differences as Markdown; ``better`` names the run the interval says is better (each metric's
    direction from its stream, ``Stream.higher_is_better``), ``-`` where it holds zero."""
    from activescene.evaluate.report import HIGHER_IS_BETTER, LABELS

    lines = [
        f"{a} minus {b}, {data}",
        "",
        "| stream | difference [95% paired interval] | better | scenes |",
        "|---|---|---|---|",
    ]
    for r in rows:
        up = HIGHER_IS_BETTER.get(r["stream"], True)
        a_better, b_better = (r["low"] > 0, r["high"] < 0) if up else (r["high"] < 0, r["low"] > 0)
        better = "A" if a_better else "B" if b_better else "-"
        cell = f"{r['value']:+.3f} [{r['low']:+.3f}, {r['high']:+.3f}]"
        lines.append(f"| {LABELS.get(r['stream'], r['stream'])} | {cell} | {better} | {r['scenes']} |")
    return "\n".join(lines)
