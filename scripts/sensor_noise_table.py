"""Accuracy against depth-camera noise level: every model on the same evaluation clips at every level.

For each model and each level of the Kinect-class sensor model (``activescene.data.sensor``; level 0 is the
clean frame), the docs/evaluation.md protocol on one part; writes ``sensor.json``, ``sensor.md`` (the
metrics with 95% intervals, and each model's drop from its own clean figure) and ``sensor.png`` (accuracy
against level) to ``--out``.

    .venv/bin/python scripts/sensor_noise_table.py --models cpu-small-plain runs/cpu-small-noise \\
        --data data/cpu-small/occluded/val --levels 0 0.5 1 2 --out results/cpu-small/sensor/val
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from activescene.evaluate.report import LABELS, evaluate_run
from activescene.locks import make_folder

METRICS = tuple(
    (key, LABELS[key])
    for key in ("position_to_class", "position_to_class/hidden", "pixel_to_class", "enumerate", "class_to_position")
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", required=True, help="bundled names or run folders")
    parser.add_argument("--data", required=True, type=Path, help="one part, e.g. data/cpu-small/occluded/val")
    parser.add_argument("--levels", nargs="+", type=float, default=[0.0, 0.5, 1.0, 2.0])
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--max-scenes", type=int)
    parser.add_argument(
        "--components",
        action="store_true",
        help="instead: each error of the camera model alone, "
        "at the first --levels value, for each model (components.md)",
    )
    args = parser.parse_args()
    out = make_folder(args.out)
    part = "val" if args.data.name == "val" else "test"
    if args.components:
        components(args, out, part)
        return
    rows = []
    for model in args.models:
        for level in args.levels:
            sensor = None if level == 0 else f"kinect@{level:g}"
            result = evaluate_run(model, args.data, max_scenes=args.max_scenes, part=part, progress=True, sensor=sensor)
            (split,) = result["splits"].values()
            rows.append({"model": model, "level": level, **{k: split[k] for k, _ in METRICS if k in split}})
            print(f"{model} at level {level:g}: position -> class {split['position_to_class']['value']:.3f}")
    (out / "sensor.json").write_text(json.dumps({"data": str(args.data), "rows": rows}, indent=1) + "\n")
    lines = [
        f"Accuracy through the Kinect-class depth camera model (`{args.data}`, level 0 = clean frames; "
        "95% bootstrap intervals; in brackets after the value, the drop from the same model's clean figure)",
        "",
        "| model | level | " + " | ".join(name for _, name in METRICS) + " |",
        "|---|---|" + "---|" * len(METRICS),
    ]
    clean = {r["model"]: r for r in rows if r["level"] == 0}
    for r in rows:
        cells = []
        for key, _ in METRICS:
            m = r.get(key)
            if m is None:
                cells.append("-")
                continue
            cell = f"{m['value']:.3f} [{m['low']:.3f}, {m['high']:.3f}]"
            if r["model"] in clean and r["level"] != 0 and key in clean[r["model"]]:
                cell += f" ({m['value'] - clean[r['model']][key]['value']:+.3f})"
            cells.append(cell)
        lines.append(f"| {r['model']} | {r['level']:g} | " + " | ".join(cells) + " |")
    (out / "sensor.md").write_text("\n".join(lines) + "\n")
    plot(rows, args.models, out / "sensor.png")
    print("\n".join(lines))
    print(f"wrote {out / 'sensor.md'}, {out / 'sensor.json'}, {out / 'sensor.png'}")


COMPONENTS = {
    "axial noise": ("axial_a", "axial_b"),
    "missing depth behind edges": ("edge_dropout",),
    "missing depth at grazing angles": ("grazing_dropout",),
    "holes": ("holes",),
    "quantisation": ("quantization",),
    "RGB noise": ("rgb_sigma",),
    "exposure": ("exposure",),
}


def components(args, out: Path, part: str) -> None:
    """Each error of ``SENSORS["kinect"]`` alone (the others off) at one level: which of them costs what."""
    import dataclasses

    from activescene.data.sensor import SENSORS

    kinect = dataclasses.replace(SENSORS["kinect"], level=args.levels[0])
    off = {name: 0.0 for fields in COMPONENTS.values() for name in fields}
    head = f"Each error of the camera model alone at level {args.levels[0]:g} (`{args.data}`, position -> class)"
    lines = [head, "", "| model | clean | " + " | ".join(COMPONENTS) + " |", "|---|---|" + "---|" * len(COMPONENTS)]
    for model in args.models:
        cells = []
        for fields in [(), *COMPONENTS.values()]:
            sensor = (
                None
                if not fields
                else dataclasses.replace(kinect, **{**off, **{f: getattr(kinect, f) for f in fields}})
            )
            result = evaluate_run(model, args.data, max_scenes=args.max_scenes, part=part, sensor=sensor)
            (split,) = result["splits"].values()
            cells.append(f"{split['position_to_class']['value']:.3f}")
        lines.append(f"| {model} | " + " | ".join(cells) + " |")
    (out / "components.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def plot(rows, models, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    for ax, (key, name) in zip(axes, METRICS[:1] + METRICS[2:4], strict=True):
        for model in models:
            mine = [r for r in rows if r["model"] == model and key in r]
            x = [r["level"] for r in mine]
            ax.plot(x, [r[key]["value"] for r in mine], marker="o", label=model)
            ax.fill_between(x, [r[key]["low"] for r in mine], [r[key]["high"] for r in mine], alpha=0.2)
        ax.set_xlabel("noise level (1 = Kinect-class)")
        ax.set_title(name)
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
