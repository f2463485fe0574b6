"""The active-vision gate on the cluttered split, and the sweep of world knobs that chose its defaults.

``run``: generate (or resume) a val part of the cluttered split at 64 x 64 from the lattice rig and run the gate
(``activescene gate``) for ``seek`` after 4 frames and ``census`` after 3 and 4 on ``--episodes`` episodes;
writes ``gate-seek``, ``gate-census`` and ``gate-census-4`` (``.json``, ``.md``, ``.png``) and a ``gate.md``
summary into ``--out``.

``sweep``: the same on ``--scenes`` val scenes for each setting of the world's knobs (``scene.clutter.area``,
the number of occluders) and of the recognition rule (``min_pixels``, ``hollow_axis_deg``); writes
``sweep.json`` and ``sweep.md`` (the table in docs/active.md) into ``--out``.

    .venv/bin/python scripts/active_gate.py sweep --data data/gate-sweep --out results/cluttered/gate
    .venv/bin/python scripts/active_gate.py run --data data/cluttered --out results/cluttered/gate
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

from activescene.active.tasks import Recognition
from activescene.data.config import DatasetConfig
from activescene.data.generate import generate
from activescene.evaluate.gate import gate, gate_lines, write_gate

RESOLUTION = 64
WORLDS = {  # name: scene.clutter changes (the defaults are ClutterConfig's)
    "area 2.2": {"area": 2.2},
    "area 2.0": {"area": 2.0},
    "area 1.7": {"area": 1.7},
    "area 1.5": {"area": 1.5},
    "area 1.7, 1-2 occluders": {"area": 1.7, "occluders": (1, 2)},
    "area 1.7, 4-6 occluders": {"area": 1.7, "occluders": (4, 6)},
}
RULES = ((10, 30.0), (10, 45.0), (20, 45.0), (30, 45.0))
"""Recognition rules of the sweep: (min_pixels, hollow_axis_deg)."""


def world_config(clutter: dict | None = None) -> DatasetConfig:
    """The cluttered split's dataset config at ``RESOLUTION`` with ``clutter`` changes to its knobs."""
    config = DatasetConfig()
    camera = dataclasses.replace(config.scene.camera, rig="lattice", width=RESOLUTION, height=RESOLUTION)
    camera = dataclasses.replace(camera, views=camera.lattice_views)
    scene = dataclasses.replace(
        config.scene, camera=camera, clutter=dataclasses.replace(config.scene.clutter, **(clutter or {}))
    )
    return dataclasses.replace(config, scene=scene)


def val_part(root: Path, scenes: int, clutter: dict | None, workers: int) -> Path:
    generate(root, "cluttered", "val", scenes, world_config(clutter), 0, workers, progress=False)
    return root / "cluttered" / "val"


def cmd_run(args: argparse.Namespace) -> None:
    part = val_part(Path(args.data), args.episodes, None, args.workers)
    out = Path(args.out)
    recognition = Recognition(min_pixels=args.min_pixels)
    summary = ["# The gate on the cluttered split (val)", ""]
    for task, frames in (("seek", 4), ("census", 3), ("census", 4)):
        t0 = time.time()
        result = gate(part, task, args.episodes, frames, recognition, progress=True)
        result["seconds"] = round(time.time() - t0, 1)
        write_gate(result, out)  # census after 4 frames goes to gate-census-4, beside the gate's 3
        summary += gate_lines(result) + [""]
        print("\n".join(gate_lines(result)) + "\n", flush=True)
    (out / "gate.md").write_text("\n".join(summary))
    print(f"wrote {out}")


def cmd_sweep(args: argparse.Namespace) -> None:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for w, (name, clutter) in enumerate(WORLDS.items()):
        part = val_part(Path(args.data) / f"world{w}", args.scenes, clutter, args.workers)
        for min_pixels, hollow in RULES:
            rec = Recognition(min_pixels=min_pixels, hollow_axis_deg=hollow)
            seek = gate(part, "seek", args.scenes, 4, rec)
            census = gate(part, "census", args.scenes, 3, rec)
            row = {
                "world": name,
                "clutter": clutter,
                "min_pixels": min_pixels,
                "hollow_axis_deg": hollow,
                "seek_oracle": seek["policies"]["oracle"]["mean"][-1],
                "seek_best": seek["best_baseline"],
                "seek_best_value": seek["policies"][seek["best_baseline"]]["mean"][-1],
                "census_oracle": census["policies"]["oracle"]["mean"][-1],
                "census_open_loop": census["policies"]["open-loop"]["mean"][-1],
                "seek_passed": seek["passed"],
                "census_passed": census["passed"],
            }
            row["census_gap"] = row["census_oracle"] - row["census_open_loop"]
            rows.append(row)
            print(
                f"{name}, min_pixels {min_pixels}, hollow {hollow:g}: seek oracle {row['seek_oracle']:.3f}, "
                f"best baseline {row['seek_best']} {row['seek_best_value']:.3f}; census oracle "
                f"{row['census_oracle']:.3f}, open-loop {row['census_open_loop']:.3f}",
                flush=True,
            )
    (out / "sweep.json").write_text(json.dumps({"scenes": args.scenes, "rows": rows}, indent=1) + "\n")
    lines = [
        f"Gate sweep on {args.scenes} val scenes per world (seek after 4 frames, census after 3).",
        "",
        "| world | min_pixels | hollow axis | seek oracle | best baseline | census oracle | open-loop | gap | gate |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        verdict = (
            "passes"
            if r["seek_passed"] and r["census_passed"]
            else ("seek only" if r["seek_passed"] else "census only" if r["census_passed"] else "fails")
        )
        cells = [
            r["world"],
            r["min_pixels"],
            f"{r['hollow_axis_deg']:g}",
            f"{r['seek_oracle']:.3f}",
            f"{r['seek_best']} {r['seek_best_value']:.3f}",
            f"{r['census_oracle']:.3f}",
            f"{r['census_open_loop']:.3f}",
            f"{r['census_gap']:.3f}",
            verdict,
        ]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    (out / "sweep.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {out / 'sweep.md'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="the gate on the default world")
    run.add_argument("--data", default="data/cluttered")
    run.add_argument("--out", default="results/cluttered/gate")
    run.add_argument("--episodes", type=int, default=2000, help="episodes, and val scenes generated (default 2000)")
    run.add_argument("--min-pixels", type=int, default=Recognition().min_pixels)
    run.add_argument("--workers", type=int, default=2)
    sweep = sub.add_parser("sweep", help="the gate for each setting of the world's knobs")
    sweep.add_argument("--data", default="data/gate-sweep")
    sweep.add_argument("--out", default="results/cluttered/gate")
    sweep.add_argument("--scenes", type=int, default=300)
    sweep.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    {"run": cmd_run, "sweep": cmd_sweep}[args.command](args)


if __name__ == "__main__":
    main()
