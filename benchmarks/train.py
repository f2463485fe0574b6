"""Training throughput per encoder, and the data loader's throughput alone.

For each encoder at 64 and 128 pixels (the preset's widths and dense heads; at
128 the thesis's encoders get one more stride-2 convolution, which keeps their
feature map as small as at 64), the frames per second of whole training steps
(forward, every stream's loss, backward, optimizer step) and the frames per
second the DataLoader delivers with no training, every read checked against
the shards' SHA-256 (docs/data.md); the share of the loader's time those checks
take is measured too. The loader should deliver at least twice what training
consumes. The loader is measured again on the same scenes drawn with the
randomised look (``--appearance randomised``), whose pixel noise the reader
draws as it decodes each scene (docs/renderers.md, "Appearance"). A small
dataset is generated into a temporary folder first. Writes
``benchmarks/results/train.json`` and prints one summary line.

    .venv/bin/python benchmarks/train.py                  # about 5 minutes on 2 cores
    .venv/bin/python benchmarks/train.py --device cuda --preset configs/thesis.yaml --resolutions 128
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import torch
from torch.utils.data import DataLoader

from activescene import __version__
from activescene.data.clips import ClipDataset, UpdateBatchSampler, collate
from activescene.data.config import DatasetConfig
from activescene.data.generate import generate
from activescene.data.shards import sha256_bytes
from activescene.evaluate.scoring import to_device
from activescene.models import ENCODERS, build_model
from activescene.render.appearance import RANDOMISED, AppearanceConfig
from activescene.render.base import RenderConfig
from activescene.scene.config import CameraConfig, SceneConfig
from activescene.train.config import load_run_config
from activescene.train.loop import make_optimizer
from common import write_result


def make_data(root: Path, resolution: int, scenes: int, appearance: AppearanceConfig | None = None) -> Path:
    render = RenderConfig(appearance=appearance or AppearanceConfig())
    config = DatasetConfig(scene=SceneConfig(camera=CameraConfig(width=resolution, height=resolution)), render=render)
    generate(root, "occluded", "train", scenes, config, base_seed=0, workers=2, progress=False)
    return root / "occluded" / "train"


def loader_for(dataset, batch: int, steps: int, workers: int) -> DataLoader:
    sampler = UpdateBatchSampler(len(dataset), batch, steps, seed=0)
    return DataLoader(
        dataset, batch_sampler=sampler, collate_fn=collate, num_workers=workers, prefetch_factor=4 if workers else None
    )


def train_fps(model_config, dataset, batch: int, clip: int, steps: int, warmup: int, device: str) -> float:
    torch.manual_seed(0)
    model = build_model(model_config).to(device).train()
    optimizer = make_optimizer(model, load_run_config(None).train)
    # Pre-load the batches so that only training is timed.
    batches = [to_device(b, torch.device(device)) for b in loader_for(dataset, batch, warmup + steps, 0)]
    amp = device.startswith("cuda")
    for i, b in enumerate(batches):
        if i == warmup:
            if amp:
                torch.cuda.synchronize()
            start = time.perf_counter()
        with torch.autocast(device_type="cuda", dtype=torch.bfloat16, enabled=amp):
            loss = model(b)["loss"]
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
    if amp:
        torch.cuda.synchronize()
    return steps * batch * clip / (time.perf_counter() - start)


def loader_fps(dataset, batch: int, clip: int, steps: int, workers: int) -> float:
    it = iter(loader_for(dataset, batch, steps + 2, workers))
    next(it)
    next(it)  # workers started and warm
    start = time.perf_counter()
    for _ in range(steps):
        next(it)
    return steps * batch * clip / (time.perf_counter() - start)


def check_share(dataset, clips: int) -> float:
    """The share of a clip's load time that the SHA-256 checks of its scene's members take."""
    start = time.perf_counter()
    for i in range(clips):
        dataset[(i % len(dataset), i)]
    total = time.perf_counter() - start
    start = time.perf_counter()
    for i in range(clips):
        entry = dataset.index.entries[i % len(dataset)]
        with open(entry.shard, "rb") as f:
            for offset, size in entry.members.values():
                f.seek(offset)
                sha256_bytes(f.read(size))
    return (time.perf_counter() - start) / total


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", type=Path, default=Path(__file__).parents[1] / "configs" / "cpu-small.yaml")
    parser.add_argument("--resolutions", type=int, nargs="+", default=[64, 128])
    parser.add_argument("--encoders", nargs="+", default=sorted(ENCODERS))
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    parser.add_argument("--steps", type=int, default=12, help="timed training steps per encoder")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--quick", action="store_true", help="tiny sizes: checks the benchmark runs")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "train.json")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    preset = load_run_config(args.preset)
    tc = preset.train
    batch, clip = (4, 4) if args.quick else (tc.batch_size, tc.clip_length)
    steps = 2 if args.quick else args.steps
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for resolution in args.resolutions:
            folder = make_data(Path(tmp) / str(resolution), resolution, 6 if args.quick else 48)
            extra = max(0, (resolution // preset.model.resolution).bit_length() - 1)
            mc = dataclasses.replace(preset.model, resolution=resolution, conv_layers=preset.model.conv_layers + extra)
            dataset = ClipDataset(folder, clip, mc.max_objects, tc.moves, spec=mc.input_spec())
            looks = make_data(Path(tmp) / f"{resolution}-randomised", resolution, 6 if args.quick else 48, RANDOMISED)
            randomised = ClipDataset(looks, clip, mc.max_objects, tc.moves, spec=mc.input_spec())
            for appearance, read in (("plain", dataset), ("randomised", randomised)):
                for workers in sorted({tc.num_workers, 2}):
                    fps = loader_fps(read, batch, clip, steps * 2, workers)
                    rows.append(
                        {
                            "kind": "loader",
                            "appearance": appearance,
                            "resolution": resolution,
                            "workers": workers,
                            "frames_per_s": fps,
                        }
                    )
                    print(
                        f"  loader {resolution}px, {appearance} look, {workers} workers: {fps:.0f} frames/s",
                        file=sys.stderr,
                    )
            share = check_share(dataset, 4 if args.quick else 40)
            rows.append({"kind": "checks", "resolution": resolution, "share_of_load_time": share})
            print(f"  SHA-256 checks: {100 * share:.1f}% of a clip's load time at {resolution}px", file=sys.stderr)
            for encoder in args.encoders:
                config = dataclasses.replace(mc, encoder=encoder)
                fps = train_fps(config, dataset, batch, clip, steps, 2, args.device)
                params = sum(p.numel() for p in build_model(config).parameters())
                rows.append(
                    {
                        "kind": "train",
                        "encoder": encoder,
                        "resolution": resolution,
                        "frames_per_s": fps,
                        "parameters": params,
                        "batch": batch,
                        "clip": clip,
                    }
                )
                print(
                    f"  train {encoder} {resolution}px: {fps:.0f} frames/s ({params / 1e6:.2f} M parameters)",
                    file=sys.stderr,
                )
    slowest_margin = {}
    for resolution in args.resolutions:
        loader = next(
            r["frames_per_s"]
            for r in rows
            if r["kind"] == "loader"
            and r["resolution"] == resolution
            and r["workers"] == tc.num_workers
            and r["appearance"] == "plain"
        )
        fastest = max(r["frames_per_s"] for r in rows if r["kind"] == "train" and r["resolution"] == resolution)
        slowest_margin[resolution] = loader / fastest
    result = {
        "benchmark": "train",
        "version": __version__,
        "preset": str(args.preset),
        "device": args.device if args.device == "cpu" else torch.cuda.get_device_name(),
        "machine": {"cpus": os.cpu_count(), "torch_threads": torch.get_num_threads(), "platform": platform.platform()},
        "rows": rows,
        "loader_over_fastest_training": slowest_margin,
    }
    trained = [r for r in rows if r["kind"] == "train"]
    train_rows = ", ".join(f"{r['encoder']}@{r['resolution']} {r['frames_per_s']:.0f}" for r in trained)
    margins = ", ".join(f"{k}px {v:.1f}x" for k, v in slowest_margin.items())
    write_result(
        args.out,
        result,
        f"train: frames/s {train_rows} on {result['device']}; loader "
        f"({tc.num_workers} workers) delivers {margins} the fastest encoder's need",
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
