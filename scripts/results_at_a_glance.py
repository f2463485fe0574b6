"""The README's "results at a glance" table, from an evaluation's metrics.json.

    .venv/bin/python scripts/results_at_a_glance.py results/cpu-small/metrics.json \
        --runs cpu-small-scene_map cpu-small-cnn_lstm cpu-small-cnn

One row per metric, one column per run (occluded test part, last frame, 95%
intervals) and the thesis's CNN+RNN beside them; then the clear part's
position -> class.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from activescene.evaluate.report import LABELS, THESIS

ROWS = [(key, LABELS[key]) for key in ("position_to_class", "pixel_to_class", "enumerate", "class_to_position",
                                       "stacking", "neighbour_class", "position_to_class/hidden")]  # fmt: skip


def cell(metric: dict | None) -> str:
    if metric is None:
        return "-"
    return f"{metric['value']:.3f} [{metric['low']:.3f}, {metric['high']:.3f}]"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("metrics", type=Path)
    parser.add_argument("--runs", nargs="+", required=True, help="run folder names, in column order")
    args = parser.parse_args()
    results = {Path(r["run"]).name: r for r in json.loads(args.metrics.read_text())["runs"]}
    missing = [r for r in args.runs if r not in results]
    if missing:
        raise SystemExit(f"{args.metrics}: no runs {missing}; it holds {sorted(results)}")
    runs = [results[r] for r in args.runs]
    names = [f"{Path(r['run']).name.removeprefix('cpu-small-')} ({r['step']} updates)" for r in runs]
    scenes = runs[0]["splits"]["occluded"]["position_to_class"]["scenes"]
    print(f"| occluded test, {scenes} scenes | " + " | ".join(names) + " | thesis CNN+RNN |")
    print("|---|" + "---|" * (len(runs) + 1))
    for key, label in ROWS:
        thesis = THESIS["occluded"]["cnn_lstm"].get(key, "-")
        print(f"| {label} | " + " | ".join(cell(r["splits"]["occluded"].get(key)) for r in runs) + f" | {thesis} |")
    clear = " | ".join(cell(r["splits"]["clear"].get("position_to_class")) for r in runs)
    print(f"| clear test: position -> class | {clear} | {THESIS['clear']['cnn_lstm']['position_to_class']} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
