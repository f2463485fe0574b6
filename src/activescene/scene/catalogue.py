"""Worlds from a catalogue file: the shapes a scene's objects are drawn from, built-in or meshes (docs/world.md,
"Worlds").

A catalogue is a YAML or JSON file (a relative ``scene.catalogue`` is taken from the working folder on the
command line and from the config file's folder inside one; mesh paths from the catalogue's folder)::

    name: kitchen                  # the world's name, recorded in every scene
    shapes:
      - cube                       # a built-in shape by name (world.BUILTIN_SHAPES), its own symmetry
      - sphere
      - name: mug                  # a mesh: OBJ, PLY, STL, OFF or glTF/GLB, read with trimesh
        mesh: meshes/mug.obj       # relative to the catalogue file
        symmetry_deg: 360          # the turn about the vertical axis that brings it onto itself: null when every
                                   # turn does (no yaw, as a cone), 360 when only a whole one does (the yaw
                                   # stream answers for 60, 90 and 180 and refuses others)

Class ``k`` is shape ``k // 7`` in colour ``k % 7``, in the catalogue's order. A mesh is read z up (glTF: y up,
turned), scaled into the objects' 0.2 m cube (its longest side 0.2 m, centred over its bottom centre, resting on
z = 0) and painted in the object's colour; its own materials and textures are ignored. Each mesh's SHA-256 goes
into the scene JSON and the part's manifest, so a generate resumed after a mesh changed is refused and
``verify`` checks every scene against the manifest's record (a ``.gltf``'s separate ``.bin`` is not hashed:
prefer ``.glb``).
"""

from __future__ import annotations

import functools
import hashlib
import re
from pathlib import Path

import numpy as np

from activescene.config import read_config_file
from activescene.errors import ConfigError
from activescene.scene.world import BUILTIN_SHAPES, WORLDS, Shape, World

MESH_SUFFIXES = (".obj", ".ply", ".stl", ".off", ".gltf", ".glb")
"""Mesh files a catalogue may name (what trimesh reads without further plugins)."""
MAX_TRIANGLES = 20_000
"""Most triangles of one mesh: the exact ray caster tests every ray against every triangle of an object it may
hit, so a finer mesh is refused (decimate it first, e.g. with trimesh or Blender)."""
GLTF = (".gltf", ".glb")
"""Mesh files whose up axis is y (the glTF specification's), turned to the world's z when read; every other
format is read with z up, as Blender and most CAD tools export OBJ, PLY and STL for a z-up scene."""
FLAT = 0.01
"""A mesh thinner than this share of its longest side along an axis is refused as flat."""
MAX_SHAPES = 64
"""Most shapes in one world (64 x 7 classes)."""
NAME = re.compile(r"[a-z][a-z0-9_]{0,31}")
"""A shape's or world's name: lower case, digits and underscores, as the built-in names are."""


def resolve_world(world: str, catalogue: str | None, field: str = "scene.catalogue") -> World:
    """The world of ``scene.world`` (a preset's name) or ``scene.catalogue`` (a file; ``field`` names where it
    was given, in the error)."""
    if catalogue is not None:
        if world != "thesis":
            raise ConfigError(
                f"scene.world: {world!r} and scene.catalogue {catalogue!r} both name the world; give one "
                "(a catalogue lists built-in shapes by name too)"
            )
        path = Path(catalogue).expanduser().resolve()
        stat = path.stat() if path.is_file() else None
        if stat is None:
            raise ConfigError(f"{field}: {catalogue} is not a file")
        return _read_catalogue(str(path), stat.st_mtime_ns, stat.st_size)
    if world not in WORLDS:
        raise ConfigError(f"scene.world: unknown world {world!r}; presets: {', '.join(WORLDS)} (or scene.catalogue)")
    return WORLDS[world]


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


@functools.lru_cache(maxsize=16)
def _read_catalogue(path: str, mtime_ns: int, size: int) -> World:
    """One catalogue file read and checked (cached by path, modification time and size)."""
    where = f"catalogue {path}"
    data = read_config_file(path)
    if not isinstance(data, dict) or not data:
        raise ConfigError(f"{where}: expected a mapping with 'name' and 'shapes', got {str(data)[:80]!r}")
    unknown = sorted(set(data) - {"name", "shapes"})
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; a catalogue has 'name' and 'shapes'")
    name = data.get("name")
    if not isinstance(name, str) or not NAME.fullmatch(name) or name in WORLDS:
        raise ConfigError(
            f"{where}: name: expected lower-case letters, digits and underscores (not a preset's name), got {name!r}"
        )
    entries = data.get("shapes")
    if not isinstance(entries, list) or not 1 <= len(entries) <= MAX_SHAPES:
        raise ConfigError(f"{where}: shapes: expected a list of 1 to {MAX_SHAPES} shapes")
    shapes: list[Shape] = []
    for k, entry in enumerate(entries):
        shapes.append(_shape(entry, Path(path).parent, f"{where}: shapes[{k}]"))
    names = [s.name for s in shapes]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ConfigError(f"{where}: shapes: each name once, got {', '.join(twice)} more than once")
    return World(name, tuple(shapes))


