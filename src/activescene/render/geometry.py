"""Geometry of everything in a scene, shared by all backends.

Each solid is a list of parts in world coordinates: ``ConvexPart`` (a convex
polyhedron, kept both as triangles and as half-spaces; SciPy's ``ConvexHull``
gives both), ``RoundPart`` (an upright cylinder or cone, exact for the ray
caster, tessellated for rasterisers), or ``MeshPart`` (triangles with a normal
at each corner: the sphere, the torus and every mesh file of a catalogue, the
same triangles for every backend). The room is a floor and four inward
walls. Colours are linear RGB; ``instance`` is the mask id.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import ConvexHull

from activescene.scene.catalogue import load_mesh
from activescene.scene.types import Scene, SceneObject, world_from_object
from activescene.scene.world import (
    COLOR_RGB,
    DIAMOND_BELT_RADIUS,
    DIAMOND_BELT_Z,
    DIAMOND_TIP_RADIUS,
    FLOOR_RGB,
    HOLLOW_WALL,
    MASK_OBSTACLE,
    MASK_ROOM,
    OBSTACLE_RGB,
    ROOM_HALF_EXTENT,
    THESIS,
    UNIFORM_WALL_RGB,
    WALL_HEIGHT,
    WALL_RGB,
    World,
)


@dataclass(frozen=True)
class ConvexPart:
    """Convex polyhedron: half-spaces ``planes @ [x, 1] <= 0`` (unit outward normals)."""

    vertices: np.ndarray  # (n, 3)
    triangles: np.ndarray  # (t, 3) vertex indices
    planes: np.ndarray  # (f, 4): normal xyz, offset


@dataclass(frozen=True)
class RoundPart:
    """Upright cylinder (``apex`` False) or cone with its base disc at ``base_z``."""

    center_xy: tuple[float, float]
    base_z: float
    radius: float
    height: float
    apex: bool


@dataclass(frozen=True)
class MeshPart:
    """Triangles ``corners`` (t, 3, 3) with a unit normal at each corner ``normals`` (t, 3, 3), interpolated across
    a triangle by every backend, and their bounding box ``low``, ``high`` (3,) for the ray caster."""

    corners: np.ndarray
    normals: np.ndarray
    low: np.ndarray
    high: np.ndarray


def mesh_part(corners: np.ndarray, normals: np.ndarray) -> MeshPart:
    flat = corners.reshape(-1, 3)
    return MeshPart(corners, normals, flat.min(0), flat.max(0))


@dataclass(frozen=True)
class Solid:
    instance: int
    albedo: tuple[float, float, float]
    parts: list[ConvexPart | RoundPart | MeshPart] = field(default_factory=list)


def convex_part(vertices: np.ndarray) -> ConvexPart:
    hull = ConvexHull(vertices)
    # Orient every triangle counter-clockwise seen from outside.
    tris = hull.simplices.copy()
    v = vertices
    normals = np.cross(v[tris[:, 1]] - v[tris[:, 0]], v[tris[:, 2]] - v[tris[:, 0]])
    flip = (normals * hull.equations[:, :3]).sum(1) < 0
    tris[flip] = tris[flip][:, ::-1]
    # Coplanar facets repeat a plane; the ray caster needs each plane once.
    _, first = np.unique(np.round(hull.equations, 9), axis=0, return_index=True)
    return ConvexPart(vertices=vertices, triangles=tris, planes=hull.equations[np.sort(first)].copy())


def box_vertices(center: np.ndarray, half: np.ndarray) -> np.ndarray:
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
    return center + signs * half


SPHERE_SEGMENTS = (32, 16)
"""Facets of the sphere around and from pole to pole."""
TORUS_RADII = (0.07, 0.03)
"""The torus's ring radius and tube radius for the 0.2 m object: it stands on its rim, its axis along its local
x axis (so a half turn brings it onto itself), 0.2 m tall and wide and 0.06 m thick."""
TORUS_SEGMENTS = (32, 12)
"""Facets of the torus around its ring and around its tube."""


def _grid_triangles(points: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two triangles per cell of a (rows, cols, 3) grid of points and normals, the last column closing onto the
    first: (t, 3, 3) corners and normals, counter-clockwise seen along the normals."""
    a, b = points, np.roll(points, -1, axis=1)
    na, nb = normals, np.roll(normals, -1, axis=1)
    c, d = a[1:], b[1:]
    nc, nd = na[1:], nb[1:]
    a, b, na, nb = a[:-1], b[:-1], na[:-1], nb[:-1]
    corners = np.concatenate([np.stack([a, b, d], -2), np.stack([a, d, c], -2)]).reshape(-1, 3, 3)
    normals = np.concatenate([np.stack([na, nb, nd], -2), np.stack([na, nd, nc], -2)]).reshape(-1, 3, 3)
    return corners, normals


