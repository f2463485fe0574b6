"""A 3D recording of a scene, and of what a model made of it, for the Rerun viewer (``rerun-sdk``).

``activescene show PART --rerun FILE.rrd`` and ``activescene demo --rerun FILE.rrd`` write one; open it with
``rerun FILE.rrd`` (the viewer ships with the ``viz`` extra: ``pip install 'activescene[viz]'``). On the
``frame`` timeline, for each frame watched:

- ``room/camera``: the true camera pose (``cam_to_world``) with its pinhole (the dataset's ``K``), and under it
  the ``rgb`` frame and the ``depth`` image, which the viewer lifts into the room as a point cloud;
- ``room/points``: the same depth as coloured points in the room frame, computed here (so the recording holds
  the cloud itself, for tools other than the viewer);
- with a model: ``room/estimate``, the camera where the model believes it stands (its own pose estimate,
  ``scene_map`` models), ``room/listed``, the objects it lists so far as boxes in the room, and
  ``map/objectness``, its detection map from above (``scene_map``).

Static: ``room/truth``, the true objects as boxes with their class names, and ``room/walls``. Coordinates are
the room frame of docs/world.md (metres, z up). Written by hand on the Rerun SDK's archetypes: it is the
library the field uses for this, and the only logic here is which of our arrays goes where.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from activescene.data.codec import SceneRecord
from activescene.data.spec import scene_camera
from activescene.data.targets import odometry
from activescene.errors import ConfigError
from activescene.scene.world import COLOR_RGB, OBJECT_SIZE, ROOM_HALF_EXTENT, WALL_HEIGHT

MAX_POINTS = 4096
"""Depth points per frame kept in ``room/points`` (a uniform subsample; the viewer's own cloud is complete)."""


def rerun_sdk():
    """The ``rerun`` module, or a one-line ``ConfigError`` with the install command."""
    try:
        import rerun as rr
    except ImportError as exc:
        raise ConfigError("--rerun needs the Rerun SDK: pip install 'activescene[viz]' (rerun-sdk)") from exc
    return rr


def _rgb8(colour: str) -> list[int]:
    return [int(round(255 * c ** (1 / 2.2))) for c in COLOR_RGB[colour]]  # linear RGB -> sRGB for display


def depth_points(record: SceneRecord, view: int) -> tuple[np.ndarray, np.ndarray]:
    """Room-frame points (N, 3) and their colours (N, 3) uint8 of one view's depth (planar z, 0 = no hit),
    through the dataset's intrinsics ``K`` and the view's ``cam_to_world``."""
    depth = record.depth[view]
    K = np.asarray(record.meta["camera"]["K"], dtype=np.float64)
    rows, cols = np.nonzero(depth > 0)
    z = depth[rows, cols].astype(np.float64)
    x = (cols + 0.5 - K[0, 2]) / K[0, 0] * z  # pixel (row i, column j) covers [j, j + 1) x [i, i + 1)
    y = (rows + 0.5 - K[1, 2]) / K[1, 1] * z
    cam = np.stack([x, y, z, np.ones_like(z)], 1)
    world = (np.asarray(record.meta["views"][view]["cam_to_world"], dtype=np.float64) @ cam.T).T[:, :3]
    return world, record.rgb[view][rows, cols]


def open_command(recording: Path | str) -> str:
    """How to open ``recording`` from here: ``rerun FILE`` where the viewer is on the PATH, else the viewer
    beside this Python (a virtual environment that is not activated, such as ``.venv/bin/rerun``)."""
    import shutil
    import sys

    viewer = shutil.which("rerun") and "rerun"
    beside = Path(sys.executable).parent / "rerun"
    if not viewer:
        viewer = str(beside) if beside.exists() else "rerun (pip install 'activescene[viz]')"
    return f"{viewer} {recording}"


def check_rrd_path(out: Path | str) -> Path:
    """``out`` if a recording can be written there: a ``.rrd`` name, not a folder, no file in its way."""
    from activescene.locks import make_folder

    out = Path(out)
    if out.is_dir():
        raise ConfigError(f"--rerun {out}: is a folder; name a .rrd file")
    if out.suffix.lower() != ".rrd":
        raise ConfigError(f"--rerun {out}: name a .rrd file")
    make_folder(out.parent, create=False, what=f"--rerun {out}: its folder")
    return out


def record_scene(record: SceneRecord, out: Path | str, views: list[int] | None = None, model: Any = None) -> Path:
    """Write the Rerun recording of ``record`` seen along ``views`` (default: every view in order) to ``out``
    (a ``.rrd``); with ``model`` (what ``activescene.load_model`` returns) also what it lists and believes
    after each frame. Returns the path."""
    rr = rerun_sdk()
    out = check_rrd_path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    views = list(range(record.rgb.shape[0])) if views is None else [int(v) for v in views]
    rec = rr.RecordingStream("activescene", recording_id=record.key)
    rec.save(str(out))
    rec.log("room", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    half = ROOM_HALF_EXTENT
    rec.log(
        "room/walls",
        rr.Boxes3D(
            centers=[[0, 0, WALL_HEIGHT / 2]], half_sizes=[[half, half, WALL_HEIGHT / 2]], colors=[[90, 90, 90]]
        ),
        static=True,
    )
    truth = record.meta["objects"]
    rec.log(
        "room/truth",
        rr.Boxes3D(
            centers=[[o["position"][0], o["position"][1], o["position"][2] + OBJECT_SIZE / 2] for o in truth],
            half_sizes=[[OBJECT_SIZE / 2] * 3 for _ in truth],
            colors=[_rgb8(o["color"]) for o in truth],
            labels=[f"{o['color']} {o['shape']}" for o in truth],
        ),
        static=True,
    )
    cam = record.meta["camera"]
    K = np.asarray(cam["K"], dtype=np.float32)
    for v in views:
        if not 0 <= v < record.rgb.shape[0]:
            raise ConfigError(f"view {v}: the scene has views 0..{record.rgb.shape[0] - 1}")
    scene = model.observe() if model is not None else None
    motion = None
    if scene is not None:
        model.config.input_spec().check(f"scene {record.key}", scene_camera(record), record.meta)
        if model.config.scene_map.odometry:  # told the true motion between the views, as perceive_record does
            motion = odometry(record.meta, np.asarray(views))
    for t, v in enumerate(views):
        rec.set_time("frame", sequence=t)
        pose = np.asarray(record.meta["views"][v]["cam_to_world"], dtype=np.float32)
        rec.log("room/camera", rr.Transform3D(translation=pose[:3, 3], mat3x3=pose[:3, :3]))
        rec.log(
            "room/camera/image",
            rr.Pinhole(
                image_from_camera=K, width=cam["width"], height=cam["height"], camera_xyz=rr.ViewCoordinates.RDF
            ),
        )
        rec.log("room/camera/image/rgb", rr.Image(record.rgb[v]))
        rec.log("room/camera/image/depth", rr.DepthImage(record.depth[v], meter=1.0))
        points, colours = depth_points(record, v)
        if len(points) > MAX_POINTS:
            keep = np.linspace(0, len(points) - 1, MAX_POINTS).astype(int)
            points, colours = points[keep], colours[keep]
        rec.log("room/points", rr.Points3D(points, colors=colours, radii=0.005))
        if scene is not None:
            _log_beliefs(rr, rec, scene.perceive(record.rgb[v], record.depth[v], None if motion is None else motion[t]))
    rec.flush()
    return out


def _log_beliefs(rr, rec, scene) -> None:
    """What the model makes of the frames so far: its pose estimate, its listing in the room, its map."""
    try:
        pose = scene.pose()
    except ConfigError:  # the thesis's encoders keep no pose: their answers stay in the ego frame, not drawn
        return
    where = [[pose["x"], pose["y"], pose["height"]]]
    rec.log(
        "room/estimate",
        rr.Points3D(where, radii=0.04, colors=[[255, 140, 0]], labels=["where the model thinks it stands"]),
    )
    listed = scene.objects()
    centres = [np.add(scene.to_room(o.position), (0, 0, OBJECT_SIZE / 2)) for o in listed]
    rec.log(
        "room/listed",
        rr.Boxes3D(
            centers=centres or np.zeros((0, 3)),
            half_sizes=[[OBJECT_SIZE / 2 * 1.1] * 3 for _ in listed],
            colors=[_rgb8(o.colour) for o in listed],
            labels=[f"{o.name} {o.confidence:.2f}" for o in listed],
        ),
    )
    net = scene.model.network
    if "enumerate" in net.streams and net.reader is not None:
        import torch

        with torch.no_grad():
            maps = net.streams["enumerate"](net.read(scene._latest()), {})["maps"][0, -1]  # (L, outputs, G, G)
        objectness = torch.sigmoid(maps[:, 0]).amax(0).flip(0).numpy()  # rows: +y up, as seen from above
        rec.log("map/objectness", rr.Image((objectness * 255).astype(np.uint8)))


def read_entities(path: Path | str) -> dict[str, int]:
    """{entity path: rows} of a recording, read back with the SDK (what a test checks)."""
    rr = rerun_sdk()  # noqa: F841 - the import error, if any, is the one-line ConfigError
    from rerun.chunk import RrdReader

    rows: dict[str, int] = {}
    for chunk in RrdReader(str(path)).stream().to_chunks():
        name = str(chunk.entity_path)
        rows[name] = rows.get(name, 0) + chunk.num_rows
    return rows