def _shape(entry: object, folder: Path, where: str) -> Shape:
    if isinstance(entry, str):
        if entry not in BUILTIN_SHAPES:
            raise ConfigError(
                f"{where}: {entry!r} is no built-in shape ({', '.join(BUILTIN_SHAPES)}); a mesh needs name and mesh"
            )
        return Shape(entry, BUILTIN_SHAPES[entry])
    if not isinstance(entry, dict) or "name" not in entry:
        raise ConfigError(f"{where}: expected a built-in shape's name or a mapping of name, mesh and symmetry_deg")
    unknown = sorted(set(entry) - {"name", "mesh", "symmetry_deg"})
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; a shape has name, mesh and symmetry_deg")
    name = entry["name"]
    if not isinstance(name, str) or not NAME.fullmatch(name):
        raise ConfigError(f"{where}.name: expected lower-case letters, digits and underscores, got {name!r}")
    if "mesh" not in entry:
        if name not in BUILTIN_SHAPES:
            raise ConfigError(f"{where}: {name!r} is no built-in shape; give its mesh file")
        if "symmetry_deg" in entry:
            raise ConfigError(f"{where}.symmetry_deg: a built-in shape keeps its own ({BUILTIN_SHAPES[name]})")
        return Shape(name, BUILTIN_SHAPES[name])
    if name in BUILTIN_SHAPES:
        raise ConfigError(f"{where}.name: {name!r} is a built-in shape's; give the mesh another name")
    symmetry = entry.get("symmetry_deg")
    if symmetry is not None:
        if isinstance(symmetry, bool) or not isinstance(symmetry, int | float) or not 0 < symmetry <= 360:
            raise ConfigError(f"{where}.symmetry_deg: expected degrees in (0, 360] or null, got {symmetry!r}")
        if abs(360 / symmetry - round(360 / symmetry)) > 1e-6:
            raise ConfigError(f"{where}.symmetry_deg: a whole number of turns must make 360 degrees, got {symmetry}")
        symmetry = float(symmetry)
    mesh = entry["mesh"]
    if not isinstance(mesh, str) or not mesh:
        raise ConfigError(f"{where}.mesh: expected a file name, got {mesh!r}")
    path = (folder / mesh).resolve()
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise ConfigError(f"{where}.mesh: {mesh} is not one of {', '.join(MESH_SUFFIXES)}")
    if not path.is_file():
        raise ConfigError(f"{where}.mesh: {path} is not a file")
    return Shape(name, symmetry, str(path), file_sha256(path))


def load_mesh(shape: Shape, size: float) -> tuple[np.ndarray, np.ndarray]:
    """A mesh shape's (vertices (n, 3) float64, faces (m, 3) int64) in its local frame: scaled so its longest
    side is ``size``, centred over the origin, resting on z = 0. Refuses a file that changed since its world was
    made (its SHA-256), that is no triangle mesh, or that is finer than ``MAX_TRIANGLES``."""
    vertices, faces = _mesh_file(shape.mesh, shape.sha256)
    low, high = vertices.min(0), vertices.max(0)
    scale = size / float((high - low).max())
    centre = np.array([(low[0] + high[0]) / 2, (low[1] + high[1]) / 2, low[2]])
    return (vertices - centre) * scale, faces


@functools.lru_cache(maxsize=64)
def _mesh_file(path: str, sha256: str | None) -> tuple[np.ndarray, np.ndarray]:
    try:
        import trimesh
    except ImportError as exc:
        raise ConfigError(f"mesh {path}: reading meshes needs trimesh: pip install 'activescene[meshes]'") from exc
    if sha256 is not None and Path(path).is_file() and file_sha256(Path(path)) != sha256:
        raise ConfigError(f"mesh {path}: the file changed since its world was made (its SHA-256 differs)")
    try:
        mesh = trimesh.load(path, force="mesh", process=True)
    except Exception as exc:  # trimesh raises many kinds on a bad file
        raise ConfigError(f"mesh {path}: not a mesh trimesh can read ({type(exc).__name__}: {exc})"[:300]) from exc
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))), dtype=np.int64)
    vertices = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=np.float64)
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise ConfigError(f"mesh {path}: holds no triangles")
    if len(faces) > MAX_TRIANGLES:
        raise ConfigError(f"mesh {path}: {len(faces)} triangles, more than {MAX_TRIANGLES}; decimate it first")
    if Path(path).suffix.lower() in GLTF:  # glTF is y up by its specification; the world is z up
        vertices = vertices[:, [0, 2, 1]] * [1.0, -1.0, 1.0]  # a quarter turn about x: y -> z, z -> -y
    extent = np.ptp(vertices, axis=0) if np.isfinite(vertices).all() else np.zeros(3)
    if float(extent.max()) <= 0 or float(extent.min()) < FLAT * float(extent.max()):
        raise ConfigError(
            f"mesh {path}: its vertices are not finite or span no volume (extents {np.round(extent, 6).tolist()}: "
            "a flat mesh scaled into the object's cube is a sheet no camera sees edge-on)"
        )
    return vertices, faces


def check_meshes(world: World, size: float) -> None:
    """Read every mesh of ``world`` (a generate run's check before any folder is made): a file that is no mesh,
    flat, too fine or changed is refused now, not at the first scene that draws it."""
    for shape in world.shapes:
        if shape.mesh is not None:
            load_mesh(shape, size)
