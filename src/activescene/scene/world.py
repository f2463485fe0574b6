"""Fixed facts of the world (docs/world.md): room, palette, shapes, sizes.

Everything here is constant across scenes; the per-scene draws live in
``sample.py``. Colours are linear RGB.
"""

from __future__ import annotations

SHAPES: tuple[str, ...] = ("cube", "hollow_cube", "diamond", "cone", "cylinder")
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


def class_index(shape: str, color: str) -> int:
    """Class id of a (shape, colour) pair: ``shape_idx * 7 + color_idx``."""
    return SHAPES.index(shape) * len(COLORS) + COLORS.index(color)


def class_name(index: int) -> tuple[str, str]:
    """(shape, colour) of a class id."""
    if not 0 <= index < NUM_CLASSES:
        raise ValueError(f"class index {index} outside [0, {NUM_CLASSES})")
    return SHAPES[index // len(COLORS)], COLORS[index % len(COLORS)]
