"""Pinhole cameras on a ring or at free poses (docs/world.md) and the frames they define.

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


POSE_FIELDS = ("x", "y", "height", "heading_deg", "tilt_deg")
"""A free view's pose (``CameraRig.poses``): the camera's foot point on the floor (x, y, metres), its height
above it, its heading (the horizontal direction it faces, degrees counter-clockwise from the room's +x) and
its tilt (positive looks up)."""


@dataclass(frozen=True)
class CameraRig:
    """The V cameras of one scene: intrinsics shared; poses on a ring (``rig="ring"``, from ``radius``,
    ``mount_height``, ``tilt_deg`` and ``phi0_deg``) or one per view (``poses``, ``POSE_FIELDS``)."""

    width: int
    height: int
    fov_deg: float
    radius: float
    mount_height: float
    tilt_deg: float
    phi0_deg: float
    num_views: int
    rig: str = "ring"
    poses: tuple[tuple[float, float, float, float, float], ...] = ()

    @property
    def K(self) -> np.ndarray:  # noqa: N802 - the intrinsics matrix is K everywhere
        return intrinsics(self.width, self.height, self.fov_deg)

    def azimuth_deg(self, view: int) -> float:
        """Azimuth of view ``view`` in [0, 360): where the camera stands, as the angle of its foot point about
        the room's vertical axis (on the ring, also the direction it looks from)."""
        if self.rig == "ring":
            return (self.phi0_deg + view * 360.0 / self.num_views) % 360.0
        x, y = self.poses[view][:2]
        return math.degrees(math.atan2(y, x)) % 360.0

    def view_poses(self) -> np.ndarray:
        """(V, 5) float64 every view's pose as ``POSE_FIELDS``, for any rig."""
        if self.rig != "ring":
            return np.asarray(self.poses, np.float64).reshape(self.num_views, len(POSE_FIELDS))
        phi = np.radians((self.phi0_deg + np.arange(self.num_views) * 360.0 / self.num_views) % 360.0)
        ones = np.ones_like(phi)
        return np.stack(
            [
                self.radius * np.cos(phi),
                self.radius * np.sin(phi),
                self.mount_height * ones,
                (np.degrees(phi) + 180.0) % 360.0,
                self.tilt_deg * ones,
            ],
            -1,
        )

    def _axes(self, views: np.ndarray) -> tuple[np.ndarray, ...]:
        """Closed-form axes of ``views`` (n,): foot point, right, forward, down, horizontal forward, height."""
        if self.rig == "ring":  # the ring's own closed form: the stored scenes' poses to the last bit
            phi = np.radians((self.phi0_deg + views * 360.0 / self.num_views) % 360.0)
            t = math.radians(self.tilt_deg)
            c, s, zero = np.cos(phi), np.sin(phi), np.zeros_like(phi)
            foot = np.stack([self.radius * c, self.radius * s, zero], -1)
            right = np.stack([-s, c, zero], -1)  # forward_h x up
            forward_h = np.stack([-c, -s, zero], -1)
            forward = np.stack([-math.cos(t) * c, -math.cos(t) * s, np.full_like(phi, math.sin(t))], -1)
            down = np.stack([-math.sin(t) * c, -math.sin(t) * s, np.full_like(phi, -math.cos(t))], -1)
            return foot, right, forward, down, forward_h, np.full_like(phi, self.mount_height)
        pose = self.view_poses()[views]
        psi, t = np.radians(pose[:, 3]), np.radians(pose[:, 4])
        zero = np.zeros_like(psi)
        foot = np.stack([pose[:, 0], pose[:, 1], zero], -1)
        forward_h = np.stack([np.cos(psi), np.sin(psi), zero], -1)
        right = np.stack([np.sin(psi), -np.cos(psi), zero], -1)  # forward_h x up
        up = np.array([0.0, 0.0, 1.0])
        forward = np.cos(t)[:, None] * forward_h + np.sin(t)[:, None] * up
        down = np.sin(t)[:, None] * forward_h - np.cos(t)[:, None] * up  # forward x right
        return foot, right, forward, down, forward_h, pose[:, 2]

    def cam_to_world_all(self) -> np.ndarray:
        """(V, 4, 4) float64 poses of every view; columns are the camera's x, y, z axes and its centre."""
        foot, right, forward, down, _, height = self._axes(np.arange(self.num_views))
        pose = np.tile(np.eye(4), (self.num_views, 1, 1))
        pose[:, :3, 0], pose[:, :3, 1], pose[:, :3, 2] = right, down, forward
        pose[:, :3, 3] = foot
        pose[:, 2, 3] += height
        return pose

    def base_to_world_all(self) -> np.ndarray:
        """(V, 4, 4) float64 poses of the untilted ego frames on the floor (x right, y forward, z up)."""
        foot, right, _, _, forward_h, _ = self._axes(np.arange(self.num_views))
        pose = np.tile(np.eye(4), (self.num_views, 1, 1))
        pose[:, :3, 0], pose[:, :3, 1], pose[:, :3, 3] = right, forward_h, foot
        return pose

    def cam_to_world(self, view: int) -> np.ndarray:
        """(4, 4) float64 pose of one view."""
        return self.cam_to_world_all()[view]

    def base_to_world(self, view: int) -> np.ndarray:
        """(4, 4) float64 ego frame of one view."""
        return self.base_to_world_all()[view]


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
