"""The scene sampler: a pure function of (base seed, split, part, index).

``scene_seed`` mixes the four into one 63-bit integer through NumPy's
``SeedSequence`` (so train and test streams never share a draw), and every
random draw of the scene comes from one ``np.random.Generator`` built from
that seed. Nothing global is touched, so any scene can be regenerated alone.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from activescene.errors import ConfigError
from activescene.scene.camera import CameraRig
from activescene.scene.config import CameraConfig, SceneConfig
from activescene.scene.types import PARTS, SPLITS, Obstacle, Scene, SceneObject, rectangle_corners
from activescene.scene.world import COLORS, OBJECT_SIZE, World


class PlacementError(RuntimeError):
    """The sampler could not place the objects within its retry budget."""


def scene_id(split: str, part: str, index: int) -> str:
    return f"{split}-{part}-{index:06d}"


def scene_seed(base_seed: int, split: str, part: str, index: int) -> int:
    """63-bit seed of one scene; distinct (split, part, index) give independent streams."""
    if split not in SPLITS:
        raise ConfigError(f"split: unknown split {split!r}; expected one of {SPLITS}")
    if part not in PARTS:
        raise ConfigError(f"part: unknown part {part!r}; expected one of {PARTS}")
    if base_seed < 0 or index < 0:
        raise ConfigError(f"seed and index must be non-negative, got seed={base_seed}, index={index}")
    entropy = [base_seed, SPLITS.index(split), PARTS.index(part), index]
    words = np.random.SeedSequence(entropy).generate_state(2, dtype=np.uint32)
    return int((int(words[0]) << 31) ^ int(words[1]))


def sample_scene(
    config: SceneConfig,
    base_seed: int,
    split: str,
    part: str,
    index: int,
    generator_info: dict[str, Any] | None = None,
) -> Scene:
    """Draw scene ``index`` of ``split``/``part``; identical arguments give an identical scene."""
    config.validate()
    world = config.resolved_world()
    seed = scene_seed(base_seed, split, part, index)
    check_split_rig(split, config.camera.rig)
    if split == "cluttered":
        config.check_clutter_world()
    rng = np.random.default_rng(seed)
    cam = config.camera
    tilt = float(rng.uniform(-cam.max_tilt_deg, cam.max_tilt_deg))
    phi0 = float(rng.uniform(0.0, 360.0)) if cam.random_phi0 else 0.0
    elevation = math.radians(rng.uniform(*config.sun_elevation_deg))
    azimuth = float(rng.uniform(0.0, 2.0 * math.pi))
    light = (
        math.cos(elevation) * math.cos(azimuth),
        math.cos(elevation) * math.sin(azimuth),
        math.sin(elevation),
    )
    obstacle = None
    if split == "occluded":
        length, thickness, height = config.obstacle_size
        obstacle = Obstacle(
            center=(0.0, 0.0, height / 2.0),
            size=(length, thickness, height),
            yaw=float(rng.uniform(0.0, math.pi)),
        )
    occluders: tuple[Obstacle, ...] = ()
    for _ in range(config.scene_tries):
        if split == "cluttered":
            occluders = _place_occluders(config, rng)
            objects = None if occluders is None else _place_clutter_objects(config, world, rng, occluders)
        else:
            objects = _place_objects(config, world, rng, obstacle)
        if objects is not None:
            break
    else:
        raise PlacementError(
            f"{scene_id(split, part, index)}: could not place objects after {config.scene_tries} scene draws "
            f"of {config.placement_tries} tries each; lower scene.max_objects or scene.min_center_distance"
        )
    poses: tuple = ()
    if cam.rig == "lattice":
        poses = lattice_poses(cam)
    elif cam.rig != "ring":  # from a stream of their own: the objects are the ring's scene's, only the cameras move
        poses = free_poses(cam, np.random.default_rng([seed, POSE_STREAM]))
    rig = CameraRig(
        width=cam.width,
        height=cam.height,
        fov_deg=cam.fov_deg,
        radius=cam.radius,
        mount_height=cam.mount_height,
        tilt_deg=tilt if cam.rig == "ring" else 0.0,  # a lattice's views are level
        phi0_deg=phi0,
        num_views=cam.views,
        rig=cam.rig,
        poses=poses,
    )
    return Scene(
        id=scene_id(split, part, index),
        split=split,
        part=part,
        index=index,
        seed=seed,
        light_direction=light,
        objects=objects,
        obstacle=obstacle,
        camera=rig,
        generator=generator_info or {},
        walls=config.walls,
        occluders=occluders or (),
        max_per_class=config.max_per_class,
        world=world,
    )


POSE_STREAM = 1
"""Seed-sequence word of a free rig's camera poses, apart from the scene's own draws."""


def free_poses(cam: CameraConfig, rng: np.random.Generator) -> tuple[tuple[float, ...], ...]:
    """The ``views`` poses (``camera.POSE_FIELDS``) of a ``free`` or ``path`` rig.

    ``free``: each view on its own, uniform in the annulus ``free_radius`` (uniform in angle and distance),
    its height uniform in ``free_height``, its heading the direction to the room's centre turned by a uniform
    +-``free_yaw_deg``, its tilt uniform in +-``max_tilt_deg``. ``path``: a drive around the room, one way
    (either): the angle about the centre advances by ``path_step_deg`` x U(0.5, 1.5) a view, and distance,
    height, turn and tilt each wander within their ranges by a reflected random walk of a tenth of the range
    a view, from a uniform start.
    """
    V = cam.views
    bounds = np.array(
        [
            cam.free_radius,
            cam.free_height,
            (-cam.free_yaw_deg, cam.free_yaw_deg),
            (-cam.max_tilt_deg, cam.max_tilt_deg),
        ],
        np.float64,
    )
    low, high = bounds[:, 0], bounds[:, 1]
    if cam.rig == "free":
        theta = rng.uniform(0.0, 360.0, V)
        values = rng.uniform(low, high, (V, 4))
    else:
        direction = 1.0 if rng.integers(2) else -1.0
        steps = cam.path_step_deg * rng.uniform(0.5, 1.5, V - 1)
        theta = (rng.uniform(0.0, 360.0) + direction * np.concatenate([[0.0], np.cumsum(steps)])) % 360.0
        values = np.empty((V, 4))
        values[0] = rng.uniform(low, high)
        span = high - low
        for k in range(1, V):
            step = values[k - 1] + rng.normal(0.0, 0.1, 4) * span
            step = np.where(step > high, 2 * high - step, step)  # reflected at the bounds
            values[k] = np.clip(np.where(step < low, 2 * low - step, step), low, high)
    radius, height, turn, tilt = values.T
    phi = np.radians(theta)
    heading = (theta + 180.0 + turn) % 360.0
    return tuple(
        (float(r * np.cos(a)), float(r * np.sin(a)), float(h), float(y), float(t))
        for r, a, h, y, t in zip(radius, phi, height, heading, tilt, strict=True)
    )


def check_split_rig(split: str, rig: str) -> None:
    """The cluttered split and the lattice rig go together, and only together."""
    if (split == "cluttered") != (rig == "lattice"):
        raise ConfigError(
            f"camera.rig: the cluttered split is seen from the lattice rig and the lattice only sees cluttered rooms "
            f"(its foot points stand where the other splits put objects); got split {split!r} with rig {rig!r}"
        )


def lattice_poses(cam: CameraConfig) -> tuple[tuple[float, ...], ...]:
    """The ``lattice`` rig's poses (``camera.POSE_FIELDS``): view ``p * headings + h`` stands on foot point ``p``
    of ``CameraConfig.lattice_feet`` and faces heading ``h * 360 / headings`` degrees, level, ``mount_height``
    high. The same for every scene, so a move between views is a fixed table (``activescene.active.lattice``)."""
    step = 360.0 / cam.lattice_headings
    return tuple(
        (float(x), float(y), float(cam.mount_height), h * step, 0.0)
        for x, y in cam.lattice_feet()
        for h in range(cam.lattice_headings)
    )


def _place_occluders(config: SceneConfig, rng: np.random.Generator) -> tuple[Obstacle, ...] | None:
    """The cluttered split's boxes: each centred uniformly in the area with a uniform yaw, length and height, kept
    ``occluder_gap`` from the others and ``camera_clearance`` from every lattice foot point."""
    clutter = config.clutter
    feet = config.camera.lattice_feet()
    placed: list[Obstacle] = []
    for _ in range(int(rng.integers(clutter.occluders[0], clutter.occluders[1] + 1))):
        for _ in range(config.placement_tries):
            length = float(rng.uniform(*clutter.occluder_length))
            height = float(rng.uniform(*clutter.occluder_height))
            centre = rng.uniform(-clutter.area, clutter.area, 2)
            yaw = float(rng.uniform(0.0, math.pi))
            size = (length, clutter.occluder_thickness, height)
            box = Obstacle(center=(float(centre[0]), float(centre[1]), height / 2.0), size=size, yaw=yaw)
            footprint = box.footprint()
            if _point_polygon_distance(feet, footprint) < clutter.camera_clearance:
                continue
            if any(polygon_distance(footprint, other.footprint()) < clutter.occluder_gap for other in placed):
                continue
            placed.append(box)
            break
        else:
            return None
    return tuple(placed)


def _place_clutter_objects(
    config: SceneConfig, world: World, rng: np.random.Generator, occluders: tuple[Obstacle, ...]
) -> tuple[SceneObject, ...] | None:
    """The cluttered split's objects: classes from a random ``colours`` x ``shapes`` subset of the palette (so
    objects share a colour or a shape with others), ground objects uniform in the area, clear of the occluders and
    the lattice's foot points, stacked as in the other splits."""
    clutter = config.clutter
    count = int(rng.integers(clutter.objects[0], clutter.objects[1] + 1))
    colours = rng.choice(len(COLORS), size=clutter.colours, replace=False)
    shapes = rng.choice(world.num_shapes, size=clutter.shapes, replace=False)
    palette = np.array([s * len(COLORS) + c for s in shapes for c in colours])
    classes = draw_classes(rng, palette, count, config.max_per_class, config.repeat_probability)
    feet = config.camera.lattice_feet()
    polys = [o.footprint() for o in occluders]

    def spot_ok(spot: np.ndarray, yaw: float) -> bool:
        if np.hypot(*(feet - spot).T).min() < clutter.camera_clearance:
            return False
        footprint = rectangle_corners(spot, OBJECT_SIZE, OBJECT_SIZE, yaw)
        return all(polygon_distance(footprint, poly) >= config.obstacle_clearance for poly in polys)

    def draw(r: np.random.Generator) -> np.ndarray:
        return r.uniform(-clutter.area, clutter.area, 2)

    return _place_objects(config, world, rng, None, count=count, classes=classes, draw=draw, spot_ok=spot_ok)


