"""Choose, on val, how far a model with odometry trusts its own pose estimates (``model.scene_map.pose_sigma``).

Scores the evaluation clips of each val part with every candidate (``()``: pure dead reckoning; otherwise the
Kalman filter of ``activescene.models.geometry.place_step`` with the estimate's heading and foot-point errors, in
degrees and metres), prints the table, and with ``--write`` keeps the best (position -> class averaged over the
parts) in the run's model.json, as ``activescene calibrate --write`` keeps a listing threshold (docs/world.md,
"Odometry").

    python scripts/calibrate_pose_sigma.py runs/cpu-small-free --data data/cpu-small/occluded/val \\
        data/free/occluded/val data/path/occluded/val --write
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from activescene.evaluate.calibrate import pose_sigma_curve, set_decoding
from activescene.models.io import load

CANDIDATES = (None, (), (2.0, 0.05), (5.0, 0.1), (10.0, 0.2), (20.0, 0.4))
"""None: no odometry (each frame by its own estimate, for reference); (): pure dead reckoning; else the filter."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run")
    parser.add_argument("--data", nargs="+", required=True, help="val parts")
    parser.add_argument("--max-scenes", type=int, default=100)
    parser.add_argument("--write", action="store_true", help="keep the best in the run's model.json")
    parser.add_argument("--exact-motion", action="store_true", help="tell the exact motion (no odometry error)")
    parser.add_argument("--out", help="also write the table (tables.md) and the figures (pose_sigma.json) here")
    args = parser.parse_args()
    model = load(args.run).model
    if args.exact_motion and args.write:
        parser.error("--exact-motion scores a motion no robot has; choose with its error (drop --exact-motion)")
    curve = pose_sigma_curve(model, args.data, list(CANDIDATES), args.max_scenes, progress=True,
                             odometry_noise=0.0 if args.exact_motion else None)  # fmt: skip
    names = [Path(p).parent.parent.name + "/" + Path(p).parent.name for p in args.data]
    motion = "the exact motion" if args.exact_motion else f"odometry with its error ({curve['odometry_noise']:g})"
    lines = [f"Position -> class / enumerate on the first {args.max_scenes} scenes of each val part, the last of the "
             f"evaluation clip's 18 frames ({motion}):", "",
             "| pose_sigma (deg, m) | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]  # fmt: skip
    for sigma, row in zip(curve["sigmas"], curve["rows"], strict=True):
        label = ("no odometry: each frame's own estimate" if sigma is None else
                 "dead reckoning" if not sigma else f"{sigma[0]:g}, {sigma[1]:g}")  # fmt: skip
        cells = [f"{r['position_to_class']:.3f} / {r['enumerate']:.3f}" for r in row.values()]
        mark = " (best)" if sigma == curve["best"] else ""
        lines.append(f"| {label}{mark} | " + " | ".join(cells) + " |")
    table = "\n".join(lines)
    print(table)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "tables.md").write_text(table + "\n")
        (out / "pose_sigma.json").write_text(json.dumps(curve, indent=1) + "\n")
    if args.write:
        folder = set_decoding(args.run, {"scene_map.pose_sigma": tuple(curve["best"])})
        print(f"wrote model.scene_map.pose_sigma = {curve['best']} into {folder}")


if __name__ == "__main__":
    main()
