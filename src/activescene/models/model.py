"""The multi-task model: one encoder, several streams, one summed loss.

``SceneModel.forward(batch)`` returns ``{"loss": total, "<stream>": loss, ...}``
so that DDP sees the loss computed inside ``forward``; ``predict`` and
``score`` serve evaluation. ``build_model`` is the factory from a config.

The streams are built for the encoder's kind of embedding (``vector`` or
``map``, ``activescene.models.registry``); a map is decoded once per step by
the model's reader and every stream reads the decoded map. The encoder's
dense predictions add the auxiliary losses of ``activescene.models.dense``.
"""

from __future__ import annotations

import dataclasses

import torch
from torch import nn

from activescene.data.clips import PER_FRAME_KEYS
from activescene.models import encoders as _encoders  # noqa: F401 - registers the encoders
from activescene.models import map_streams as _map_streams  # noqa: F401 - registers the map streams
from activescene.models import scene_map as _scene_map  # noqa: F401 - registers the scene_map encoder
from activescene.models import streams as _streams  # noqa: F401 - registers the streams
from activescene.models import yaw as _yaw  # noqa: F401 - registers the yaw stream
from activescene.models.config import ModelConfig
from activescene.models.dense import dense_losses
from activescene.models.map_reader import MapReader
from activescene.models.registry import ENCODERS, build_stream, default_streams
from activescene.models.streams import QValues
from activescene.models.view_geometry import detection_maps
from activescene.models.view_scorer import ViewScorer


def last_step(batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The batch with its per-step targets cut to the last step (T = 1)."""
    return {k: (v[:, -1:] if k in PER_FRAME_KEYS else v) for k, v in batch.items()}


class SceneModel(nn.Module):
    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        config.validate()
        if not config.streams:  # every registered stream but the optional ones, named in the saved config
            config = dataclasses.replace(config, streams=default_streams())
        self.config = config
        self.encoder = ENCODERS[config.encoder](config)
        self.reader = MapReader(config) if self.encoder.embedding_kind == "map" else None
        self.streams = nn.ModuleDict({name: build_stream(name, config) for name in config.streams})
        for stream in self.streams.values():  # a stream that reads through another is told the others
            if hasattr(stream, "bind"):
                stream.bind(dict(self.streams))
        self.q_values = None
        if config.q_values:
            self.q_values = ViewScorer(config) if config.q_head == "views" else QValues(config, self.embedding_size)

    @property
    def embedding_size(self) -> int:
        """Numbers in one scene embedding."""
        return getattr(self.encoder, "embedding_size", self.config.embedding)

    def embed(self, frames: torch.Tensor, motion: torch.Tensor | None = None) -> torch.Tensor:
        """frames (B, T, 4, H, W) -> embeddings (B, T, E); ``motion`` (B, T, 3), the clip's ``odometry``, for a
        model that takes it (``model.scene_map.odometry``)."""
        return self.encoder(frames) if motion is None else self.encoder(frames, motion)

    def embed_batch(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """A batch of clips -> embeddings (B, T, E), with the clips' odometry for a model that takes it."""
        return self.embed(batch["frames"], batch["odometry"] if self.config.scene_map.odometry else None)

    def read(self, emb: torch.Tensor):
        """What the streams read from embeddings (B, T, E): the embeddings themselves, or the decoded map."""
        return emb if self.reader is None else self.reader(emb)

    def action_values(
        self,
        emb: torch.Tensor,
        num_views: int,
        detections: torch.Tensor | None = None,
        history: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """The Q stream's values (B, 7) of the moves from embeddings (B, E), on a ring of ``num_views`` views; a
        view-scoring head also reads the enumerate stream's detection maps (B, L, 15, G, G), computed here
        unless given, and the pose part (B, T, 3) of every embedding of the episode so far (``history``)."""
        if self.q_values is None:
            raise RuntimeError("this model has no Q stream (model.q_values: false)")
        if isinstance(self.q_values, ViewScorer):
            if detections is None:
                with torch.no_grad():
                    detections = detection_maps(self, emb.detach())
            return self.q_values(emb.detach(), detections.detach(), num_views, history)
        return self.q_values(emb)

    def stream_losses(
        self, emb: torch.Tensor, batch: dict[str, torch.Tensor], per_step: bool = False
    ) -> dict[str, torch.Tensor]:
        """Every supervised stream's loss on embeddings (B, T, E): scalars, or (B, T) with ``per_step``."""
        view = self.read(emb)
        return {name: stream.loss(stream(view, batch), batch, per_step) for name, stream in self.streams.items()}

    def forward(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        motion = batch["odometry"] if self.config.scene_map.odometry else None
        emb, aux = (
            self.encoder.encode(batch["frames"]) if motion is None else self.encoder.encode(batch["frames"], motion)
        )
        losses = self.stream_losses(emb, batch)
        total = torch.stack(list(losses.values())).sum()
        extra = dense_losses(aux, batch, full_pose=self.config.scene_map.pose_model == "free")
        weights = {"seg": self.config.dense_weight, "pose": self.config.scene_map.pose_weight}
        for name, value in extra.items():
            total = total + weights[name] * value
        losses.update(extra)
        losses["loss"] = total
        return losses

    def predict(self, emb: torch.Tensor, batch: dict[str, torch.Tensor]) -> dict[str, dict[str, torch.Tensor]]:
        """Every stream's predictions on embeddings (B, T, E) for the queries of ``batch``."""
        view = self.read(emb)
        return {name: stream(view, batch) for name, stream in self.streams.items()}

    @torch.no_grad()
    def score(self, batch: dict[str, torch.Tensor]) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """Per-scene (numerator, denominator) of every stream's metric at the last frame."""
        emb = self.embed_batch(batch)[:, -1:]
        last = last_step(batch)
        view = self.read(emb)
        scores = {}
        for name, stream in self.streams.items():
            pred = stream(view, last)
            scores[name] = stream.score(pred, last)
            if hasattr(stream, "extra_scores"):
                scores.update(stream.extra_scores(pred, last))
        return scores


def build_model(config: ModelConfig) -> SceneModel:
    return SceneModel(config)
