"""The table of scripts/measure_switches.sh: the preset's val figures, then each switch's paired difference.

Usage: python scripts/switches_table.py OUT NAME... > OUT/switches.md

Reads ``OUT/preset/metrics.json`` (``activescene evaluate --out``) and ``OUT/NAME/paired.json`` (``activescene
evaluate NAME preset --paired --out``) for every NAME, and prints one Markdown table: a row for the preset with
each stream's value and 95% interval, a row per switch with its difference to the preset and the paired 95%
interval (a star where the interval excludes zero).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from activescene.evaluate.report import LABELS

COLUMNS = ("position_to_class", "position_to_class/hidden", "enumerate", "pixel_to_class", "class_to_position")
SWITCHES = {
    "rmsprop": "`train.optimizer: rmsprop`, `train.lr: 1e-5` (the thesis's)",
    "constant": "`train.schedule: constant`",
    "conv-none": "`model.conv_norm: none`",
    "raw-queries": "`model.query_frequencies: 0`",
    "closest-first": "`model.matching: closest_first`",
    "position-only": "`model.match_class_weight: 0` (the thesis's)",
}
"""The switch each run name of scripts/measure_switches.sh turns (the run's own override is in its config.json)."""


def table(out: Path, names: list[str]) -> str:
    preset = json.loads((out / "preset" / "metrics.json").read_text())["runs"][0]
    (split,) = preset["splits"].values()
    head = "| run | " + " | ".join(LABELS.get(c, c) for c in COLUMNS) + " |"
    lines = [head, "|---" * (len(COLUMNS) + 1) + "|"]
    cells = [f"{split[c]['value']:.3f} [{split[c]['low']:.3f}, {split[c]['high']:.3f}]" for c in COLUMNS]
    lines.append(f"| preset ({split['_data']}, {split[COLUMNS[0]]['scenes']} scenes) | " + " | ".join(cells) + " |")
    for name in names:
        rows = {r["stream"]: r for r in json.loads((out / name / "paired.json").read_text())["rows"]}
        cells = []
        for c in COLUMNS:
            r = rows[c]
            star = "*" if r["low"] > 0 or r["high"] < 0 else ""
            cells.append(f"{r['value']:+.3f} [{r['low']:+.3f}, {r['high']:+.3f}]{star}")
        lines.append(f"| {SWITCHES.get(name, name)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("out", type=Path, help="the folder the evaluations wrote to (OUT/preset, OUT/NAME)")
    p.add_argument("names", nargs="+", help="the switches' run names")
    args = p.parse_args()
    print(table(args.out, args.names))


if __name__ == "__main__":
    main()
