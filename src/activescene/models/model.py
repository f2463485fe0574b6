"""The multi-task model: one encoder, several streams, one summed loss.

``SceneModel.forward(batch)`` returns ``{"loss": total, "<stream>": loss, ...}``
so that DDP sees the loss computed inside ``forward``; ``predict`` and
``score`` serve evaluation. ``build_model`` is the factory from a config.
"""

from __future__ import annotations

import torch
from torch import nn

from activescene.models import encoders as _encoders  # noqa: F401 - registers the encoders
from activescene.models import streams as _streams  # noqa: F401 - registers the streams
from activescene.models.config import ModelConfig
from activescene.models.registry import ENCODERS, STREAMS
from activescene.models.streams import QValues


def last_step(batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The batch with its per-step targets cut to the last step (T = 1)."""
    per_step = ("position", "pixel", "pixel_valid", "views")
    return {k: (v[:, -1:] if k in per_step else v) for k, v in batch.items()}


class SceneModel(nn.Module):
    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        config.validate()
        self.config = config
        self.encoder = ENCODERS[config.encoder](config)
        self.streams = nn.ModuleDict({name: STREAMS[name](config) for name in config.streams})
        self.q_values = QValues(config) if config.q_values else None

    def embed(self, frames: torch.Tensor) -> torch.Tensor:
        """frames (B, T, 4, H, W) -> embeddings (B, T, E)."""
        return self.encoder(frames)

    def stream_losses(
        self, emb: torch.Tensor, batch: dict[str, torch.Tensor], per_step: bool = False
    ) -> dict[str, torch.Tensor]:
        """Every supervised stream's loss on embeddings (B, T, E): scalars, or (B, T) with ``per_step``."""
        return {name: stream.loss(stream(emb, batch), batch, per_step) for name, stream in self.streams.items()}

    def forward(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        losses = self.stream_losses(self.embed(batch["frames"]), batch)
        losses["loss"] = torch.stack(list(losses.values())).sum()
        return losses

    @torch.no_grad()
    def score(self, batch: dict[str, torch.Tensor]) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """Per-scene (numerator, denominator) of every stream's metric at the last frame."""
        emb = self.embed(batch["frames"])[:, -1:]
        last = last_step(batch)
        return {name: stream.score(stream(emb, last), last) for name, stream in self.streams.items()}


def build_model(config: ModelConfig) -> SceneModel:
    return SceneModel(config)
