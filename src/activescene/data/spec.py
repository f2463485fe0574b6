"""What a model takes in, as one record: the input spec.

A trained model is built for one kind of input: images of one size, one camera's field of view (the pinhole
it lifts pixels with), one depth encoding, and, unless it estimates its full pose, the ring its cameras stand
on; a model that takes odometry also expects its motion with a known error. ``InputSpec`` holds these facts.
``activescene.models.config.ModelConfig.input_spec()`` makes it from the model's config (which every
checkpoint's ``config.json`` records), and every reader of data for a model (training, evaluation, the environments, the
query API, the viewer) checks it once against the data's cameras with ``check`` or ``check_part``: one message
that names every field that differs and the model field that holds it.

A data part's cameras are read from its manifest (``config.scene.camera``, what the generator was told); a
path without one (a single shard, a manifest that records no cameras) from its first scene's JSON, which records
the same fields, and a lone scene (the query API, the viewer) from its own. The depth encoding and the
odometry error are what the clips are made with, not facts of the data, so they are not checked.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from activescene.data.read import find_manifests, load_manifest
from activescene.errors import DatasetError
from activescene.scene.config import times
from activescene.scene.world import world_of

DEPTH_SCALE = 0.2
"""Depth enters a network as tanh(DEPTH_SCALE * depth) (``data.targets.depth_to_input``): every model's default."""

MODEL_FIELDS = {
    "resolution": "model.resolution",
    "fov_deg": "model.fov_deg",
    "rig": "model.scene_map.pose_model",
    "radius": "model.scene_map.ring_radius",
    "mount_height": "model.scene_map.mount_height",
}
"""The model config field that holds each checked fact, named in the message when data differ."""


