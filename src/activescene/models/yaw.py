"""Which way an object faces: yaw answers modulo each shape's symmetry, and the ``yaw`` stream.

A shape that looks the same after a turn of ``period`` (``world.YAW_SYMMETRY_DEG``) is answered with the cosine and
sine of its yaw scaled by 2 pi / period, one (cos, sin) pair per period of ``YAW_PERIODS``; an object's answer is its
own period's pair (``yaw_pair``). Cones and cylinders, with no yaw, are never asked. docs/world.md, "Orientation".
"""

from __future__ import annotations

import math

import torch

from activescene.models.config import ModelConfig
from activescene.models.geometry import heading_of
from activescene.models.registry import register_stream
from activescene.models.streams import QueryHead, Stream, masked_mean
from activescene.protocol import HISTOGRAM_SPAN
from activescene.scene.world import YAW_SYMMETRY_DEG

YAW_PERIODS = tuple(math.radians(d) for d in dict.fromkeys(YAW_SYMMETRY_DEG.values()) if d is not None)
"""The symmetry periods a yaw answer is given for (radians; cube, hollow cube, diamond): one (cos, sin) pair
each, the answer for an object being the pair of its shape's period."""


def yaw_errors(pair: torch.Tensor, yaw: torch.Tensor, period: torch.Tensor) -> torch.Tensor:
    """Angular error in degrees, modulo each object's symmetry, of yaw answers ``pair`` (..., 2): the cosine and
    sine of the yaw scaled by 2 pi / period (so that one turn of the answer is one period of the shape) against
    the true ego-frame ``yaw`` (...,) of objects of ``period`` (..., radians; 0: no yaw, error 0)."""
    turns = 2 * torch.pi / period.clamp_min(1e-6)
    off = torch.atan2(pair[..., 1], pair[..., 0]) - yaw * turns
    off = torch.atan2(torch.sin(off), torch.cos(off)).abs()  # wrapped into [0, pi]
    return torch.where(period > 0, torch.rad2deg(off / turns), torch.zeros_like(off))


def yaw_target(yaw: torch.Tensor, period: torch.Tensor) -> torch.Tensor:
    """(..., 2) the cosine and sine of the ego yaw scaled by 2 pi / period: equal for every pose of the shape
    that looks the same."""
    angle = yaw * 2 * torch.pi / period.clamp_min(1e-6)
    return torch.stack([torch.cos(angle), torch.sin(angle)], -1)


def yaw_pair(answer: torch.Tensor, period: torch.Tensor) -> torch.Tensor:
    """The (cos, sin) pair (..., 2) of each object's own period out of a yaw answer (..., len(YAW_PERIODS), 2);
    ``period`` (...,) radians (0: any pair; its error is 0 anyway)."""
    table = torch.tensor(YAW_PERIODS, device=period.device, dtype=period.dtype)
    index = (period[..., None] - table).abs().argmin(-1)
    return answer.gather(-2, index[..., None, None].expand(*index.shape, 1, 2)).squeeze(-2)


def yaw_from_pair(pair: torch.Tensor, period: float) -> torch.Tensor:
    """Yaw (radians, in (-period / 2, period / 2]) from an answer's (cos, sin) pair for ``period``."""
    return torch.atan2(pair[..., 1], pair[..., 0]) * period / (2 * torch.pi)


