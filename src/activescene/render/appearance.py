"""Appearance randomisation of the fast renderer (docs/renderers.md, "Appearance").

A model trained on one renderer's exact shading reads another's worse (docs/results.md, "Another renderer").
``AppearanceConfig`` (``render.appearance``) gives a range to each shading value of the OpenGL backend; every
scene draws its own values from a random stream of its own (the scene's seed and ``APPEARANCE_STREAM``), so the
objects, cameras and every other draw of the scene are the plain dataset's, only the look changes, and the same
seed gives the same bytes. The values drawn are the scene's ``appearance`` entry in its JSON (``Appearance``),
and the renderer reads them from there. The defaults fix every value at the plain look, which is then drawn by
the plain shader, unchanged to the bit.

Pixel noise is the one value the renderer does not draw: the PNGs hold the noiseless image and the reader adds
the scene's noise (``add_pixel_noise``, called by ``activescene.data.codec.decode_sample``), seeded by the
scene, so every reader sees the same noisy pixels and a part is a third of the bytes and twice as fast to write
(a PNG of noise compresses badly; docs/renderers.md, "Appearance").
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from activescene.config import check_finite
from activescene.errors import ConfigError
from activescene.scene.types import Scene

FRESNEL_F0 = 0.04
"""Reflectance at normal incidence of ``reflection``'s Fresnel term (a dielectric of index 1.5)."""

APPEARANCE_STREAM = 2
"""Seed-sequence word of a scene's appearance draws (``[seed, APPEARANCE_STREAM]``), apart from its other draws;
its pixel noise, added when the scene is read, comes from ``[seed, APPEARANCE_STREAM, 1]``."""

Range = tuple[float, float]


