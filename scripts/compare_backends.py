"""One scene from the OpenGL and the Blender backend side by side (the README's picture).

    .venv-blender/bin/python scripts/compare_backends.py --out docs/backends.png

Rows: OpenGL colour, Cycles colour (16 samples, and with denoise when
``--denoise``), and where the two masks disagree. Needs the ``blender`` extra.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from activescene.render.base import RenderConfig, make_renderer
from activescene.scene.config import CameraConfig, SceneConfig
from activescene.scene.sample import sample_scene


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/backends.png"))
    parser.add_argument("--resolution", type=int, default=128)
    parser.add_argument("--split", default="occluded")
    parser.add_argument("--index", type=int, default=3)
    parser.add_argument("--samples", type=int, default=64)
    parser.add_argument("--views", default="0,9,18,27", help="comma-separated views of the 36")
    args = parser.parse_args()
    views = [int(v) for v in args.views.split(",")]
    config = SceneConfig(camera=CameraConfig(width=args.resolution, height=args.resolution))
    scene = sample_scene(config, 0, args.split, "test", args.index)
    renders = {}
    cycles = RenderConfig(backend="blender", samples=args.samples, denoise=True)
    for label, render in [("OpenGL (default)", RenderConfig()), (f"Cycles, {args.samples} spp, denoised", cycles)]:
        renderer = make_renderer(render)
        renders[label] = renderer.render(scene)
        renderer.close()
    (gl_label, gl), (_, bl) = renders.items()
    fig, axes = plt.subplots(3, len(views), figsize=(2.2 * len(views), 7.0), squeeze=False)
    rows = [(label, out.rgb) for label, out in renders.items()]
    rows.append(("masks differ (red)", np.where((gl.mask != bl.mask)[..., None], [255, 0, 0], gl.rgb // 3 + 120)))
    for r, (label, images) in enumerate(rows):
        for c, v in enumerate(views):
            ax = axes[r, c]
            ax.imshow(images[v].astype(np.uint8))
            ax.set_xticks([])
            ax.set_yticks([])
            if c == 0:
                ax.set_ylabel(label, fontsize=8)
            if r == 0:
                ax.set_title(f"view {v}", fontsize=9)
    both = (gl.depth > 0) & (bl.depth > 0)
    fig.suptitle(
        f"{scene.id}: depth MAE {np.abs(gl.depth - bl.depth)[both].mean() * 1000:.3f} mm, "
        f"masks agree on {(gl.mask == bl.mask).mean():.3%} of pixels",
        fontsize=9,
    )
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"{gl_label} vs Blender -> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