def sphere_triangles(size: float) -> tuple[np.ndarray, np.ndarray]:
    """A sphere filling the object's cube, resting on z = 0: (t, 3, 3) corners and normals."""
    around, poles = SPHERE_SEGMENTS
    theta = np.linspace(0.0, math.pi, poles + 1)[:, None]  # from the south pole up
    phi = (np.arange(around) * 2 * math.pi / around)[None, :]
    normal = np.stack(np.broadcast_arrays(np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), -np.cos(theta)), -1)
    corners, normals = _grid_triangles(normal * size / 2 + [0.0, 0.0, size / 2], normal)
    keep = np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1) > 1e-12
    return corners[keep], normals[keep]  # the poles' cells are triangles: their second halves have no area


def torus_triangles(size: float) -> tuple[np.ndarray, np.ndarray]:
    """The standing torus (``TORUS_RADII``): (t, 3, 3) corners and normals."""
    s = size / 0.2
    ring, tube = TORUS_RADII[0] * s, TORUS_RADII[1] * s
    around, section = TORUS_SEGMENTS
    u = (np.arange(around + 1) * 2 * math.pi / around)[:, None]  # around the ring, in the y-z plane
    v = (np.arange(section) * 2 * math.pi / section)[None, :]  # around the tube
    radial = np.stack(np.broadcast_arrays(np.zeros_like(u), np.cos(u), np.sin(u)), -1)  # (around + 1, 1, 3)
    axis = np.array([1.0, 0.0, 0.0])
    normal = np.cos(v)[..., None] * radial + np.sin(v)[..., None] * axis
    centre = radial * ring + [0.0, 0.0, ring + tube]
    points = centre + tube * normal
    corners, normals = _grid_triangles(points.swapaxes(0, 1), normal.swapaxes(0, 1))
    return corners, normals


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(n, 3) unit normals at a mesh's vertices: the area-weighted mean of its faces' normals."""
    face = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    out = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(out, faces[:, k], face)
    length = np.linalg.norm(out, axis=1, keepdims=True)
    return np.where(length > 0, out / np.maximum(length, 1e-300), [0.0, 0.0, 1.0])


def local_parts(shape: str, size: float, world: World = THESIS) -> list[tuple[str, np.ndarray | tuple]]:
    """Parts of a shape of ``world`` in its local frame (bottom centre at the origin), before yaw."""
    found = world.shape(shape) if shape in world.shape_names else None
    if found is not None and found.mesh is not None:
        vertices, faces = load_mesh(found, size)
        return [("mesh", (vertices[faces], vertex_normals(vertices, faces)[faces]))]
    s = size / 0.2  # every figure below is for the 0.2 m object
    h = 0.1 * s
    if shape == "cube":
        return [("convex", box_vertices(np.array([0, 0, h]), np.array([h, h, h])))]
    if shape == "hollow_cube":
        w = HOLLOW_WALL * s
        return [
            ("convex", box_vertices(np.array([0, 0, w / 2]), np.array([h, h, w / 2]))),
            ("convex", box_vertices(np.array([0, 0, 2 * h - w / 2]), np.array([h, h, w / 2]))),
            ("convex", box_vertices(np.array([0, h - w / 2, h]), np.array([h, w / 2, h - w]))),
            ("convex", box_vertices(np.array([0, -h + w / 2, h]), np.array([h, w / 2, h - w]))),
        ]
    if shape == "diamond":
        rings = [
            (DIAMOND_TIP_RADIUS * s, 0.0),
            (DIAMOND_BELT_RADIUS * s, DIAMOND_BELT_Z[0] * s),
            (DIAMOND_BELT_RADIUS * s, DIAMOND_BELT_Z[1] * s),
            (DIAMOND_TIP_RADIUS * s, 2 * h),
        ]
        angles = np.arange(6) * math.pi / 3.0
        verts = [np.stack([r * np.cos(angles), r * np.sin(angles), np.full(6, z)], 1) for r, z in rings]
        return [("convex", np.concatenate(verts))]
    if shape == "cylinder":
        return [("round", (h, 2 * h, False))]
    if shape == "cone":
        return [("round", (h, 2 * h, True))]
    if shape == "pyramid":
        base = box_vertices(np.array([0, 0, 0]), np.array([h, h, 0]))[::2]  # the four corners at z = 0
        return [("convex", np.concatenate([base, [[0.0, 0.0, 2 * h]]]))]
    if shape == "sphere":
        return [("mesh", sphere_triangles(size))]
    if shape == "torus":
        return [("mesh", torus_triangles(size))]
    raise ValueError(f"unknown shape {shape!r}")


def object_solid(obj: SceneObject, world: World = THESIS) -> Solid:
    pose = world_from_object(obj)
    parts: list[ConvexPart | RoundPart | MeshPart] = []
    for kind, data in local_parts(obj.shape, obj.size, world):
        if kind == "convex":
            parts.append(convex_part(data @ pose[:3, :3].T + pose[:3, 3]))
        elif kind == "mesh":
            corners, normals = data
            parts.append(mesh_part(corners @ pose[:3, :3].T + pose[:3, 3], normals @ pose[:3, :3].T))
        else:
            radius, height, apex = data
            parts.append(RoundPart((obj.position[0], obj.position[1]), obj.position[2], radius, height, apex))
    return Solid(instance=obj.id, albedo=COLOR_RGB[obj.color], parts=parts)


def scene_solids(scene: Scene) -> list[Solid]:
    """The obstacles (the occluded split's slab, the cluttered split's occluders) followed by the objects in id
    order."""
    solids = []
    for o in scene.obstacles:
        local = box_vertices(np.zeros(3), np.asarray(o.size) / 2.0)
        c, s = math.cos(o.yaw), math.sin(o.yaw)
        rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
        solids.append(Solid(MASK_OBSTACLE, OBSTACLE_RGB, [convex_part(local @ rot.T + np.asarray(o.center))]))
    solids.extend(object_solid(o, scene.world) for o in scene.objects)
    return solids


@dataclass(frozen=True)
class RoomPlane:
    """A rectangle of the room: points p with ``normal . p = offset`` inside ``bounds``."""

    axis: int  # the coordinate held fixed
    value: float
    normal: tuple[float, float, float]  # facing into the room
    bounds: tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
    albedo: tuple[float, float, float]


def wall_rgb(walls: str = "coloured") -> dict[str, tuple[float, float, float]]:
    """The colour of each wall (``x-``, ``x+``, ``y-``, ``y+``) for a scene's ``walls``."""
    return dict(WALL_RGB) if walls == "coloured" else dict.fromkeys(WALL_RGB, UNIFORM_WALL_RGB)


