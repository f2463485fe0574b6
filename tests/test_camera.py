"""Camera ring geometry: intrinsics, poses, ego frames and projection."""

from __future__ import annotations

import math

import numpy as np
import pytest

from activescene.scene import SceneConfig, intrinsics, project, sample_scene


def test_intrinsics_follow_the_pixel_convention():
    K = intrinsics(128, 96, 90.0)
    assert K[0, 0] == K[1, 1] == pytest.approx(64.0)  # (W / 2) / tan(45 deg)
    assert (K[0, 2], K[1, 2]) == (64.0, 48.0)


def test_poses_are_rigid_and_look_at_the_axis():
    s = sample_scene(SceneConfig(), 1, "clear", "train", 0)
    cam = s.camera
    tilt = math.radians(cam.tilt_deg)
    for v in range(cam.num_views):
        pose = cam.cam_to_world(v)
        R, c = pose[:3, :3], pose[:3, 3]
        assert np.allclose(R.T @ R, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
        assert np.isclose(math.hypot(c[0], c[1]), 1.2) and np.isclose(c[2], 0.4)
        forward, right = R[:, 2], R[:, 0]
        assert np.isclose(right[2], 0.0), "camera x stays horizontal"
        assert np.isclose(forward[2], math.sin(tilt)), "positive tilt looks up"
        # The optical axis passes through the vertical axis x = y = 0.
        t = -(c[:2] @ forward[:2]) / (forward[:2] @ forward[:2])
        assert np.allclose(c[:2] + t * forward[:2], 0.0, atol=1e-9)
        base = cam.base_to_world(v)
        assert np.allclose(base[:3, 3], [c[0], c[1], 0.0])
        assert np.allclose(base[:3, 0], right) and np.allclose(base[:3, 2], [0, 0, 1])
        assert np.isclose(np.linalg.det(base[:3, :3]), 1.0)
    steps = np.diff([cam.azimuth_deg(v) for v in range(cam.num_views)]) % 360
    assert np.allclose(steps, 10.0)


def test_project_centre_and_corners():
    s = sample_scene(SceneConfig(), 2, "clear", "train", 0)
    cam = s.camera
    pose = cam.cam_to_world(0)
    K = cam.K
    # A point 2 m straight ahead lands on the principal point at depth 2.
    uv, depth = project((pose[:3, 3] + 2.0 * pose[:3, 2])[None], K, pose)
    assert np.allclose(uv, [[64, 64]]) and np.isclose(depth[0], 2.0)
    # 45 deg to the right at depth 1 lands on the right border (90 deg field of view).
    uv, _ = project((pose[:3, 3] + pose[:3, 2] + pose[:3, 0])[None], K, pose)
    assert np.allclose(uv, [[128, 64]])


@pytest.mark.parametrize("rig", ["free", "path"])
def test_free_poses_stay_in_their_ranges_and_the_objects_stay_the_rings(rig):
    import dataclasses

    from activescene.scene.config import CameraConfig
    from activescene.scene.types import Scene

    ring = SceneConfig(camera=CameraConfig(views=36))
    config = dataclasses.replace(ring, camera=dataclasses.replace(ring.camera, rig=rig))
    for index in range(5):
        s = sample_scene(config, 3, "occluded", "train", index)
        assert s.objects == sample_scene(ring, 3, "occluded", "train", index).objects, "only the cameras move"
        cam, poses = s.camera, s.camera.view_poses()
        x, y, height, heading, tilt = poses.T
        r = np.hypot(x, y)
        assert (r >= 1.0 - 1e-9).all() and (r <= 1.45 + 1e-9).all()
        assert (height >= 0.25 - 1e-9).all() and (height <= 0.6 + 1e-9).all() and (np.abs(tilt) <= 12.5 + 1e-9).all()
        to_centre = np.degrees(np.arctan2(-y, -x))
        turn = (heading - to_centre + 180) % 360 - 180
        assert (np.abs(turn) <= 35 + 1e-6).all()
        for v in range(cam.num_views):
            pose = cam.cam_to_world(v)
            R, c = pose[:3, :3], pose[:3, 3]
            assert np.allclose(R.T @ R, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
            assert np.allclose(c, [x[v], y[v], height[v]])
            forward = R[:, 2]
            assert np.isclose(forward[2], math.sin(math.radians(tilt[v]))), "positive tilt looks up"
            assert np.isclose(math.degrees(math.atan2(forward[1], forward[0])) % 360, heading[v] % 360)
            assert np.isclose(R[2, 0], 0.0), "camera x stays horizontal"
            base = cam.base_to_world(v)
            assert np.allclose(base[:3, 3], [x[v], y[v], 0.0]) and np.allclose(base[:3, 2], [0, 0, 1])
        assert Scene.from_dict(s.to_dict()).camera == cam
        if rig == "path":  # a drive: each view a short step on from the last, one way round
            steps = (np.diff(np.degrees(np.arctan2(y, x))) + 180) % 360 - 180
            assert (np.abs(steps) >= 5 - 1e-6).all() and (np.abs(steps) <= 15 + 1e-6).all()
            assert len(set(np.sign(steps))) == 1
            assert np.abs(np.diff(height)).max() <= 0.35 * 0.1 * 4


def test_a_ring_scene_is_written_as_before_and_bad_poses_are_refused():
    from activescene.errors import SceneValidationError
    from activescene.scene.config import CameraConfig
    from activescene.scene.types import validate_scene_dict

    ring = sample_scene(SceneConfig(), 3, "clear", "train", 0).to_dict()
    assert "rig" not in ring["camera"] and "poses" not in ring["camera"]
    free = sample_scene(SceneConfig(camera=CameraConfig(rig="free")), 3, "clear", "train", 0).to_dict()
    validate_scene_dict(free)
    free["camera"]["poses"][2] = [1.0, 0.0, float("nan"), 0.0, 0.0]
    with pytest.raises(SceneValidationError, match=r"camera.poses\[2\]: values must be finite"):
        validate_scene_dict(free)
    free["camera"]["poses"] = free["camera"]["poses"][:3]
    with pytest.raises(SceneValidationError, match="expected a list of 36 poses"):
        validate_scene_dict(free)
    free["camera"]["rig"] = "orbit"
    with pytest.raises(SceneValidationError, match="camera.rig: expected one of"):
        validate_scene_dict(free)
