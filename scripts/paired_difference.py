"""Two runs on the same test clips: the difference of every metric, with a paired 95% bootstrap interval.

    .venv/bin/python scripts/paired_difference.py runs/cpu-small-cnn_lstm runs/cpu-small-cnn \
        --data data/cpu-small/occluded/test

``activescene evaluate`` gives each model its own interval; two models that
differ by less than the width of those intervals can still differ reliably,
because both answer the same scenes and the scenes' difficulty is shared.
This scores both runs on the evaluation's clips (docs/evaluation.md) and resamples the
scenes once for both, so the interval is that of the difference (A minus B;
for class_to_position, an error, below zero means A is better). Prints one
Markdown row per stream.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from activescene.evaluate.metrics import paired_difference
from activescene.evaluate.scoring import score_split
from activescene.models.io import load_model_weights


def scores(run: Path, data: Path, scenes: int | None, seed: int):
    return score_split(load_model_weights(run), data, seed, scenes)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a", type=Path, help="run A")
    parser.add_argument("b", type=Path, help="run B")
    parser.add_argument("--data", required=True, type=Path, help="one test split folder")
    parser.add_argument("--scenes", type=int, default=None, help="the first N scenes (default all)")
    parser.add_argument("--bootstrap", type=int, default=1000, help="resamples (default 1000)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the clips and the bootstrap (default 0)")
    args = parser.parse_args()
    a, b = scores(args.a, args.data, args.scenes, args.seed), scores(args.b, args.data, args.scenes, args.seed)
    print(f"{args.a} minus {args.b}, {args.data}\n")
    print("| stream | difference [95% paired interval] | scenes |\n|---|---|---|")
    for name in sorted(set(a) & set(b)):
        d = paired_difference(a[name], b[name], args.bootstrap, args.seed)
        print(f"| {name} | {d['value']:+.3f} [{d['low']:+.3f}, {d['high']:+.3f}] | {d['scenes']} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