def room_planes(walls: str = "coloured") -> list[RoomPlane]:
    e, h = ROOM_HALF_EXTENT, WALL_HEIGHT
    full = (-e, e)
    rgb = wall_rgb(walls)
    return [
        RoomPlane(2, 0.0, (0, 0, 1), (full, full, (0.0, 0.0)), FLOOR_RGB),
        RoomPlane(0, -e, (1, 0, 0), ((-e, -e), full, (0.0, h)), rgb["x-"]),
        RoomPlane(0, e, (-1, 0, 0), ((e, e), full, (0.0, h)), rgb["x+"]),
        RoomPlane(1, -e, (0, 1, 0), (full, (-e, -e), (0.0, h)), rgb["y-"]),
        RoomPlane(1, e, (0, -1, 0), (full, (e, e), (0.0, h)), rgb["y+"]),
    ]


ROOM_INSTANCE = MASK_ROOM


@dataclass
class TriangleMesh:
    """Triangle soup, three vertices per triangle, for rasterisers.

    ``slot`` is the object's position in ``scene.objects`` (-1 for the room and
    obstacle); objects' vertices are contiguous and in slot order.
    """

    positions: np.ndarray  # (n, 3) float32
    normals: np.ndarray  # (n, 3) float32
    albedo: np.ndarray  # (n, 3) float32
    instance: np.ndarray  # (n,) float32
    slot: np.ndarray  # (n,) float32
    object_ranges: list[tuple[int, int]]  # first vertex and vertex count per slot

    def interleaved(self) -> np.ndarray:
        """(n, 11) float32: position, normal, albedo, instance, slot."""
        return np.concatenate(
            [self.positions, self.normals, self.albedo, self.instance[:, None], self.slot[:, None]], axis=1
        ).astype(np.float32)


