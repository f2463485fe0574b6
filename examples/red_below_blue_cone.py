"""The thesis's first program (section 3.7): every red object that lies below a blue cone.

    .venv/bin/python examples/red_below_blue_cone.py --data data/cpu-small/occluded/test --scene 3

The model watches the evaluation's 18-frame +2 trajectory of a dataset scene
(or of a freshly rendered one without --data), then a plain Python program
runs over its symbolic answers: list every object, keep the red ones with
something on top, and keep those whose object on top is a blue cone. The
truth from the scene JSON is printed beside the answer.
"""

from __future__ import annotations

import argparse

import activescene
from activescene.data.read import read_scenes
from activescene.demo import fresh_scene, trajectory_views


def red_objects_below_a_blue_cone(scene) -> list:
    """The thesis's pseudo-code, line for line, on ``activescene.query.Scene``."""
    target_objects = []
    for obj in scene.objects():
        above = scene.above(obj)
        if above is not None and obj.colour == "red" and above.shape == "cone" and above.colour == "blue":
            target_objects.append(obj)
    return target_objects


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="cpu-small", help="a bundled model or a run folder")
    parser.add_argument("--data", help="a dataset part to take the scene from (default: render a fresh one)")
    parser.add_argument("--scene", type=int, default=0, help="index of the scene in --data, or the fresh scene's seed")
    args = parser.parse_args()
    model = activescene.load_model(args.model)
    if args.data:
        record = next(r for i, r in enumerate(read_scenes(args.data)) if i == args.scene)
    else:
        record = fresh_scene(model.config.resolution, seed=args.scene)
    scene = model.observe().perceive_record(record, trajectory_views(record))

    found = red_objects_below_a_blue_cone(scene)
    print(f"scene {record.key}: the model names {len(found)} red object(s) below a blue cone")
    for obj in found:
        print(
            f"  {obj.name} at ego ({obj.position[0]:+.2f}, {obj.position[1]:+.2f}, {obj.position[2]:+.2f}) m, "
            f"confidence {obj.confidence:.2f}"
        )
    by_id = {o["id"]: o for o in record.meta["objects"]}
    truth = [
        o
        for o in record.meta["objects"]
        if o["color"] == "red"
        and o["above"] is not None
        and (by_id[o["above"]]["shape"], by_id[o["above"]]["color"]) == ("cone", "blue")
    ]
    print("  truth: " + (", ".join(f"red {o['shape']}" for o in truth) or "none in this scene"))


if __name__ == "__main__":
    main()