@dataclass(frozen=True)
class AppearanceConfig:
    """Ranges of the shading values each scene draws (uniformly, ``shininess`` log-uniformly); a range ``(x, x)``
    fixes a value. Gains multiply the plain look's ``render`` settings."""

    sun: Range = (1.0, 1.0)
    """The sun's strength, a gain on ``render.diffuse``."""
    sun_tint: float = 0.0
    """Largest change of each of the sun's colour channels, the three then scaled to a mean of 1 (0.1: warm to
    cool white); the highlight takes the same colour."""
    ambient: Range = (1.0, 1.0)
    """The uniform ambient light, a gain on ``render.ambient``."""
    sky: Range = (0.0, 0.0)
    """Light from the sky: the sky's colour times this, on a face by how far it turns up ((1 + n_z) / 2), as the
    open room is lit from above in Cycles."""
    bounce: Range = (0.0, 0.0)
    """Light thrown back by the floor: its colour times this, on a face by how far it turns down
    ((1 - n_z) / 2), an approximation of inter-reflection."""
    shadow_blur: Range = (1.0, 1.0)
    """Radius of the shadow filter in shadow-map texels: 1 is the plain look's 3 x 3 filter, larger gives
    softer shadow edges."""
    specular: Range = (1.0, 1.0)
    """The highlight's weight, a gain on ``render.specular``."""
    shininess: Range = (1.0, 1.0)
    """The highlight's exponent, a gain on ``render.shininess`` (drawn log-uniformly)."""
    exposure: Range = (1.0, 1.0)
    """The linear colour is multiplied by this before the sRGB curve (clipped at white)."""
    gamma: Range = (1.0, 1.0)
    """The sRGB value (0..1) is raised to this power: below 1 brightens the shadows."""
    albedo: float = 0.0
    """Largest relative change of each colour channel of each object's albedo (0.1: red stays red), and of the
    room's and the boxes' (one change for all of them)."""
    pixel_noise: Range = (0.0, 0.0)
    """Pixel noise: the standard deviation, in 8-bit levels, of Gaussian noise on each channel of each pixel
    that sees a surface (the sky stays clean, as in Cycles); added by the reader, not stored."""
    reflection: Range = (0.0, 0.0)
    """Reflection of the surroundings, a gain on Schlick's Fresnel term (F0 = 0.04, a dielectric's, as Cycles'
    Principled BSDF): each surface mirrors the sky where its reflected ray points up and the lit floor where it
    points down (a soft horizon, for a rough surface), most at grazing angles, and its diffuse light is weighted
    by 1 - F, so a top face seen from the side takes the sky's colour as in Cycles; F is at most 1, and at
    ``1 / FRESNEL_F0`` every surface is a mirror. Drawn after every other value, so a config without it draws
    what it drew before."""

    ALIASES: ClassVar[dict[str, str]] = {"noise": "pixel_noise"}
    """Parts written when the renderer stored the noise name the range ``noise``; their manifests still read."""

    RANGES = (
        "sun",
        "ambient",
        "sky",
        "bounce",
        "shadow_blur",
        "specular",
        "shininess",
        "exposure",
        "gamma",
        "pixel_noise",
        "reflection",
    )

    @property
    def randomised(self) -> bool:
        """Whether this config changes the plain look (then every scene records its ``Appearance``)."""
        return self != AppearanceConfig()

    def validate(self) -> None:
        check_finite(self, "render.appearance.")
        for name in self.RANGES:
            lo, hi = getattr(self, name)
            if not 0.0 <= lo <= hi:
                raise ConfigError(f"render.appearance.{name}: need 0 <= low <= high, got {(lo, hi)}")
        for name in ("exposure", "gamma", "shininess"):
            if getattr(self, name)[0] <= 0.0:
                raise ConfigError(f"render.appearance.{name}: must be positive, got {getattr(self, name)}")
        for name, top in (("sun_tint", 0.5), ("albedo", 0.5)):
            if not 0.0 <= getattr(self, name) <= top:
                raise ConfigError(f"render.appearance.{name}: must lie in 0..{top}, got {getattr(self, name)}")
        if self.shadow_blur[1] > 8.0:
            raise ConfigError(f"render.appearance.shadow_blur: at most 8 texels, got {self.shadow_blur}")
        if self.pixel_noise[1] > 64.0:
            raise ConfigError(f"render.appearance.pixel_noise: at most 64 levels, got {self.pixel_noise}")
        if self.reflection[1] > 1.0 / FRESNEL_F0:
            raise ConfigError(
                f"render.appearance.reflection: at most {1.0 / FRESNEL_F0:g} (every surface a mirror), "
                f"got {self.reflection}"
            )


RANDOMISED = AppearanceConfig(
    sun=(0.8, 1.3),
    sun_tint=0.1,
    ambient=(0.6, 1.4),
    sky=(0.0, 0.6),
    bounce=(0.0, 0.3),
    shadow_blur=(1.0, 4.0),
    specular=(0.0, 1.5),
    shininess=(0.5, 2.0),
    exposure=(0.8, 1.3),
    gamma=(0.85, 1.15),
    albedo=0.1,
    pixel_noise=(0.0, 12.0),
    reflection=(0.0, 1.0),
)
"""``generate --appearance randomised``: the ranges the bundled ``cpu-small`` was fine-tuned with (docs/renderers.md,
"Appearance"), set from what OpenGL and Cycles differ in and checked on the Cycles val part, not tuned there.
The first randomisation had no ``reflection`` (``configs/looks-v1.yaml``; docs/experiments.md, section 8)."""

PRESETS = {"plain": AppearanceConfig(), "randomised": RANDOMISED}
"""``generate --appearance NAME``."""


