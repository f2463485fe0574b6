"""How a model's answers improve as it watches more frames of the evaluation clip (docs/evaluation.md).

    .venv/bin/python scripts/per_frame_accuracy.py runs/cpu-small-cnn runs/cpu-small-cnn_lstm \
        --data data/cpu-small/occluded/test --scenes 300

The metric at frame t is the evaluation's, on the first t frames of the same
clips (18 frames along +2 from the seeded start): a clip of length t draws the
same start and the same pixel queries for its frames as the full clip does.
Prints one line per run and stream.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from activescene.data.clips import ClipDataset, evaluation_items
from activescene.evaluate.scoring import score_dataset
from activescene.models.io import load


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--data", required=True, type=Path, help="one test split folder")
    parser.add_argument("--scenes", type=int, default=300, help="the first N scenes")
    parser.add_argument("--frames", default="1,3,6,9,12,15,18")
    parser.add_argument("--streams", nargs="+", default=["position_to_class", "enumerate"])
    args = parser.parse_args()
    frames = [int(t) for t in args.frames.split(",")]
    items = evaluation_items(args.scenes)
    for run in args.runs:
        model = load(run).model
        c = model.config
        rates: dict[str, list[float]] = {s: [] for s in args.streams}
        for t in frames:
            clips = ClipDataset(args.data, t, c.max_objects, fixed_step=2, resolution=c.resolution,
                                depth_scale=c.depth_scale)  # fmt: skip
            scores = score_dataset(model, clips, items, torch.device("cpu"), batch_size=50)
            for s in args.streams:
                num, den = scores[s]
                rates[s].append(float(num.sum() / den.sum()))
        for s in args.streams:
            print(f"{run.name} {s}: " + " ".join(f"f{t}:{r:.3f}" for t, r in zip(frames, rates[s], strict=True)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