@dataclass(frozen=True)
class InputSpec:
    """The input a model is built for; None in a field: any value is accepted."""

    resolution: int | None = None
    """Image side in pixels (the data's ``camera.width`` and ``camera.height``)."""
    fov_deg: float | None = None
    """Horizontal field of view of the pinhole camera (``camera.fov_deg``; ``scene.camera.intrinsics``)."""
    rig: str | None = None
    """``ring``: every camera on the ring of ``radius`` and ``mount_height``; None: any rig (a model that
    estimates its full pose)."""
    radius: float | None = None
    """The ring's radius in metres (``camera.radius``), checked for a ``ring`` spec."""
    mount_height: float | None = None
    """The ring cameras' height in metres (``camera.mount_height``), checked for a ``ring`` spec."""
    depth_scale: float = DEPTH_SCALE
    """Depth enters the model as tanh(depth_scale * depth); not a property of the data, so never checked."""
    odometry_noise: float = 0.0
    """The error of the motion the model is told between frames (``data.clips.make_clip``; 0: none drawn)."""
    max_per_class: int = 1
    """Most objects of one class the model reads in a scene (``model.max_per_class``; 1, the thesis's world); a
    part generated with a larger ``scene.max_per_class`` is refused (docs/world.md, "Duplicates")."""
    max_objects: int | None = None
    """Object slots the model's targets hold (``model.max_objects``); a part whose generator may draw more
    (``scene.max_objects``, the cluttered split's ``scene.clutter.objects``) is refused before any work."""
    shapes: tuple[str, ...] | None = None
    """The shapes the model's class heads name, in class order (``model.world``); a scene of a world with other
    shapes, or the same in another order, is refused (docs/world.md, "Worlds"). None: any."""
    symmetries: tuple[float | None, ...] | None = None
    """Each of ``shapes``' symmetry in degrees (None: no yaw): a shape of the same name that turns onto itself
    otherwise is another shape to the yaw stream, and refused."""

    def world_differences(self, meta: dict[str, Any]) -> list[str]:
        """How the world of a scene's JSON differs from the model's (``shapes``, ``symmetries``), as a phrase, or
        nothing."""
        if self.shapes is None:
            return []
        world = world_of(meta)
        if world.shape_names != self.shapes:
            return [f"shapes {', '.join(world.shape_names)}, the model names {', '.join(self.shapes)} (model.world)"]
        have = tuple(s.symmetry_deg for s in world.shapes)
        if self.symmetries is not None and have != self.symmetries:
            k = next(i for i, (a, b) in enumerate(zip(have, self.symmetries, strict=True)) if a != b)
            return [
                f"shape {self.shapes[k]} turns onto itself every {have[k]} degrees, the model's every "
                f"{self.symmetries[k]} (model.world)"
            ]
        return []

    def differences(self, camera: dict[str, Any]) -> list[str]:
        """How cameras described as the scene JSON or the manifest does (``width``, ``height``, ``fov_deg``,
        ``rig``, ``radius``, ``mount_height``) differ from this spec, one phrase per field."""
        out = []
        width, height = camera.get("width"), camera.get("height")
        if self.resolution is not None and width is not None and (width, height) != (self.resolution,) * 2:
            out.append(
                f"images {height} x {width}, the model expects {self.resolution} x {self.resolution} "
                f"({MODEL_FIELDS['resolution']})"
            )
        have = camera.get("fov_deg")
        if self.fov_deg is not None and have is not None and abs(float(have) - self.fov_deg) > 1e-6:
            out.append(f"fov_deg {have:g}, the model was built for {self.fov_deg:g} ({MODEL_FIELDS['fov_deg']})")
        rig = camera.get("rig", "ring")
        if self.rig is not None and rig != self.rig:
            out.append(
                f"a {rig} rig, the model was built for the {self.rig} ({MODEL_FIELDS['rig']}: free reads any "
                "rig; docs/world.md)"
            )
        elif self.rig == "ring":
            for name in ("radius", "mount_height"):
                want, have = getattr(self, name), camera.get(name)
                if want is not None and have is not None and abs(float(have) - want) > 1e-6:
                    out.append(f"{name} {have:g}, the model was built for {want:g} ({MODEL_FIELDS[name]})")
        return out

    def check(self, where: str | Path, camera: dict[str, Any], meta: dict[str, Any] | None = None) -> None:
        """Refuse, in one line naming ``where``, cameras that differ from this spec, and the world of the scene JSON
        ``meta`` (when given)."""
        problems = self.differences(camera) + ([] if meta is None else self.world_differences(meta))
        if problems:
            raise DatasetError(
                f"{where}: the data do not fit the model's input: {'; '.join(problems)}. Use data "
                "made for this model or a model trained on this data."
            )

    def check_part(self, path: str | Path, first_scene: Any = None) -> None:
        """``check`` every manifest under ``path`` (its generator's camera config), and ``first_scene()``'s own
        cameras (a callable returning a ``SceneRecord``; None: nothing more to check), so a manifest edited to fit
        the model does not let scenes that do not fit through."""
        manifests = find_manifests(Path(path)) if Path(path).is_dir() else []
        records = [load_manifest(m) for m in manifests]
        for manifest, record in zip(manifests, records, strict=True):
            where = path if len(manifests) == 1 else manifest.parent
            camera = _manifest_camera(record)
            if camera is not None:
                self.check(where, camera)
            per_class = _manifest_scene(record).get("max_per_class", 1)
            if isinstance(per_class, bool) or not isinstance(per_class, int):
                raise DatasetError(
                    f"{manifest}: config.scene.max_per_class: expected a whole number, got {per_class!r:.40}"
                )
            most = _most_objects(record)
            if self.max_objects is not None and most is not None and most > self.max_objects:
                raise DatasetError(
                    f"{where}: its scenes hold up to {most} objects, more than the model's max_objects="
                    f"{self.max_objects} (model.max_objects); raise it (it changes no weight of a model that lists)"
                )
            if per_class > self.max_per_class:
                raise DatasetError(
                    f"{where}: generated with scene.max_per_class {per_class} (a class may appear "
                    f"{per_class} times in a scene); the model reads each class at most "
                    f"{times(self.max_per_class)} "
                    '(model.max_per_class; docs/world.md, "Duplicates"). Use data generated with '
                    "a bound the model takes, or train one with that model.max_per_class."
                )
        if first_scene is not None:
            record = first_scene()
            self.check(path, scene_camera(record), record.meta)


def _manifest_scene(manifest: dict[str, Any]) -> dict[str, Any]:
    """The scene config a manifest's generator was told (``config.scene``); empty if it records none."""
    config = manifest.get("config")
    scene = config.get("scene") if isinstance(config, dict) else None
    return scene if isinstance(scene, dict) else {}


def _most_objects(manifest: dict[str, Any]) -> int | None:
    """The most objects a part's generator may put in a scene (its manifest's ``config.scene``), None if it
    records none."""
    scene = _manifest_scene(manifest)
    if manifest.get("split") == "cluttered":
        objects = (scene.get("clutter") or {}).get("objects")
        most = objects[1] if isinstance(objects, list) and len(objects) == 2 else None
    else:
        most = scene.get("max_objects")
    return most if isinstance(most, int) and not isinstance(most, bool) else None


def _manifest_camera(manifest: dict[str, Any]) -> dict[str, Any] | None:
    """The camera config a manifest's generator was told (``config.scene.camera``), None if it records none."""
    camera = _manifest_scene(manifest).get("camera")
    return camera if isinstance(camera, dict) and "width" in camera else None


def scene_camera(record: Any) -> dict[str, Any]:
    """A scene's cameras as ``InputSpec.differences`` reads them: its JSON's ``camera`` (with ``rig``, ring when
    absent) and the size of its images."""
    views, height, width = record.rgb.shape[:3]
    return {**record.meta.get("camera", {}), "width": width, "height": height}
