"""How fast a program can ask a scene: load a model, perceive an 18-frame clip, list its objects.

Times, over ``--repeats`` fresh rounds, ``activescene.load_model`` (the bundled
cpu-small by default), 18 calls of ``Scene.perceive`` along the evaluation's +2
trajectory of a rendered scene, and one ``Scene.objects()``; the scene is
rendered once beforehand and not timed. Writes
``benchmarks/results/query.json`` and prints one summary line.

    .venv/bin/python benchmarks/query.py                 # a few seconds
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from pathlib import Path

import torch

import activescene
from activescene.demo import fresh_scene, trajectory_views
from common import write_result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="cpu-small", help="a bundled model or a run folder")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "query.json")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    resolution = activescene.load_model(args.model).config.resolution
    record = fresh_scene(resolution, seed=123)
    views = trajectory_views(record)
    rounds = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        model = activescene.load_model(args.model)
        t1 = time.perf_counter()
        scene = model.observe().perceive_record(record, views)
        t2 = time.perf_counter()
        listed = scene.objects()
        t3 = time.perf_counter()
        rounds.append(
            {
                "load_s": t1 - t0,
                "perceive_18_s": t2 - t1,
                "objects_s": t3 - t2,
                "total_s": t3 - t0,
                "objects": len(listed),
            }
        )
    median = {k: statistics.median(r[k] for r in rounds) for k in ("load_s", "perceive_18_s", "objects_s", "total_s")}
    result = {
        "benchmark": "query",
        "version": activescene.__version__,
        "model": args.model,
        "resolution": resolution,
        "machine": {"cpus": os.cpu_count(), "torch_threads": torch.get_num_threads(), "platform": platform.platform()},
        "rounds": rounds,
        "median": median,
    }
    summary = (
        f"query: load {median['load_s']:.3f} s + 18 frames {median['perceive_18_s']:.3f} s + objects() "
        f"{median['objects_s']:.3f} s = {median['total_s']:.3f} s (median of {args.repeats})"
    )
    write_result(args.out, result, summary)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
