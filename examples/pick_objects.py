"""The thesis's second program (section 3.7), picking: find every "ripe" object and say where to reach for it.

    .venv/bin/python examples/pick_objects.py --data data/cpu-small/clear/test --scene 5 --ripe red yellow

The thesis's example is a robot arm circling a plant to pick ripe fruit: the
semantic question (is it ripe?) and the spatial one (where is it?) come from
one embedding. Here a "ripe" object is one of the given colours, and it can be
picked when nothing stands on it. For each, the program prints where to
reach: in the ego frame of the last view (what the model answers in) and in
the room (with that view's pose from the scene JSON, as a robot would know
its own arm's pose).
"""

from __future__ import annotations

import argparse

import numpy as np

import activescene
from activescene.data.read import read_scenes
from activescene.demo import fresh_scene, trajectory_views
from activescene.errors import ConfigError
from activescene.query import ego_to_room


def pickable(scene, ripe: set[str]) -> list:
    """Objects of a ripe colour that nothing stands on, most confident first."""
    return [obj for obj in scene.objects() if obj.colour in ripe and scene.above(obj) is None]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="cpu-small", help="a bundled model or a run folder")
    parser.add_argument("--data", help="a dataset part to take the scene from (default: render a fresh one)")
    parser.add_argument("--scene", type=int, default=0, help="index of the scene in --data, or the fresh scene's seed")
    parser.add_argument("--ripe", nargs="+", default=["red"], help="the colours that count as ripe")
    args = parser.parse_args()
    model = activescene.load_model(args.model)
    if args.data:
        record = next(r for i, r in enumerate(read_scenes(args.data)) if i == args.scene)
    else:
        record = fresh_scene(model.config.resolution, seed=args.scene)
    views = trajectory_views(record)
    scene = model.observe().perceive_record(record, views)
    base = np.asarray(record.meta["views"][views[-1]]["base_to_world"])
    picks = pickable(scene, set(args.ripe))
    print(f"scene {record.key}: {len(picks)} object(s) to pick ({', '.join(args.ripe)}, nothing on top)")
    for obj in picks:
        try:  # where a robot would reach: the room frame from the model's own pose estimate (scene_map models)
            room = scene.to_room(obj.position)
        except ConfigError:  # the thesis's encoders keep no pose: use the view's true pose instead
            room = ego_to_room(base, obj.position)
        print(
            f"  pick the {obj.name}: ego ({obj.position[0]:+.2f}, {obj.position[1]:+.2f}, {obj.position[2]:+.2f}) m, "
            f"room ({room[0]:+.2f}, {room[1]:+.2f}, {room[2]:+.2f}) m, confidence {obj.confidence:.2f}"
        )
    truth = [o for o in record.meta["objects"] if o["color"] in args.ripe and o["above"] is None]
    places = [
        f"{o['color']} {o['shape']} at room ({o['position'][0]:+.2f}, {o['position'][1]:+.2f}, {o['position'][2]:+.2f})"
        for o in truth
    ]
    print("  truth: " + (", ".join(places) or "none"))


if __name__ == "__main__":
    main()
