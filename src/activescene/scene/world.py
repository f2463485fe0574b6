"""Fixed facts of the world (docs/world.md): room, palette, shapes, sizes.

Everything here is constant across scenes; the per-scene draws live in
``sample.py``. Colours are linear RGB.
"""

from __future__ import annotations

from dataclasses import dataclass

SHAPES: tuple[str, ...] = ("cube", "hollow_cube", "diamond", "cone", "cylinder")
"""The thesis's five shapes, in class order (``class_index``): the shapes of the default world, ``THESIS``."""
COLORS: tuple[str, ...] = ("red", "green", "blue", "yellow", "white", "grey", "purple")
NUM_CLASSES = len(SHAPES) * len(COLORS)

COLOR_RGB: dict[str, tuple[float, float, float]] = {
    "red": (1.0, 0.0, 0.0),
    "green": (0.0, 1.0, 0.0),
    "blue": (0.0, 0.0, 1.0),
    "yellow": (1.0, 1.0, 0.0),
    "white": (1.0, 1.0, 1.0),
    "grey": (0.15, 0.15, 0.15),
    "purple": (1.0, 0.0, 1.0),
}

YAW_SYMMETRY_DEG: dict[str, float | None] = {
    "cube": 90.0,
    "hollow_cube": 180.0,
    "diamond": 60.0,
    "cone": None,
    "cylinder": None,
}
"""The turn about its vertical axis that brings each shape onto itself: its yaw is defined only modulo this
(None: any turn does, so it has no yaw to ask about). The hollow cube's open axis is its local x axis, the
diamond's vertices lie every 60 degrees."""

OBJECT_SIZE = 0.2
"""Edge of every object's bounding cube, metres."""

ROOM_HALF_EXTENT = 3.0
"""The floor is the square [-3, 3] x [-3, 3] at z = 0."""
WALL_HEIGHT = 1.5
FLOOR_RGB = (0.061, 0.054, 0.057)
WALL_RGB: dict[str, tuple[float, float, float]] = {
    "x-": (0.8, 0.376, 0.0),  # orange
    "x+": (0.8, 0.004, 0.0),  # red
    "y-": (0.0, 0.115, 0.8),  # blue
    "y+": (0.055, 0.8, 0.003),  # green
}
UNIFORM_WALL_RGB = (0.45, 0.45, 0.45)
"""Every wall's colour with ``scene.walls: uniform`` (a grey no object has)."""
WALLS = ("coloured", "uniform")
"""``scene.walls``: four walls of four colours (the thesis's), or all one grey."""
OBSTACLE_RGB = (1.0, 1.0, 1.0)
SKY_RGB = (0.55, 0.65, 0.8)
"""Colour of rays that leave the room over the walls (depth 0, mask 0)."""

# Hollow cube: a square tube open along the object's local x axis.
HOLLOW_WALL = 0.02
# Diamond: hexagonal gem; small hexagons at the bottom and top, a wide belt.
DIAMOND_TIP_RADIUS = 0.03
DIAMOND_BELT_RADIUS = 0.1
DIAMOND_BELT_Z = (0.2 / 3.0, 0.4 / 3.0)

MASK_ROOM = 0
MASK_OBSTACLE = 255


EXTRA_SHAPES: dict[str, float | None] = {"sphere": None, "torus": 180.0, "pyramid": 90.0}
"""The procedural shapes beside the thesis's five (docs/world.md, "Worlds"), with their symmetry as in
``YAW_SYMMETRY_DEG``: a sphere of the object's size; a torus standing on its rim (a ring of tube radius 0.03 m
round a circle of 0.07 m, its axis along its local x axis, so a half turn brings it onto itself, as the hollow
cube); a square pyramid on its base."""
BUILTIN_SHAPES: dict[str, float | None] = {**YAW_SYMMETRY_DEG, **EXTRA_SHAPES}
"""Every shape the renderers make without a mesh file, and its symmetry."""


