"""Blender Cycles against the default OpenGL backend, in the same run: images/s at 128 x 128, 36 views.

Cycles with 16 samples per pixel, with and without OpenImageDenoise, as one
backend call per scene and end to end through ``generate`` (1 and 2 workers);
OpenGL measured the same way beside it. Needs the ``blender`` extra (the
``.venv-blender`` environment of ``scripts/setup.sh``). Writes
``benchmarks/results/blender.json`` and prints one summary line.

    .venv-blender/bin/python benchmarks/blender.py           # about 4 minutes on 2 cores
    .venv-blender/bin/python benchmarks/blender.py --quick   # a smoke run
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
from importlib.metadata import version
from pathlib import Path

from activescene import __version__
from activescene.render.blender import check_bpy
from common import write_result
from render import end_to_end, render_only


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="32 px, few scenes: checks the benchmark runs")
    parser.add_argument("--samples", type=int, default=16)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "blender.json")
    args = parser.parse_args()
    check_bpy()  # not imported here: rendering workers are spawned from this process
    resolution = 32 if args.quick else 128
    n_gl, n_bl = (4, 1) if args.quick else (40, 2)
    cycles = {"samples": args.samples, "blender_device": "cpu"}
    rows = [
        render_only(resolution, "opengl", n_gl),
        end_to_end(resolution, "opengl", 1, n_gl),
        render_only(resolution, "blender", n_bl, denoise=False, **cycles),
        render_only(resolution, "blender", n_bl, denoise=True, **cycles),
        end_to_end(resolution, "blender", 1, n_bl, **cycles),
        end_to_end(resolution, "blender", 2, 2 * n_bl, **cycles),
    ]
    for r in rows:
        label = r["backend"] + (" +denoise" if r.get("denoise") else "")
        print(f"  {r['kind']:>11} {label:>16} x{r['workers']}: {r['images_per_s']:8.2f} images/s", file=sys.stderr)
    gl = rows[0]["images_per_s"]
    plain, denoised = rows[2]["images_per_s"], rows[3]["images_per_s"]
    result = {
        "benchmark": "blender",
        "version": __version__,
        "quick": args.quick,
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "bpy": version("bpy")},
        "rows": rows,
        "summary": {
            "resolution": resolution,
            "samples": args.samples,
            "opengl_images_per_s": gl,
            "cycles_images_per_s": plain,
            "cycles_denoise_images_per_s": denoised,
            "opengl_over_cycles": gl / plain,
            "seconds_per_36_view_scene": rows[2]["seconds"] / rows[2]["scenes"],
        },
    }
    s = result["summary"]
    write_result(
        args.out,
        result,
        f"blender: Cycles {args.samples} spp at {resolution} px {plain:.2f} images/s ({denoised:.2f} with denoise), "
        f"{s['seconds_per_36_view_scene']:.1f} s per 36-view scene; OpenGL {gl:.0f} images/s in the same run, "
        f"{s['opengl_over_cycles']:.0f}x faster",
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
