"""Per-view ground truth of a rendered scene (the ``views`` list of scene-v1).

Computed from the scene and the render, never guessed: ``uv`` and ``depth``
project each object's centre (position + size / 2 up) with ``K`` and
``cam_to_world``; ``pixels`` counts the object's id in the mask;
``visible_fraction`` divides that by the footprint the object would have with
nothing else in the scene (the renderer's ``solo_pixels``), 0 when it would
be out of view anyway.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from activescene.render.base import RenderOutput
from activescene.scene.camera import project
from activescene.scene.types import Scene


def view_annotations(scene: Scene, out: RenderOutput) -> list[dict[str, Any]]:
    cam = scene.camera
    K = cam.K
    centres = np.stack([o.center for o in scene.objects])
    ids = np.array([o.id for o in scene.objects])
    counts = np.stack([np.bincount(m.reshape(-1), minlength=256) for m in out.mask])  # (V, 256)
    cam_poses, base_poses = cam.cam_to_world_all(), cam.base_to_world_all()
    free = cam.view_poses() if cam.rig != "ring" else None
    views = []
    for v in range(cam.num_views):
        c2w = cam_poses[v]
        uv, depth = project(centres, K, c2w)
        objects = []
        for k, obj in enumerate(scene.objects):
            pixels = int(counts[v, ids[k]])
            alone = int(out.solo_pixels[v, k])
            objects.append(
                {
                    "id": obj.id,
                    "uv": [float(uv[k, 0]), float(uv[k, 1])],
                    "depth": float(depth[k]),
                    "pixels": pixels,
                    "visible_fraction": pixels / alone if alone else 0.0,
                }
            )
        views.append(
            {
                "index": v,
                "azimuth_deg": cam.azimuth_deg(v),
                "cam_to_world": c2w.tolist(),
                "base_to_world": base_poses[v].tolist(),
                # A free rig's views each have their own heading and tilt (a ring's: phi + 180, camera.tilt_deg).
                **({"heading_deg": float(free[v, 3]), "tilt_deg": float(free[v, 4])} if free is not None else {}),
                "objects": objects,
            }
        )
    return views
