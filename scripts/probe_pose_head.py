"""How well can a pose head read where the camera stands off the ring? A probe on frozen features.

The ``cpu-small-plain`` backbone (trained on the ring) gives the quarter-resolution context map of frames from a
free-rig part; two small heads are trained on it to estimate the heading and the foot point, one from the map's
mean (what the ring's pose head reads) and one from the map itself with the frame's depth (what ``pose_model:
free`` reads, ``activescene.models.scene_map``). Prints each head's median position and heading error on val
frames (docs/models.md).

    python scripts/probe_pose_head.py --train data/free/occluded/train --val data/free/occluded/val
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from activescene.data.clips import ClipDataset, collate
from activescene.models.encoders import centre
from activescene.models.geometry import true_pose
from activescene.models.io import load


def context_maps(model, part: str, clips: int, seed: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Context maps (N, C, h, w), the true poses (N, 6) and the depth channel at the maps' resolution (N, 1, h, w)
    of ``clips`` random 6-frame clips of ``part``."""
    # The frozen ring model reads free-rig parts here on purpose: only the image size and field of view are checked.
    spec = dataclasses.replace(model.config.input_spec(), rig=None, radius=None, mount_height=None)
    ds = ClipDataset(part, length=6, max_objects=10, spec=spec)
    rng = np.random.default_rng(seed)
    items = [(int(rng.integers(len(ds))), int(rng.integers(1 << 30))) for _ in range(clips)]
    maps, poses, depths = [], [], []
    backbone = model.encoder.backbone
    for i in range(0, clips, 16):
        batch = collate([ds[it] for it in items[i : i + 16]])
        frames = batch["frames"].flatten(0, 1)
        with torch.no_grad():
            quarter = backbone.blocks(backbone.down(backbone.stem(centre(frames))))
        stride = frames.shape[-1] // quarter.shape[-1]
        maps.append(quarter)
        poses.append(true_pose(batch).flatten(0, 1))
        depths.append(frames[:, 3:4, stride // 2 :: stride, stride // 2 :: stride])
    return torch.cat(maps), torch.cat(poses), torch.cat(depths)


class MeanHead(nn.Module):
    def __init__(self, channels: int) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(channels, 128), nn.LeakyReLU(0.1), nn.Linear(128, 4))

    def forward(self, maps, depth):
        return self.net(maps.mean((2, 3)))


class MapHead(nn.Module):
    def __init__(self, channels: int) -> None:
        super().__init__()
        self.conv = nn.Sequential(
            nn.Conv2d(channels + 1, channels, 3, 2, 1),
            nn.LeakyReLU(0.1),
            nn.Conv2d(channels, 32, 3, 2, 1),
            nn.LeakyReLU(0.1),
            nn.AdaptiveAvgPool2d(4),
            nn.Flatten(),
        )
        self.net = nn.Sequential(nn.Linear(32 * 16, 128), nn.LeakyReLU(0.1), nn.Linear(128, 4))

    def forward(self, maps, depth):
        return self.net(self.conv(torch.cat([maps, depth], 1)))


def decode(raw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    return F.normalize(raw[:, :2], dim=-1), 2 * torch.tanh(raw[:, 2:4] / 2)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="cpu-small-plain")
    parser.add_argument("--train", default="data/free/occluded/train")
    parser.add_argument("--val", default="data/free/occluded/val")
    parser.add_argument("--clips", type=int, default=400, help="training clips of 6 frames")
    parser.add_argument("--steps", type=int, default=1500)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.manual_seed(args.seed)
    model = load(args.model).model
    start = time.time()
    train = context_maps(model, args.train, args.clips, args.seed)
    val = context_maps(model, args.val, 60, args.seed + 1)
    channels = train[0].shape[1]
    for name, head in (("mean of the map", MeanHead(channels)), ("the map and its depth", MapHead(channels))):
        opt = torch.optim.AdamW(head.parameters(), 2e-3)
        for _ in range(args.steps):
            idx = torch.randint(len(train[0]), (128,))
            unit, position = decode(head(train[0][idx], train[2][idx]))
            truth = train[1][idx]
            loss = (1 - (unit * truth[:, :2]).sum(-1)).mean() + (position - truth[:, 2:4]).abs().sum(-1).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        with torch.no_grad():
            unit, position = decode(head(val[0], val[2]))
        error = (position - val[1][:, 2:4]).norm(dim=-1)
        turn = torch.rad2deg(torch.acos((unit * val[1][:, :2]).sum(-1).clamp(-1, 1)))
        print(
            f"{name}: median position error {error.median():.3f} m (mean {error.mean():.3f}), median heading "
            f"error {turn.median():.1f} deg, on {len(error)} val frames ({time.time() - start:.0f} s)"
        )


if __name__ == "__main__":
    main()