def draw_classes(
    rng: np.random.Generator, pool: np.ndarray, count: int, per_class: int, repeat: float = 0.0
) -> np.ndarray:
    """``count`` classes from ``pool`` with at most ``per_class`` of each. With ``per_class`` 1, distinct classes
    uniformly (the draw the thesis's world always made: the same numbers from the same generator). Above 1, one
    object after another: with probability ``repeat`` the class of an object already drawn (uniform over the
    objects whose class has room left, so a class twice is likelier to come a third time), else a class not yet
    in the scene, uniformly (or a repeat where every class of ``pool`` is in)."""
    if per_class == 1:
        return rng.choice(pool, size=count, replace=False)
    out: list[int] = []
    for _ in range(count):
        room = [c for c in out if out.count(c) < per_class]
        fresh = [c for c in pool.tolist() if c not in out]
        if room and (not fresh or rng.random() < repeat):
            out.append(room[int(rng.integers(len(room)))])
        else:
            out.append(fresh[int(rng.integers(len(fresh)))])
    return np.array(out, dtype=np.int64)


def _point_polygon_distance(points: np.ndarray, poly: np.ndarray) -> float:
    """Smallest distance from any of ``points`` (N, 2) to the convex polygon ``poly``; 0 when one lies inside."""
    inside = np.ones(len(points), bool)
    edges = np.roll(poly, -1, axis=0) - poly
    for start, edge in zip(poly, edges, strict=True):  # counter-clockwise: inside is left of every edge
        inside &= edge[0] * (points[:, 1] - start[1]) - edge[1] * (points[:, 0] - start[0]) >= 0.0
    if inside.any():
        return 0.0
    return _points_to_segments(points, poly)


