"""Configuration of the scene sampler and the camera ring (docs/world.md).

Angles are degrees here (config files), radians everywhere else. ``validate``
refuses impossible values before any work starts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from activescene.config import check_finite
from activescene.errors import ConfigError
from activescene.scene.world import COLORS, OBJECT_SIZE, ROOM_HALF_EXTENT, WALL_HEIGHT, WALLS, World

NUM_COLOURS = len(COLORS)

MAX_RESOLUTION = 1024
"""Largest image side: every view of a scene is rendered into one texture atlas, and one 36-view scene at
1024 px already holds 113 M pixels per array."""
MAX_PER_CLASS = 3
"""Most instances of one class in a scene (``scene.max_per_class``)."""


def is_per_class(value: object) -> bool:
    """Whether ``value`` is a bound a scene or a model may take for ``max_per_class``: a whole number (not a bool)
    in 1..``MAX_PER_CLASS``."""
    return isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= MAX_PER_CLASS


def times(n: int) -> str:
    """``once`` or ``N times``: how often a class may come, in a message."""
    return "once" if n == 1 else f"{n} times"


MAX_VIEWS = 128
"""Most views on the ring (the renderer's atlas holds at most 128 tiles)."""
RIGS = ("ring", "free", "path", "lattice")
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
    ``free_yaw_deg``, tilted by up to ``max_tilt_deg``), ``path`` (consecutive free poses along a smooth
    random drive around the room, as a robot would move) or ``lattice`` (a square grid of foot points, each with
    evenly spaced headings, at ``mount_height`` and no tilt: the poses a robot on the grid can reach by discrete
    moves, pre-rendered so that active vision replays stored frames; ``views`` must be their number)."""
    free_radius: tuple[float, float] = (1.0, 1.45)
    """``free``/``path``: range of a camera's distance from the room's vertical axis, metres."""
    free_height: tuple[float, float] = (0.25, 0.6)
    """``free``/``path``: range of a camera's height above the floor, metres."""
    free_yaw_deg: float = 35.0
    """``free``/``path``: largest turn of a camera's heading away from the room's centre."""
    path_step_deg: float = 10.0
    """``path``: mean advance of the camera around the room's centre from one view to the next (each step
    drawn from 0.5 to 1.5 times it)."""
    lattice_points: int = 4
    """``lattice``: foot points along each side of the square grid (4: 16 foot points)."""
    lattice_spacing: float = 1.0
    """``lattice``: distance between neighbouring foot points, metres (the grid is centred on the room)."""
    lattice_headings: int = 8
    """``lattice``: headings at every foot point, evenly spaced from the room's +x axis (8: every 45 degrees)."""

    @property
    def lattice_views(self) -> int:
        """How many views a ``lattice`` rig has: foot points times headings."""
        return self.lattice_points**2 * self.lattice_headings

    def lattice_feet(self) -> np.ndarray:
        """(P, 2) float64 the lattice's foot points (x, y), row by row: x fastest, from the -x, -y corner."""
        n, s = self.lattice_points, self.lattice_spacing
        ticks = (np.arange(n) - (n - 1) / 2.0) * s
        ys, xs = np.meshgrid(ticks, ticks, indexing="ij")
        return np.stack([xs.ravel(), ys.ravel()], -1)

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
            raise ConfigError(
                f"camera.free_radius: need 0 < low <= high < {ROOM_HALF_EXTENT - 0.05} (inside the "
                f"walls), got {self.free_radius}"
            )
        if not 0.0 < h0 <= h1 < WALL_HEIGHT:
            raise ConfigError(f"camera.free_height: need 0 < low <= high < {WALL_HEIGHT}, got {self.free_height}")
        if not 0.0 <= self.free_yaw_deg < 90.0:
            raise ConfigError(f"camera.free_yaw_deg: must lie in [0, 90), got {self.free_yaw_deg}")
        if not 0.0 < self.path_step_deg <= 90.0:
            raise ConfigError(f"camera.path_step_deg: must lie in (0, 90], got {self.path_step_deg}")
        if self.rig == "lattice":
            if not (
                self.lattice_points >= 2
                and self.lattice_headings % 4 == 0
                and self.lattice_headings >= 4
                and self.lattice_spacing > 0.0
            ):
                raise ConfigError(
                    "camera.lattice_points (>= 2), lattice_headings (a multiple of 4: sideways is a right angle) and "
                    "lattice_spacing (> 0): got "
                    f"{self.lattice_points}, {self.lattice_headings}, {self.lattice_spacing}"
                )
            reach = (self.lattice_points - 1) / 2.0 * self.lattice_spacing
            if reach >= ROOM_HALF_EXTENT - 0.05:
                raise ConfigError(
                    f"camera.lattice_spacing: the grid reaches {reach} m from the centre, into the "
                    f"walls at {ROOM_HALF_EXTENT} m"
                )
            if self.views != self.lattice_views:
                raise ConfigError(
                    f"camera.views: a lattice of {self.lattice_points} x {self.lattice_points} foot points and "
                    f"{self.lattice_headings} headings has {self.lattice_views} views, got {self.views}"
                )
            if not self.mount_height < WALL_HEIGHT:
                raise ConfigError(f"camera.mount_height: must be below the walls ({WALL_HEIGHT} m)")

    @property
    def nearest(self) -> float:
        """The closest any camera of this rig comes to the room's vertical axis, metres."""
        if self.rig == "lattice":
            return float(np.hypot(*self.lattice_feet().T).min())
        return self.radius if self.rig == "ring" else self.free_radius[0]


