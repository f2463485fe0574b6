"""Where pixel -> class loses: the ray's read-out against reading the map where the queried pixel's surface is.

    .venv/bin/python scripts/probe_pixel_readout.py runs/cpu-small-scene_map --data data/cpu-small/occluded/val

On the evaluation clips (docs/evaluation.md), at the last frame, for every queried pixel: whether the pixel
stream answers right; whether the position -> class stream answers right when asked at the pixel's true
surface point (the pixel's ray at its true depth, at the bottom of that height level, as its queries are),
and at the point where the pixel stream's ray stops (its expected depth); and how far that stop lies from
the true depth. If the map is read right at the surface but the ray stops elsewhere, what loses is finding
the surface along the ray, not the map. Prints one summary (docs/experiments.md, section 7).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from activescene.data.clips import collate, evaluation_dataset, evaluation_items
from activescene.errors import ActivesceneError, ConfigError
from activescene.models.geometry import ego_points
from activescene.models.io import load
from activescene.models.model import last_step
from activescene.scene.world import OBJECT_SIZE


def _right(pred: dict, last: dict) -> torch.Tensor:
    """(B, 1, N) True where both colour and shape are the queried object's."""
    color, shape = last["color"][:, None], last["shape"][:, None]
    return (pred["color"].argmax(-1) == color) & (pred["shape"].argmax(-1) == shape)


@torch.no_grad()
def probe(model, data: Path | str, scenes: int, batch_size: int = 16) -> dict[str, float]:
    mc = model.config
    if mc.encoder != "scene_map" or mc.scene_map.view_depth:
        raise ConfigError(
            "the probe measures a scene_map model's ray read-out (model.scene_map.view_depth: 0), "
            "e.g. runs/cpu-small-scene_map or cpu-small-free; this one reads pixels at their "
            "surface"
        )
    dataset = evaluation_dataset(data, mc.max_objects, mc.input_spec())
    items = evaluation_items(min(scenes, len(dataset)), 0)
    pixel, position = model.streams["pixel_to_class"], model.streams["position_to_class"]
    rows = []
    for i in range(0, len(items), batch_size):
        batch = collate([dataset[item] for item in items[i : i + batch_size]])
        last = last_step(batch)
        view = model.read(model.embed_batch(batch)[:, -1:])
        pred = pixel(view, last)
        right = _right(pred, last)
        rays = (last["pixel"] * 2 - 1) * pixel.tan_half
        surface = {}
        for name, depth in (("true", last["pixel_depth"]), ("stop", pred["stop"])):
            points = ego_points(depth, rays, view.tilt[:, :, None], view.height[:, :, None])
            level = (points[..., 2] / OBJECT_SIZE).floor().clamp(0, mc.scene_map.levels - 1)
            asked = position(view, {"position": torch.cat([points[..., :2], (level * OBJECT_SIZE)[..., None]], -1)})
            surface[name] = _right(asked, last)
        mask = pixel.mask(last)
        error = (pred["stop"] - last["pixel_depth"]).abs()
        for values in zip(right[mask], surface["true"][mask], surface["stop"][mask], error[mask], strict=True):
            rows.append([float(v) for v in values])
    r = np.array(rows)
    far = r[:, 3] > 0.1
    return {
        "queries": len(r),
        "pixel_stream": r[:, 0].mean(),
        "position_at_true_surface": r[:, 1].mean(),
        "position_at_ray_stop": r[:, 2].mean(),
        "median_stop_error_m": float(np.median(r[:, 3])),
        "share_stop_off_by_over_0.1m": far.mean(),
        "pixel_stream_when_stop_off": r[far, 0].mean(),
        "pixel_stream_when_stop_close": r[~far, 0].mean(),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", help="a bundled model or a run folder (a scene_map model)")
    parser.add_argument("--data", type=Path, required=True, help="a val part, e.g. data/cpu-small/occluded/val")
    parser.add_argument("--scenes", type=int, default=200)
    args = parser.parse_args()
    try:
        result = probe(load(args.model).model, args.data, args.scenes)
    except ActivesceneError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for key, value in result.items():
        print(f"{key}: {value:.3f}" if isinstance(value, float) else f"{key}: {value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
