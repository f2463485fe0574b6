"""Can the cpu-small convolutions tell shapes apart? Two probes with the same three convolutions.

    .venv/bin/python scripts/shape_probe.py --data data/cpu-small/clear

``crop``: 16 x 16 RGB-D crops centred on objects with at least ``--min-pixels``
pixels in view, one linear layer on the flattened 2 x 2 map, shape alone, 128
crops per update. ``scene``: whole 64 x 64 frames of training clips (8 clips
of 18 frames per update, as in cpu-small), the shape read by one linear layer
from the 8 x 8 map at each object's query pixel (``grid_sample``), so the
pixel says where to look and no embedding or query head is involved. Both
report shape accuracy on held-out test scenes (chance 0.2). If ``crop`` learns
and ``scene`` does not, the convolutions can see shape but do not learn it in
whole frames, where an object sits anywhere in a cell among clutter.

``--stack pooled`` (``model.conv_style: pooled``) swaps the strided
convolutions (kernels 7, 5, 3, stride 2) for kernel-3 convolutions at stride 1,
each followed by 2 x 2 max pooling: the same output size and about the same
multiply-adds, with shift tolerance built in.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.utils.data import DataLoader

from activescene.data.clips import ClipDataset, SceneIndex, StepBatchSampler, collate, frames_to_input
from activescene.models.config import CONV_STYLES
from activescene.models.encoders import conv_input, conv_stack
from activescene.scene.world import SHAPES

CHANNELS, LAYERS = 32, 3  # configs/cpu-small.yaml's width and its first three convolutions


def make_stack(style: str) -> nn.Sequential:
    """The preset's first three convolutions in ``model.conv_style`` ``style``."""
    return conv_stack(4, CHANNELS, LAYERS, style=style)


def object_crops(path: Path, scenes: int, min_pixels: int, rng: np.random.Generator):
    """(crops (M, 4, 16, 16), shapes (M,)) from 6 random views of the first ``scenes`` scenes."""
    index = SceneIndex(path)
    crops, shapes = [], []
    for i in range(min(scenes, len(index))):
        record = index.read(i)
        for v in rng.choice(record.rgb.shape[0], 6, replace=False):
            frame = np.pad(frames_to_input(record.rgb[v : v + 1], record.depth[v : v + 1])[0], ((0, 0), (8, 8), (8, 8)))
            for obj in record.meta["objects"]:
                rows, cols = np.nonzero(record.mask[v] == obj["id"])
                if len(rows) >= min_pixels:
                    r, c = int(rows.mean()), int(cols.mean())
                    crops.append(frame[:, r : r + 16, c : c + 16])
                    shapes.append(SHAPES.index(obj["shape"]))
    return torch.from_numpy(np.stack(crops)), torch.tensor(shapes)


def crop_probe(args: argparse.Namespace) -> list[tuple[int, float]]:
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    x_train, y_train = object_crops(args.data / "train", args.scenes, args.min_pixels, rng)
    x_test, y_test = object_crops(args.data / "test", args.scenes // 4, args.min_pixels, rng)
    net = nn.Sequential(make_stack(args.stack), nn.Flatten(), nn.Linear(CHANNELS * 4, len(SHAPES)))
    opt = torch.optim.AdamW(net.parameters(), args.lr)
    curve = []
    for step in range(args.steps + 1):
        if step % args.every == 0:
            with torch.no_grad():
                net.eval()
                curve.append((step, float((net(conv_input(x_test)).argmax(-1) == y_test).float().mean())))
                net.train()
        pick = torch.randint(len(x_train), (128,))
        loss = F.cross_entropy(net(conv_input(x_train[pick])), y_train[pick])
        opt.zero_grad()
        loss.backward()
        opt.step()
    print(f"crop: {len(x_train)} training crops, {len(x_test)} test crops (objects with >= {args.min_pixels} px)")
    return curve


def scene_shapes(cnn: nn.Module, head: nn.Module, batch: dict[str, torch.Tensor]):
    """(logits (B, T, N, 5), mask (B, T, N)) of every object in view, read at its query pixel."""
    B, T = batch["frames"].shape[:2]
    fmap = cnn(conv_input(batch["frames"]))
    grid = (batch["pixel"].flatten(0, 1) * 2 - 1)[:, :, None]  # (B T, N, 1, 2), x = u, y = v in [-1, 1]
    feat = F.grid_sample(fmap, grid, align_corners=False)[..., 0].transpose(1, 2)
    return head(feat).view(B, T, -1, len(SHAPES)), batch["pixel_valid"] & batch["valid"][:, None]


def scene_probe(args: argparse.Namespace) -> list[tuple[int, float]]:
    torch.manual_seed(0)
    cnn, head = make_stack(args.stack), nn.Linear(CHANNELS, len(SHAPES))
    train = ClipDataset(args.data / "train", 18, 10, resolution=64)
    test = collate([ClipDataset(args.data / "test", 18, 10, resolution=64)[(i, i)] for i in range(args.scenes // 8)])
    loader = DataLoader(train, batch_sampler=StepBatchSampler(len(train), 8, args.steps + 1, 0), collate_fn=collate,
                        num_workers=1)  # fmt: skip
    opt = torch.optim.AdamW([*cnn.parameters(), *head.parameters()], args.lr)
    curve = []
    for step, batch in enumerate(loader):
        if step % args.every == 0:
            with torch.no_grad():
                cnn.eval()
                logits, mask = scene_shapes(cnn, head, test)
                hit = (logits.argmax(-1) == test["shape"][:, None]) & mask
                curve.append((step, float(hit.sum() / mask.sum())))
                cnn.train()
        logits, mask = scene_shapes(cnn, head, batch)
        target = batch["shape"][:, None].expand_as(mask)
        loss = F.cross_entropy(logits[mask], target[mask])
        opt.zero_grad()
        loss.backward()
        opt.step()
    return curve


def stack_seconds(kind: str, repeats: int = 5) -> float:
    """Seconds for one forward and backward pass of the stack over 144 frames (one cpu-small update)."""
    net, frames = make_stack(kind), conv_input(torch.rand(144, 4, 64, 64))
    for _ in range(2):
        net(frames).sum().backward()
    start = time.perf_counter()
    for _ in range(repeats):
        net(frames).sum().backward()
    return (time.perf_counter() - start) / repeats


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("data/cpu-small/clear"), help="split with train/, test/")
    parser.add_argument("--probe", choices=["crop", "scene", "both"], default="both")
    parser.add_argument("--stack", choices=CONV_STYLES, default="strided", help="model.conv_style")
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--every", type=int, default=150)
    parser.add_argument("--scenes", type=int, default=600, help="training scenes for the crops; a quarter tests")
    parser.add_argument("--min-pixels", type=int, default=20)
    parser.add_argument("--lr", type=float, default=1e-3)
    args = parser.parse_args()
    print(f"{args.stack}: {stack_seconds(args.stack):.3f} s forward + backward per 144 frames of 64 x 64")
    for name, probe in (("crop", crop_probe), ("scene", scene_probe)):
        if args.probe in (name, "both"):
            curve = probe(args)
            print(f"{name} ({args.stack}): held-out shape accuracy " + " ".join(f"{s}:{a:.3f}" for s, a in curve))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
