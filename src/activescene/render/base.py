"""The renderer protocol: a scene description in, RGB-D and instance masks out.

Every backend (OpenGL default, NumPy reference ray caster, optional Blender)
returns a ``RenderOutput`` with the arrays of SPEC section 3 plus the pixel
count each object would cover with nothing else in the scene, from which the
per-view ground truth is computed (``annotate.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from activescene.errors import ConfigError
from activescene.scene.types import Scene


@dataclass(frozen=True)
class RenderConfig:
    """Shading and backend settings shared by the backends."""

    backend: str = "opengl"
    """``opengl`` (fast default), ``raycast`` (exact NumPy reference)."""
    ambient: float = 0.25
    """Weak ambient term so shadowed faces are not black."""
    diffuse: float = 0.85
    specular: float = 0.3
    shininess: float = 32.0
    shadow_map_size: int = 2048
    """Texels per side of the sun's shadow map (OpenGL)."""
    segments: int = 64
    """Facets of tessellated cylinders and cones (OpenGL)."""

    def validate(self) -> None:
        if self.backend not in RENDERERS:
            raise ConfigError(f"render.backend: unknown renderer {self.backend!r}; expected one of {sorted(RENDERERS)}")
        if self.shadow_map_size < 16:
            raise ConfigError(f"render.shadow_map_size: must be at least 16, got {self.shadow_map_size}")
        if self.segments < 8:
            raise ConfigError(f"render.segments: must be at least 8, got {self.segments}")


RENDERERS = ("opengl", "raycast")


@dataclass
class RenderOutput:
    """All views of one scene.

    rgb: (V, H, W, 3) uint8, sRGB.
    depth: (V, H, W) float32, planar z-depth in metres, 0 where nothing is hit.
    mask: (V, H, W) uint8 instance ids: 0 room, 255 obstacle, k object id k.
    solo_pixels: (V, N) int64, pixels object ``scene.objects[n]`` covers alone.
    """

    rgb: np.ndarray
    depth: np.ndarray
    mask: np.ndarray
    solo_pixels: np.ndarray


class Renderer(Protocol):
    name: str

    def render(self, scene: Scene) -> RenderOutput: ...

    def close(self) -> None: ...


def make_renderer(config: RenderConfig | None = None) -> Renderer:
    """Build the backend that ``config.backend`` names."""
    config = config or RenderConfig()
    config.validate()
    if config.backend == "opengl":
        from activescene.render.opengl import OpenGLRenderer

        return OpenGLRenderer(config)
    from activescene.render.raycast import RaycastRenderer

    return RaycastRenderer(config)


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    """sRGB transfer function of linear values in [0, 1]."""
    c = np.clip(c, 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1.0 / 2.4) - 0.055)