def _place_objects(
    config: SceneConfig,
    world: World,
    rng: np.random.Generator,
    obstacle: Obstacle | None,
    count: int | None = None,
    classes: np.ndarray | None = None,
    draw: Any = None,
    spot_ok: Any = None,
) -> tuple[SceneObject, ...] | None:
    """One attempt at the objects of a scene; ``None`` when a ground object found no spot. ``count``, ``classes``,
    ``draw`` (a ground spot from the generator) and ``spot_ok`` (spot, yaw -> bool) replace the thesis's splits'
    draws (the cluttered split's)."""
    if count is None:
        count = int(rng.integers(config.min_objects, config.max_objects + 1))
        classes = draw_classes(
            rng, np.arange(world.num_classes), count, config.max_per_class, config.repeat_probability
        )
    obstacle_poly = None if obstacle is None else obstacle.footprint()
    placed: list[dict[str, Any]] = []
    ground: list[np.ndarray] = []
    while len(placed) < count:
        yaw = float(rng.uniform(0.0, 2.0 * math.pi)) if config.random_yaw else 0.0
        spot = _find_ground_spot(config, rng, yaw, ground, obstacle_poly, draw, spot_ok)
        if spot is None:
            return None
        ground.append(spot)
        base = {"id": len(placed) + 1, "position": (float(spot[0]), float(spot[1]), 0.0), "yaw": yaw}
        placed.append(base)
        if len(placed) < count and rng.random() < config.stack_probability:
            top_yaw = float(rng.uniform(0.0, 2.0 * math.pi)) if config.random_yaw else 0.0
            top = {
                "id": len(placed) + 1,
                "position": (base["position"][0], base["position"][1], OBJECT_SIZE),
                "yaw": top_yaw,
                "below": base["id"],
            }
            base["above"] = top["id"]
            placed.append(top)
    objects = []
    for spec, cls in zip(placed, classes, strict=True):
        shape, color = world.class_name(int(cls))
        objects.append(
            SceneObject(
                id=spec["id"],
                shape=shape,
                color=color,
                position=spec["position"],
                yaw=spec["yaw"],
                below=spec.get("below"),
                above=spec.get("above"),
            )
        )
    return tuple(objects)


