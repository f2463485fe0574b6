"""Default backend: OpenGL 3.3 through moderngl on a headless EGL context.

Mesa's llvmpipe on a CPU, the NVIDIA EGL driver on a GPU; the same code. All
views of a scene are drawn by one instanced draw call into an atlas of tiles:
the vertex shader maps instance v through camera v and into tile v, and four
clip distances keep each triangle inside its own tile. Outputs are written
without multisampling, so depth and ids are exact per pixel centre (the GLSL
programs are in ``render/shaders.py``):

- colour (RGBA8): Blinn-Phong under a sun with a shadow map, weak ambient,
  converted to sRGB in the shader (a scene of randomised appearance adds its
  sky and floor light, exposure and gamma there and its albedo gains to the
  mesh; its pixel noise is added when the scene is read, ``render/appearance.py``);
- RG32F: planar camera depth (metres) and the instance id;
- for visible fractions, a second pass draws only the objects, without depth
  test, with MAX blending into one channel per object, so each channel holds
  the footprint the object would have alone.
"""

from __future__ import annotations

import dataclasses
import math

import moderngl
import numpy as np

from activescene.render.appearance import Appearance, scene_appearance
from activescene.render.base import RenderConfig, RenderOutput
from activescene.render.geometry import TriangleMesh, scene_mesh
from activescene.render.shaders import COVERAGE, EMPTY_FRAGMENT, SHADE, SHADOW_VERTEX, VERTEX
from activescene.scene.types import Scene
from activescene.scene.world import FLOOR_RGB, ROOM_HALF_EXTENT, SKY_RGB, WALL_HEIGHT

NEAR, FAR = 0.02, 20.0
GL_CLIP_DISTANCE0 = 0x3000
MAX_VIEWS_PER_DRAW = 128  # 96 bytes of uniforms per view within the 16 KiB UBO minimum


