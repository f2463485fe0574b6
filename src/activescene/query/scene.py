"""The ``Scene`` and ``Model`` of the query API: frames perceived one at a time, questions answered from the
latest embedding (the package's front, ``activescene.query``, says how to use it)."""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import Any

import numpy as np
import torch

from activescene.data.codec import SceneRecord
from activescene.data.spec import scene_camera
from activescene.data.targets import NO_COLOR, STACK_HAS_ABOVE, STACK_HAS_BELOW, frames_to_input, odometry
from activescene.devices import resolve_device
from activescene.errors import ConfigError
from activescene.models.config import SceneMapConfig
from activescene.models.geometry import POSE_SIZE, ego_to_world
from activescene.models.model import SceneModel
from activescene.models.yaw import yaw_from_pair, yaw_pair
from activescene.query.answers import ClassAnswer, SceneObject, listing, top_classes
from activescene.scene.config import SceneConfig
from activescene.scene.world import COLORS, OBJECT_SIZE, World

OBJECT_REACH = SceneConfig().placement_radius + OBJECT_SIZE / 2
"""Metres from the room's centre within which an object's bottom centre can be (the scenes' placement disc
and half an object); ``class_at`` farther out says there is nothing."""
OBJECT_HEIGHTS = (-OBJECT_SIZE / 2, 1.5 * OBJECT_SIZE)
"""Bottom-centre heights ``class_at`` answers for: an object on the floor (0) or on another one (0.2 m), with
half an object's slack either way."""
MAX_DEPTH = 20.0
"""Depth above this many metres is refused as a unit mistake (the room's farthest point is under 6 m away)."""


def _motion_array(motion, shape: tuple[int, ...]) -> np.ndarray:
    """``motion`` as a float64 array of ``shape``, finite, or a one-line ``ConfigError`` naming what was given."""
    try:
        given = np.asarray(motion, dtype=np.float64)
    except (TypeError, ValueError):
        given = None
    if given is None or given.shape != shape or not np.isfinite(given).all() or np.asarray(motion).dtype == bool:
        raise ConfigError(
            f"motion: expected {'three' if shape == (3,) else f'{shape[0]} rows of three'} finite "
            f"numbers (dx, dy metres, dheading radians), got {motion!r}"
        )
    return given


def _check_top_k(top_k: int | None) -> None:
    if top_k is not None and (isinstance(top_k, bool) or not isinstance(top_k, int) or top_k < 1):
        raise ConfigError(f"top_k: expected a whole number >= 1 (or None), got {top_k!r}")


def _class_of(world: World, shape: str, colour: str) -> tuple[int, int]:
    """(shape index, colour index) of a class the model's ``world`` names, or a one-line error naming it."""
    if shape not in world.shape_names:
        raise ConfigError(f"shape {shape!r}: expected one of {list(world.shape_names)} (the model's world)")
    if colour not in COLORS:
        raise ConfigError(f"colour {colour!r}: expected one of {list(COLORS)}")
    return world.shape_names.index(shape), COLORS.index(colour)


