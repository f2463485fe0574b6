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
