"""Rendering and dataset-writing throughput: images/s, scenes/s, bytes per scene.

End to end (sample, render, annotate, encode, write shards, manifest), as
``activescene generate`` runs it, for the default backend at 64 and 128 pixels
with 1 and 2 workers, the same with the randomised look (``--appearance randomised``) at 128 pixels, and the
reference ray caster in the same run; plus the
bare render time of one backend call, to show where the time goes. Writes
``benchmarks/results/render.json`` and prints one summary line.

    .venv/bin/python benchmarks/render.py            # about 2 minutes on 2 cores
    .venv/bin/python benchmarks/render.py --quick    # a smoke run
    .venv/bin/python benchmarks/render.py --table    # the README's table from the last results
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

from activescene import __version__
from activescene.data.config import DatasetConfig
from activescene.data.generate import generate
from activescene.render.appearance import PRESETS, dress
from activescene.render.base import RenderConfig, make_renderer
from activescene.scene.config import CameraConfig, SceneConfig
from activescene.scene.sample import sample_scene
from common import write_result


def dataset_config(resolution: int, backend: str, appearance: str = "plain") -> DatasetConfig:
    scene = SceneConfig(camera=CameraConfig(width=resolution, height=resolution))
    render = RenderConfig(backend=backend, appearance=PRESETS[appearance])
    return DatasetConfig(scene=scene, render=render, scenes_per_shard=20)


def end_to_end(resolution: int, backend: str, workers: int, scenes: int, appearance: str = "plain") -> dict:
    config = dataset_config(resolution, backend, appearance)
    with tempfile.TemporaryDirectory() as root:
        start = time.perf_counter()
        manifest = generate(root, "occluded", "train", scenes, config, base_seed=0, workers=workers, progress=False)
        wall = time.perf_counter() - start
    views = config.scene.camera.views
    return {
        "kind": "end_to_end",
        "backend": backend,
        "appearance": appearance,
        "resolution": resolution,
        "workers": workers,
        "scenes": scenes,
        "seconds": wall,
        "scenes_per_s": scenes / wall,
        "images_per_s": scenes * views / wall,
        "bytes_per_scene": manifest["bytes"] / scenes,
    }


def render_only(resolution: int, backend: str, scenes: int, appearance: str = "plain") -> dict:
    config = dataset_config(resolution, backend, appearance)
    renderer = make_renderer(config.render)
    looks = config.render.appearance
    batch = [dress(sample_scene(config.scene, 0, "occluded", "train", i), looks) for i in range(scenes + 1)]
    renderer.render(batch[0])  # warm-up: shader compilation, atlas allocation
    start = time.perf_counter()
    for scene in batch[1:]:
        renderer.render(scene)
    wall = time.perf_counter() - start
    renderer.close()
    views = config.scene.camera.views
    return {
        "kind": "render_only",
        "backend": backend,
        "appearance": appearance,
        "resolution": resolution,
        "workers": 1,
        "scenes": scenes,
        "seconds": wall,
        "scenes_per_s": scenes / wall,
        "images_per_s": scenes * views / wall,
    }


def gl_renderer_name() -> str:
    renderer = make_renderer(RenderConfig(backend="opengl"))
    name = renderer.ctx.info["GL_RENDERER"]
    renderer.close()
    return name


def markdown_table(result: dict) -> str:
    """The README's table, from a results file."""
    lines = [
        "| measurement | backend | look | pixels | workers | images/s | scenes/s | MB/scene on disk |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in result["rows"]:
        size = f"{r['bytes_per_scene'] / 1e6:.3f}" if "bytes_per_scene" in r else "-"
        kind = "end to end" if r["kind"] == "end_to_end" else "render call only"
        lines.append(
            f"| {kind} | {r['backend']} | {r.get('appearance', 'plain')} | {r['resolution']} | {r['workers']} "
            f"| {r['images_per_s']:.0f} "
            f"| {r['scenes_per_s']:.2f} | {size} |"
        )
    m = result["machine"]
    lines.append(f"\n({m['cpus']} CPUs, {m['gl_renderer']}, activescene {result['version']}.)")
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="few scenes: checks the benchmark runs, not the figures")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "render.json")
    parser.add_argument("--table", action="store_true", help="print the Markdown table of an existing --out file")
    args = parser.parse_args()
    if args.table:
        print(markdown_table(json.loads(args.out.read_text())))
        return 0
    n = {64: 8, 128: 6} if args.quick else {64: 200, 128: 120}
    n_ray = {64: 1, 128: 1} if args.quick else {64: 3, 128: 2}
    rows = []
    for resolution in (64, 128):
        rows.append(render_only(resolution, "opengl", max(2, n[resolution] // 4)))
        for workers in (1, 2):
            rows.append(end_to_end(resolution, "opengl", workers, n[resolution]))
        rows.append(end_to_end(resolution, "raycast", 1, n_ray[resolution]))
    rows.append(render_only(128, "opengl", max(2, n[128] // 4), "randomised"))
    for workers in (1, 2):
        rows.append(end_to_end(128, "opengl", workers, n[128], "randomised"))
    for row in rows:
        print(
            f"  {row['kind']:>10} {row['backend']:>7} {row['appearance']:>10} {row['resolution']:>3}px "
            f"x{row['workers']}: "
            f"{row['images_per_s']:8.1f} images/s {row['scenes_per_s']:7.2f} scenes/s"
            + (f"  {row['bytes_per_scene'] / 1e6:.3f} MB/scene" if "bytes_per_scene" in row else ""),
            file=sys.stderr,
        )

    def fastest(appearance: str) -> dict:
        at_128 = [r for r in rows if r["kind"] == "end_to_end" and r["resolution"] == 128 and r["backend"] == "opengl"]
        return max((r for r in at_128 if r["appearance"] == appearance), key=lambda r: r["images_per_s"])

    best, looks = fastest("plain"), fastest("randomised")
    ray = next(r for r in rows if r["backend"] == "raycast" and r["resolution"] == 128)
    result = {
        "benchmark": "render",
        "version": __version__,
        "quick": args.quick,
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
            "gl_renderer": gl_renderer_name(),
        },
        "rows": rows,
        "summary": {
            "images_per_s_128": best["images_per_s"],
            "workers_128": best["workers"],
            "mb_per_scene_128": best["bytes_per_scene"] / 1e6,
            "speedup_vs_raycast_128": best["images_per_s"] / ray["images_per_s"],
            "randomised_images_per_s_128": looks["images_per_s"],
            "randomised_over_plain_128": looks["images_per_s"] / best["images_per_s"],
        },
    }
    s = result["summary"]
    write_result(
        args.out,
        result,
        f"render: {s['images_per_s_128']:.0f} RGB-D images/s at 128x128 end to end with {s['workers_128']} workers "
        f"({result['machine']['gl_renderer']}), {s['mb_per_scene_128']:.3f} MB per 36-view scene, "
        f"{s['speedup_vs_raycast_128']:.0f}x the reference ray caster; randomised look "
        f"{s['randomised_images_per_s_128']:.0f} images/s ({s['randomised_over_plain_128']:.2f}x plain)",
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
