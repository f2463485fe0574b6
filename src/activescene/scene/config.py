"""Configuration of the scene sampler and the camera ring (docs/world.md).

Angles are degrees here (config files), radians everywhere else. ``validate``
refuses impossible values before any work starts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from activescene.config import check_finite
from activescene.errors import ConfigError
from activescene.scene.world import NUM_CLASSES, OBJECT_SIZE, ROOM_HALF_EXTENT, WALL_HEIGHT, WALLS

MAX_RESOLUTION = 1024
"""Largest image side: every view of a scene is rendered into one texture atlas, and one 36-view scene at
1024 px already holds 113 M pixels per array."""
MAX_VIEWS = 128
"""Most views on the ring (the renderer's atlas holds at most 128 tiles)."""
RIGS = ("ring", "free", "path")
"""Camera rigs (``camera.rig``, docs/world.md)."""


@dataclass(frozen=True)
class CameraConfig:
    """The cameras around the scene: the thesis's ring, or free poses (``rig``)."""

    width: int = 128
    """Image width, pixels."""
    height: int = 128
    """Image height, pixels."""
    views: int = 36
    """Views per scene, evenly spaced in azimuth."""
    fov_deg: float = 90.0
    """Horizontal field of view."""
    radius: float = 1.2
    """Distance of every camera from the vertical axis through the origin, metres."""
    mount_height: float = 0.4
    """Camera height above the floor, metres."""
    max_tilt_deg: float = 12.5
    """Per-scene pitch drawn uniformly from [-max, +max]; positive looks up."""
    random_phi0: bool = True
    """Draw the azimuth of view 0 per scene (False: 0 deg, the original's fixed path)."""
    rig: str = "ring"
    """Where the views stand: ``ring`` (the thesis's: evenly spaced on a circle of ``radius`` at
    ``mount_height``, one tilt per scene, each looking at the room's centre), ``free`` (every view an
    independent pose: ``free_radius`` from the centre, ``free_height`` high, turned from the centre by up to
    ``free_yaw_deg``, tilted by up to ``max_tilt_deg``) or ``path`` (consecutive free poses along a smooth
    random drive around the room, as a robot would move)."""
    free_radius: tuple[float, float] = (1.0, 1.45)
    """``free``/``path``: range of a camera's distance from the room's vertical axis, metres."""
    free_height: tuple[float, float] = (0.25, 0.6)
    """``free``/``path``: range of a camera's height above the floor, metres."""
    free_yaw_deg: float = 35.0
    """``free``/``path``: largest turn of a camera's heading away from the room's centre."""
    path_step_deg: float = 10.0
    """``path``: mean advance of the camera around the room's centre from one view to the next (each step
    drawn from 0.5 to 1.5 times it)."""

    def validate(self) -> None:
        if not (1 <= self.width <= MAX_RESOLUTION and 1 <= self.height <= MAX_RESOLUTION):
            raise ConfigError(
                f"camera: resolution must lie in 1..{MAX_RESOLUTION} pixels, got {self.width} x {self.height}"
            )
        if not 1 <= self.views <= MAX_VIEWS:
            raise ConfigError(f"camera.views: need 1..{MAX_VIEWS} views, got {self.views}")
        if not 0.0 < self.fov_deg < 180.0:
            raise ConfigError(f"camera.fov_deg: must lie in (0, 180), got {self.fov_deg}")
        if not 0.0 <= self.max_tilt_deg < 90.0:
            raise ConfigError(f"camera.max_tilt_deg: must lie in [0, 90), got {self.max_tilt_deg}")
        if self.radius <= 0.0:
            raise ConfigError(f"camera.radius: must be positive, got {self.radius}")
        if not self.mount_height > 0.0:
            raise ConfigError(f"camera.mount_height: must be positive, got {self.mount_height}")
        if self.rig not in RIGS:
            raise ConfigError(f"camera.rig: expected {', '.join(RIGS)}, got {self.rig!r}")
        (r0, r1), (h0, h1) = self.free_radius, self.free_height
        if not 0.0 < r0 <= r1 < ROOM_HALF_EXTENT - 0.05:
            raise ConfigError(f"camera.free_radius: need 0 < low <= high < {ROOM_HALF_EXTENT - 0.05} (inside the "
                              f"walls), got {self.free_radius}")  # fmt: skip
        if not 0.0 < h0 <= h1 < WALL_HEIGHT:
            raise ConfigError(f"camera.free_height: need 0 < low <= high < {WALL_HEIGHT}, got {self.free_height}")
        if not 0.0 <= self.free_yaw_deg < 90.0:
            raise ConfigError(f"camera.free_yaw_deg: must lie in [0, 90), got {self.free_yaw_deg}")
        if not 0.0 < self.path_step_deg <= 90.0:
            raise ConfigError(f"camera.path_step_deg: must lie in (0, 90], got {self.path_step_deg}")

    @property
    def nearest(self) -> float:
        """The closest any camera of this rig comes to the room's vertical axis, metres."""
        return self.radius if self.rig == "ring" else self.free_radius[0]


@dataclass(frozen=True)
class SceneConfig:
    """What goes into a scene and where."""

    min_objects: int = 4
    """Fewest objects in a scene (inclusive)."""
    max_objects: int = 10
    """Most objects in a scene (inclusive); the thesis code made 5-6."""
    stack_probability: float = 0.5
    """Chance that a second object is stacked on each ground object."""
    placement_radius: float = 0.75
    """Ground objects' bottom centres lie inside this disc around the origin, metres."""
    min_center_distance: float = 0.31
    """Smallest distance between two ground objects' centres, metres."""
    random_yaw: bool = True
    """Draw each object's yaw uniformly (the thesis used none)."""
    obstacle_size: tuple[float, float, float] = (1.3, 0.1, 0.6)
    """Occluded split: length, thickness and height of the wall slab, metres."""
    obstacle_clearance: float = 0.05
    """Smallest gap between an object's footprint and the obstacle, metres."""
    sun_elevation_deg: tuple[float, float] = (30.0, 75.0)
    """Range of the sun's elevation above the horizon."""
    placement_tries: int = 200
    """Positions tried for one ground object before the scene is drawn again."""
    scene_tries: int = 100
    """Whole-scene redraws before sampling gives up with an error."""
    camera: CameraConfig = field(default_factory=CameraConfig)
    """The ring of cameras (``CameraConfig``)."""
    walls: str = "coloured"
    """``coloured``: four walls of four colours, which tell a camera where it looks from (the thesis's); or
    ``uniform``: all one grey, the thesis's open question of what the colours are worth (docs/world.md)."""

    def validate(self) -> None:
        check_finite(self, "scene.")  # NaN passes every range check below
        self.camera.validate()
        if self.walls not in WALLS:
            raise ConfigError(f"scene.walls: expected {' or '.join(WALLS)}, got {self.walls!r}")
        if self.min_objects < 1:
            raise ConfigError(f"scene.min_objects: need at least 1, got {self.min_objects}")
        if self.max_objects < self.min_objects:
            raise ConfigError(f"scene.max_objects ({self.max_objects}) is below scene.min_objects ({self.min_objects})")
        if self.max_objects > NUM_CLASSES:
            raise ConfigError(
                f"scene.max_objects: {self.max_objects} objects cannot all have unique classes; there are {NUM_CLASSES}"
            )
        if self.max_objects > 254:
            raise ConfigError("scene.max_objects: mask ids 1..254 allow at most 254 objects")
        if not 0.0 <= self.stack_probability <= 1.0:
            raise ConfigError(f"scene.stack_probability: must lie in [0, 1], got {self.stack_probability}")
        if self.placement_radius <= 0.0:
            raise ConfigError(f"scene.placement_radius: must be positive, got {self.placement_radius}")
        if self.min_center_distance < 0.0:
            raise ConfigError(f"scene.min_center_distance: must be >= 0, got {self.min_center_distance}")
        lo, hi = self.sun_elevation_deg
        if not 0.0 < lo <= hi <= 90.0:
            raise ConfigError(f"scene.sun_elevation_deg: need 0 < low <= high <= 90, got {(lo, hi)}")
        if min(self.obstacle_size) <= 0.0:
            raise ConfigError(f"scene.obstacle_size: every extent must be positive, got {self.obstacle_size}")
        if self.placement_tries < 1 or self.scene_tries < 1:
            raise ConfigError("scene.placement_tries and scene.scene_tries must be at least 1")
        # Worst case every object stands on the floor (unless stacking is certain).
        ground = self.max_objects if self.stack_probability < 1.0 else math.ceil(self.max_objects / 2)
        capacity = max_ground_objects(self.placement_radius, self.min_center_distance)
        if ground > capacity:
            raise ConfigError(
                f"scene.max_objects: {ground} ground objects cannot fit in a disc of radius "
                f"{self.placement_radius} m with centres {self.min_center_distance} m apart "
                f"(at most {capacity} by the hexagonal packing bound)"
            )
        if self.camera.nearest <= self.placement_radius + OBJECT_SIZE:
            name = "camera.radius" if self.camera.rig == "ring" else "camera.free_radius"
            raise ConfigError(
                f"{name} ({self.camera.nearest} m) must exceed scene.placement_radius + object size "
                f"({self.placement_radius + OBJECT_SIZE} m): cameras would stand inside the objects"
            )


def max_ground_objects(radius: float, min_distance: float) -> int:
    """Upper bound on points in a disc of ``radius`` at least ``min_distance`` apart.

    Discs of radius d/2 around the points are disjoint and lie inside the
    disc of radius ``radius + d/2``; no packing of equal discs beats the
    hexagonal density pi / sqrt(12).
    """
    if min_distance <= 0.0:
        return 10**9
    half = min_distance / 2.0
    return int(math.pi / math.sqrt(12.0) * ((radius + half) / half) ** 2)
