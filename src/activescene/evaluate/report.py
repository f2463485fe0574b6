"""Evaluation of trained runs on the held-out test splits, as JSON and thesis-style tables.

``evaluate_runs`` scores every run on the same clips (docs/evaluation.md: 18 frames along
+2 from a seeded start, metrics at the last frame) and writes
``metrics.json`` and ``tables.md``: the layouts of the thesis's tables 3.1
(clear) and 3.2 (occluded) - position->class, neighbour, class->position,
enumerate - and A.1 / A.2 - pixel->class, stacking - with 95% bootstrap
intervals and the thesis's values beside ours.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from activescene.data.read import evaluation_parts, load_manifest
from activescene.data.sensor import parse_sensor
from activescene.data.shards import atomic_write_text
from activescene.devices import resolve_device
from activescene.evaluate.metrics import summarize
from activescene.evaluate.scoring import score_split
from activescene.models.io import load
from activescene.models.registry import STREAMS

# docs/evaluation.md (thesis tables 3.1, 3.2, A.1, A.2).
THESIS = {
    "clear": {
        "cnn": {
            "position_to_class": 0.81,
            "neighbour_class": 0.82,
            "class_to_position": 0.106,
            "enumerate": 0.71,
            "pixel_to_class": 0.80,
            "stacking": 0.95,
        },
        "cnn_lstm": {
            "position_to_class": 0.94,
            "neighbour_class": 0.87,
            "class_to_position": 0.093,
            "enumerate": 0.89,
            "pixel_to_class": 0.92,
            "stacking": 0.99,
        },
        "convlstm": {
            "position_to_class": 0.83,
            "neighbour_class": 0.76,
            "class_to_position": 0.119,
            "enumerate": 0.71,
            "pixel_to_class": 0.79,
            "stacking": 0.97,
        },
    },
    "occluded": {
        "cnn": {
            "position_to_class": 0.54,
            "neighbour_class": 0.63,
            "class_to_position": 0.207,
            "enumerate": 0.43,
            "pixel_to_class": 0.54,
            "stacking": 0.73,
        },
        "cnn_lstm": {
            "position_to_class": 0.92,
            "neighbour_class": 0.86,
            "class_to_position": 0.110,
            "enumerate": 0.85,
            "pixel_to_class": 0.89,
            "stacking": 0.95,
        },
        "convlstm": {
            "position_to_class": 0.69,
            "neighbour_class": 0.70,
            "class_to_position": 0.180,
            "enumerate": 0.60,
            "pixel_to_class": 0.67,
            "stacking": 0.93,
        },
    },
}
TABLES = [
    ("Table 3.1", "clear", ("position_to_class", "neighbour_class", "class_to_position", "enumerate")),
    ("Table 3.2", "occluded", ("position_to_class", "neighbour_class", "class_to_position", "enumerate")),
    ("Table A.1", "clear", ("pixel_to_class", "stacking")),
    ("Table A.2", "occluded", ("pixel_to_class", "stacking")),
    ("Memory, occluded", "occluded", ("position_to_class/in_view", "position_to_class/hidden")),
]


def _labels() -> tuple[dict[str, str], dict[str, bool]]:
    labels, higher = {}, {}
    for name, kinds in STREAMS.items():
        stream = next(iter(kinds.values()))  # every kind of a stream shares its metric
        labels[name], higher[name] = stream.label, stream.higher_is_better
        for extra, label in stream.extra_labels.items():
            labels[extra] = label
            higher[extra] = getattr(stream, "extra_higher_is_better", {}).get(extra, stream.higher_is_better)
    return labels, higher


LABELS, HIGHER_IS_BETTER = _labels()
"""Every metric's display name and direction, as the registered streams give them (``Stream.label``,
``higher_is_better``, ``extra_labels``)."""


def evaluate_run(
    run: Path | str,
    data: Path | str,
    batch_size: int = 32,
    resamples: int = 1000,
    seed: int = 0,
    num_workers: int = 0,
    device: str = "cpu",
    max_scenes: int | None = None,
    part: str = "test",
    allow_incomplete: bool = False,
    progress: bool = False,
    sensor: str | None = None,
) -> dict[str, Any]:
    parse_sensor(sensor, "--sensor-noise")  # refused before any weights are read
    device = resolve_device(device)  # once: "auto" means one device for loading and scoring
    model, step, _ = load(run, device)
    result: dict[str, Any] = {
        "run": str(run),
        "encoder": model.config.encoder,
        "step": step,
        "classes": model.config.world.num_classes,
        "splits": {},
    }
    if sensor is not None:
        result["sensor_noise"] = sensor
    for split, folder in evaluation_parts(data, part, allow_incomplete).items():
        scores = score_split(
            model,
            folder,
            seed,
            max_scenes,
            batch_size,
            num_workers,
            device,
            f"evaluate {split}/{folder.name}" if progress else None,
            sensor,
        )
        result["splits"][split] = {name: summarize(num, den, resamples, seed) for name, (num, den) in scores.items()}
        result["splits"][split]["_data"] = str(folder)
        result["splits"][split]["_part"] = load_manifest(folder / "manifest.json").get("part", part)
    return result


def _cell(metric: dict[str, float] | None, name: str) -> str:
    if metric is None or not _finite(metric.get("value")):
        return "-"  # no metric, or no scene asked its question (a model that listed nothing has no instance_l2)
    digits = 3
    low, high = (f"{metric[k]:.{digits}f}" if _finite(metric.get(k)) else "-" for k in ("low", "high"))
    return f"{metric['value']:.{digits}f} [{low}, {high}]"


def _finite(x: Any) -> bool:
    return isinstance(x, int | float) and math.isfinite(x)


def json_ready(x: Any) -> Any:
    """``x`` with every NaN or infinity as None (null), so ``metrics.json`` is JSON every parser reads."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: json_ready(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_ready(v) for v in x]
    return x