def turn_yaw_pairs(pairs: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """Yaw answers ``pairs`` (..., len(YAW_PERIODS), 2), one (cos, sin) pair per period, turned by ``angle``
    (..., radians; a frame's turn): each pair by the angle times its period's turns, so a yaw ``psi`` comes out
    as ``psi + angle``. From a frame's ego frame into the room frame with the angle of its ego x axis
    (``ego_x_angle``), back with its negative."""
    turns = 2 * torch.pi / torch.tensor(YAW_PERIODS, dtype=pairs.dtype, device=pairs.device)
    scaled = angle[..., None] * turns
    c, s = torch.cos(scaled), torch.sin(scaled)
    x, y = pairs[..., 0], pairs[..., 1]
    return torch.stack([c * x - s * y, s * x + c * y], -1)


def ego_x_angle(pose: torch.Tensor) -> torch.Tensor:
    """The angle (...,) of the ego x axis in the room frame for poses (..., POSE_SIZE): a quarter turn clockwise of
    the heading (ego y, the way the camera faces)."""
    return heading_of(pose) - torch.pi / 2


MEDIAN_BINS = 360
"""Bins of the median's histogram: a quarter of a degree each."""


@register_stream("yaw", optional=True)
class Yaw(Stream):
    """Ego xyz of an object -> which way it faces, modulo its shape's symmetry (``world.YAW_SYMMETRY_DEG``): for
    each period of ``YAW_PERIODS`` the cosine and sine of the yaw scaled to one turn per period, the object's
    answer being its own period's pair; loss: squared distance to the true pair. Cones and cylinders, which
    look the same at every turn, are not asked. Optional: built where ``model.streams`` names it (docs/world.md,
    "Orientation")."""

    label = "yaw, mean error modulo symmetry (deg)"
    higher_is_better = False
    extra_labels = {
        "yaw/within_10_deg": "yaw within 10 degrees (share)",
        "yaw/median_deg": "yaw, median error modulo symmetry (deg)",
    }
    extra_higher_is_better = {"yaw/within_10_deg": True}  # a share, where the stream's own metric is an error

    def __init__(self, config: ModelConfig) -> None:
        super().__init__(config)
        self.head = QueryHead(config.embedding, 3, config.head_hidden, 2 * len(YAW_PERIODS), config.query_frequencies)

    def forward(self, emb, batch):
        out = self.head(emb, batch["position"])
        return {"yaw": out.view(*out.shape[:-1], len(YAW_PERIODS), 2)}

    @staticmethod
    def asked(batch) -> torch.Tensor:
        """(B, T, N) the objects with a yaw to ask about."""
        mask = batch["valid"] & (batch["yaw_period"] > 0)
        return mask[:, None].expand(-1, batch["yaw"].shape[1], -1)

    def loss(self, pred, batch, per_step=False):
        period = batch["yaw_period"][:, None].expand_as(batch["yaw"])
        target = yaw_target(batch["yaw"], period)
        return masked_mean(((yaw_pair(pred["yaw"], period) - target) ** 2).sum(-1), self.asked(batch), per_step)

    def _errors(self, pred, batch) -> tuple[torch.Tensor, torch.Tensor]:
        period = batch["yaw_period"]
        errors = yaw_errors(yaw_pair(pred["yaw"][:, -1], period), batch["yaw"][:, -1], period)
        return errors, self.asked(batch)[:, -1]

    def score(self, pred, batch):
        errors, mask = self._errors(pred, batch)
        return (errors * mask).sum(-1), mask.sum(-1).float()

    def extra_scores(self, pred, batch) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """The share of the asked objects whose yaw is within 10 degrees, and the median error: per scene the
        counts of its objects' errors in ``MEDIAN_BINS`` bins over [0, 90] degrees, pooled over scenes and
        resampled scene by scene as every metric (``evaluate.metrics.histogram_median``), to 0.25 degrees."""
        errors, mask = self._errors(pred, batch)
        asked = mask.sum(-1).float()
        bins = (errors / HISTOGRAM_SPAN * MEDIAN_BINS).long().clamp(0, MEDIAN_BINS - 1)
        counts = (torch.nn.functional.one_hot(bins, MEDIAN_BINS) * mask[..., None]).sum(1).float()
        return {
            f"{self.name}/within_10_deg": (((errors <= 10) & mask).sum(-1).float(), asked),
            f"{self.name}/median_deg": (counts, asked),  # a histogram: its metric is the median (evaluate.metrics)
        }