@dataclass(frozen=True)
class Appearance:
    """The shading values of one scene (its JSON's ``appearance``), drawn from an ``AppearanceConfig``."""

    sun: float
    sun_colour: tuple[float, float, float]
    ambient: float
    sky: float
    bounce: float
    shadow_blur: float
    specular: float
    shininess: float
    exposure: float
    gamma: float
    object_albedo: tuple[tuple[float, float, float], ...]
    """One gain per colour channel of each object, in the order of ``scene.objects``."""
    room_albedo: tuple[float, float, float]
    """One gain per colour channel of the walls, the floor and the boxes."""
    pixel_noise: float
    """Added by the reader (``add_pixel_noise``), not by the renderer."""
    reflection: float = 0.0

    OPTIONAL: ClassVar[dict[str, float]] = {"reflection": 0.0}
    """Fields added after parts were written: a scene's ``appearance`` leaves them out at this value (so a look
    without them records the values it recorded before), and one without them reads as this value."""

    def to_dict(self) -> dict[str, Any]:
        return {
            f.name: _plain(getattr(self, f.name))
            for f in dataclasses.fields(self)
            if not (f.name in self.OPTIONAL and getattr(self, f.name) == self.OPTIONAL[f.name])
        }

    @classmethod
    def from_dict(cls, data: Any, where: str = "appearance", objects: int | None = None) -> Appearance:
        """Parse a scene's ``appearance`` (of a scene of ``objects`` objects); ``ConfigError`` names the field that
        is missing or wrong."""
        names = [f.name for f in dataclasses.fields(cls)]
        if isinstance(data, dict):
            data = {**cls.OPTIONAL, **data}
        if not isinstance(data, dict) or set(data) != set(names):
            got = sorted(data) if isinstance(data, dict) else type(data).__name__
            raise ConfigError(f"{where}: expected the fields {names}, got {got}")
        shapes = {"sun_colour": (3,), "room_albedo": (3,), "object_albedo": (objects, 3)}
        values = {}
        for name in names:
            try:
                value = np.asarray(data[name], dtype=np.float64)
            except (TypeError, ValueError):
                value = None
            want = shapes.get(name, ())
            if value is not None and name == "object_albedo" and value.shape == (0,):
                value = value.reshape(0, 3)  # a scene of no objects
            fits = value is not None and value.ndim == len(want)
            fits = fits and all(w is None or w == s for w, s in zip(want, value.shape, strict=True))
            if not fits or isinstance(data[name], bool):
                raise ConfigError(f"{where}.{name}: expected numbers of shape {want}, got {data[name]!r}")
            if not np.all(np.isfinite(value)) or np.any(value < 0):
                raise ConfigError(f"{where}.{name}: must be finite and not negative, got {data[name]!r}")
            values[name] = value
        for name in ("exposure", "gamma", "shininess"):
            if values[name] <= 0:
                raise ConfigError(f"{where}.{name}: must be positive, got {data[name]!r}")
        if values["reflection"] > 1.0 / FRESNEL_F0:
            raise ConfigError(f"{where}.reflection: at most {1.0 / FRESNEL_F0:g}, got {data['reflection']!r}")
        return cls(
            **{n: float(v) for n, v in values.items() if v.ndim == 0},
            sun_colour=tuple(float(x) for x in values["sun_colour"]),
            room_albedo=tuple(float(x) for x in values["room_albedo"]),
            object_albedo=tuple(tuple(float(x) for x in row) for row in values["object_albedo"].reshape(-1, 3)),
        )


def draw(config: AppearanceConfig, seed: int, num_objects: int) -> Appearance:
    """The appearance of the scene of ``seed`` with ``num_objects`` objects; a pure function of its arguments."""
    rng = np.random.default_rng([seed, APPEARANCE_STREAM])

    def uniform(name: str) -> float:
        lo, hi = getattr(config, name)
        return float(rng.uniform(lo, hi))

    sun = uniform("sun")
    tint = 1.0 + rng.uniform(-config.sun_tint, config.sun_tint, 3)
    tint = tint / tint.mean()
    ambient, sky, bounce, blur, specular = (uniform(n) for n in ("ambient", "sky", "bounce", "shadow_blur", "specular"))
    lo, hi = config.shininess
    shininess = float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
    exposure, gamma = uniform("exposure"), uniform("gamma")
    gains = 1.0 + rng.uniform(-config.albedo, config.albedo, (num_objects + 1, 3))
    return Appearance(
        sun=sun,
        sun_colour=tuple(float(x) for x in tint),
        ambient=ambient,
        sky=sky,
        bounce=bounce,
        shadow_blur=blur,
        specular=specular,
        shininess=shininess,
        exposure=exposure,
        gamma=gamma,
        object_albedo=tuple(tuple(float(x) for x in row) for row in gains[:num_objects]),
        room_albedo=tuple(float(x) for x in gains[num_objects]),
        pixel_noise=uniform("pixel_noise"),
        reflection=uniform("reflection"),
    )


