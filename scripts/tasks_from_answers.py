"""The few-shot tasks answered with no training at all, from a model's own answers (``Scene.objects()``).

    .venv/bin/python scripts/tasks_from_answers.py --model cpu-small-plain --data data/cpu-small/occluded/val

A diagnosis for the few-shot heads (docs/query.md): if a model's listed objects
already answer ``contains-red`` or ``count-stacked``, the embedding holds the
answer and a head that does worse loses it. Each scene is watched along 18
frames at +2 views from a start drawn from ``--seed``; the model's listed
objects (and ``Scene.below`` of each) are written as a scene JSON and scored
with the task's own label function (``activescene.fewshot.task_by_name``), the
one that labels the true scene. Prints one Markdown row per task: accuracy with a 95%
bootstrap interval over scenes, and the rate of the commonest label.
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

import activescene
from activescene.data.read import read_scenes
from activescene.evaluate.metrics import summarize
from activescene.fewshot import task_by_name

TASKS = ("contains-red", "contains-cone", "count-objects", "any-stacked", "count-stacked")


def answered_scene(scene) -> dict:
    """The model's answers about ``scene`` as a scene JSON of its listed objects (``color``, ``shape``, and
    ``below`` set where ``Scene.below`` names a support), so a task's own label function scores them."""
    objects = scene.objects()
    return {
        "objects": [
            {"color": o.colour, "shape": o.shape, "below": 0 if scene.below(o) is not None else None} for o in objects
        ]
    }


def score(model, data, tasks, scenes: int, seed: int = 0) -> dict[str, dict]:
    rng = np.random.default_rng(seed)
    labellers = {t: task_by_name(t).label for t in tasks}
    hits = {t: [] for t in tasks}
    labels = {t: [] for t in tasks}
    for record in itertools.islice(read_scenes(data), scenes):
        views = record.rgb.shape[0]
        start = int(rng.integers(views))
        scene = model.observe().perceive_record(record, [(start + 2 * i) % views for i in range(18)])
        answered = answered_scene(scene)
        for t, label in labellers.items():
            labels[t].append(label(record.meta))
            hits[t].append(float(label(answered) == labels[t][-1]))
    out = {}
    for t in tasks:
        h = np.array(hits[t])
        out[t] = summarize(h, np.ones_like(h), 1000, seed)
        out[t]["majority_rate"] = float(np.bincount(labels[t]).max() / len(labels[t]))
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="cpu-small")
    parser.add_argument("--data", required=True, help="one part, e.g. data/cpu-small/occluded/val")
    parser.add_argument("--scenes", type=int, default=100)
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    results = score(activescene.load_model(args.model), args.data, args.tasks, args.scenes, args.seed)
    print("| task | accuracy from the model's answers [95%] | commonest label's rate |")
    print("|---|---|---|")
    for t, r in results.items():
        print(f"| {t} | {r['value']:.3f} [{r['low']:.3f}, {r['high']:.3f}] | {r['majority_rate']:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