def _round_triangles(part: RoundPart, segments: int) -> tuple[np.ndarray, np.ndarray]:
    theta = np.arange(segments + 1) * (2.0 * math.pi / segments)
    cx, cy = part.center_xy
    z0, z1, r = part.base_z, part.base_z + part.height, part.radius
    ring = np.stack([np.cos(theta), np.sin(theta)], 1)
    pos, nor = [], []
    a, b = ring[:-1], ring[1:]
    n_tri = len(a)

    def add(p: np.ndarray, n: np.ndarray) -> None:
        pos.append(p)
        nor.append(n)

    def xyz(xy: np.ndarray, z: float, radius: float) -> np.ndarray:
        return np.concatenate([xy * radius + (cx, cy), np.full((len(xy), 1), z)], 1)

    centre0 = np.tile([cx, cy, z0], (n_tri, 1))
    down = np.tile([0.0, 0.0, -1.0], (n_tri, 1))
    add(np.stack([centre0, xyz(b, z0, r), xyz(a, z0, r)], 1), np.stack([down] * 3, 1))
    if part.apex:
        slope = r / part.height

        def side_normal(xy: np.ndarray) -> np.ndarray:
            n = np.concatenate([xy, np.full((len(xy), 1), slope)], 1)
            return n / np.linalg.norm(n, axis=1, keepdims=True)

        mid = ring[:-1] + ring[1:]
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        apex = np.tile([cx, cy, z1], (n_tri, 1))
        add(
            np.stack([xyz(a, z0, r), xyz(b, z0, r), apex], 1),
            np.stack([side_normal(a), side_normal(b), side_normal(mid)], 1),
        )
    else:
        centre1 = np.tile([cx, cy, z1], (n_tri, 1))
        up = np.tile([0.0, 0.0, 1.0], (n_tri, 1))
        add(np.stack([centre1, xyz(a, z1, r), xyz(b, z1, r)], 1), np.stack([up] * 3, 1))
        na = np.concatenate([a, np.zeros((n_tri, 1))], 1)
        nb = np.concatenate([b, np.zeros((n_tri, 1))], 1)
        add(np.stack([xyz(a, z0, r), xyz(b, z0, r), xyz(b, z1, r)], 1), np.stack([na, nb, nb], 1))
        add(np.stack([xyz(a, z0, r), xyz(b, z1, r), xyz(a, z1, r)], 1), np.stack([na, nb, na], 1))
    return np.concatenate(pos).reshape(-1, 3), np.concatenate(nor).reshape(-1, 3)


def _convex_triangles(part: ConvexPart) -> tuple[np.ndarray, np.ndarray]:
    v = part.vertices[part.triangles]  # (t, 3, 3)
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return v.reshape(-1, 3), np.repeat(n, 3, axis=0)


def _room_triangles(plane: RoomPlane) -> tuple[np.ndarray, np.ndarray]:
    (x0, x1), (y0, y1), (z0, z1) = plane.bounds
    if plane.axis == 2:
        quad = [(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0)]
    elif plane.axis == 0:
        quad = [(x0, y0, z0), (x0, y1, z0), (x0, y1, z1), (x0, y0, z1)]
    else:
        quad = [(x0, y0, z0), (x1, y0, z0), (x1, y0, z1), (x0, y0, z1)]
    q = np.asarray(quad, dtype=np.float64)
    pos = q[[0, 1, 2, 0, 2, 3]]
    return pos, np.tile(plane.normal, (6, 1)).astype(np.float64)


def scene_mesh(scene: Scene, segments: int = 64) -> TriangleMesh:
    """Triangle soup of room, obstacle and objects; round parts use ``segments`` facets."""
    chunks: list[tuple[np.ndarray, np.ndarray, tuple[float, float, float], int, int]] = []
    for plane in room_planes(scene.walls):
        p, n = _room_triangles(plane)
        chunks.append((p, n, plane.albedo, ROOM_INSTANCE, -1))
    slot_of = {o.id: i for i, o in enumerate(scene.objects)}
    for solid in scene_solids(scene):
        slot = slot_of.get(solid.instance, -1) if solid.instance != MASK_OBSTACLE else -1
        for part in solid.parts:
            if isinstance(part, MeshPart):
                p, n = part.corners.reshape(-1, 3), part.normals.reshape(-1, 3)
            elif isinstance(part, ConvexPart):
                p, n = _convex_triangles(part)
            else:
                p, n = _round_triangles(part, segments)
            chunks.append((p, n, solid.albedo, solid.instance, slot))
    positions = np.concatenate([c[0] for c in chunks]).astype(np.float32)
    normals = np.concatenate([c[1] for c in chunks]).astype(np.float32)
    albedo = np.concatenate([np.tile(c[2], (len(c[0]), 1)) for c in chunks]).astype(np.float32)
    instance = np.concatenate([np.full(len(c[0]), c[3]) for c in chunks]).astype(np.float32)
    slot = np.concatenate([np.full(len(c[0]), c[4]) for c in chunks]).astype(np.float32)
    ranges = []
    for k in range(len(scene.objects)):
        idx = np.flatnonzero(slot == k)
        ranges.append((int(idx[0]), int(idx[-1] - idx[0] + 1)))
    return TriangleMesh(positions, normals, albedo, instance, slot, ranges)
