"""Can which way an object faces be read from the frames at all? A probe on crops of single views.

For every cube, hollow cube and diamond that covers at least ``--min-pixels`` of a view, a square RGB-D crop
around its pixels (``--crop`` pixels a side, centred on their mean) and its yaw in that view's ego frame
(``data.targets.clip_targets``) modulo its shape's symmetry. A small CNN learns, on the train part's crops, the
(cos, sin) pair of each period's scaled yaw (as the ``yaw`` stream answers, docs/models.md) and is scored on the
val part's crops: mean error modulo symmetry and the share within 10 degrees, beside what a constant answer
scores (chance). If a CNN that sees the object's own pixels cannot read its yaw, no map read-out can; if it can,
the loss lies between the pixels and the map (docs/world.md, "Orientation").

    .venv/bin/python scripts/probe_yaw.py --train data/cpu-small/occluded/train --val data/cpu-small/occluded/val \
        --train-scenes 4000 --val-scenes 300 --epochs 12 --json results/yaw/probe-crops-val.json
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from activescene.data.read import read_scenes
from activescene.data.shards import atomic_write_json
from activescene.data.targets import clip_targets, depth_to_input
from activescene.models.yaw import YAW_PERIODS, yaw_errors, yaw_pair, yaw_target


def crops(part: str, scenes: int, views: int, size: int, min_pixels: int, seed: int):
    """(crops (M, 4, size, size) float32, yaw (M,), period (M,)) of the part's first ``scenes`` scenes, ``views``
    random views each."""
    rng = np.random.default_rng(seed)
    images, yaws, periods = [], [], []
    half = size // 2
    for k, record in enumerate(read_scenes(part)):
        if k >= scenes:
            break
        chosen = rng.choice(record.rgb.shape[0], size=min(views, record.rgb.shape[0]), replace=False)
        targets = clip_targets(record.meta, record.mask, chosen, len(record.meta["objects"]), rng)
        frames = np.concatenate(
            [record.rgb[chosen].transpose(0, 3, 1, 2) / 255.0, depth_to_input(record.depth[chosen])[:, None]], 1
        ).astype(np.float32)
        padded = np.pad(frames, ((0, 0), (0, 0), (half, half), (half, half)))
        for t in range(len(chosen)):
            for j, obj in enumerate(record.meta["objects"]):
                if targets["yaw_period"][j] == 0:
                    continue
                rows, cols = np.nonzero(record.mask[chosen[t]] == obj["id"])
                if len(rows) < min_pixels:
                    continue
                r, c = int(rows.mean()), int(cols.mean())
                images.append(padded[t, :, r : r + size, c : c + size])
                yaws.append(targets["yaw"][t, j])
                periods.append(targets["yaw_period"][j])
    return torch.from_numpy(np.stack(images)), torch.tensor(yaws), torch.tensor(periods)


def net(size: int) -> nn.Module:
    return nn.Sequential(
        nn.Conv2d(4, 32, 3, padding=1),
        nn.LeakyReLU(0.1),
        nn.Conv2d(32, 32, 3, padding=1),
        nn.LeakyReLU(0.1),
        nn.MaxPool2d(2),
        nn.Conv2d(32, 64, 3, padding=1),
        nn.LeakyReLU(0.1),
        nn.MaxPool2d(2),
        nn.Flatten(),
        nn.Linear(64 * (size // 4) ** 2, 128),
        nn.LeakyReLU(0.1),
        nn.Linear(128, 2 * len(YAW_PERIODS)),
    )


def score(model: nn.Module, x: torch.Tensor, yaw: torch.Tensor, period: torch.Tensor) -> dict[str, float]:
    with torch.no_grad():
        answer = torch.cat([model(x[i : i + 512]) for i in range(0, len(x), 512)]).view(-1, len(YAW_PERIODS), 2)
    errors = yaw_errors(yaw_pair(answer, period), yaw, period)
    return {
        "mean_deg": float(errors.mean()),
        "median_deg": float(errors.median()),
        "within_10_deg": float((errors <= 10).float().mean()),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--train", required=True)
    parser.add_argument("--val", required=True)
    parser.add_argument("--train-scenes", type=int, default=1500)
    parser.add_argument("--val-scenes", type=int, default=200)
    parser.add_argument("--views", type=int, default=6, help="random views per scene")
    parser.add_argument("--crop", type=int, default=24)
    parser.add_argument("--min-pixels", type=int, default=30)
    parser.add_argument("--epochs", type=int, default=8)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    torch.manual_seed(0)
    start = time.time()
    train = crops(args.train, args.train_scenes, args.views, args.crop, args.min_pixels, 0)
    val = crops(args.val, args.val_scenes, args.views, args.crop, args.min_pixels, 1)
    model = net(args.crop)
    constant = nn.Sequential(nn.Flatten(), nn.Linear(4 * args.crop**2, 2 * len(YAW_PERIODS)))
    nn.init.zeros_(constant[1].weight)
    nn.init.constant_(constant[1].bias, 1.0)  # the same answer for every crop: what chance scores
    optimiser = torch.optim.Adam(model.parameters(), 1e-3)
    x, yaw, period = train
    for epoch in range(args.epochs):
        model.train()
        order = torch.randperm(len(x))
        for i in range(0, len(x), 64):
            b = order[i : i + 64]
            answer = model(x[b]).view(-1, len(YAW_PERIODS), 2)
            loss = ((yaw_pair(answer, period[b]) - yaw_target(yaw[b], period[b])) ** 2).sum(-1).mean()
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
        model.eval()
        print(f"epoch {epoch + 1}: val {score(model, *val)}", flush=True)
    result = {
        "train": args.train,
        "val": args.val,
        "train_scenes": args.train_scenes,
        "val_scenes": args.val_scenes,
        "views": args.views,
        "epochs": args.epochs,
        "train_crops": len(x),
        "val_crops": len(val[0]),
        "crop": args.crop,
        "min_pixels": args.min_pixels,
        "cnn": score(model, *val),
        "constant": score(constant, *val),
        "periods_deg": [round(math.degrees(p)) for p in YAW_PERIODS],
        "seconds": time.time() - start,
    }
    print(json.dumps(result, indent=1))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_json(args.json, result)  # the project's writer: a killed run leaves no half file
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
