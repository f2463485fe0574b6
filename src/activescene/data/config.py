"""Configuration of dataset generation: what is sampled, how it is rendered and stored."""

from __future__ import annotations

from dataclasses import dataclass, field

from activescene.errors import ConfigError
from activescene.render.base import RenderConfig
from activescene.scene.config import SceneConfig


@dataclass(frozen=True)
class DatasetConfig:
    """Everything that decides the bytes of a dataset, except seed, split, part and count."""

    scene: SceneConfig = field(default_factory=SceneConfig)
    """What is in a scene and where the cameras stand (``activescene.scene.config.SceneConfig``)."""
    render: RenderConfig = field(default_factory=RenderConfig)
    """How it is drawn (``activescene.render.base.RenderConfig``)."""
    scenes_per_shard: int = 100
    """Scenes per tar shard; shard k holds indices [k * n, (k + 1) * n)."""
    png_level: int = 3
    """zlib level of the PNG-coded arrays (0-9): smaller files against encoding time."""

    def validate(self) -> None:
        self.scene.validate()
        self.render.validate()
        if self.scenes_per_shard < 1:
            raise ConfigError(f"scenes_per_shard: must be at least 1, got {self.scenes_per_shard}")
        if not 0 <= self.png_level <= 9:
            raise ConfigError(f"png_level: must lie in 0..9, got {self.png_level}")
