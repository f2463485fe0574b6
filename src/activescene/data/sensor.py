"""A consumer RGB-D camera's errors, applied to clean rendered frames when clips are loaded.

The renderers give perfect depth. A Kinect-class structured-light or time-of-flight camera does not
(docs/world.md, "Sensor noise"). ``SensorNoise`` turns a clean frame into what such a camera would have
returned, so one rendered dataset serves every noise level and nothing is rendered twice:

- **axial noise**: Gaussian along the ray with sigma_z = a + b (z - z0)^2 metres, the model Nguyen, Izadi and
  Lovell (2012) fitted to a Kinect (a = 0.0012, b = 0.0019, z0 = 0.4);
- **missing depth at object edges**: a pixel on the far side of a depth edge (a 4-neighbour nearer by more
  than ``edge_jump`` metres) reads 0 (no return) with probability ``edge_dropout``: the shadow band of a
  structured-light camera, a pixel or two wide at its 640 px, so a fraction of one of ours at 64 px;
- **missing depth at grazing angles**: where the surface is seen at more than ``grazing_deg`` from its
  normal (normals from the depth image itself) the pixel reads 0 with probability ``grazing_dropout``;
- **random holes**: any other pixel reads 0 with probability ``holes``;
- **depth quantisation**: a disparity camera measures inverse depth in uniform steps of ``quantization``
  per metre, so depth comes in steps of about ``quantization`` z^2 metres (a Kinect's 1/8 pixel disparity
  step at 580 px focal length and 7.5 cm baseline: 0.125 / (580 x 0.075) = 0.0029 per metre);
- **RGB noise and exposure**: per-pixel Gaussian noise of ``rgb_sigma`` (0..255 units) and one gain per
  frame drawn uniformly from 1 +- ``exposure``.

0 is the renderer's own "no return" (sky): missing depth looks like what the model already knows as
nothing. ``level`` scales every random part at once (noise sigmas and dropout probabilities; 0 is the clean
frame, 1 the Kinect-class figures above, 2 twice them); the quantisation step is the camera's and stays.
The ground truth (targets, queried depths, labels) is never touched: only the network's input is.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from activescene.config import check_finite
from activescene.errors import ConfigError
from activescene.scene.camera import intrinsics


@dataclass(frozen=True)
class SensorNoise:
    axial_a: float = 0.0012
    """Axial noise sigma at ``axial_z0`` (m)."""
    axial_b: float = 0.0019
    """Growth of the axial sigma with (z - z0)^2 (m^-1)."""
    axial_z0: float = 0.4
    """Depth (m) where the axial sigma is smallest."""
    edge_jump: float = 0.05
    """A depth step (m) to a 4-neighbour that makes a pixel an edge."""
    edge_dropout: float = 0.3
    """Probability that a pixel on the far side of an edge reads 0."""
    grazing_deg: float = 80.0
    """Incidence angle (degrees from the surface normal) beyond which a pixel may read 0."""
    grazing_dropout: float = 0.5
    """Probability that a pixel seen beyond ``grazing_deg`` reads 0."""
    holes: float = 0.005
    """Probability that any other pixel reads 0."""
    quantization: float = 0.0029
    """Depth step per metre squared (m^-1): the step at depth z is ``quantization`` z^2; 0 for none."""
    rgb_sigma: float = 2.0
    """Per-pixel RGB noise, in 0..255 units."""
    exposure: float = 0.05
    """Each frame's brightness gain is drawn uniformly from 1 +- this."""
    level: float = 1.0
    """Scales every random part (sigmas, probabilities, exposure); 0 gives the clean frame back."""
    min_level: float = -1.0
    """With 0 <= min_level < level, each clip's level is drawn uniformly from [min_level, level] (training
    augmentation over a range of cameras, ``kinect@0-2``); negative: always ``level``."""
    clean_share: float = 0.0
    """Probability that a clip is left exactly as rendered, quantisation included (training augmentation that
    keeps clean frames familiar, ``kinect@0-2,clean_share=0.5``)."""

    def validate(self) -> None:
        check_finite(self, "sensor noise ")
        for f in dataclasses.fields(self):
            if f.name != "min_level" and getattr(self, f.name) < 0:
                raise ConfigError(
                    f"sensor noise {f.name}: must be a finite number, not negative, got {getattr(self, f.name)}"
                )
        if self.clean_share > 1:
            raise ConfigError(f"sensor noise clean_share: must lie in 0..1, got {self.clean_share}")
        for name in ("edge_dropout", "grazing_dropout", "holes", "exposure"):
            if getattr(self, name) * self.level > 1:
                raise ConfigError(
                    f"sensor noise {name} x level: must be at most 1, got {getattr(self, name)} x {self.level}"
                )
        if self.min_level > self.level:
            raise ConfigError(f"sensor noise level range {self.min_level}-{self.level}: the first must not be larger")
        if self.grazing_deg > 90:
            raise ConfigError(f"sensor noise grazing_deg: must lie in 0..90, got {self.grazing_deg}")

    def apply(
        self, rgb: np.ndarray, depth: np.ndarray, fov_deg: float, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """Clean frames (T, H, W, 3) uint8 and (T, H, W) float32 metres (0: no return) -> the camera's."""
        if self.clean_share > 0 and rng.random() < self.clean_share:
            return rgb, np.asarray(depth, np.float32)
        s = self.level if self.min_level < 0 else float(rng.uniform(self.min_level, self.level))
        depth = np.asarray(depth, np.float32)
        T, H, W = depth.shape
        valid = depth > 0
        out = depth.copy()
        if s > 0:
            sigma = (self.axial_a + self.axial_b * (depth - self.axial_z0) ** 2) * s
            out = out + rng.standard_normal(depth.shape).astype(np.float32) * sigma
            drop = np.zeros_like(valid)
            if self.edge_dropout > 0:
                drop |= edge_pixels(depth, self.edge_jump) & (rng.random(depth.shape) < self.edge_dropout * s)
            if self.grazing_dropout > 0 and self.grazing_deg < 90:
                grazing = incidence_deg(depth, fov_deg) > self.grazing_deg
                drop |= grazing & (rng.random(depth.shape) < self.grazing_dropout * s)
            if self.holes > 0:
                drop |= rng.random(depth.shape) < self.holes * s
            valid = valid & ~drop & (out > 0)
        if self.quantization > 0:  # uniform steps of inverse depth (disparity): z^2 x quantization in depth
            inverse = np.round(1 / np.maximum(out, 1e-3) / self.quantization) * self.quantization
            out = 1 / np.maximum(inverse, self.quantization)
        out = np.where(valid, out, 0.0).astype(np.float32)
        if s > 0 and (self.rgb_sigma > 0 or self.exposure > 0):
            gain = 1 + (rng.random((T, 1, 1, 1)) * 2 - 1) * self.exposure * s
            noisy = rgb.astype(np.float32) * gain + rng.standard_normal(rgb.shape) * self.rgb_sigma * s
            rgb = np.clip(np.round(noisy), 0, 255).astype(np.uint8)
        return rgb, out


SENSORS = {"none": SensorNoise(level=0.0, quantization=0.0), "kinect": SensorNoise()}
"""Named sensor models: ``none`` (the renderer's clean frames) and ``kinect`` (the figures above)."""


def parse_sensor(spec: str | SensorNoise | None, where: str = "sensor noise") -> SensorNoise | None:
    """``none``, ``kinect``, ``kinect@LEVEL`` (e.g. ``kinect@2``, twice the noise) or ``kinect@LOW-HIGH`` (each
    clip's level drawn from that range), then any ``,FIELD=VALUE`` of ``SensorNoise`` (e.g.
    ``kinect@0-2,clean_share=0.5``) -> a model, or None for the clean frames. ``where`` names the field in
    the error."""
    if spec is None or isinstance(spec, SensorNoise):
        if spec is not None:
            spec.validate()
        clean = spec is not None and spec.level == 0 and spec.quantization == 0
        return None if spec is None or clean else spec
    head, *overrides = str(spec).split(",")
    name, at, level = head.partition("@")
    if name not in SENSORS:
        raise ConfigError(f"{where} {spec!r}: expected {', '.join(SENSORS)} or NAME@LEVEL, e.g. kinect@0.5")
    sensor = SENSORS[name]
    if at and not level:  # "kinect@": a level was promised and not given
        raise ConfigError(f"{where} {spec!r}: after @ a level or a range, e.g. kinect@0.5 or kinect@0-2")
    if level:
        low, dash, high = level.partition("-")
        try:
            sensor = dataclasses.replace(
                sensor, level=float(high if dash else low), min_level=float(low) if dash else -1.0
            )
        except ValueError as exc:
            raise ConfigError(f"{where} {spec!r}: after @ a level or a range, e.g. kinect@0.5 or kinect@0-2") from exc
    fields = {f.name for f in dataclasses.fields(SensorNoise)} - {"level", "min_level"}
    for item in overrides:
        key, eq, value = item.partition("=")
        if key not in fields or not eq:
            raise ConfigError(
                f"{where} {spec!r}: {item!r} is not FIELD=VALUE of a sensor field ({', '.join(sorted(fields))})"
            )
        try:
            sensor = dataclasses.replace(sensor, **{key: float(value)})
        except ValueError as exc:
            raise ConfigError(f"{where} {spec!r}: {key} must be a number, got {value!r}") from exc
    return parse_sensor(sensor, where)


def edge_pixels(depth: np.ndarray, jump: float) -> np.ndarray:
    """(T, H, W) True on the far side of a depth edge: where a 4-neighbour is nearer by more than ``jump``
    metres. That is where a structured-light camera's projector or camera cannot see (its shadow band) and
    where a time-of-flight pixel mixes two surfaces; the nearer surface itself keeps its depth."""
    near = np.where(depth > 0, depth, 1e6)  # no return: farther than anything
    edge = np.zeros(depth.shape, bool)
    edge[:, 1:] |= near[:, 1:] - near[:, :-1] > jump
    edge[:, :-1] |= near[:, :-1] - near[:, 1:] > jump
    edge[:, :, 1:] |= near[:, :, 1:] - near[:, :, :-1] > jump
    edge[:, :, :-1] |= near[:, :, :-1] - near[:, :, 1:] > jump
    return edge & (depth > 0)


def incidence_deg(depth: np.ndarray, fov_deg: float) -> np.ndarray:
    """(T, H, W) the angle (degrees) between each pixel's viewing ray and its surface's normal, the normal
    from the cross product of the back-projected points' image gradients (90 where it cannot be told)."""
    T, H, W = depth.shape
    K = intrinsics(W, H, fov_deg)
    u = (np.arange(W) + 0.5 - K[0, 2]) / K[0, 0]
    v = (np.arange(H) + 0.5 - K[1, 2]) / K[1, 1]
    ray = np.stack(np.broadcast_arrays(u[None, :], v[:, None], np.ones((1, 1))), -1)  # (H, W, 3)
    points = ray[None] * depth[..., None]  # (T, H, W, 3): camera coordinates of z-depth
    du = np.gradient(points, axis=2)
    dv = np.gradient(points, axis=1)
    normal = np.cross(du, dv)
    norm = np.linalg.norm(normal, axis=-1) * np.linalg.norm(ray, axis=-1)[None]
    cos = np.abs((normal * ray[None]).sum(-1)) / np.maximum(norm, 1e-12)
    angle = np.degrees(np.arccos(np.clip(cos, 0, 1)))
    return np.where((norm > 1e-12) & (depth > 0), angle, 90.0)
