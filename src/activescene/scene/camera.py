"""Pinhole cameras on a ring (SPEC section 2) and the frames they define.

Camera axes follow OpenCV: x right, y down, z forward. The ego ("base") frame
of a view has its origin at the camera's foot point on the floor, x to the
camera's right, y forward (horizontal), z up. Pixel (row i, column j) covers
[j, j+1) x [i, i+1); its centre is (j + 0.5, i + 0.5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def intrinsics(width: int, height: int, fov_deg: float) -> np.ndarray:
    """K (3, 3) float64 for a horizontal field of view and square pixels."""
    f = (width / 2.0) / math.tan(math.radians(fov_deg) / 2.0)
    return np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class CameraRig:
    """The V cameras of one scene: intrinsics shared, poses on a ring."""

    width: int
    height: int
    fov_deg: float
    radius: float
    mount_height: float
    tilt_deg: float
    phi0_deg: float
    num_views: int

    @property
    def K(self) -> np.ndarray:
        return intrinsics(self.width, self.height, self.fov_deg)

    def azimuth_deg(self, view: int) -> float:
        """Azimuth of view ``view`` in [0, 360)."""
        return (self.phi0_deg + view * 360.0 / self.num_views) % 360.0

    def _axes(self, view: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        phi = math.radians(self.azimuth_deg(view))
        foot = np.array([self.radius * math.cos(phi), self.radius * math.sin(phi), 0.0])
        forward_h = np.array([-math.cos(phi), -math.sin(phi), 0.0])
        up = np.array([0.0, 0.0, 1.0])
        right = np.cross(forward_h, up)
        return foot, right, forward_h, up

    def cam_to_world(self, view: int) -> np.ndarray:
        """(4, 4) float64 pose; columns are the camera's x, y, z axes and its centre."""
        foot, right, forward_h, up = self._axes(view)
        t = math.radians(self.tilt_deg)
        forward = math.cos(t) * forward_h + math.sin(t) * up
        down = np.cross(forward, right)
        pose = np.eye(4)
        pose[:3, 0], pose[:3, 1], pose[:3, 2] = right, down, forward
        pose[:3, 3] = foot + self.mount_height * up
        return pose

    def base_to_world(self, view: int) -> np.ndarray:
        """(4, 4) float64 pose of the untilted ego frame on the floor."""
        foot, right, forward_h, up = self._axes(view)
        pose = np.eye(4)
        pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = right, forward_h, up, foot
        return pose

    def cam_to_world_all(self) -> np.ndarray:
        """(V, 4, 4) float64 poses of every view."""
        return np.stack([self.cam_to_world(i) for i in range(self.num_views)])


def project(points_world: np.ndarray, K: np.ndarray, cam_to_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project world points (N, 3) into a view.

    Returns ``uv`` (N, 2) in continuous pixel coordinates and planar ``depth``
    (N,) along the optical axis; points behind the camera get negative depth.
    """
    world_to_cam = np.linalg.inv(cam_to_world)
    p = points_world @ world_to_cam[:3, :3].T + world_to_cam[:3, 3]
    depth = p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = (p[:, :2] / depth[:, None]) * np.array([K[0, 0], K[1, 1]]) + np.array([K[0, 2], K[1, 2]])
    return uv, depth


def rotation_z(yaw: float) -> np.ndarray:
    """(3, 3) rotation about world z by ``yaw`` radians."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