@dataclass(frozen=True)
class ClutterConfig:
    """The ``cluttered`` split (docs/world.md): several occluders of different sizes among objects spread over the
    room, classes that share colours and shapes, seen from a pose lattice. Chosen with the active-vision gate
    (docs/active.md)."""

    objects: tuple[int, int] = (6, 10)
    """Fewest and most objects in a scene (inclusive)."""
    area: float = 1.7
    """Ground objects' bottom centres and occluders' centres lie in the square [-area, area]^2, metres."""
    occluders: tuple[int, int] = (3, 5)
    """Fewest and most occluders (boxes of the obstacle's white) in a scene."""
    occluder_length: tuple[float, float] = (0.5, 1.2)
    """Range of an occluder's length, metres (its thickness is ``occluder_thickness``)."""
    occluder_height: tuple[float, float] = (0.3, 0.8)
    """Range of an occluder's height, metres: low ones hide what stands on the floor, not what is stacked."""
    occluder_thickness: float = 0.1
    """Thickness of every occluder, metres."""
    occluder_gap: float = 0.3
    """Smallest distance between two occluders' footprints, metres."""
    camera_clearance: float = 0.4
    """Smallest distance of an object's bottom centre, or an occluder's footprint, from any lattice foot point."""
    colours: int = 3
    """Colours a scene's classes are drawn from (a random subset): objects share colours with others."""
    shapes: int = 4
    """Shapes a scene's classes are drawn from (a random subset): objects share shapes with others."""

    def validate(self) -> None:
        """What holds whatever the scene's other fields: how many objects the classes leave room for depends on
        ``scene.max_per_class`` and the world's shapes, and is checked with the scene (``SceneConfig.validate``)."""
        (lo, hi), (o_lo, o_hi) = self.objects, self.occluders
        if not 1 <= lo <= hi:
            raise ConfigError(f"scene.clutter.objects: need 1 <= low <= high, got {self.objects}")
        if not 0 <= o_lo <= o_hi <= 12:
            raise ConfigError(f"scene.clutter.occluders: need 0 <= low <= high <= 12, got {self.occluders}")
        if not 1 <= self.colours <= NUM_COLOURS or self.shapes < 1:
            raise ConfigError(
                f"scene.clutter.colours/shapes: need 1..{NUM_COLOURS} and at least 1 (at most the world's shapes), "
                f"got {self.colours} and {self.shapes}"
            )
        if not 0.0 < self.area < ROOM_HALF_EXTENT - OBJECT_SIZE:
            raise ConfigError(f"scene.clutter.area: must lie in (0, {ROOM_HALF_EXTENT - OBJECT_SIZE}), got {self.area}")
        for name in ("occluder_length", "occluder_height"):
            a, b = getattr(self, name)
            if not 0.0 < a <= b:
                raise ConfigError(f"scene.clutter.{name}: need 0 < low <= high, got {(a, b)}")
        if min(self.occluder_thickness, self.camera_clearance) <= 0.0 or self.occluder_gap < 0.0:
            raise ConfigError(
                "scene.clutter.occluder_thickness and camera_clearance must be positive, occluder_gap >= 0"
            )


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
    clutter: ClutterConfig = field(default_factory=ClutterConfig)
    """What the ``cluttered`` split puts in a room (``ClutterConfig``); the other splits ignore it."""
    max_per_class: int = 1
    """Most objects of one class (shape and colour) in a scene, 1 to 3: 1 is the thesis's world, every class at
    most once; above 1 a scene may hold the same class twice or three times (docs/world.md, "Duplicates")."""
    repeat_probability: float = 0.3
    """With ``max_per_class`` above 1: the chance that an object takes the class of one drawn before it (one
    with room left) instead of a class not yet in the scene. Ignored at 1."""
    walls: str = "coloured"
    """``coloured``: four walls of four colours, which tell a camera where it looks from (the thesis's); or
    ``uniform``: all one grey, the thesis's open question of what the colours are worth (docs/world.md)."""
    world: str = "thesis"
    """The shapes objects are drawn from (``world.WORLDS``): ``thesis``, its five primitives (35 classes), or
    ``extended``, those and a sphere, a torus and a pyramid (56 classes; docs/world.md, "Worlds")."""
    catalogue: str | None = None
    """A catalogue file naming the world's shapes, built-in or meshes, instead of a preset
    (``activescene.scene.catalogue``; docs/world.md, "Worlds")."""

    def resolved_world(self) -> World:
        """The ``World`` of ``world`` or ``catalogue`` (a catalogue is read and its meshes hashed once)."""
        from activescene.scene.catalogue import resolve_world

        return resolve_world(self.world, self.catalogue)

    def check_clutter_world(self) -> None:
        """The cluttered split's draw of ``clutter.shapes`` shapes needs a world of at least that many (checked
        for that split alone: the others ignore the clutter section)."""
        world = self.resolved_world()
        if self.clutter.shapes > world.num_shapes:
            raise ConfigError(
                f"scene.clutter.shapes: {self.clutter.shapes} shapes, but world {world.name!r} has {world.num_shapes}"
            )

    def validate(self) -> None:
        check_finite(self, "scene.")  # NaN passes every range check below
        world = self.resolved_world()
        self.camera.validate()
        if self.walls not in WALLS:
            raise ConfigError(f"scene.walls: expected {' or '.join(WALLS)}, got {self.walls!r}")
        if self.min_objects < 1:
            raise ConfigError(f"scene.min_objects: need at least 1, got {self.min_objects}")
        if self.max_objects < self.min_objects:
            raise ConfigError(f"scene.max_objects ({self.max_objects}) is below scene.min_objects ({self.min_objects})")
        if not is_per_class(self.max_per_class):
            raise ConfigError(f"scene.max_per_class: need an integer 1..{MAX_PER_CLASS}, got {self.max_per_class!r}")
        if not 0.0 <= self.repeat_probability <= 1.0:
            raise ConfigError(f"scene.repeat_probability: must lie in [0, 1], got {self.repeat_probability}")
        if self.max_objects > world.num_classes * self.max_per_class:
            raise ConfigError(
                f"scene.max_objects: {self.max_objects} objects cannot be drawn from {world.num_classes} classes "
                f"with at most {self.max_per_class} of each (lower scene.max_objects and scene.min_objects, or raise "
                "scene.max_per_class)"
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
        self.clutter.validate()
        room = self.clutter.colours * self.clutter.shapes * self.max_per_class
        if self.clutter.objects[1] > room:
            bound = "colours x shapes" + (" x scene.max_per_class" if self.max_per_class > 1 else "")
            raise ConfigError(
                f"scene.clutter.objects: need 1 <= low <= high <= {bound} ({room}), got {self.clutter.objects}"
            )
        if self.camera.rig != "lattice" and self.camera.nearest <= self.placement_radius + OBJECT_SIZE:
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
