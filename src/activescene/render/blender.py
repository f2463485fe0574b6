"""High-fidelity backend: Blender's Cycles path tracer through the ``bpy`` module (optional extra).

The same scene description as the other backends becomes Blender meshes (the
rasteriser's triangles, with its smooth normals on cylinders and cones),
Principled BSDF materials of the same linear albedos, a sun lamp along the
scene's light direction with a small angular size (soft shadows), and a sky
that lights the open room (global illumination). Every view is one Cycles
render into a multilayer EXR, read back with OpenEXR:

- ``rgb`` from the Combined pass (scene-linear) through the sRGB curve;
- ``depth`` from the Z pass (planar, metres; 0 where the ray escapes);
- ``mask`` from the Object Index pass (each object's ``pass_index`` is its id).

By default each pixel is sampled at its centre only (pixel filter width
0.01), like the rasteriser, so that rgb, depth and mask line up; set
``RenderConfig.blender_filter_width`` (e.g. 1.5) for anti-aliased colour.
``solo_pixels`` (the footprint each object would have alone) is geometry, not
appearance: it comes from the exact ray caster.

``bpy`` pins ``numpy<2``; install with ``pip install 'activescene[blender]'``.
"""

from __future__ import annotations

import contextlib
import importlib.util
import math
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from activescene.errors import ConfigError
from activescene.render.appearance import refuse_appearance
from activescene.render.base import RenderConfig, RenderOutput, linear_to_srgb
from activescene.render.geometry import scene_mesh
from activescene.render.raycast import solo_pixel_counts
from activescene.scene.types import Scene
from activescene.scene.world import SKY_RGB

INSTALL_HINT = "the blender renderer needs Blender's bpy module: pip install 'activescene[blender]'"
# OpenCV camera axes (x right, y down, z forward) to Blender's (x right, y up, looking down -z).
CV_TO_BLENDER = np.diag([1.0, -1.0, -1.0, 1.0])
GPU_BACKENDS = ("OPTIX", "CUDA", "HIP", "ONEAPI", "METAL")


def check_bpy() -> None:
    """Raise the install hint if ``bpy`` or ``OpenEXR`` is missing, without importing them.

    Importing ``bpy`` puts Blender's own ``scripts/modules`` (with a pure-Python
    ``bpy`` package) on ``sys.path``; a process spawned after that would find
    that package first and fail. So the parent of rendering workers only looks.
    """
    for module in ("bpy", "OpenEXR"):
        try:
            found = importlib.util.find_spec(module) is not None
        except (ImportError, ValueError):  # e.g. sys.modules[module] is None
            found = False
        if not found:
            raise ConfigError(f"{INSTALL_HINT} (no module named {module!r})")


def _drop_blender_script_paths() -> None:
    """Forget the ``.../blender/X.Y/scripts/...`` entries a parent's ``import bpy`` left on ``sys.path``.

    ``import bpy`` adds Blender's script folders, one of which holds a pure-Python
    ``bpy`` package; a process spawned later inherits the path and would import
    that package instead of the module (``No module named '_bpy'``).
    """

    def blenders(entry: str) -> bool:
        parts = Path(entry).parts
        return "scripts" in parts and ("bpy" in parts or "blender" in parts)

    sys.path[:] = [entry for entry in sys.path if not blenders(entry)]


def import_bpy():
    """``bpy`` and ``OpenEXR``, or a ConfigError that says how to install them."""
    if "bpy" not in sys.modules:
        _drop_blender_script_paths()
    try:
        import bpy
        import OpenEXR
    except ImportError as exc:
        raise ConfigError(f"{INSTALL_HINT} ({exc})") from exc
    return bpy, OpenEXR


@contextlib.contextmanager
def quiet_stdout():
    """Silence Blender's per-render log lines, which it writes to the C-level stdout."""
    try:
        fd = os.dup(1)
    except OSError:  # no real stdout (e.g. captured by a test runner)
        yield
        return
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 1)
        try:
            yield
        finally:
            os.dup2(fd, 1)
            os.close(fd)


