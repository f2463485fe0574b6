"""The README's "results at a glance" table, from evaluations' metrics.json files.

    .venv/bin/python scripts/results_at_a_glance.py results/renderers/looks/opengl-test/metrics.json \
        results/cpu-small/pixel/test/metrics.json results/cpu-small/metrics.json \
        --runs cpu-small-looks cpu-small-surface cpu-small-scene_map-memoryless cpu-small-cnn_lstm \
        --names "cpu-small (4000 + 1000 updates)" "cpu-small-plain (4000 updates)" \
        "scene_map-memoryless (4000 updates)" "cnn_lstm (4000 updates)"

One row per metric, one column per run (occluded test part, last frame, 95%
intervals) and the thesis's CNN+RNN beside them; then the clear part's
position -> class.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from activescene.evaluate.report import LABELS, THESIS

ROWS = [
    (key, LABELS[key])
    for key in (
        "position_to_class",
        "pixel_to_class",
        "enumerate",
        "class_to_position",
        "stacking",
        "neighbour_class",
        "position_to_class/hidden",
    )
]


def cell(metric: dict | None) -> str:
    if metric is None:
        return "-"
    return f"{metric['value']:.3f} [{metric['low']:.3f}, {metric['high']:.3f}]"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("metrics", type=Path, nargs="+", help="metrics.json files, read in order")
    parser.add_argument("--runs", nargs="+", required=True, help="run folder names, in column order")
    parser.add_argument("--names", nargs="+", help="column headings, one per run (default: run name and updates)")
    args = parser.parse_args()
    if args.names is not None and len(args.names) != len(args.runs):
        raise SystemExit(f"--names: {len(args.names)} headings for {len(args.runs)} runs")
    results = {Path(r["run"]).name: r for path in args.metrics for r in json.loads(path.read_text())["runs"]}
    missing = [r for r in args.runs if r not in results]
    if missing:
        raise SystemExit(f"{' '.join(map(str, args.metrics))}: no runs {missing}; they hold {sorted(results)}")
    runs = [results[r] for r in args.runs]
    names = args.names or [f"{Path(r['run']).name.removeprefix('cpu-small-')} ({r['step']} updates)" for r in runs]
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
