"""Dense auxiliary supervision: what every pixel shows, and where the camera stands.

A stream's query gives a frame a handful of labels; the renderer knows the class
of every pixel (mask and scene JSON, ``activescene.data.targets.pixel_labels``), so
a per-pixel class head on an encoder's convolutional features gives it
thousands. Encoders return their dense predictions from ``encode``; this module
turns them into losses beside the streams'. Nothing here is an input: the
camera's azimuth and tilt are targets of the ``scene_map`` encoder's pose head,
as the objects' ego positions are targets of the streams.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from activescene.data.targets import background_labels

BACKGROUND_WEIGHT = 0.1
"""Weight of floor/walls, obstacle and sky in the per-pixel loss: they cover most pixels and are easy."""


class DenseHead(nn.Module):
    """A 1 x 1 convolution: features (N, C, h, w) -> per-pixel class logits (N, classes + 3, h, w): the world's
    object classes, then floor and walls, the obstacle and the sky (``data.targets.background_labels``)."""

    def __init__(self, channels: int, num_classes: int) -> None:
        super().__init__()
        self.conv = nn.Conv2d(channels, num_classes + 3, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv(x)


def label_weights(labels: int, device=None) -> torch.Tensor:
    """Per-label weights of ``labels`` per-pixel labels (a world's classes and the three background ones)."""
    w = torch.ones(labels, device=device)
    w[list(background_labels(labels - 3))] = BACKGROUND_WEIGHT
    return w


def labels_at(seg: torch.Tensor, size: int) -> torch.Tensor:
    """Per-pixel labels (..., H, W) sampled at the centre pixel of each cell of a (size, size) map."""
    stride = seg.shape[-1] // size
    return seg[..., stride // 2 :: stride, stride // 2 :: stride]


def seg_loss(logits: torch.Tensor, seg: torch.Tensor) -> torch.Tensor:
    """Weighted cross-entropy of logits (B, T, labels, h, w) against the clip's labels (B, T, H, W)."""
    target = labels_at(seg, logits.shape[-1]).long()
    weights = label_weights(logits.shape[2], logits.device)
    return F.cross_entropy(logits.flatten(0, 1), target.flatten(0, 1), weight=weights)


def pose_loss(pose: torch.Tensor, batch: dict[str, torch.Tensor], full: bool = False) -> torch.Tensor:
    """Poses (B, T, POSE_SIZE) (``geometry.POSE_FIELDS``) against the views' true poses in ``batch``
    (``data.targets.view_poses``, (B, T) each): 1 - cos of the heading's error plus the absolute tilt error, and
    with ``full`` (a model that estimates where it stands) the absolute errors of the foot point and height,
    metres. A ring model's heading error is its azimuth's."""
    cosine = pose[..., 0] * torch.cos(batch["heading"]) + pose[..., 1] * torch.sin(batch["heading"])
    loss = (1 - cosine).mean() + (pose[..., 5] - batch["tilt"]).abs().mean()
    if full:
        loss = loss + (pose[..., 2] - batch["camera_x"]).abs().mean() + (pose[..., 3] - batch["camera_y"]).abs().mean()
        loss = loss + (pose[..., 4] - batch["camera_height"]).abs().mean()
    return loss


def dense_losses(
    aux: dict[str, torch.Tensor], batch: dict[str, torch.Tensor], full_pose: bool = False
) -> dict[str, torch.Tensor]:
    """The auxiliary losses of an encoder's dense predictions: ``seg`` and ``pose`` where predicted
    (``full_pose``: the pose head estimates the foot point and height too)."""
    out = {}
    if "seg" in aux:
        out["seg"] = seg_loss(aux["seg"], batch["seg"])
    if "pose" in aux:
        out["pose"] = pose_loss(aux["pose"], batch, full_pose)
    return out
