"""Where a seek answer is lost (issue 36; docs/active.md): on the oracle-reader's paths, which part of the
model's answer fails when the views did show the target.

    python scripts/seek_probe.py MODEL --data data/cluttered/cluttered/val --episodes 200

For each episode the perfect reader says whether the target was recognised in the path's views. Per frame, the
model's answer is split into: listed (the enumerate stream names the class), its ego answer placed within
SEEK_RADIUS through its own pose estimate (``to_room``), placed within SEEK_RADIUS with the view's true pose (the
task's score, ``tasks.answer_success``), and, for absent queries, a false listing. Writes a JSON beside the
printed table.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from activescene.active.lattice import load_scenes, sequences, task_episodes
from activescene.active.tasks import SEEK_RADIUS, Recognition
from activescene.evaluate.lattice import _oracle_path, perceive
from activescene.query import ego_to_room, load_model
from activescene.scene.lattice import lattice_camera, move_table


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("model")
    ap.add_argument("--data", required=True)
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--frames", type=int, default=4)
    ap.add_argument("--out", default=None)
    ap.add_argument("--list-threshold", type=float, help="list at this threshold instead of the model's own")
    a = ap.parse_args()
    model = load_model(a.model)
    if a.list_threshold is not None:  # the same weights read at another decision rule (e.g. the thesis's 0.5)
        import dataclasses

        model.config = dataclasses.replace(model.config, list_threshold=a.list_threshold)
        model.network.config = model.config
    rec = Recognition()
    scenes, rays = load_scenes(a.data, a.episodes, rec, keep_frames=True)
    table = move_table(lattice_camera(scenes[0].meta))
    seqs = sequences(a.frames)
    eps, starts = task_episodes("seek", [s.meta for s in scenes], a.episodes, 0)
    rows = []
    for i, (e, (s, start)) in enumerate(zip(eps, starts, strict=True)):
        scene = scenes[s]
        views = _oracle_path("seek", e, scene, table, start, seqs)
        rng = np.random.default_rng([0, i, 17])
        for k, seen in enumerate(perceive(model, scene, views, rng)):
            listed = seen.position_of(e.shape, e.colour) is not None
            row = {"episode": i, "frame": k + 1, "present": e.present, "listed": listed}
            if e.present:
                truth = np.asarray(scene.meta["objects"][e.target]["position"][:2])
                row["recognised"] = bool(scene.recognised[views[: k + 1], e.target].any())
                ego = seen.position_of(e.shape, e.colour, listed_only=False).position
                own = np.asarray(seen.to_room(ego)[:2])
                true = ego_to_room(scene.meta["views"][views[k]]["base_to_world"], ego)[:2]
                row["placed_own_pose"] = bool(np.linalg.norm(own - truth) <= SEEK_RADIUS)
                row["placed_true_pose"] = bool(np.linalg.norm(true - truth) <= SEEK_RADIUS)
                row["ego_error_m"] = float(np.linalg.norm(true - truth))
            rows.append(row)
        if (i + 1) % 50 == 0:
            print(f"  {i + 1}/{a.episodes}", file=sys.stderr)
    out = {}
    for f in range(1, a.frames + 1):
        at = [r for r in rows if r["frame"] == f]
        pres = [r for r in at if r["present"] and r["recognised"]]
        absent = [r for r in at if not r["present"]]
        out[f] = {
            "present_recognised": len(pres),
            "listed": float(np.mean([r["listed"] for r in pres])) if pres else None,
            "placed_own_pose": float(np.mean([r["placed_own_pose"] for r in pres])) if pres else None,
            "placed_true_pose": float(np.mean([r["placed_true_pose"] for r in pres])) if pres else None,
            "listed_and_placed_own_pose": float(np.mean([r["listed"] and r["placed_own_pose"] for r in pres]))
            if pres
            else None,
            "listed_and_placed_true_pose": float(np.mean([r["listed"] and r["placed_true_pose"] for r in pres]))
            if pres
            else None,
            "median_error_true_pose_m": float(np.median([r["ego_error_m"] for r in pres])) if pres else None,
            "absent": len(absent),
            "absent_listed": float(np.mean([r["listed"] for r in absent])) if absent else None,
        }
    print(
        f"model {a.model} listing at {model.config.list_threshold:g}, {a.episodes} val episodes on the "
        "oracle-reader's paths; among present targets the perfect reader recognised:"
    )
    print(
        "| frame | recognised | listed | placed (own pose) | placed (true pose) | both (own pose) | both (true pose, "
        "the task's score) | median error (true pose) | absent listed |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for f, o in out.items():
        print(
            f"| {f} | {o['present_recognised']} | {o['listed']:.3f} | {o['placed_own_pose']:.3f} | "
            f"{o['placed_true_pose']:.3f} | {o['listed_and_placed_own_pose']:.3f} | "
            f"{o['listed_and_placed_true_pose']:.3f} | {o['median_error_true_pose_m']:.2f} m | "
            f"{o['absent_listed']:.3f} |"
        )
    if a.out:
        with open(a.out, "w") as fh:
            json.dump({"model": a.model, "data": a.data, "episodes": a.episodes, "frames": out}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