def dress(scene: Scene, config: AppearanceConfig) -> Scene:
    """``scene`` with the appearance it draws from ``config`` (unchanged when ``config`` is the plain look)."""
    if not config.randomised:
        return scene
    return dataclasses.replace(scene, appearance=draw(config, scene.seed, len(scene.objects)).to_dict())


def scene_appearance(scene: Scene) -> Appearance | None:
    """The scene's recorded appearance, or None for the plain look."""
    if scene.appearance is None:
        return None
    return Appearance.from_dict(scene.appearance, f"scene {scene.id}.appearance", len(scene.objects))


def refuse_appearance(scene: Scene, backend: str) -> None:
    """Backends that draw only the plain look refuse a scene that asks for another."""
    if scene.appearance is not None:
        raise ConfigError(
            f"scene {scene.id}: it has a randomised appearance (render.appearance), which only the opengl backend "
            f"draws; the {backend} backend draws the plain look"
        )


def add_noise(rgb: np.ndarray, hit: np.ndarray, sigma: float, seed: int, frame: int | None = None) -> np.ndarray:
    """(V, H, W, 3) uint8 ``rgb`` with Gaussian noise of ``sigma`` levels where ``hit`` (V, H, W); the sky is kept.
    ``frame``: a frame rendered on the fly (the continuous environments), whose noise is its own."""
    if sigma <= 0.0:
        return rgb
    rng = np.random.default_rng([seed, APPEARANCE_STREAM, 1] + ([] if frame is None else [frame]))
    noise = rng.standard_normal(rgb.shape, dtype=np.float32)
    noise *= np.float32(sigma)
    noise += rgb
    np.rint(noise, out=noise)
    np.clip(noise, 0, 255, out=noise)
    return np.where(hit[..., None], noise.astype(np.uint8), rgb)


def add_pixel_noise(
    rgb: np.ndarray, depth: np.ndarray, meta: dict[str, Any], where: str, frame: int | None = None
) -> np.ndarray:
    """A read scene's (V, H, W, 3) ``rgb`` with the pixel noise its JSON ``meta`` asks for (``appearance``'s
    ``pixel_noise``, on the pixels of ``depth`` > 0), or ``rgb`` itself. A part written before the noise moved to
    the reader has its noise in the PNGs and the field ``noise`` instead: it is read as stored. ``frame``: the
    index of a frame rendered on the fly (``add_noise``)."""
    if not isinstance(meta, dict):
        raise ConfigError(f"{where}: expected the scene's JSON object, got {type(meta).__name__}")
    look = meta.get("appearance")
    if not isinstance(look, dict) or "pixel_noise" not in look:
        return rgb
    if "noise" in look:
        raise ConfigError(
            f"{where}: appearance has both noise (stored in the PNGs) and pixel_noise (added on "
            "reading); a scene has one"
        )
    sigma, seed = look["pixel_noise"], meta.get("seed")
    if isinstance(sigma, bool) or not isinstance(sigma, numbers.Real) or not 0.0 <= float(sigma) <= 64.0:
        raise ConfigError(f"{where}: appearance.pixel_noise must be a number of levels in 0..64, got {sigma!r:.60}")
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or int(seed) < 0:
        raise ConfigError(f"{where}: the scene's seed must be a whole number, not negative, got {seed!r:.60}")
    return add_noise(rgb, depth > 0, float(sigma), int(seed), frame)


def _plain(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value
