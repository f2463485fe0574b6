"""One table from runs evaluated at different times: their ``eval/metrics.json`` combined.

    .venv/bin/python scripts/combine_evaluations.py runs/cpu-small-scene_map runs/cpu-small-cnn_lstm \
        --out results/cpu-small

``activescene evaluate RUN ...`` writes each run's scores to ``RUN/eval/``;
runs trained in different sessions (or by ``scripts/reproduce_cpu_small.sh``
with a few ``RUNS`` at a time) are evaluated separately, and this writes their
combined ``metrics.json`` and ``tables.md`` without reading the test parts
again. It refuses runs scored on different folders or parts, and runs whose
newest checkpoint is newer than their evaluation.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from activescene.evaluate.report import write_report
from activescene.models.io import find_checkpoint


def scored_on(result: dict) -> dict[str, tuple[str, str]]:
    return {split: (scores.get("_data"), scores.get("_part")) for split, scores in result["splits"].items()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, required=True, help="folder for the combined metrics.json and tables.md")
    args = parser.parse_args()
    results = []
    for run in args.runs:
        path = run / "eval" / "metrics.json"
        if not path.exists():
            raise SystemExit(f"{path}: missing; run activescene evaluate {run} --data ... first")
        (result,) = json.loads(path.read_text())["runs"]
        found = find_checkpoint(run)
        if found is not None and found[1] != result["step"]:
            raise SystemExit(f"{path}: scores step {result['step']}, the run's newest checkpoint is step {found[1]}")
        if results and scored_on(result) != scored_on(results[0]):
            raise SystemExit(f"{path}: scored on {scored_on(result)}, {args.runs[0]} on {scored_on(results[0])}")
        results.append(result)
    metrics, tables = write_report(results, args.out)
    print(f"wrote {metrics} and {tables}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
