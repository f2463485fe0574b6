"""The table of scripts/measure_switches.sh: each base run's val figures, then each switch's paired difference.

Usage: python scripts/switches_table.py OUT ROW... > OUT/switches.md

A ROW is a base run's name (``preset``), read from ``OUT/NAME/metrics.json`` (``activescene evaluate --out``),
or ``NAME:BASE`` for a switch, read from ``OUT/NAME/paired.json`` (``activescene evaluate NAME BASE --paired
--out``). One Markdown table: a base's row holds each stream's value and 95% interval, a switch's row its
difference to its base and the paired 95% interval (a star where the interval excludes zero).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from activescene.evaluate.report import LABELS

COLUMNS = ("position_to_class", "position_to_class/hidden", "enumerate", "pixel_to_class", "class_to_position")
SWITCHES = {
    "preset": "the preset (configs/cpu-small.yaml, scene_map)",
    "lstm": "the preset with `model.encoder: cnn_lstm`",
    "lstm-layer-norm": "`model.norm: layer`",
    "rmsprop": "`train.optimizer: rmsprop`, `train.lr: 1e-5` (the thesis's)",
    "constant": "`train.schedule: constant`",
    "conv-none": "`model.conv_norm: none`",
    "raw-queries": "`model.query_frequencies: 0`",
    "closest-first": "`model.matching: closest_first`",
    "position-only": "`model.match_class_weight: 0` (the thesis's)",
}
"""The switch each run name of scripts/measure_switches.sh turns (the run's own override is in its config.json)."""


def table(out: Path, rows: list[str]) -> str:
    lines = ["| run | " + " | ".join(LABELS.get(c, c) for c in COLUMNS) + " |", "|---" * (len(COLUMNS) + 1) + "|"]
    for row in rows:
        name, _, base = row.partition(":")
        if not base:
            (split,) = json.loads((out / name / "metrics.json").read_text())["runs"][0]["splits"].values()
            cells = [f"{split[c]['value']:.3f} [{split[c]['low']:.3f}, {split[c]['high']:.3f}]" for c in COLUMNS]
            label = f"**{SWITCHES.get(name, name)}** ({split['_data']}, {split[COLUMNS[0]]['scenes']} scenes)"
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
            continue
        paired = {r["stream"]: r for r in json.loads((out / name / "paired.json").read_text())["rows"]}
        cells = []
        for c in COLUMNS:
            r = paired[c]
            star = "*" if r["low"] > 0 or r["high"] < 0 else ""
            cells.append(f"{r['value']:+.3f} [{r['low']:+.3f}, {r['high']:+.3f}]{star}")
        lines.append(f"| {SWITCHES.get(name, name)}, minus `{base}` | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("out", type=Path, help="the folder the evaluations wrote to (OUT/preset, OUT/NAME)")
    p.add_argument("rows", nargs="+", help="NAME (a base run) or NAME:BASE (a switch, paired against BASE)")
    args = p.parse_args()
    print(table(args.out, args.rows))


if __name__ == "__main__":
    main()
