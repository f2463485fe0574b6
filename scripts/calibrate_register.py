"""Choose scan matching's decision rule on val parts (docs/evaluation.md, "Off the ring").

For a model with odometry, scores the first ``--scenes`` scenes of each ``--data`` val part (position -> class,
enumerate success, class -> position, the last of the evaluation clip's frames) without scan matching and with
it at each candidate (minimum overlap, distance cap) of ``activescene.models.registration``, and prints one
Markdown table. The constants are module-level (``MIN_OVERLAP``, ``CAP``), not config fields: the table is how
their values were chosen.

    .venv/bin/python scripts/calibrate_register.py cpu-small-free --data data/free/occluded/val --scenes 200

``--write``: then turn scan matching on in the model folder's config (``model.scene_map.register: true``, with
``activescene.evaluate.calibrate.set_decoding``; ``--force`` for a bundled model). The model then matches at the
module's constants, whichever candidate won here: change them in the module to use another.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
import torch

from activescene.data.read import check_part
from activescene.errors import ConfigError
from activescene.evaluate.calibrate import check_writable, set_decoding
from activescene.evaluate.scoring import score_split
from activescene.models import registration
from activescene.models.io import load

STREAMS = ("position_to_class", "enumerate", "class_to_position")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("model", help="a model with odometry (a run, a model folder or a bundled name)")
    p.add_argument("--data", nargs="+", required=True, help="val parts")
    p.add_argument("--scenes", type=int, default=200, help="the first N scenes of each part (default 200)")
    p.add_argument("--candidates", nargs="+", default=["0.5/0.05", "0.7/0.05", "0.85/0.05", "0.7/0.08"],
                   help="OVERLAP/CAP pairs: the least share of points matched, the distance cap (m)")  # fmt: skip
    constants = f"overlap {registration.MIN_OVERLAP:g}, cap {registration.CAP:g} m"
    p.add_argument("--write", action="store_true",
                   help=f"turn scan matching on in MODEL's folder afterwards ({constants})")  # fmt: skip
    p.add_argument("--force", action="store_true", help="with --write: also a bundled model")
    args = p.parse_args()
    if args.write and not args.force:
        try:
            check_writable(args.model)  # before the sweep, not after it
        except ConfigError as exc:
            raise SystemExit(f"calibrate_register: {exc}") from None
    for part in args.data:
        check_part(part, ("val",), "--data")
    model = load(args.model, "cpu").model.eval()
    if not model.config.scene_map.odometry:
        raise SystemExit(f"{args.model}: scan matching corrects the placement by odometry; this model takes none")
    header = "| scan matching | " + " | ".join(f"{part}: {s}" for part in args.data for s in STREAMS) + " |"
    print(header)
    print("|---" * (1 + len(args.data) * len(STREAMS)) + "|")
    for candidate in ["off", *args.candidates]:
        on = candidate != "off"
        if on:
            registration.MIN_OVERLAP, registration.CAP = (float(x) for x in candidate.split("/"))
        config = dataclasses.replace(model.config.scene_map, register=on)
        object.__setattr__(model.config, "scene_map", config)
        cells = []
        with torch.no_grad():
            for part in args.data:
                scores = score_split(model, part, 0, args.scenes)
                cells += [f"{np.sum(scores[s][0]) / np.sum(scores[s][1]):.3f}" for s in STREAMS]
        label = "off" if not on else f"overlap {registration.MIN_OVERLAP:g}, cap {registration.CAP:g} m"
        print(f"| {label} | " + " | ".join(cells) + " |", flush=True)
    if args.write:
        folder = set_decoding(args.model, {"scene_map.register": True}, force=args.force)
        print(f"wrote model.scene_map.register = true into {folder}")


if __name__ == "__main__":
    main()