class Scene:
    """What a model has seen of one scene so far; ``perceive`` one frame at a time, then ask."""

    def __init__(self, model: Model) -> None:
        self.model = model
        self._net = model.network
        self._world = model.config.world  # the classes the model names
        self._state = self._net.encoder.init_state(1, model.device)
        self._emb: torch.Tensor | None = None
        self._read: dict[str, Any] = {}  # the latest frame's map read-out and its enumerate answer, computed once
        self._tracker = None  # an odometry model's placement of the frames so far (``FrameTracker``)
        self.frames = 0
        """How many frames the scene has perceived."""

    # -- watching ---------------------------------------------------------------------------------------------
    def perceive(self, rgb: np.ndarray, depth: np.ndarray, motion=None) -> Scene:
        """Take in one view, ``rgb`` (H, W, 3) uint8 and ``depth`` (H, W) float32 metres (0 = no hit), or a
        sequence of them in order, (T, H, W, 3) and (T, H, W); H = W the model's resolution, as ``read_scenes``
        yields them. ``motion`` (3,) or (T, 3), for a model that takes odometry (``model.scene_map.odometry``): how the
        camera moved into the frame, as (dx, dy) metres in the previous view's ego frame (x right, y forward)
        and the change of heading in radians; the first frame's is not read. Returns the scene, for
        chaining."""
        rgb, depth = np.asarray(rgb), np.asarray(depth)
        if rgb.ndim == 4:
            if depth.ndim != 3 or len(depth) != len(rgb):
                raise ConfigError(
                    f"rgb {rgb.shape} is a sequence of frames; depth must be one of the same "
                    f"length, (T, H, W), got {depth.shape}"
                )
            if len(rgb) == 0:
                raise ConfigError("rgb: a sequence of no frames; pass at least one")
            motions = [None] * len(rgb) if motion is None else _motion_array(motion, (len(rgb), 3))
            for r, d, m in zip(rgb, depth, motions, strict=True):
                self.perceive(r, d, m)
            return self
        size = self.model.config.resolution
        if rgb.shape != (size, size, 3) or rgb.dtype != np.uint8:
            raise ConfigError(f"rgb: expected ({size}, {size}, 3) uint8, got {rgb.shape} {rgb.dtype}")
        if depth.shape != (size, size) or depth.dtype != np.float32:
            raise ConfigError(f"depth: expected ({size}, {size}) float32 metres, got {depth.shape} {depth.dtype}")
        if not np.isfinite(depth).all() or (depth < 0).any():
            raise ConfigError("depth: values must be finite and non-negative (metres, 0 where nothing was hit)")
        if depth.max(initial=0.0) > MAX_DEPTH:
            raise ConfigError(
                f"depth: values up to {float(depth.max()):.1f}, but depth is in metres and nothing in "
                f"the room is over {MAX_DEPTH:.0f} m away; millimetres? pass depth / 1000"
            )
        frame = frames_to_input(rgb[None], depth[None], self.model.config.depth_scale)
        place = self._placer(motion, frame)
        with torch.no_grad():
            x = torch.from_numpy(frame).to(self.model.device)
            if place is None:
                emb, self._state = self._net.encoder.step(x, self._state)
            else:
                emb, self._state = self._net.encoder.step(x, self._state, place)
        self._emb = emb[:, None]  # (1, T = 1, E)
        self._read = {}
        self.frames += 1
        return self

    def _placer(self, motion, frame: np.ndarray):
        """How an odometry model places the next frame (``SceneMapEncoder.place``: from the last frame's pose and
        variance, kept here, and ``motion``; with ``model.scene_map.register``, then matched against the earlier
        frames by the scene's own scan matcher on the ``frame``'s depth (1, 4, H, W), the network's input); None for a
        model without odometry."""
        if not self.model.config.scene_map.odometry:
            if motion is not None:
                raise ConfigError(
                    "motion: this model places each frame by its own pose estimate and takes no "
                    "motion (model.scene_map.odometry is false)"
                )
            return None
        if self.frames == 0:  # nothing moved into the first frame: a motion given is checked, not read
            if motion is not None:
                _motion_array(motion, (3,))
            step = torch.zeros(1, 3)
        elif motion is None:
            raise ConfigError(
                "this model places each frame by the camera's motion since the last one "
                "(model.scene_map.odometry): pass motion=(dx, dy, dheading)"
            )
        else:
            step = torch.tensor(_motion_array(motion, (3,)), dtype=torch.float32)[None]

        if self._tracker is None:
            from activescene.models.scene_map import FrameTracker

            self._tracker = FrameTracker(self._net.encoder, self.model.device)
        return self._tracker.placer(step, torch.from_numpy(frame))

    def perceive_record(self, record: SceneRecord, views: list[int] | np.ndarray) -> Scene:
        """Perceive the ``views`` (indices) of a dataset scene in order; returns the scene, for chaining. A model
        that takes odometry is told the true motion between them (``data.targets.odometry``). A scene of cameras the
        model was not built for (another image size, rig or field of view) is refused, as a dataset of them is."""
        if not isinstance(record, SceneRecord):
            raise ConfigError(
                f"record: expected a scene as read_scenes yields it (a SceneRecord), got {type(record).__name__}"
            )
        if isinstance(views, str | bytes) or not isinstance(views, list | tuple | range | np.ndarray):
            raise ConfigError(f"views: expected a list of view indices, got {views!r:.40}")
        self.model.config.input_spec().check(f"scene {record.key}", scene_camera(record), record.meta)
        for v in views:
            if isinstance(v, bool | np.bool_) or not isinstance(v, numbers.Integral):
                raise ConfigError(f"view {v!r:.40}: expected a whole number, the index of a view")
            if not 0 <= int(v) < record.rgb.shape[0]:
                raise ConfigError(f"view {v}: the scene has views 0..{record.rgb.shape[0] - 1}")
        views = [int(v) for v in views]
        motion = (
            odometry(record.meta, np.asarray(views)) if self.model.config.scene_map.odometry else [None] * len(views)
        )
        if self.model.config.scene_map.odometry and self.frames:  # the first of these follows the last frame perceived
            raise ConfigError(
                "perceive_record: a model with odometry needs the motion from the last frame; start a "
                "new scene (model.observe()) or call perceive with motion"
            )
        for v, m in zip(views, motion, strict=True):
            self.perceive(record.rgb[v], record.depth[v], m)
        return self

    @property
    def embedding(self) -> np.ndarray:
        """The scene embedding after the latest frame, (E,) float32."""
        return self._latest()[0, 0].cpu().numpy().astype(np.float32)

    # -- asking -----------------------------------------------------------------------------------------------
    def _latest(self) -> torch.Tensor:
        if self._emb is None:
            raise ConfigError("the scene has perceived no frame yet: call perceive(rgb, depth) first")
        return self._emb

    def _ask(self, stream: str, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        if stream not in self._net.streams:
            raise ConfigError(f"this model has no {stream} stream (it has {sorted(self._net.streams)})")
        latest = self._latest()
        if not batch and stream in self._read:  # a question without a query (enumerate), asked again
            return self._read[stream]
        with torch.no_grad():
            if "view" not in self._read:
                self._read["view"] = self._net.read(latest)
            out = self._net.streams[stream](self._read["view"], {k: v.to(self.model.device) for k, v in batch.items()})
        if not batch:
            self._read[stream] = out
        return out

    @staticmethod
    def _class_batch(classes: list[tuple[int, int]]) -> dict[str, torch.Tensor]:
        return {
            "shape": torch.tensor([[s for s, _ in classes]]),
            "color": torch.tensor([[c for _, c in classes]]),
            "valid": torch.ones(1, len(classes), dtype=torch.bool),
        }

    def objects(self) -> list[SceneObject]:
        """Every object the model lists (the enumerate stream), most confident first, until it says no more
        (has-more below ``model.list_threshold``)."""
        pred = self._ask("enumerate", {})
        more = pred["more"][0, -1].sigmoid()
        classes, listed = listing(pred, self.model.config.list_threshold)  # the model's threshold (calibrate)
        out = []
        for k in range(int(listed[0].sum())):
            index = int(classes[0, k])
            shape, colour = self._world.class_name(index)
            position = tuple(float(x) for x in pred["position"][0, -1, k])
            out.append(SceneObject(shape, colour, index, position, float(more[k])))
        return self._with_yaw(out)

    def _with_yaw(self, objects: list[SceneObject]) -> list[SceneObject]:
        """``objects`` with the yaw stream's answer at each one's place (a model with that stream; a shape with a
        symmetry period), else as they are."""
        if "yaw" not in self._net.streams or not objects:
            return objects
        points = torch.tensor([o.position for o in objects], dtype=torch.float32)
        answer = self._ask(
            "yaw", {"position": points.view(1, 1, -1, 3), "valid": torch.ones(1, len(objects), dtype=bool)}
        )["yaw"][0, -1]
        out = []
        for k, obj in enumerate(objects):
            degrees = self._world.symmetry[obj.shape]
            if degrees is not None:
                period = math.radians(degrees)
                pair = yaw_pair(answer[k], torch.tensor(period, dtype=answer.dtype))
                obj = dataclasses.replace(obj, yaw=float(yaw_from_pair(pair, period)))
            out.append(obj)
        return out

    def class_at(
        self, position: tuple[float, float, float], top_k: int | None = None
    ) -> ClassAnswer | list[ClassAnswer] | None:
        """The class of the object whose bottom centre is at ``position`` (ego frame of the latest view), or
        None where no object can stand: farther than ``OBJECT_REACH`` from the room's centre (placed with a
        ``scene_map`` model's own pose estimate; for the thesis's encoders, at (0, ring radius, 0) in every ego
        frame of the ring), or at a height outside ``OBJECT_HEIGHTS``. A model whose map covers a larger room
        than the thesis's (``scene_map.extent`` above its default, as ``cpu-small-seek``'s +-2 m for the
        cluttered split) answers anywhere on its map instead. With ``top_k``, the k most probable classes (an
        empty list where no object can stand)."""
        _check_top_k(top_k)
        try:
            point = torch.as_tensor(position, dtype=torch.float32)
        except (TypeError, ValueError, RuntimeError):
            point = torch.zeros(0)  # refused just below, naming what was given
        booleans = isinstance(position, tuple | list) and any(isinstance(v, bool | np.bool_) for v in position)
        if point.shape != (3,) or not torch.isfinite(point).all() or booleans or np.asarray(position).dtype == bool:
            raise ConfigError(f"position: expected three finite numbers (x, y, z) in metres, got {position!r}")
        x, y, z = (float(v) for v in point)
        extent = self.model.config.scene_map.extent
        if self._net.encoder.embedding_kind == "map":
            room = self.to_room((x, y, z))[:2]
            outside = (
                max(abs(room[0]), abs(room[1])) > extent
                if extent > SceneMapConfig().extent
                else float(np.hypot(*room)) > OBJECT_REACH
            )
        else:
            outside = float(np.hypot(x, y - self.model.config.scene_map.ring_radius)) > OBJECT_REACH
        if outside or not OBJECT_HEIGHTS[0] <= z <= OBJECT_HEIGHTS[1]:
            return [] if top_k else None
        pred = self._ask(
            "position_to_class", {"position": point.view(1, 1, 1, 3), "valid": torch.ones(1, 1, dtype=bool)}
        )
        top = top_classes(pred["color"][0, -1, 0], pred["shape"][0, -1, 0], top_k or 1, self._world)
        return top if top_k else top[0]

    def pixel_class(self, u: float, v: float, top_k: int | None = None) -> ClassAnswer | list[ClassAnswer]:
        """The class of the object at pixel coordinates (u, v) of the latest view (u along columns, v down rows,
        continuous: pixel (row i, column j) covers [j, j + 1) x [i, i + 1)); with ``top_k``, the k most
        probable classes."""
        _check_top_k(top_k)
        size = self.model.config.resolution
        if not all(isinstance(x, numbers.Real) and not isinstance(x, bool | np.bool_) for x in (u, v)):
            raise ConfigError(f"pixel ({u!r:.40}, {v!r:.40}): expected two numbers (u along columns, v down rows)")
        if not (0 <= u < size and 0 <= v < size):
            raise ConfigError(f"pixel ({u}, {v}): outside the {size} x {size} view")
        pixel = torch.tensor([[[[u / size, v / size]]]], dtype=torch.float32)
        pred = self._ask(
            "pixel_to_class",
            {"pixel": pixel, "pixel_valid": torch.ones(1, 1, 1, dtype=bool), "valid": torch.ones(1, 1, dtype=bool)},
        )
        top = top_classes(pred["color"][0, -1, 0], pred["shape"][0, -1, 0], top_k or 1, self._world)
        return top if top_k else top[0]

    def positions_of(self, shape: str, colour: str) -> list[SceneObject]:
        """Every object of this class the model lists (``objects``), most confident first, each with its own
        place: the answer for a class a scene may hold more than once (``scene.max_per_class``, docs/world.md
        "Duplicates"); an empty list when none is listed. Needs the enumerate stream."""
        _class_of(self._world, shape, colour)
        if "enumerate" not in self._net.streams:
            raise ConfigError("positions_of: this model has no enumerate stream, which lists each object")
        index = self._world.class_index(shape, colour)
        return [o for o in self.objects() if o.class_index == index]

    def position_of(self, shape: str, colour: str, listed_only: bool = True) -> SceneObject | None:
        """Where the model places the object of this class, with the confidence of its listing; None when the
        model's ``objects`` does not list the class (the scene holds none, as far as the model can tell). With
        ``listed_only=False`` (or a model without the enumerate stream) the place is given for any class, with
        confidence 0 where it is not listed. The class -> position stream answers one place per class: in a
        scene that holds the class more than once, ``positions_of`` gives each listed one."""
        s, c = _class_of(self._world, shape, colour)
        index = self._world.class_index(shape, colour)
        listed = {o.class_index: o.confidence for o in self.objects()} if "enumerate" in self._net.streams else None
        if listed_only and listed is not None and index not in listed:
            return None
        pred = self._ask("class_to_position", self._class_batch([(s, c)]))
        position = tuple(float(x) for x in pred["position"][0, -1, 0])
        return SceneObject(shape, colour, index, position, (listed or {}).get(index, 0.0))

    def ask(self, head) -> int:
        """The answer of a few-shot head (``activescene.few_shot`` or ``load_head``) about this scene: its label,
        an integer in ``0..classes - 1`` (for ``contains-red``: 1 if the model sees a red object)."""
        if not callable(getattr(head, "predict", None)) or not hasattr(head, "task"):
            raise ConfigError(f"ask: expected a few-shot head (activescene.few_shot or load_head), got {head!r:.80}")
        return int(head.predict(self._net, self._latest()[:, 0])[0])

    # -- where the camera is ----------------------------------------------------------------------------------
    def pose(self) -> dict[str, float]:
        """The model's own estimate of the latest view's camera pose, in the room frame as the scene JSON gives
        it (docs/world.md): ``azimuth_deg`` (where the camera stands about the room's centre), ``x``, ``y`` (its
        foot point, metres), ``height``, ``heading_deg`` (the way it faces) and ``tilt_deg``. A ``ring`` pose
        model places its estimate on its ring. ``scene_map`` models only (the thesis's encoders keep no pose)."""
        if self._net.encoder.embedding_kind != "map":
            raise ConfigError(f"pose: a {self.model.config.encoder} model keeps no pose estimate (scene_map does)")
        ch, sh, x, y, height, tilt = (float(v) for v in self._latest()[0, 0, -POSE_SIZE:])
        return {
            "azimuth_deg": float(np.degrees(np.arctan2(y, x))) % 360.0,
            "x": x,
            "y": y,
            "height": height,
            "heading_deg": float(np.degrees(np.arctan2(sh, ch))) % 360.0,
            "tilt_deg": float(np.degrees(tilt)),
        }

    def to_room(self, position) -> tuple[float, float, float]:
        """A point (x, y, z) in the latest view's ego frame to the room frame (origin at the room's centre on
        the floor, z up), from the model's own pose estimate (``pose``), as a robot without ground truth has
        it; ``ego_to_room`` does it with a known pose."""
        try:
            point = np.asarray(position, dtype=np.float64)
        except (TypeError, ValueError):
            point = np.empty(0)
        if point.shape != (3,) or not np.isfinite(point).all() or np.asarray(position).dtype == bool:
            raise ConfigError(f"position: expected three finite numbers (x, y, z) in metres, got {position!r}")
        if self._net.encoder.embedding_kind != "map":
            raise ConfigError(f"to_room: a {self.model.config.encoder} model keeps no pose estimate (scene_map does)")
        pose = self._latest()[0, 0, -POSE_SIZE:].double()
        xy = ego_to_world(torch.tensor(point[:2]), pose)
        return float(xy[0]), float(xy[1]), float(point[2])

    def _neighbour(self, obj: SceneObject | tuple[str, str], wanted: int) -> SceneObject | None:
        shape, colour = _shape_and_colour(obj)
        s, c = _class_of(self._world, shape, colour)
        batch = self._class_batch([(s, c)])
        stack = self._ask("stacking", batch)["stack"][0, -1, 0].softmax(-1)
        if int(stack.argmax()) != wanted:
            return None
        pred = self._ask("neighbour_class", batch)
        pc, ps = pred["color"][0, -1, 0].softmax(-1), pred["shape"][0, -1, 0].softmax(-1)
        none = self._world.num_shapes  # the shape label that means "no neighbour"
        pc, ps = pc[:NO_COLOR] / pc[:NO_COLOR].sum(), ps[:none] / ps[:none].sum()  # there is one: which?
        nc, ns = int(pc.argmax()), int(ps.argmax())
        other = self.position_of(self._world.shape_names[ns], COLORS[nc], listed_only=False)
        confidence = float(stack[wanted] * pc[nc] * ps[ns])
        return SceneObject(other.shape, other.colour, other.class_index, other.position, confidence)

    def above(self, obj: SceneObject | tuple[str, str]) -> SceneObject | None:
        """The object standing on ``obj`` (a ``SceneObject`` or (shape, colour)), or None if the model says none."""
        return self._neighbour(obj, STACK_HAS_ABOVE)

    def below(self, obj: SceneObject | tuple[str, str]) -> SceneObject | None:
        """The object ``obj`` stands on, or None if the model says it stands on the floor."""
        return self._neighbour(obj, STACK_HAS_BELOW)

    def neighbour(self, obj: SceneObject | tuple[str, str]) -> ClassAnswer | None:
        """The class of the object directly on or under ``obj``, or None if the model says there is none."""
        shape, colour = _shape_and_colour(obj)
        pred = self._ask("neighbour_class", self._class_batch([_class_of(self._world, shape, colour)]))
        pc, ps = pred["color"][0, -1, 0].softmax(-1), pred["shape"][0, -1, 0].softmax(-1)
        c, s = int(pc.argmax()), int(ps.argmax())
        if c == NO_COLOR or s == self._world.num_shapes:
            return None
        name = self._world.shape_names[s]
        return ClassAnswer(name, COLORS[c], self._world.class_index(name, COLORS[c]), float(pc[c] * ps[s]))


class Model:
    """A trained scene model ready for questions: ``observe()`` starts a scene."""

    def __init__(self, network: SceneModel, source: str, step: int = 0, device: str | torch.device = "cpu") -> None:
        self.network = network.eval()
        self.config = network.config
        self.source, self.step, self.device = source, step, resolve_device(device)

    def observe(self) -> Scene:
        """A fresh scene: nothing perceived yet."""
        return Scene(self)

    def __repr__(self) -> str:
        return f"Model({self.source!r}, encoder={self.config.encoder}, step={self.step})"


def _shape_and_colour(obj) -> tuple[str, str]:
    """An object of ``objects()`` or a (shape, colour) pair, as the questions about an object take it."""
    if isinstance(obj, SceneObject):
        return obj.shape, obj.colour
    if isinstance(obj, tuple | list) and len(obj) == 2 and all(isinstance(x, str) for x in obj):
        return obj[0], obj[1]
    raise ConfigError(f"object: expected one of objects() or a (shape, colour) pair, got {obj!r:.60}")
