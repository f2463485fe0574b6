"""Probe: a scene model's own answers against the gate's perfect reader, on the same paths of the cluttered split.

The gate (``activescene gate``) scores every policy by a perfect reader that names an object once it covers
``min_pixels`` in a view. Here the views each policy takes (the oracle's, ``info-gain``'s, ``random``'s, on
``--episodes`` seek and census episodes of a val part, as the gate draws them) are shown to a trained model
through the query API, told the agent's motion with the model's own odometry error, and after every frame:

- ``seek``: the model's answer is ``position_of(shape, colour)`` (None: not there), placed in the room by its own
  pose estimate (``to_room``); right when the presence is right and, if present, within 0.3 m of the target;
- ``census``: recall of the model's listing (``objects()``, classes) against the room's objects, and the share
  of what it lists that is in the room (precision).

Printed per frame beside the perfect reader's on the same paths; ``--out FILE.json`` keeps the numbers.

    .venv/bin/python scripts/probe_seek_reader.py runs/cpu-small-cluttered --data data/cluttered/cluttered/val
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from activescene.active.gate import load_scenes, paths, run_baseline, sequences
from activescene.active.tasks import SEEK_RADIUS, Recognition, census_recall, census_starts, seek_episodes, seek_success
from activescene.data.clips import odometry
from activescene.query import load_model
from activescene.scene.lattice import lattice_camera, move_distances, move_table
from activescene.scene.world import class_index


def perceive(model, scene, views: list[int], rng: np.random.Generator):
    """The query API's scene after each of ``views`` (a generator of it, frame by frame)."""
    motions = odometry(scene.meta, np.asarray(views), rng, model.config.motion_noise())
    seen = model.observe()
    for k, v in enumerate(views):
        motion = motions[k] if model.config.scene_map.odometry else None
        seen.perceive(scene.rgb[v], scene.depth[v], motion)
        yield seen


def seek_answers(model, scene, episode, views, rng) -> np.ndarray:
    out = []
    for seen in perceive(model, scene, views, rng):
        found = seen.position_of(episode.shape, episode.colour)
        if episode.target is None:
            out.append(float(found is None))
        elif found is None:
            out.append(0.0)
        else:
            room = np.asarray(seen.to_room(found.position)[:2])
            truth = np.asarray(scene.meta["objects"][episode.target]["position"][:2])
            out.append(float(np.linalg.norm(room - truth) <= SEEK_RADIUS))
    return np.array(out)


def census_answers(model, scene, views, rng) -> tuple[np.ndarray, np.ndarray]:
    truth = {o["class"] for o in scene.meta["objects"]}
    recall, precision = [], []
    for seen in perceive(model, scene, views, rng):
        listed = {class_index(o.shape, o.colour) for o in seen.objects()}
        recall.append(len(listed & truth) / len(truth))
        precision.append(len(listed & truth) / len(listed) if listed else 1.0)
    return np.array(recall), np.array(precision)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", help="a run folder or bundled model")
    parser.add_argument("--data", required=True, type=Path, help="a lattice val part")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--policies", nargs="+", default=["oracle", "info-gain", "random"])
    parser.add_argument("--out", type=Path, help="keep the numbers in this JSON file")
    args = parser.parse_args()
    model = load_model(args.model)
    recognition = Recognition()
    scenes, rays = load_scenes(args.data, args.episodes, recognition, keep_frames=True)
    table = move_table(lattice_camera(scenes[0].meta))
    distances = move_distances(table)
    rng = np.random.default_rng(0)
    result = {"model": str(args.model), "data": str(args.data), "episodes": args.episodes}
    for task, frames in (("seek", 4), ("census", 3)):
        metas = [s.meta for s in scenes]
        eps = seek_episodes(metas, args.episodes, 0) if task == "seek" else census_starts(metas, args.episodes, 0)
        seqs = sequences(frames)
        rows: dict[str, dict[str, list]] = {p: {"reader": [], "model": [], "precision": []} for p in args.policies}
        for i, e in enumerate(eps):
            s, start = (e.scene, e.start) if task == "seek" else e
            scene, rec = scenes[s], scenes[s].recognised
            for policy in args.policies:
                if policy == "oracle":
                    visited = paths(table, start, seqs)
                    if task == "seek":
                        curves = np.ones((len(seqs), frames)) if e.target is None else np.maximum.accumulate(
                            rec[visited, e.target], axis=1)  # fmt: skip
                    else:
                        curves = np.logical_or.accumulate(rec[visited], axis=1).mean(axis=2)
                    views = visited[int((curves[:, -1] + 1e-3 * curves.sum(axis=1)).argmax())].tolist()
                else:
                    colour = e.colour if task == "seek" else None
                    views, _ = run_baseline(policy, scene, rays, table, distances, start, frames, recognition, colour,
                                            i)  # fmt: skip
                if task == "seek":
                    rows[policy]["reader"].append(seek_success(rec, e, views))
                    rows[policy]["model"].append(seek_answers(model, scene, e, views, rng))
                else:
                    rows[policy]["reader"].append(census_recall(rec, views))
                    recall, precision = census_answers(model, scene, views, rng)
                    rows[policy]["model"].append(recall)
                    rows[policy]["precision"].append(precision)
        result[task] = {}
        print(f"\n{task} ({args.episodes} episodes): perfect reader / {args.model}, per frame")
        for policy, r in rows.items():
            reader, mine = np.mean(r["reader"], axis=0), np.mean(r["model"], axis=0)
            result[task][policy] = {"reader": reader.tolist(), "model": mine.tolist()}
            line = " ".join(f"{a:.3f}/{b:.3f}" for a, b in zip(reader, mine, strict=True))
            if r["precision"]:
                result[task][policy]["precision"] = np.mean(r["precision"], axis=0).tolist()
                line += f"  (model's precision after the last frame {result[task][policy]['precision'][-1]:.3f})"
            print(f"  {policy:10s} {line}")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1) + "\n")
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