def markdown_tables(results: list[dict[str, Any]]) -> str:
    encoders = [r["encoder"] for r in results]
    classes = sorted({int(r.get("classes", 35)) for r in results})  # a result of an earlier version: the thesis's
    has_thesis = [e for e in dict.fromkeys(encoders) if any(e in THESIS[s] for s in THESIS)]
    missing = [e for e in dict.fromkeys(encoders) if e not in has_thesis]
    thesis_note = f"the thesis's value after the slash ({', '.join(has_thesis)})" if has_thesis else ""
    if missing:
        thesis_note += ("; " if thesis_note else "") + f"the thesis has no row for {', '.join(missing)}"
    lines = [
        "Evaluation protocol (docs/evaluation.md): held-out scenes, 18 frames along a fixed +2 trajectory from a",
        "seeded start (on a lattice part, a seeded walk of its moves; the same clips for every model), metrics at",
        "the last frame, 95% bootstrap intervals over scenes in brackets. Chance for a class (colour and shape) is",
        f"1/{'/'.join(map(str, classes))} (its world's classes); {thesis_note}.",
        "",
    ]
    shown = {s for _, _, streams in TABLES for s in streams}
    tables = list(TABLES)
    for split in ("clear", "occluded"):  # streams of the registry that the thesis's tables do not hold
        others = sorted({k for r in results for k in r["splits"].get(split, {}) if not k.startswith("_")} - shown)
        if others:
            tables.append((f"Other streams, {split}", split, tuple(others)))
    thesis_splits = {split for _, split, _ in TABLES}
    for split in dict.fromkeys(s for r in results for s in r["splits"] if s not in thesis_splits):  # cluttered
        every = [k for r in results for k in r["splits"].get(split, {}) if not k.startswith("_")]
        ordered = tuple(
            dict.fromkeys(k for k in (*[s for _, _, streams in TABLES[:4] for s in streams], *every) if k in every)
        )
        tables.append((f"Every stream, {split}", split, ordered))
    for title, split, streams in tables:
        if not any(streams[0] in r["splits"].get(split, {}) for r in results):
            continue
        first = next(r["splits"][split] for r in results if streams[0] in r["splits"].get(split, {}))
        lines.append(
            f"### {title} - {split} scenes ({first[streams[0]]['scenes']} {first.get('_part', 'test')} scenes)"
        )
        lines.append("")
        lines.append("| encoder | step | " + " | ".join(LABELS.get(s, s) for s in streams) + " |")
        lines.append("|---|---|" + "---|" * len(streams))
        for r in results:
            if split not in r["splits"]:
                continue
            thesis = THESIS.get(split, {}).get(r["encoder"], {})
            cells = []
            for s in streams:
                ours = _cell(r["splits"][split].get(s), s)
                cells.append(f"{ours} / {thesis[s]}" if s in thesis else ours)
            # Two runs of one encoder (an ablation) are told apart by their run folders.
            label = r["encoder"] if encoders.count(r["encoder"]) == 1 else f"{r['encoder']} ({Path(r['run']).name})"
            lines.append(f"| {label} | {r['step']} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def write_report(results: list[dict[str, Any]], out: Path | str) -> tuple[Path, Path]:
    from activescene.locks import make_folder

    out = make_folder(out, what="--out")
    metrics = out / "metrics.json"
    atomic_write_text(metrics, json.dumps(json_ready({"runs": results}), indent=1, allow_nan=False) + "\n")
    tables = out / "tables.md"
    atomic_write_text(tables, markdown_tables(results) + "\n")
    return metrics, tables
