"""Scenes where a class comes more than once (``scene.max_per_class``, docs/world.md "Duplicates"): how often
the draw repeats a class, and whether a model's listing names each instance.

``draw`` samples scenes (no rendering) at every bound and prints, per bound, the share of scenes holding a
repeated class, of scenes holding a class three times, and of objects sharing their class with another.
``listing`` reads a rendered ring part and, for every repeated class of every scene, asks the model (the query
API's ``Scene.positions_of`` after 18 frames, every second view) where its instances are: it prints how many
repeated classes were listed exactly as often as the scene holds them (and fewer or more often), and each listed
instance's distance to a true one of its class, matched one to one (Hungarian).

    .venv/bin/python scripts/probe_repeated_classes.py draw --scenes 1000
    .venv/bin/activescene generate --out data/repeated --split occluded --part val --scenes 30 --resolution 64 \\
        --max-per-class 3
    .venv/bin/python scripts/probe_repeated_classes.py listing cpu-small data/repeated/occluded/val
"""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

from activescene.data.shards import atomic_write_json


def draw(args: argparse.Namespace) -> dict:
    from activescene.scene import SceneConfig, sample_scene
    from activescene.scene.config import MAX_PER_CLASS

    rows = []
    for bound in range(1, MAX_PER_CLASS + 1):
        config = SceneConfig(max_per_class=bound)
        repeated = triple = shared = objects = 0
        for i in range(args.scenes):
            counts = Counter(o.class_index for o in sample_scene(config, args.seed, args.split, "train", i).objects)
            repeated += max(counts.values()) >= 2
            triple += max(counts.values()) >= 3
            shared += sum(n for n in counts.values() if n > 1)
            objects += sum(counts.values())
        rows.append(
            {
                "max_per_class": bound,
                "scenes_with_a_repeat": repeated / args.scenes,
                "scenes_with_a_triple": triple / args.scenes,
                "objects_sharing_their_class": shared / objects,
            }
        )
    print(
        f"{args.scenes} {args.split} train scenes of base seed {args.seed}, repeat_probability "
        f"{SceneConfig().repeat_probability}\n"
    )
    print("| max_per_class | scenes with a repeated class | with a class three times | objects sharing their class |")
    print("|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['max_per_class']} | {r['scenes_with_a_repeat']:.3f} | {r['scenes_with_a_triple']:.3f} | "
            f"{r['objects_sharing_their_class']:.3f} |"
        )
    return {"scenes": args.scenes, "split": args.split, "seed": args.seed, "rows": rows}


def listing(args: argparse.Namespace) -> dict:
    import activescene
    from activescene.data.read import read_scenes
    from activescene.data.targets import ego_from_world
    from activescene.scene.types import repeated_classes
    from activescene.scene.world import class_name

    model = activescene.load_model(args.model)
    outcome: Counter = Counter()
    errors: list[float] = []
    for record in read_scenes(args.part):
        repeated = repeated_classes(record.meta)
        if not repeated:
            continue
        views = list(range(0, record.rgb.shape[0], 2))[:18]
        scene = model.observe().perceive_record(record, views)
        base = np.asarray(record.meta["views"][views[-1]]["base_to_world"])
        for index, count in repeated.items():
            truth = ego_from_world(
                base, np.array([o["position"] for o in record.meta["objects"] if o["class"] == index])
            )
            listed = scene.positions_of(*class_name(index))
            outcome["exactly" if len(listed) == count else "fewer" if len(listed) < count else "more"] += 1
            if listed:
                cost = np.linalg.norm(np.array([o.position for o in listed])[:, None] - truth[None], axis=-1)
                rows, cols = linear_sum_assignment(cost)
                errors.extend(cost[rows, cols].tolist())
    total = sum(outcome.values())
    if not total:
        raise SystemExit(f"{args.part}: no scene holds a repeated class (generate it with --max-per-class 2 or 3)")
    e = np.array(errors)
    print(
        f"{args.model} on {args.part}: {total} repeated classes; listed exactly as often as they occur "
        f"{outcome['exactly']}, fewer {outcome['fewer']}, more {outcome['more']}; {len(e)} listed instances "
        f"matched, median distance {np.median(e):.3f} m, within 0.25 m {np.mean(e < 0.25):.3f}"
    )
    return {
        "model": args.model,
        "part": str(args.part),
        "repeated_classes": total,
        **dict(outcome),
        "matched": len(e),
        "median_m": float(np.median(e)),
        "within_0.25": float(np.mean(e < 0.25)),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("draw", help="how often the draw repeats a class")
    p.add_argument("--scenes", type=int, default=1000)
    p.add_argument("--split", default="occluded", choices=["clear", "occluded"])
    p.add_argument("--seed", type=int, default=7)
    p = sub.add_parser("listing", help="whether a model lists each instance of a repeated class")
    p.add_argument("model")
    p.add_argument("part", type=Path)
    for p in sub.choices.values():
        p.add_argument("--json", type=Path, help="also write the figures here")
    args = parser.parse_args()
    result = draw(args) if args.command == "draw" else listing(args)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_json(args.json, result)  # the project's writer: a killed run leaves no half file
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
