"""The renderer protocol: a scene description in, RGB-D and instance masks out.

Every backend (OpenGL default, NumPy reference ray caster, optional Blender)
returns a ``RenderOutput`` with the arrays of docs/data.md plus the pixel
count each object would cover with nothing else in the scene, from which the
per-view ground truth is computed (``annotate.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from activescene.config import check_finite
from activescene.errors import ConfigError
from activescene.render.appearance import AppearanceConfig
from activescene.scene.types import Scene


@dataclass(frozen=True)
class RenderConfig:
    """Shading and backend settings shared by the backends."""

    backend: str = "opengl"
    """``opengl`` (fast default), ``raycast`` (exact NumPy reference), ``blender`` (Cycles, optional extra)."""
    ambient: float = 0.25
    """Weak ambient term so shadowed faces are not black."""
    diffuse: float = 0.85
    """Weight of the Lambertian term of the sun."""
    specular: float = 0.3
    """Weight of the Blinn-Phong highlight."""
    shininess: float = 32.0
    """Blinn-Phong exponent: larger is a smaller, sharper highlight."""
    shadow_map_size: int = 2048
    """Texels per side of the sun's shadow map (OpenGL)."""
    segments: int = 64
    """Facets of tessellated cylinders and cones (OpenGL, Blender)."""
    samples: int = 16
    """Cycles path samples per pixel (Blender)."""
    denoise: bool = False
    """Run Blender's OpenImageDenoise on the colour (Blender)."""
    blender_device: str = "auto"
    """``auto`` (a GPU when Blender finds one, else the CPU), ``cpu`` or ``gpu`` (Blender)."""
    blender_threads: int = 0
    """CPU threads per Cycles render (0: all; set 1 per worker when rendering with several workers)."""
    blender_filter_width: float = 0.01
    """Pixel filter width in pixels: 0.01 samples pixel centres like the rasteriser (masks line up);
    Blender's own default 1.5 anti-aliases the colour (Blender)."""
    blender_bounces: int = 6
    """Maximum light bounces of the path tracer (Blender)."""
    blender_sun_angle_deg: float = 2.0
    """Angular diameter of the sun: the softness of shadows (Blender)."""
    blender_sky_strength: float = 1.0
    """Strength of the sky's light into the open room (camera rays always see the plain sky colour)."""
    blender_roughness: float = 0.45
    """Roughness of every surface's Principled BSDF (Blender)."""
    appearance: AppearanceConfig = field(default_factory=AppearanceConfig)
    """Per-scene randomisation of the look (``activescene.render.appearance``; OpenGL only): the defaults are
    the plain look; ``generate --appearance randomised`` sets the ranges the bundled models were trained with."""

    def validate(self) -> None:
        check_finite(self, "render.")  # NaN passes every range check below
        if self.backend not in RENDERERS:
            raise ConfigError(f"render.backend: unknown renderer {self.backend!r}; expected one of {sorted(RENDERERS)}")
        if not 16 <= self.shadow_map_size <= 8192:
            raise ConfigError(f"render.shadow_map_size: must lie in 16..8192 texels, got {self.shadow_map_size}")
        if self.segments < 8:
            raise ConfigError(f"render.segments: must be at least 8, got {self.segments}")
        if self.samples < 1:
            raise ConfigError(f"render.samples: must be at least 1, got {self.samples}")
        if self.blender_device not in ("auto", "cpu", "gpu"):
            raise ConfigError(f"render.blender_device: expected auto, cpu or gpu, got {self.blender_device!r}")
        for name in ("ambient", "diffuse", "specular", "shininess", "blender_sky_strength"):
            if getattr(self, name) < 0:
                raise ConfigError(f"render.{name}: must not be negative, got {getattr(self, name)}")
        if self.shininess <= 0:  # pow(x, 0) is 1: a highlight over every lit face
            raise ConfigError(f"render.shininess: must be positive (the highlight's exponent), got {self.shininess}")
        if not 0 <= self.blender_roughness <= 1:
            raise ConfigError(f"render.blender_roughness: must lie in 0..1, got {self.blender_roughness}")
        self.appearance.validate()
        if self.appearance.randomised and self.backend != "opengl":
            raise ConfigError(
                f"render.appearance: only the opengl backend randomises the look; the {self.backend} backend draws "
                "the plain look (leave render.appearance at its defaults, or --appearance plain)"
            )
        if self.blender_filter_width <= 0:
            raise ConfigError(f"render.blender_filter_width: must be positive, got {self.blender_filter_width}")


RENDERERS: dict[str, str] = {
    "opengl": "activescene.render.opengl:OpenGLRenderer",
    "raycast": "activescene.render.raycast:RaycastRenderer",
    "blender": "activescene.render.blender:BlenderRenderer",
}
"""Every backend by name -> ``module:class``, imported only when built (so this module imports no backend,
and a backend's optional dependencies load only when asked for). The CLI's ``--renderer`` choices are its
keys; a new backend joins by adding one line (its class takes a ``RenderConfig``; an optional static
``check_available()`` raises, with the install command, when its dependencies are missing)."""


def renderer_class(name: str) -> type:
    """The class of the backend ``name`` (``RENDERERS``)."""
    import importlib

    if name not in RENDERERS:
        raise ConfigError(f"render.backend: unknown renderer {name!r}; expected one of {sorted(RENDERERS)}")
    module, _, cls = RENDERERS[name].partition(":")
    return getattr(importlib.import_module(module), cls)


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


def require_backend(config: RenderConfig) -> None:
    """Fail now, with the install command, if the backend's optional dependencies are missing."""
    check = getattr(renderer_class(config.backend), "check_available", None)
    if check is not None:
        check()


def make_renderer(config: RenderConfig | None = None) -> Renderer:
    """Build the backend that ``config.backend`` names."""
    config = config or RenderConfig()
    config.validate()
    return renderer_class(config.backend)(config)


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    """sRGB transfer function of linear values in [0, 1]."""
    c = np.clip(c, 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1.0 / 2.4) - 0.055)