def _find_ground_spot(
    config: SceneConfig,
    rng: np.random.Generator,
    yaw: float,
    ground: list[np.ndarray],
    obstacle_poly: np.ndarray | None,
    draw: Any = None,
    spot_ok: Any = None,
) -> np.ndarray | None:
    for _ in range(config.placement_tries):
        if draw is not None:
            spot = draw(rng)
        else:  # uniform over the disc: radius ~ R * sqrt(U)
            r = config.placement_radius * math.sqrt(rng.random())
            theta = rng.uniform(0.0, 2.0 * math.pi)
            spot = np.array([r * math.cos(theta), r * math.sin(theta)])
        if any(np.hypot(*(spot - other)) < config.min_center_distance for other in ground):
            continue
        if spot_ok is not None and not spot_ok(spot, yaw):
            continue
        if obstacle_poly is not None:
            footprint = rectangle_corners(spot, OBJECT_SIZE, OBJECT_SIZE, yaw)
            if polygon_distance(footprint, obstacle_poly) < config.obstacle_clearance:
                continue
        return spot
    return None


def polygon_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Euclidean distance between two convex polygons (M, 2) and (N, 2); 0 when they overlap."""
    if _polygons_overlap(a, b):
        return 0.0
    return min(_points_to_segments(a, b), _points_to_segments(b, a))


def _polygons_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    # Separating-axis test over every edge normal of both polygons.
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for nx, ny in np.stack([-edges[:, 1], edges[:, 0]], axis=1):
            pa, pb = a @ (nx, ny), b @ (nx, ny)
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def _points_to_segments(points: np.ndarray, poly: np.ndarray) -> float:
    start, end = poly, np.roll(poly, -1, axis=0)
    seg = end - start
    rel = points[:, None, :] - start[None, :, :]
    t = np.clip((rel * seg).sum(-1) / (seg * seg).sum(-1), 0.0, 1.0)
    closest = start[None] + t[..., None] * seg[None]
    return float(np.sqrt(((points[:, None, :] - closest) ** 2).sum(-1)).min())
