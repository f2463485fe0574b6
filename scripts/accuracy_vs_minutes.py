"""Validation accuracy against wall-clock minutes, for runs compared at equal time.

    .venv/bin/python scripts/accuracy_vs_minutes.py runs/cpu-small-scene_map runs/cpu-small-cnn_lstm \
        --out results/cpu-small/accuracy_vs_minutes.png

Reads each run's ``log.jsonl`` (the validation records on the val parts carry
the run's wall-clock ``minutes``) and draws, per metric, one curve per run
against minutes: what an hour of CPU buys, and where a longer run would go.
Also prints a Markdown table of each metric at the minutes every run reached
(read off the curves, linearly between validations). Runs trained side by side
share the machine, so compare runs that were trained the same way (the README
says which were).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from activescene.evaluate.report import LABELS

METRICS = {
    f"occluded/{key}": LABELS[key]
    for key in (
        "position_to_class",
        "pixel_to_class",
        "enumerate",
        "class_to_position",
        "stacking",
        "position_to_class/hidden",
    )
}


def curves(run: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{metric: (minutes, values)} of a run's validation records."""
    records = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines() if line.strip()]
    vals = [r for r in records if "minutes" in r and any(k.startswith("val/") for k in r)]
    out = {}
    for metric in METRICS:
        points = [(r["minutes"], r[f"val/{metric}"]) for r in vals if f"val/{metric}" in r]
        if points:
            out[metric] = tuple(np.array(p) for p in zip(*points, strict=True))
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--labels", nargs="+", help="a label per run (default: the run folders' names)")
    parser.add_argument("--out", type=Path, required=True, help="the PNG to write")
    args = parser.parse_args()
    labels = args.labels or [run.name for run in args.runs]
    if len(labels) != len(args.runs):
        raise SystemExit("--labels: one label per run")
    data = {label: curves(run) for label, run in zip(labels, args.runs, strict=True)}

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = [m for m in METRICS if any(m in c for c in data.values())]
    if not shown:
        raise SystemExit("no validation records with minutes in these runs' log.jsonl")
    fig, axes = plt.subplots(2, (len(shown) + 1) // 2, figsize=(5 * ((len(shown) + 1) // 2), 8), squeeze=False)
    for ax, metric in zip(axes.flat, shown, strict=False):
        for label, c in data.items():
            if metric in c:
                ax.plot(*c[metric], marker="o", ms=3, label=label)
        ax.set_title(f"{METRICS[metric]} (occluded val)")
        ax.set_xlabel("wall-clock minutes")
        ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=8)
    for ax in list(axes.flat)[len(shown) :]:
        ax.axis("off")
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=100)
    plt.close(fig)

    common = min(max(c[m][0][-1] for m in c) for c in data.values() if c)
    marks = [t for t in (15, 30, 45, 60, 90, 120) if t <= common] or [common]
    print(f"| run | metric | {' | '.join(f'{t:.0f} min' for t in marks)} |")
    print("|---|---|" + "---|" * len(marks))
    for label, c in data.items():
        for metric in shown:
            if metric in c:
                minutes, values = c[metric]
                cells = [f"{np.interp(t, minutes, values):.3f}" if t >= minutes[0] else "-" for t in marks]
                print(f"| {label} | {METRICS[metric]} | {' | '.join(cells)} |")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
