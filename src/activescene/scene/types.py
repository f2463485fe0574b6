"""What a scene is: plain data that knows nothing of renderers.

``Scene.to_dict`` writes the ``activescene/scene-v1`` JSON of docs/data.md
(without the per-view ground truth, which needs a render);
``Scene.from_dict`` reads it back and ``validate_scene_dict`` names the first
field that breaks the schema.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from activescene.errors import SceneValidationError
from activescene.scene.camera import POSE_FIELDS, CameraRig, rotation_z
from activescene.scene.config import MAX_PER_CLASS, RIGS, is_per_class, times
from activescene.scene.world import COLORS, OBJECT_SIZE, THESIS, WALLS, World, world_of

SCHEMA = "activescene/scene-v1"
SPLITS = ("clear", "occluded", "cluttered")
"""``clear``: objects only; ``occluded``: one wall slab at the centre (the thesis's two); ``cluttered``: several
occluders among objects spread over the room, seen from a pose lattice (docs/world.md), for active vision."""
PARTS = ("train", "test", "val")
"""Parts of a split: training scenes, the held-out test scenes of the final tables, and validation scenes for
every curve, early choice and sweep. Each part is its own seeded stream (``scene_seed``)."""


@dataclass(frozen=True)
class SceneObject:
    """One primitive; ``position`` is the centre of its bottom face, world frame."""

    id: int
    shape: str
    color: str
    position: tuple[float, float, float]
    yaw: float
    size: float = OBJECT_SIZE
    below: int | None = None
    above: int | None = None

    @property
    def center(self) -> np.ndarray:
        """(3,) the centre of the object's bounding cube (position + size / 2 up)."""
        return np.asarray(self.position, dtype=np.float64) + np.array([0.0, 0.0, self.size / 2.0])

    def to_dict(self, world: World = THESIS) -> dict[str, Any]:
        """The object's JSON; ``class`` is its class id in ``world`` (the scene's)."""
        return {
            "id": self.id,
            "shape": self.shape,
            "color": self.color,
            "class": world.class_index(self.shape, self.color),
            "position": list(self.position),
            "yaw": self.yaw,
            "size": self.size,
            "below": self.below,
            "above": self.above,
        }


@dataclass(frozen=True)
class Obstacle:
    """Box with its centre, (length, thickness, height) and the yaw of its length axis."""

    center: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float

    def footprint(self) -> np.ndarray:
        """(4, 2) corners of the obstacle's floor rectangle, counter-clockwise."""
        return rectangle_corners(self.center[:2], self.size[0], self.size[1], self.yaw)

    def to_dict(self) -> dict[str, Any]:
        return {"center": list(self.center), "size": list(self.size), "yaw": self.yaw}


@dataclass(frozen=True)
class Scene:
    """One sampled scene: objects, optional obstacle, sun and camera ring."""

    id: str
    split: str
    part: str
    index: int
    seed: int
    light_direction: tuple[float, float, float]
    objects: tuple[SceneObject, ...]
    obstacle: Obstacle | None
    camera: CameraRig
    generator: dict[str, Any] = field(default_factory=dict)
    walls: str = "coloured"
    """``coloured`` (four colours, the thesis's) or ``uniform`` (all one grey, ``world.UNIFORM_WALL_RGB``)."""
    occluders: tuple[Obstacle, ...] = ()
    """The ``cluttered`` split's boxes (``obstacle`` is then None); every other split has none."""
    max_per_class: int = 1
    """Most objects of one class the scene may hold (``scene.max_per_class``; 1: every class at most once,
    the thesis's world)."""
    appearance: dict[str, Any] | None = None
    """The shading values this scene was drawn with when the renderer randomises its look
    (``render.appearance``, ``activescene.render.appearance.Appearance``); None: the plain look."""
    world: World = THESIS
    """The shapes its objects are drawn from (``scene.world`` / ``scene.catalogue``; docs/world.md, "Worlds")."""

    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        """Every box in the room that is not an object: the occluded split's slab or the cluttered split's
        occluders (mask id 255 for all)."""
        return ((self.obstacle,) if self.obstacle is not None else ()) + self.occluders

    def object_by_id(self, object_id: int) -> SceneObject:
        for obj in self.objects:
            if obj.id == object_id:
                return obj
        raise KeyError(f"scene {self.id} has no object with id {object_id}")

    def to_dict(self) -> dict[str, Any]:
        cam = self.camera
        return {
            "schema": SCHEMA,
            "id": self.id,
            "split": self.split,
            "part": self.part,
            "index": self.index,
            "seed": self.seed,
            "generator": self.generator,
            **({"walls": self.walls} if self.walls != "coloured" else {}),  # the thesis's room as it always was
            **({"max_per_class": self.max_per_class} if self.max_per_class != 1 else {}),
            "light": {"direction": list(self.light_direction)},
            "obstacle": None if self.obstacle is None else self.obstacle.to_dict(),
            **({"occluders": [o.to_dict() for o in self.occluders]} if self.occluders else {}),
            **({"appearance": self.appearance} if self.appearance is not None else {}),
            **({"world": self.world.to_dict()} if self.world != THESIS else {}),  # the thesis's scenes as they were
            "objects": [o.to_dict(self.world) for o in self.objects],
            "camera": {
                "width": cam.width,
                "height": cam.height,
                "fov_deg": cam.fov_deg,
                "K": cam.K.tolist(),
                "radius": cam.radius,
                "mount_height": cam.mount_height,
                "tilt_deg": cam.tilt_deg,
                "phi0_deg": cam.phi0_deg,
                "num_views": cam.num_views,
                # Free rigs only: a ring scene's JSON stays as it always was.
                **({"rig": cam.rig, "poses": [list(p) for p in cam.poses]} if cam.rig != "ring" else {}),
            },
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Scene:
        """Parse and validate a scene-v1 dict (extra keys such as ``views`` are ignored)."""
        validate_scene_dict(data)
        cam = data["camera"]
        obstacle = data["obstacle"]
        return cls(
            id=data["id"],
            split=data["split"],
            part=data["part"],
            index=data["index"],
            seed=data["seed"],
            light_direction=tuple(data["light"]["direction"]),
            objects=tuple(
                SceneObject(
                    id=o["id"],
                    shape=o["shape"],
                    color=o["color"],
                    position=tuple(o["position"]),
                    yaw=o["yaw"],
                    size=o["size"],
                    below=o["below"],
                    above=o["above"],
                )
                for o in data["objects"]
            ),
            obstacle=None if obstacle is None else _obstacle(obstacle),
            camera=CameraRig(
                width=cam["width"],
                height=cam["height"],
                fov_deg=cam["fov_deg"],
                radius=cam["radius"],
                mount_height=cam["mount_height"],
                tilt_deg=cam["tilt_deg"],
                phi0_deg=cam["phi0_deg"],
                num_views=cam.get("num_views", len(data.get("views", [])) or 36),
                rig=cam.get("rig", "ring"),
                poses=tuple(tuple(float(v) for v in p) for p in cam.get("poses", ())),
            ),
            generator=data.get("generator", {}),
            walls=data.get("walls", "coloured"),
            max_per_class=data.get("max_per_class", 1),
            occluders=tuple(_obstacle(o) for o in data.get("occluders", ())),
            appearance=data.get("appearance"),
            world=world_of(data),
        )


def repeated_classes(meta: dict[str, Any]) -> dict[int, int]:
    """Class index -> count of every class a scene's JSON holds more than once (``scene.max_per_class`` above 1;
    empty for the thesis's world)."""
    world = world_of(meta)
    classes = [
        obj["class"] if "class" in obj else world.class_index(obj["shape"], obj["color"]) for obj in meta["objects"]
    ]
    counts = np.bincount(np.asarray(classes, dtype=np.int64), minlength=1)
    return {int(c): int(counts[c]) for c in np.flatnonzero(counts > 1)}


def refuse_repeated_classes(meta: dict[str, Any], what: str, allowed: int = 1) -> None:
    """Refuse, naming the scene, the class and ``what`` refused it, a scene that holds a class more than
    ``allowed`` times, for the readers that ask by class (docs/world.md, "Duplicates")."""
    over = {index: n for index, n in repeated_classes(meta).items() if n > allowed}
    if over:
        index, n = next(iter(over.items()))
        shape, colour = world_of(meta).class_name(index)
        raise SceneValidationError(
            f"scene {meta.get('id')}: {n} objects of one class ({colour} {shape}), which {what} does not read: it "
            f'expects each class at most {times(allowed)} (docs/world.md, "Duplicates")'
        )


def _world(data: dict[str, Any], where: str) -> World:
    """The scene's world (``world``; none: the thesis's), named in the error when malformed."""
    try:
        world = world_of(data)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise SceneValidationError(
            f"{where}.world: expected a name and a list of shapes (name, symmetry_deg), got {data.get('world')!r:.80}"
        ) from exc
    if not world.shapes or len(set(world.shape_names)) != world.num_shapes:
        raise SceneValidationError(f"{where}.world: expected shapes of distinct names, got {world.shape_names}")
    return world


def _obstacle(data: dict[str, Any]) -> Obstacle:
    return Obstacle(center=tuple(data["center"]), size=tuple(data["size"]), yaw=data["yaw"])


def rectangle_corners(center: Any, length: float, width: float, yaw: float) -> np.ndarray:
    """(4, 2) corners, counter-clockwise, of a rectangle whose length axis has angle ``yaw``."""
    half = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=np.float64) * [length / 2.0, width / 2.0]
    return half @ rotation_z(yaw)[:2, :2].T + np.asarray(center[:2], dtype=np.float64)


def _require(data: dict[str, Any], key: str, where: str) -> Any:
    if not isinstance(data, dict):
        raise SceneValidationError(f"{where}: expected an object, got {type(data).__name__}")
    if key not in data:
        raise SceneValidationError(f"{where}: missing key '{key}'")
    return data[key]


def _vector(value: Any, n: int, where: str) -> None:
    if not (isinstance(value, list | tuple) and len(value) == n and all(isinstance(v, int | float) for v in value)):
        raise SceneValidationError(f"{where}: expected {n} numbers, got {value!r}")
    if not all(math.isfinite(v) for v in value):
        raise SceneValidationError(f"{where}: values must be finite, got {value!r}")


def validate_scene_dict(data: dict[str, Any]) -> None:
    """Raise ``SceneValidationError`` naming the first field that breaks scene-v1."""
    schema = _require(data, "schema", "scene")
    if schema != SCHEMA:
        raise SceneValidationError(f"scene.schema: expected '{SCHEMA}', got {schema!r}")
    scene_id = _require(data, "id", "scene")
    where = f"scene {scene_id}"
    for key in ("split", "part", "index", "seed", "light", "obstacle", "objects", "camera"):
        _require(data, key, where)
    if data["split"] not in SPLITS:
        raise SceneValidationError(f"{where}.split: unknown split {data['split']!r}; expected one of {SPLITS}")
    if data["part"] not in PARTS:
        raise SceneValidationError(f"{where}.part: unknown part {data['part']!r}; expected one of {PARTS}")
    _vector(_require(data["light"], "direction", f"{where}.light"), 3, f"{where}.light.direction")

    world = _world(data, where)
    scene_config = (data.get("generator") or {}).get("config", {}).get("scene", {})
    radius = scene_config.get("placement_radius", 0.75)
    per_class = data.get("max_per_class", 1)
    if not is_per_class(per_class):
        raise SceneValidationError(f"{where}.max_per_class: expected an integer 1..{MAX_PER_CLASS}, got {per_class!r}")
    area = (scene_config.get("clutter") or {}).get("area", 2.2) if data["split"] == "cluttered" else None
    obstacle = data["obstacle"]
    occluders = data.get("occluders", [])
    if not isinstance(occluders, list):
        raise SceneValidationError(f"{where}.occluders: expected a list of boxes, got {type(occluders).__name__}")
    for name, box in [("obstacle", obstacle)] + [(f"occluders[{k}]", o) for k, o in enumerate(occluders)]:
        if box is not None:
            for key, n in (("center", 3), ("size", 3)):
                _vector(_require(box, key, f"{where}.{name}"), n, f"{where}.{name}.{key}")
            _require(box, "yaw", f"{where}.{name}")
    if data["split"] == "occluded" and obstacle is None:
        raise SceneValidationError(f"{where}.obstacle: the occluded split needs an obstacle")
    if data["split"] != "occluded" and obstacle is not None:
        raise SceneValidationError(f"{where}.obstacle: only the occluded split has the slab")
    appearance = data.get("appearance")
    if appearance is not None and not isinstance(appearance, dict):
        raise SceneValidationError(
            f"{where}.appearance: expected a mapping of shading values, got {type(appearance).__name__}"
        )
    if (data["split"] == "cluttered") != bool(occluders):
        raise SceneValidationError(f"{where}.occluders: the cluttered split, and only it, has occluders")

    cam = data["camera"]
    for key in ("width", "height", "fov_deg", "radius", "mount_height", "tilt_deg", "phi0_deg"):
        _require(cam, key, f"{where}.camera")
    if not (
        isinstance(cam["width"], int) and isinstance(cam["height"], int) and cam["width"] > 0 and cam["height"] > 0
    ):
        raise SceneValidationError(f"{where}.camera: width and height must be positive integers")
    if data.get("walls", "coloured") not in WALLS:
        raise SceneValidationError(f"{where}.walls: expected one of {WALLS}, got {data['walls']!r}")
    rig = cam.get("rig", "ring")
    if rig not in RIGS:
        raise SceneValidationError(f"{where}.camera.rig: expected one of {RIGS}, got {rig!r}")
    if rig != "ring":
        poses = _require(cam, "poses", f"{where}.camera")
        views = cam.get("num_views")
        if not isinstance(poses, list) or (views is not None and len(poses) != views):
            raise SceneValidationError(f"{where}.camera.poses: expected a list of {views} poses")
        for k, pose in enumerate(poses):
            _vector(pose, len(POSE_FIELDS), f"{where}.camera.poses[{k}]")

    objects = data["objects"]
    if not isinstance(objects, list) or not objects:
        raise SceneValidationError(f"{where}.objects: expected a non-empty list")
    by_id: dict[int, dict[str, Any]] = {}
    classes: dict[int, list[int]] = {}
    for i, obj in enumerate(objects):
        at = f"{where}.objects[{i}]"
        for key in ("id", "shape", "color", "class", "position", "yaw", "size", "below", "above"):
            _require(obj, key, at)
        if obj["shape"] not in world.shape_names:
            raise SceneValidationError(
                f"{at}.shape: unknown shape {obj['shape']!r}; world {world.name!r} has {', '.join(world.shape_names)}"
            )
        if obj["color"] not in COLORS:
            raise SceneValidationError(f"{at}.color: unknown colour {obj['color']!r}; expected one of {COLORS}")
        cls = world.class_index(obj["shape"], obj["color"])
        if obj["class"] != cls:
            raise SceneValidationError(
                f"{at}.class: {obj['class']} does not match {obj['shape']}/{obj['color']} ({cls})"
            )
        if len(classes.get(cls, ())) >= per_class:
            raise SceneValidationError(
                f"{at}: duplicate class {obj['color']} {obj['shape']} (also object id "
                f"{', '.join(map(str, classes[cls]))}; the scene allows a class {times(per_class)}: max_per_class)"
            )
        classes.setdefault(cls, []).append(obj["id"])
        if not isinstance(obj["id"], int) or not 1 <= obj["id"] <= 254 or obj["id"] in by_id:
            raise SceneValidationError(f"{at}.id: ids must be unique integers in 1..254, got {obj['id']!r}")
        _vector(obj["position"], 3, f"{at}.position")
        by_id[obj["id"]] = obj

    for i, obj in enumerate(objects):
        at = f"{where}.objects[{i}]"
        below, above = obj["below"], obj["above"]
        for key, other in (("below", below), ("above", above)):
            if other is not None and other not in by_id:
                raise SceneValidationError(f"{at}.{key}: no object with id {other}")
        if below is not None:
            support = by_id[below]
            if support["above"] != obj["id"]:
                raise SceneValidationError(f"{at}.below: object {below} does not list {obj['id']} as above")
            if support["below"] is not None:
                raise SceneValidationError(f"{at}: stack higher than two (object {below} stands on {support['below']})")
            expect = np.asarray(support["position"]) + [0.0, 0.0, support["size"]]
            if not np.allclose(obj["position"], expect, atol=1e-6):
                raise SceneValidationError(f"{at}.position: a stacked object must stand on top of object {below}")
        else:
            if abs(obj["position"][2]) > 1e-6:
                raise SceneValidationError(f"{at}.position: an object with nothing below must stand on the floor")
            if area is not None:
                if max(abs(obj["position"][0]), abs(obj["position"][1])) > area + 1e-6:
                    raise SceneValidationError(
                        f"{at}.position: bottom centre {obj['position'][:2]} is outside the cluttered split's square "
                        f"of half side {area}"
                    )
            elif math.hypot(*obj["position"][:2]) > radius + 1e-6:
                raise SceneValidationError(
                    f"{at}.position: bottom centre {obj['position'][:2]} is outside the placement disc "
                    f"of radius {radius}"
                )
        if above is not None and by_id[above]["below"] != obj["id"]:
            raise SceneValidationError(f"{at}.above: object {above} does not list {obj['id']} as below")


def world_from_object(obj: SceneObject) -> np.ndarray:
    """(4, 4) transform from an object's local frame (bottom centre, yawed) to the world."""
    pose = np.eye(4)
    pose[:3, :3] = rotation_z(obj.yaw)
    pose[:3, 3] = obj.position
    return pose