@dataclass(frozen=True)
class Shape:
    """One shape of a world: its class name, the turn that brings it onto itself (``YAW_SYMMETRY_DEG``; None:
    every turn, no yaw to ask), and for a mesh shape the file (an absolute path) and its SHA-256."""

    name: str
    symmetry_deg: float | None
    mesh: str | None = None
    sha256: str | None = None

    def to_dict(self) -> dict:
        out: dict = {"name": self.name, "symmetry_deg": self.symmetry_deg}
        if self.mesh is not None:
            out.update(mesh=self.mesh, sha256=self.sha256)
        return out


@dataclass(frozen=True)
class World:
    """The shapes a scene's objects are drawn from, in class order, and the seven colours: class ``k`` is shape
    ``k // 7`` in colour ``k % 7`` (``class_index``). ``THESIS`` (the five primitives) is the default; a world's
    first shapes may be another world's (``EXTENDED`` begins with the thesis's five), so their classes keep their
    ids. A catalogue file (``scene.catalogue``) makes one with meshes (``activescene.scene.catalogue``)."""

    name: str
    shapes: tuple[Shape, ...]

    @property
    def shape_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.shapes)

    @property
    def num_shapes(self) -> int:
        return len(self.shapes)

    @property
    def num_classes(self) -> int:
        return len(self.shapes) * len(COLORS)

    @property
    def symmetry(self) -> dict[str, float | None]:
        """Shape name -> its symmetry in degrees (None: no yaw)."""
        return {s.name: s.symmetry_deg for s in self.shapes}

    def shape(self, name: str) -> Shape:
        for s in self.shapes:
            if s.name == name:
                return s
        raise KeyError(f"world {self.name!r} has no shape {name!r}; its shapes: {', '.join(self.shape_names)}")

    def class_index(self, shape: str, color: str) -> int:
        """Class id of a (shape, colour) pair: ``shape_idx * 7 + color_idx``."""
        return self.shape_names.index(shape) * len(COLORS) + COLORS.index(color)

    def class_name(self, index: int) -> tuple[str, str]:
        """(shape, colour) of a class id."""
        if not 0 <= index < self.num_classes:
            raise ValueError(f"class index {index} outside [0, {self.num_classes}) of world {self.name!r}")
        return self.shapes[index // len(COLORS)].name, COLORS[index % len(COLORS)]

    def to_dict(self) -> dict:
        return {"name": self.name, "shapes": [s.to_dict() for s in self.shapes]}

    def summary(self) -> str:
        """The world in one phrase, as ``train --print-config`` shows it."""
        return f"{self.name} ({', '.join(self.shape_names)}; {self.num_classes} classes)"

    @classmethod
    def from_dict(cls, data: dict) -> World:
        """A world as ``to_dict`` wrote it (a scene's JSON, a model's config); ``KeyError``/``TypeError`` on a
        malformed one (the readers name the file)."""
        shapes = tuple(
            Shape(
                str(s["name"]),
                None if s["symmetry_deg"] is None else float(s["symmetry_deg"]),
                s.get("mesh"),
                s.get("sha256"),
            )
            for s in data["shapes"]
        )
        return cls(str(data["name"]), shapes)


THESIS = World("thesis", tuple(Shape(name, YAW_SYMMETRY_DEG[name]) for name in SHAPES))
"""The thesis's world: its five primitives in seven colours, 35 classes."""
EXTENDED = World("extended", THESIS.shapes + tuple(Shape(n, d) for n, d in EXTRA_SHAPES.items()))
"""``--world extended``: the thesis's five and the three procedural shapes of ``EXTRA_SHAPES``, 56 classes (the
thesis's 35 keep their ids)."""
WORLDS: dict[str, World] = {"thesis": THESIS, "extended": EXTENDED}
"""The preset worlds by name (``scene.world``)."""


def world_of(meta: dict) -> World:
    """The world of a scene's JSON (``scene.world``; a scene without one is of the thesis's world)."""
    data = meta.get("world")
    return THESIS if data is None else World.from_dict(data)


def class_index(shape: str, color: str) -> int:
    """Class id of a (shape, colour) pair of the thesis's world: ``shape_idx * 7 + color_idx``."""
    return THESIS.class_index(shape, color)


def class_name(index: int) -> tuple[str, str]:
    """(shape, colour) of a class id of the thesis's world."""
    return THESIS.class_name(index)
