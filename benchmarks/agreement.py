"""Quality: how closely the OpenGL backend matches the exact ray caster.

Renders the same scenes with both backends and reports, over pixels where
both hit something, the mean and 99th-percentile absolute depth error, the
fraction of pixels whose instance id agrees, the mean absolute RGB
difference, and the relative difference of the objects' stand-alone
footprints (the denominators of ``visible_fraction``). Writes
``benchmarks/results/agreement.json`` and prints one summary line.

    .venv/bin/python benchmarks/agreement.py              # 6 scenes, 128 x 128, 36 views (about 1 minute)
    .venv/bin/python benchmarks/agreement.py --scenes 2 --resolution 64
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from activescene import __version__
from activescene.render.base import RenderConfig, make_renderer
from activescene.scene.config import CameraConfig, SceneConfig
from activescene.scene.sample import sample_scene
from common import write_result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=6, help="scenes, alternating clear and occluded")
    parser.add_argument("--resolution", type=int, default=128)
    parser.add_argument("--views", type=int, default=36)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "agreement.json")
    args = parser.parse_args()
    config = SceneConfig(camera=CameraConfig(width=args.resolution, height=args.resolution, views=args.views))
    gl = make_renderer(RenderConfig(backend="opengl"))
    ray = make_renderer(RenderConfig(backend="raycast"))
    depth_err, mask_agree, hit_agree, rgb_diff, solo_gl, solo_ray = [], [], [], [], 0, 0
    for i in range(args.scenes):
        scene = sample_scene(config, 0, ("clear", "occluded")[i % 2], "test", i)
        a, b = gl.render(scene), ray.render(scene)
        both = (a.depth > 0) & (b.depth > 0)
        depth_err.append(np.abs(a.depth - b.depth)[both])
        mask_agree.append((a.mask == b.mask).mean())
        hit_agree.append(((a.depth > 0) == (b.depth > 0)).mean())
        rgb_diff.append(np.abs(a.rgb.astype(int) - b.rgb).mean())
        solo_gl += int(a.solo_pixels.sum())
        solo_ray += int(b.solo_pixels.sum())
    gl.close()
    errors = np.concatenate(depth_err)
    result = {
        "benchmark": "agreement",
        "version": __version__,
        "scenes": args.scenes,
        "resolution": args.resolution,
        "views": args.views,
        "depth_mae_mm": float(errors.mean() * 1000),
        "depth_p99_mm": float(np.percentile(errors, 99) * 1000),
        "mask_agreement": float(np.mean(mask_agree)),
        "hit_agreement": float(np.mean(hit_agree)),
        "rgb_mean_abs_diff": float(np.mean(rgb_diff)),
        "solo_pixels_rel_diff": abs(solo_gl - solo_ray) / max(solo_ray, 1),
    }
    write_result(
        args.out,
        result,
        f"agreement: opengl vs raycast on {args.scenes} scenes at {args.resolution}px: depth MAE "
        f"{result['depth_mae_mm']:.4f} mm (p99 {result['depth_p99_mm']:.3f} mm), masks agree on "
        f"{100 * result['mask_agreement']:.3f}% of pixels, RGB differs by {result['rgb_mean_abs_diff']:.2f}/255 "
        f"on average",
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