class BlenderRenderer:
    """Cycles on the CPU, or on a GPU device when Blender finds one (``blender_device``)."""

    check_available = staticmethod(check_bpy)
    """What ``require_backend`` calls: bpy is importable, else the install command."""

    name = "blender"

    def __init__(self, config: RenderConfig | None = None) -> None:
        self.config = config or RenderConfig(backend="blender")
        self.bpy, self.exr = import_bpy()
        self._tmp = tempfile.TemporaryDirectory(prefix="activescene-blender-")
        self.device = "CPU"

    def close(self) -> None:
        self._tmp.cleanup()

    # -- scene setup ------------------------------------------------------------------------------

    def _reset(self, scene: Scene) -> None:
        bpy, c = self.bpy, self.config
        with quiet_stdout():
            bpy.ops.wm.read_factory_settings(use_empty=True)
        sc = bpy.context.scene
        sc.render.engine = "CYCLES"
        self.device = self._pick_device(c.blender_device)
        sc.cycles.device = "GPU" if self.device != "CPU" else "CPU"
        sc.cycles.samples = c.samples
        sc.cycles.use_adaptive_sampling = False
        sc.cycles.use_denoising = c.denoise
        sc.cycles.seed = scene.seed % 2**31  # the noise pattern is a function of the scene
        sc.cycles.filter_width = c.blender_filter_width
        sc.cycles.max_bounces = c.blender_bounces
        sc.render.use_persistent_data = True
        if c.blender_threads > 0:
            sc.render.threads_mode = "FIXED"
            sc.render.threads = c.blender_threads
        cam = scene.camera
        sc.render.resolution_x, sc.render.resolution_y = cam.width, cam.height
        sc.render.resolution_percentage = 100
        sc.view_settings.view_transform = "Standard"
        settings = sc.render.image_settings
        settings.media_type = "MULTI_LAYER_IMAGE"
        settings.file_format = "OPEN_EXR_MULTILAYER"
        settings.color_depth = "32"
        settings.exr_codec = "NONE"
        layer = sc.view_layers[0]
        layer.use_pass_z = True
        layer.use_pass_object_index = True
        self._world(sc)
        self._meshes(sc, scene)
        self._sun(sc, scene)
        self._camera(sc, scene)

    def _pick_device(self, wanted: str) -> str:
        """``CPU``, or the first GPU backend Blender can use when ``wanted`` is ``auto``/``gpu``."""
        if wanted == "cpu":
            return "CPU"
        prefs = self.bpy.context.preferences.addons["cycles"].preferences
        for backend in GPU_BACKENDS:
            try:
                prefs.compute_device_type = backend
            except TypeError:  # this build has no such backend
                continue
            prefs.refresh_devices()
            gpus = [d for d in prefs.devices if d.type == backend]
            if gpus:
                for d in prefs.devices:
                    d.use = d.type == backend
                return backend
        if wanted == "gpu":
            raise ConfigError("render.blender_device: gpu asked for, but Blender found no GPU device")
        return "CPU"

    def _world(self, sc) -> None:
        """Camera rays see the sky colour; light from the sky is scaled to the rasteriser's ambient level."""
        bpy = self.bpy
        world = bpy.data.worlds.new("sky")
        sc.world = world
        tree = world.node_tree
        tree.nodes.clear()
        out = tree.nodes.new("ShaderNodeOutputWorld")
        seen = tree.nodes.new("ShaderNodeBackground")
        seen.inputs["Color"].default_value = (*SKY_RGB, 1.0)
        lighting = tree.nodes.new("ShaderNodeBackground")
        lighting.inputs["Color"].default_value = (*SKY_RGB, 1.0)
        lighting.inputs["Strength"].default_value = self.config.blender_sky_strength
        path = tree.nodes.new("ShaderNodeLightPath")
        mix = tree.nodes.new("ShaderNodeMixShader")
        tree.links.new(path.outputs["Is Camera Ray"], mix.inputs["Fac"])
        tree.links.new(lighting.outputs["Background"], mix.inputs[1])
        tree.links.new(seen.outputs["Background"], mix.inputs[2])
        tree.links.new(mix.outputs["Shader"], out.inputs["Surface"])

    def _material(self, albedo: tuple[float, float, float]):
        mat = self.bpy.data.materials.new(f"albedo {albedo}")
        tree = mat.node_tree
        tree.nodes.clear()
        out = tree.nodes.new("ShaderNodeOutputMaterial")
        bsdf = tree.nodes.new("ShaderNodeBsdfPrincipled")
        bsdf.inputs["Base Color"].default_value = (*albedo, 1.0)
        bsdf.inputs["Roughness"].default_value = self.config.blender_roughness
        tree.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
        return mat

    def _meshes(self, sc, scene: Scene) -> None:
        """One Blender object per (instance, albedo): the rasteriser's triangle soup with its normals."""
        bpy = self.bpy
        mesh = scene_mesh(scene, self.config.segments)
        keys = np.concatenate([mesh.instance[:, None], mesh.albedo], 1)
        groups, inverse = np.unique(keys, axis=0, return_inverse=True)
        materials: dict[tuple, object] = {}
        for g, key in enumerate(groups):
            idx = np.flatnonzero(inverse.reshape(-1) == g)
            positions = mesh.positions[idx].astype(np.float64)
            faces = np.arange(len(idx)).reshape(-1, 3)
            data = bpy.data.meshes.new(f"instance {int(key[0])}")
            data.from_pydata(positions.tolist(), [], faces.tolist())
            data.validate(clean_customdata=False)
            normals = mesh.normals[idx].astype(np.float64)
            corners = normals.reshape(-1, 3, 3)
            if not np.allclose(corners, corners[:, :1]):
                # Smooth (cylinders, cones): the rasteriser's normals. Flat parts keep Blender's own, because
                # Cycles flips a custom normal with the face when a ray hits its back (ConvexHull's and the
                # room's triangles are not consistently wound), which left walls unlit.
                data.normals_split_custom_set_from_vertices(normals.tolist())
            albedo = tuple(float(x) for x in key[1:])
            if albedo not in materials:
                materials[albedo] = self._material(albedo)
            data.materials.append(materials[albedo])
            obj = bpy.data.objects.new(data.name, data)
            obj.pass_index = int(key[0])
            sc.collection.objects.link(obj)

    def _sun(self, sc, scene: Scene) -> None:
        from mathutils import Vector

        bpy = self.bpy
        sun = bpy.data.lights.new("sun", "SUN")
        # The rasteriser's diffuse term is albedo * diffuse * cos; a Lambertian BSDF gives albedo * E / pi.
        sun.energy = math.pi * self.config.diffuse
        sun.angle = math.radians(self.config.blender_sun_angle_deg)
        obj = bpy.data.objects.new("sun", sun)
        # A sun shines down its local -z: point +z at the light direction (towards the sun).
        obj.rotation_mode = "QUATERNION"
        obj.rotation_quaternion = Vector(scene.light_direction).normalized().to_track_quat("Z", "Y")
        sc.collection.objects.link(obj)

    def _camera(self, sc, scene: Scene) -> None:
        bpy, cam = self.bpy, scene.camera
        K = cam.K
        data = bpy.data.cameras.new("camera")
        data.sensor_fit = "HORIZONTAL"
        data.sensor_width = 36.0
        data.lens = K[0, 0] * data.sensor_width / cam.width
        data.shift_x = (cam.width / 2 - K[0, 2]) / cam.width
        data.shift_y = (K[1, 2] - cam.height / 2) / cam.width
        sc.render.pixel_aspect_x, sc.render.pixel_aspect_y = 1.0, K[0, 0] / K[1, 1]
        data.clip_start, data.clip_end = 0.01, 100.0
        obj = bpy.data.objects.new("camera", data)
        sc.collection.objects.link(obj)
        sc.camera = obj
        self._camera_object = obj

    # -- rendering --------------------------------------------------------------------------------

    def render(self, scene: Scene) -> RenderOutput:
        from mathutils import Matrix

        refuse_appearance(scene, self.name)
        cam = scene.camera
        V, H, W = cam.num_views, cam.height, cam.width
        self._reset(scene)
        sc = self.bpy.context.scene
        rgb = np.empty((V, H, W, 3), np.uint8)
        depth = np.empty((V, H, W), np.float32)
        mask = np.empty((V, H, W), np.uint8)
        path = Path(self._tmp.name) / "view.exr"
        sc.render.filepath = str(path)
        for v, pose in enumerate(cam.cam_to_world_all()):
            self._camera_object.matrix_world = Matrix((pose @ CV_TO_BLENDER).tolist())
            with quiet_stdout():
                self.bpy.ops.render.render(write_still=True)
            rgb[v], depth[v], mask[v] = self._read(path)
        return RenderOutput(rgb=rgb, depth=depth, mask=mask, solo_pixels=solo_pixel_counts(scene))

    def _read(self, path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        channels = {}
        with self.exr.File(str(path)) as f:
            for part in f.parts:
                for name, channel in part.channels.items():
                    channels[name] = np.array(channel.pixels)

        def find(suffix: str) -> np.ndarray:
            hits = [v for k, v in channels.items() if k.endswith(suffix)]
            if not hits:
                raise RuntimeError(f"{path}: Blender wrote no {suffix!r} pass (found {sorted(channels)})")
            return hits[0]

        combined = find(".Combined")[..., :3]
        z = find("Depth.Z")
        index = find("Object Index.X")
        rgb = np.rint(linear_to_srgb(combined) * 255).astype(np.uint8)
        depth = np.where(z < 1e9, z, 0.0).astype(np.float32)
        mask = np.rint(index).astype(np.uint8)
        return rgb, depth, mask