def _atlas_layout(width: int, height: int, views: int, max_size: int) -> tuple[int, int]:
    cols = max(1, min(math.ceil(math.sqrt(views)), max_size // width))
    rows = max(1, min(math.ceil(views / cols), max_size // height))
    return cols, rows


def light_matrix(direction: np.ndarray) -> np.ndarray:
    """Orthographic view-projection of the sun that covers the whole room."""
    back = direction / np.linalg.norm(direction)
    helper = np.array([0.0, 0.0, 1.0]) if abs(back[2]) < 0.99 else np.array([1.0, 0.0, 0.0])
    right = np.cross(helper, back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = right, up, back
    e = ROOM_HALF_EXTENT
    corners = np.array([[x, y, z, 1.0] for x in (-e, e) for y in (-e, e) for z in (0.0, WALL_HEIGHT)])
    local = corners @ view.T
    lo, hi = local[:, :3].min(0) - 0.05, local[:, :3].max(0) + 0.05
    ortho = np.eye(4)
    ortho[0, 0], ortho[0, 3] = 2 / (hi[0] - lo[0]), -(hi[0] + lo[0]) / (hi[0] - lo[0])
    ortho[1, 1], ortho[1, 3] = 2 / (hi[1] - lo[1]), -(hi[1] + lo[1]) / (hi[1] - lo[1])
    # The view looks along -back: larger local z is nearer the sun.
    ortho[2, 2], ortho[2, 3] = -2 / (hi[2] - lo[2]), (hi[2] + lo[2]) / (hi[2] - lo[2])
    return ortho @ view


class OpenGLRenderer:
    """Rasteriser on a standalone (headless) context; one per process."""

    name = "opengl"

    def __init__(self, config: RenderConfig | None = None, backend: str = "egl") -> None:
        self.config = config or RenderConfig()
        try:
            self.ctx = moderngl.create_standalone_context(backend=backend)
        except Exception as exc:  # noqa: BLE001 - the driver's own message is the useful part
            raise RuntimeError(
                "could not create a headless OpenGL (EGL) context; install Mesa's EGL/GL drivers "
                "(Debian: apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri) or run scripts/setup.sh. "
                f"Driver said: {exc}"
            ) from exc
        self.ctx.enable(moderngl.DEPTH_TEST)
        for i in range(4):
            self.ctx.enable_direct(GL_CLIP_DISTANCE0 + i)
        self.max_size = min(self.ctx.info["GL_MAX_TEXTURE_SIZE"], 8192)
        self.max_targets = min(8, self.ctx.info["GL_MAX_DRAW_BUFFERS"])
        shade = (SHADE % MAX_VIEWS_PER_DRAW).replace("shadow_texel_uv()", f"vec2({1.0 / self.config.shadow_map_size})")
        self._shade = self.ctx.program(vertex_shader=VERTEX % MAX_VIEWS_PER_DRAW, fragment_shader=shade)
        # A scene of randomised appearance is drawn by the same shader with its extra terms compiled in; the plain
        # look keeps the plain shader, so its bytes are what they always were.
        self._shade_look = self.ctx.program(
            vertex_shader=VERTEX % MAX_VIEWS_PER_DRAW,
            fragment_shader=shade.replace("#define MAXV", "#define APPEARANCE\n#define MAXV", 1),
        )
        self._coverage = self.ctx.program(vertex_shader=VERTEX % MAX_VIEWS_PER_DRAW, fragment_shader=COVERAGE)
        self._shadow = self.ctx.program(vertex_shader=SHADOW_VERTEX, fragment_shader=EMPTY_FRAGMENT)
        n = self.config.shadow_map_size
        self._shadow_depth = self.ctx.depth_texture((n, n))
        self._shadow_depth.compare_func = ""  # sample the stored depth as a plain float
        self._shadow_depth.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self._shadow_fbo = self.ctx.framebuffer(depth_attachment=self._shadow_depth)
        self._ubo = self.ctx.buffer(reserve=MAX_VIEWS_PER_DRAW * 96)
        self._targets: dict[tuple[int, int, int], dict] = {}

    def close(self) -> None:
        self.ctx.__enter__()  # free its objects in its own context; render() re-enters whichever it needs
        self.ctx.release()

    def _atlas(self, width: int, height: int, views: int) -> dict:
        key = (width, height, views)
        if key not in self._targets:
            cols, rows = _atlas_layout(width, height, min(views, MAX_VIEWS_PER_DRAW), self.max_size)
            size = (cols * width, rows * height)
            color = self.ctx.texture(size, 4, dtype="f1")
            depth_id = self.ctx.texture(size, 2, dtype="f4")
            zbuf = self.ctx.depth_texture(size)
            coverage = [self.ctx.texture(size, 4, dtype="f1") for _ in range(self.max_targets)]
            self._targets[key] = {
                "cols": cols,
                "rows": rows,
                "size": size,
                "main": self.ctx.framebuffer(color_attachments=[color, depth_id], depth_attachment=zbuf),
                "depth_id": self.ctx.framebuffer(color_attachments=[depth_id]),
                "coverage": [
                    self.ctx.framebuffer(color_attachments=coverage[: k + 1]) for k in range(self.max_targets)
                ],
            }
        return self._targets[key]

    def render(self, scene: Scene) -> RenderOutput:
        # Several renderers may live in one process; each draws in its own context.
        with self.ctx:
            return self._render(scene)

    def _render(self, scene: Scene) -> RenderOutput:
        cam = scene.camera
        W, H, V = cam.width, cam.height, cam.num_views
        K = cam.K
        N = len(scene.objects)
        look = scene_appearance(scene)
        mesh = scene_mesh(scene, self.config.segments)
        if look is not None:
            mesh = _dressed(mesh, look)
        shade = self._shade if look is None else self._shade_look
        vbo = self.ctx.buffer(mesh.interleaved().tobytes())
        shade_vao, cover_vao, shadow_vao = (
            self.ctx.vertex_array(prog, [(vbo, *_layout(prog))]) for prog in (shade, self._coverage, self._shadow)
        )

        light_dir = np.asarray(scene.light_direction, dtype=np.float64)
        light_mvp = light_matrix(light_dir)
        # Every pass sets the state it needs: the coverage pass of the last scene left blending on.
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.BLEND)
        self._shadow_fbo.use()
        self._shadow_fbo.clear(depth=1.0)
        self._shadow["light_mvp"].write(light_mvp.T.astype("f4").tobytes())
        shadow_vao.render(moderngl.TRIANGLES)

        atlas = self._atlas(W, H, V)
        cols, rows = atlas["cols"], atlas["rows"]
        AW, AH = atlas["size"]
        proj = (2 * K[0, 0] / W, 2 * K[0, 2] / W - 1, 2 * K[1, 1] / H, 1 - 2 * K[1, 2] / H)
        depth_ab = ((FAR + NEAR) / (FAR - NEAR), -2 * FAR * NEAR / (FAR - NEAR))
        for prog in (shade, self._coverage):
            prog["proj"].value = proj
            prog["depth_ab"].value = depth_ab
        shade["light_mvp"].write(light_mvp.T.astype("f4").tobytes())
        shade["light_dir"].value = tuple(light_dir / np.linalg.norm(light_dir))
        c = self.config
        if look is None:
            shade["material"].value = (c.ambient, c.diffuse, c.specular, c.shininess)
        else:
            self._set_look(shade, look, scene)
        shade["shadow_texel"].value = 6.0 / c.shadow_map_size * 1.5
        shade["shadow_map"].value = 0
        shade["Views"].binding = 0
        self._coverage["Views"].binding = 0

        rgb = np.empty((V, H, W, 3), np.uint8)
        depth = np.empty((V, H, W), np.float32)
        mask = np.empty((V, H, W), np.uint8)
        solo = np.zeros((V, N), np.int64)
        poses = cam.cam_to_world_all()
        per_pass = cols * rows
        sky = tuple(float(x) for x in _srgb(np.asarray(SKY_RGB)))
        for first in range(0, V, per_pass):
            views = list(range(first, min(V, first + per_pass)))
            self._write_views(poses[views], cols, rows, W, H, AW, AH)
            self._ubo.bind_to_uniform_block(0)
            fbo = atlas["main"]
            fbo.use()
            self.ctx.enable(moderngl.DEPTH_TEST)
            self.ctx.disable(moderngl.BLEND)
            fbo.use()
            fbo.clear(*sky, 1.0, depth=1.0)  # clears every colour attachment to the sky ...
            atlas["depth_id"].use()
            atlas["depth_id"].clear(0.0, 0.0, 0.0, 0.0)  # ... then depth 0 and id 0 where nothing is hit
            fbo.use()
            self._shadow_depth.use(location=0)
            shade_vao.render(moderngl.TRIANGLES, instances=len(views))
            color = self._read(fbo, 0, 4, "f1", np.uint8, AW, AH)[..., :3]
            did = self._read(fbo, 1, 2, "f4", np.float32, AW, AH)
            rgb[views] = self._tiles(color, views, cols, W, H)
            depth[views] = self._tiles(did[..., 0], views, cols, W, H)
            mask[views] = np.rint(self._tiles(did[..., 1], views, cols, W, H)).astype(np.uint8)
            # Footprints alone: groups of up to 4 * max_targets objects per draw.
            self.ctx.disable(moderngl.DEPTH_TEST)
            self.ctx.enable(moderngl.BLEND)
            self.ctx.blend_func = moderngl.ONE, moderngl.ONE
            self.ctx.blend_equation = moderngl.MAX
            group = 4 * self.max_targets
            for g in range(0, N, group):
                slots = list(range(g, min(N, g + group)))
                n_targets = math.ceil(len(slots) / 4)
                cfbo = atlas["coverage"][n_targets - 1]
                cfbo.use()
                cfbo.clear(0.0, 0.0, 0.0, 0.0)
                self._coverage["first_slot"].value = g
                start = mesh.object_ranges[slots[0]][0]
                end = sum(mesh.object_ranges[slots[-1]])
                cover_vao.render(moderngl.TRIANGLES, vertices=end - start, first=start, instances=len(views))
                for t in range(n_targets):
                    cov = self._read(cfbo, t, 4, "f1", np.uint8, AW, AH)
                    tiles = cov.reshape(rows, H, cols, W, 4)
                    # Channels hold 0 or 255; summing the bytes avoids a boolean copy of the atlas.
                    counts = tiles.sum(axis=(1, 3), dtype=np.int64).reshape(rows * cols, 4)[: len(views)] // 255
                    k = slots[4 * t : 4 * t + 4]
                    solo[views[0] : views[-1] + 1, k] = counts[:, : len(k)]
            self.ctx.disable(moderngl.BLEND)
            self.ctx.blend_equation = moderngl.FUNC_ADD
        for vao in (shade_vao, cover_vao, shadow_vao):
            vao.release()
        vbo.release()
        return RenderOutput(rgb=rgb, depth=depth, mask=mask, solo_pixels=solo)

    def _set_look(self, shade: moderngl.Program, look: Appearance, scene: Scene) -> None:
        c = self.config
        shade["material"].value = (
            c.ambient * look.ambient,
            c.diffuse,
            c.specular * look.specular,
            c.shininess * look.shininess,
        )
        colour = np.asarray(look.sun_colour)
        shade["sun_rgb"].value = tuple(c.diffuse * look.sun * colour)
        shade["sun_colour"].value = tuple(colour)
        shade["sky_rgb"].value = tuple(look.sky * np.asarray(SKY_RGB))
        shade["bounce_rgb"].value = tuple(look.bounce * np.asarray(FLOOR_RGB) * np.asarray(look.room_albedo))
        shade["blur"].value = look.shadow_blur
        shade["exposure"].value = look.exposure
        shade["gamma"].value = look.gamma
        # What a reflected ray sees: the sky's colour above the horizon, below it the floor as lit by the ambient,
        # the sky and the sun (its shadows aside).
        sun_z = max(scene.light_direction[2] / float(np.linalg.norm(scene.light_direction)), 0.0)
        floor = np.asarray(FLOOR_RGB) * np.asarray(look.room_albedo)
        lit = c.ambient * look.ambient + look.sky * np.asarray(SKY_RGB) + c.diffuse * look.sun * sun_z * colour
        shade["reflection"].value = look.reflection
        shade["sky_seen"].value = tuple(float(x) for x in SKY_RGB)
        shade["floor_seen"].value = tuple(float(x) for x in floor * lit)

    def _write_views(self, poses: np.ndarray, cols: int, rows: int, W: int, H: int, AW: int, AH: int) -> None:
        data = np.zeros(MAX_VIEWS_PER_DRAW * 24, np.float32)
        n = len(poses)
        w2c = np.linalg.inv(poses)
        # std140 mat4 is column-major: store the transpose row by row.
        data[: n * 16] = np.transpose(w2c, (0, 2, 1)).reshape(-1)
        tiles = np.zeros((n, 4))
        for k in range(n):
            r, c = divmod(k, cols)
            ox, oy = c * W, AH - (r + 1) * H  # GL's origin is the bottom-left corner
            tiles[k] = (W / AW, (2 * ox + W) / AW - 1, H / AH, (2 * oy + H) / AH - 1)
        base = MAX_VIEWS_PER_DRAW * 16
        data[base : base + n * 4] = tiles.reshape(-1)
        base2 = MAX_VIEWS_PER_DRAW * 20
        pos = np.concatenate([poses[:, :3, 3], np.ones((n, 1))], 1)
        data[base2 : base2 + n * 4] = pos.reshape(-1)
        self._ubo.write(data.tobytes())

    @staticmethod
    def _read(fbo, attachment: int, comps: int, dtype: str, np_dtype, AW: int, AH: int) -> np.ndarray:
        raw = fbo.read(components=comps, attachment=attachment, dtype=dtype)
        return np.frombuffer(raw, np_dtype).reshape(AH, AW, comps)[::-1]

    @staticmethod
    def _tiles(image: np.ndarray, views: list[int], cols: int, W: int, H: int) -> np.ndarray:
        """(n, H, W, ...) views out of an atlas (rows * H, cols * W, ...), row-major tile order."""
        rows = image.shape[0] // H
        tiles = image.reshape(rows, H, cols, W, *image.shape[2:]).swapaxes(1, 2)
        return tiles.reshape(rows * cols, H, W, *image.shape[2:])[: len(views)]


_ATTRIBUTES = (("in_pos", 3), ("in_normal", 3), ("in_albedo", 3), ("in_id", 1), ("in_slot", 1))


def _layout(program: moderngl.Program) -> tuple[str, ...]:
    """Buffer format of the interleaved mesh, skipping attributes the linker dropped."""
    parts, names = [], []
    for name, n in _ATTRIBUTES:
        if name in program:
            parts.append(f"{n}f")
            names.append(name)
        else:
            parts.append(f"{4 * n}x")
    return (" ".join(parts), *names)


def _dressed(mesh: TriangleMesh, look: Appearance) -> TriangleMesh:
    """The mesh with each object's albedo, and the room's and boxes', times the scene's gains."""
    gains = np.tile(np.asarray(look.room_albedo, np.float32), (len(mesh.albedo), 1))
    for k, (first, count) in enumerate(mesh.object_ranges):
        gains[first : first + count] = look.object_albedo[k]
    return dataclasses.replace(mesh, albedo=np.clip(mesh.albedo * gains, 0.0, 1.0).astype(np.float32))


def _srgb(c: np.ndarray) -> np.ndarray:
    from activescene.render.base import linear_to_srgb

    return linear_to_srgb(c)
