"""Reference backend: an exact ray caster in NumPy over the analytic primitives.

Slow and simple on purpose: one ray through each pixel centre, intersected
with the room's planes, convex polyhedra (boxes, the hollow cube's four
boxes, the gem, the obstacle) as half-space intersections, and exact upright
cylinders and cones. The ray direction is scaled so that its camera-z
component is 1, so the ray parameter *is* the planar depth. Shading uses the
same Blinn-Phong model as the OpenGL backend with exact hard shadows (a
shadow ray per lit pixel); tests use this backend as ground truth.
"""

from __future__ import annotations

import numpy as np

from activescene.render.appearance import refuse_appearance
from activescene.render.base import RenderConfig, RenderOutput, linear_to_srgb
from activescene.render.geometry import ConvexPart, MeshPart, RoundPart, Solid, room_planes, scene_solids
from activescene.scene.types import Scene
from activescene.scene.world import SKY_RGB

EPS = 1e-9


def intersect_convex(part: ConvexPart, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Entry distance (R,) (inf on a miss) and normal (R, 3) of rays o + t d, o (R, 3) or (3,)."""
    n, e = part.planes[:, :3], part.planes[:, 3]
    denom = d @ n.T  # (R, F)
    num = -(np.atleast_2d(o) @ n.T + e)  # inside where t * denom <= num
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = num / denom
    entering = denom < -EPS
    leaving = denom > EPS
    t_enter = np.where(entering, ratio, -np.inf)
    face = t_enter.argmax(axis=1)
    t_in = t_enter.max(axis=1)
    t_out = np.where(leaving, ratio, np.inf).min(axis=1)
    parallel_out = (~entering & ~leaving & (num < 0)).any(axis=1)
    hit = (t_in <= t_out) & (t_in > EPS) & ~parallel_out
    return np.where(hit, t_in, np.inf), n[face]


def intersect_round(part: RoundPart, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest hit of rays with an upright cylinder or cone (side and caps)."""
    o = np.broadcast_to(o, d.shape)
    ox, oy, oz = o[:, 0] - part.center_xy[0], o[:, 1] - part.center_xy[1], o[:, 2] - part.base_z
    dx, dy, dz = d[:, 0], d[:, 1], d[:, 2]
    r, h = part.radius, part.height
    if part.apex:
        k2 = (r / h) ** 2
        wo = h - oz
        a = dx * dx + dy * dy - k2 * dz * dz
        b = 2 * (ox * dx + oy * dy + k2 * wo * dz)
        c = ox * ox + oy * oy - k2 * wo * wo
    else:
        a = dx * dx + dy * dy
        b = 2 * (ox * dx + oy * dy)
        c = ox * ox + oy * oy - r * r
    best = np.full(len(d), np.inf)
    normal = np.zeros_like(d)
    disc = b * b - 4 * a * c
    ok = (disc >= 0) & (np.abs(a) > EPS)
    sq = np.sqrt(np.where(ok, disc, 0.0))
    for sign in (-1.0, 1.0):
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (-b + sign * sq) / (2 * a)
        z = oz + t * dz
        valid = ok & (t > EPS) & (z >= 0) & (z <= h) & (t < best)
        best = np.where(valid, t, best)
        x, y = ox + t * dx, oy + t * dy
        rho = np.maximum(np.hypot(x, y), EPS)
        nz = (r / h) if part.apex else 0.0
        side = np.stack([x / rho, y / rho, np.full_like(x, nz)], 1)
        side /= np.linalg.norm(side, axis=1, keepdims=True)
        normal = np.where(valid[:, None], side, normal)
    caps = [(0.0, -1.0)] if part.apex else [(0.0, -1.0), (h, 1.0)]
    for zc, nz in caps:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (zc - oz) / dz
        x, y = ox + t * dx, oy + t * dy
        valid = (np.abs(dz) > EPS) & (t > EPS) & (x * x + y * y <= r * r) & (t < best)
        best = np.where(valid, t, best)
        normal = np.where(valid[:, None], np.array([0.0, 0.0, nz]), normal)
    return best, normal


MESH_CHUNK = 1 << 21
"""Ray-triangle pairs tested at once by ``intersect_mesh`` (bounds its memory)."""


def intersect_mesh(part: MeshPart, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest hit of rays with a triangle mesh (Moller-Trumbore, either side of a triangle), the rays first
    culled by the mesh's bounding box; the normal is the corners' interpolated at the hit, turned towards the
    ray, as a rasteriser shades it."""
    o = np.broadcast_to(o, d.shape)
    best = np.full(len(d), np.inf)
    normal = np.zeros_like(d)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t0, t1 = (part.low - o) * inv, (part.high - o) * inv
    near = np.nan_to_num(np.minimum(t0, t1), nan=-np.inf).max(1)
    far = np.nan_to_num(np.maximum(t0, t1), nan=np.inf).min(1)
    rays = np.flatnonzero((near <= far) & (far > EPS))
    if not len(rays):
        return best, normal
    p0 = part.corners[:, 0]
    e1, e2 = part.corners[:, 1] - p0, part.corners[:, 2] - p0
    step = max(1, MESH_CHUNK // len(p0))
    for start in range(0, len(rays), step):
        r = rays[start : start + step]
        dr, orr = d[r][:, None], o[r][:, None]  # (R, 1, 3)
        pvec = np.cross(dr, e2)  # (R, F, 3)
        det = (e1 * pvec).sum(-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv_det = 1.0 / det
            tvec = orr - p0
            u = (tvec * pvec).sum(-1) * inv_det
            qvec = np.cross(tvec, e1)
            v = (dr * qvec).sum(-1) * inv_det
            t = (e2 * qvec).sum(-1) * inv_det
            ok = (np.abs(det) > 1e-14) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > EPS)
        t = np.where(ok, t, np.inf)
        face = t.argmin(1)
        rows = np.arange(len(r))
        hit_t = t[rows, face]
        hit = np.isfinite(hit_t)
        uu, vv = u[rows, face][:, None], v[rows, face][:, None]
        n = part.normals[face]
        n = (1 - uu - vv) * n[:, 0] + uu * n[:, 1] + vv * n[:, 2]
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        n = np.where(((n * d[r]).sum(1) > 0)[:, None], -n, n)
        best[r] = np.where(hit, hit_t, np.inf)
        normal[r] = np.where(hit[:, None], n, 0.0)
    return best, normal


def intersect_solid(solid: Solid, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    best = np.full(len(d), np.inf)
    normal = np.zeros_like(d)
    for part in solid.parts:
        if isinstance(part, MeshPart):
            fn = intersect_mesh
        else:
            fn = intersect_convex if isinstance(part, ConvexPart) else intersect_round
        t, n = fn(part, o, d)
        closer = t < best
        best = np.where(closer, t, best)
        normal = np.where(closer[:, None], n, normal)
    return best, normal


def intersect_room(o: np.ndarray, d: np.ndarray, walls: str = "coloured") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest room hit: distance (R,), normal (R, 3), albedo (R, 3) (``walls``: the scene's)."""
    o = np.broadcast_to(o, d.shape)
    best = np.full(len(d), np.inf)
    normal = np.zeros_like(d)
    albedo = np.zeros_like(d)
    for plane in room_planes(walls):
        a = plane.axis
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (plane.value - o[:, a]) / d[:, a]
        p = o + t[:, None] * d
        inside = np.ones(len(d), bool)
        for axis in range(3):
            if axis != a:
                lo, hi = plane.bounds[axis]
                inside &= (p[:, axis] >= lo - 1e-9) & (p[:, axis] <= hi + 1e-9)
        valid = inside & (t > EPS) & (t < best)
        best = np.where(valid, t, best)
        normal = np.where(valid[:, None], np.asarray(plane.normal, float), normal)
        albedo = np.where(valid[:, None], np.asarray(plane.albedo), albedo)
    return best, normal, albedo


def camera_rays(cam) -> np.ndarray:
    """(H * W, 3) ray directions through the pixel centres in camera axes, camera-z component 1."""
    K = cam.K
    jj, ii = np.meshgrid(np.arange(cam.width) + 0.5, np.arange(cam.height) + 0.5)
    return np.stack([(jj - K[0, 2]) / K[0, 0], (ii - K[1, 2]) / K[1, 1], np.ones_like(jj)], -1).reshape(-1, 3)


def solo_pixel_counts(scene: Scene) -> np.ndarray:
    """(V, N) pixels each object of ``scene.objects`` covers in each view with nothing else in the scene."""
    d_cam = camera_rays(scene.camera)
    by_id = {s.instance: s for s in scene_solids(scene)}
    poses = scene.camera.cam_to_world_all()
    solo = np.zeros((len(poses), len(scene.objects)), np.int64)
    for v, pose in enumerate(poses):
        dirs = d_cam @ pose[:3, :3].T
        for k, obj in enumerate(scene.objects):
            ts, _ = intersect_solid(by_id[obj.id], pose[:3, 3], dirs)
            solo[v, k] = int(np.isfinite(ts).sum())
    return solo


class RaycastRenderer:
    """Exact reference renderer; about a second per 36-view scene at 64 x 64."""

    name = "raycast"

    def __init__(self, config: RenderConfig | None = None) -> None:
        self.config = config or RenderConfig()

    def close(self) -> None:
        pass

    def render(self, scene: Scene) -> RenderOutput:
        refuse_appearance(scene, self.name)
        cam = scene.camera
        W, H, V = cam.width, cam.height, cam.num_views
        d_cam = camera_rays(cam)
        solids = scene_solids(scene)
        slot_of = {o.id: k for k, o in enumerate(scene.objects)}
        light = np.asarray(scene.light_direction, float)
        light /= np.linalg.norm(light)
        rgb = np.empty((V, H, W, 3), np.uint8)
        depth = np.empty((V, H, W), np.float32)
        mask = np.empty((V, H, W), np.uint8)
        solo = np.zeros((V, len(scene.objects)), np.int64)
        for v, pose in enumerate(cam.cam_to_world_all()):
            origin = pose[:3, 3]
            dirs = d_cam @ pose[:3, :3].T
            t, normal, albedo = intersect_room(origin, dirs, scene.walls)
            ids = np.zeros(len(dirs), np.uint8)
            for solid in solids:
                ts, ns = intersect_solid(solid, origin, dirs)
                if solid.instance in slot_of:
                    solo[v, slot_of[solid.instance]] = int(np.isfinite(ts).sum())
                closer = ts < t
                t = np.where(closer, ts, t)
                normal = np.where(closer[:, None], ns, normal)
                albedo = np.where(closer[:, None], np.asarray(solid.albedo), albedo)
                ids = np.where(closer, solid.instance, ids)
            hit = np.isfinite(t)
            color = self._shade(origin, dirs, t, normal, albedo, hit, light, solids)
            rgb[v] = np.rint(linear_to_srgb(color) * 255).astype(np.uint8).reshape(H, W, 3)
            depth[v] = np.where(hit, t, 0.0).astype(np.float32).reshape(H, W)
            mask[v] = ids.reshape(H, W)
        return RenderOutput(rgb=rgb, depth=depth, mask=mask, solo_pixels=solo)

    def _shade(self, origin, dirs, t, normal, albedo, hit, light, solids) -> np.ndarray:
        c = self.config
        color = np.tile(np.asarray(SKY_RGB, float), (len(dirs), 1))
        idx = np.flatnonzero(hit)
        p = origin + t[idx, None] * dirs[idx]
        n = normal[idx]
        to_eye = origin - p
        to_eye /= np.linalg.norm(to_eye, axis=1, keepdims=True)
        n = np.where(((n * to_eye).sum(1) < 0)[:, None], -n, n)
        ndl = np.maximum(n @ light, 0.0)
        lit = ndl > 0
        # Shadow rays towards the sun; only walls and solids can block them.
        start = p[lit] + n[lit] * 1e-5
        ray = np.broadcast_to(light, start.shape)
        blocked = np.zeros(len(start), bool)
        for solid in solids:
            ts, _ = intersect_solid(solid, start, ray)
            blocked |= np.isfinite(ts)
        tr, _, _ = intersect_room(start, ray)
        blocked |= np.isfinite(tr)
        shadow = np.zeros(len(idx))
        shadow[np.flatnonzero(lit)] = (~blocked).astype(float)
        half = light + to_eye
        half /= np.linalg.norm(half, axis=1, keepdims=True)
        spec = np.where(lit, np.maximum((n * half).sum(1), 0.0) ** c.shininess, 0.0)
        color[idx] = (
            albedo[idx] * (c.ambient + c.diffuse * ndl * shadow)[:, None] + (c.specular * spec * shadow)[:, None]
        )
        return color
