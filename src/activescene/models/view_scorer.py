"""A Q head that looks where each move would look: the map as the move's target view would see it.

The thesis's Q stream (``activescene.models.streams.QValues``) is an MLP over
the flat embedding: it has to learn, for every pose, which numbers of the map
a move would bring into view. ``ViewScorer`` (``model.q_head: views``, for
``scene_map`` models) does that geometry itself and learns only what is worth
looking at. For each of the 7 moves it turns the model's pose estimate by the
move (``activescene.models.view_geometry``), resamples the map into that
target view's ego frame (camera at the bottom, looking up the grid), and one
small convolutional network, shared by all moves, scores what it shows: per
cell and level the memory, whether any frame has seen it, and the enumerate
stream's belief there (objectness, entropy of colour and shape). Beside what
the map shows, each move is told how new its direction is: a soft histogram
of the angles between its target azimuth and the azimuths of every frame
seen so far (all from the model's own pose estimates), since once every cell
has been seen the map alone cannot tell a view already taken from a new one.
A learned vector per move is added too (a move of 0 shows what was just seen,
+-1 mostly the same). So what the network learns about one move holds for
every other and for every place on the ring.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from activescene.data.clips import ACTIONS
from activescene.models.config import ModelConfig
from activescene.models.encoders import he_conv
from activescene.models.geometry import POSE_SIZE, heading_of
from activescene.models.view_geometry import memory_grid, seen_cells, view_grids

HISTORY_BINS = 8
"""Bins of the angle (0 to 180 degrees) between a move's target and the views seen so far."""


def cell_features(config: ModelConfig, emb: torch.Tensor, detections: torch.Tensor) -> torch.Tensor:
    """What the scorer reads of each cell, (B, L * (D + 3), G, G): the memory, seen (0 / 1), the detection's
    objectness probability and the entropy of its colour and shape."""
    memory = memory_grid(config, emb).flatten(1, 2)  # (B, L * D, G, G)
    seen = seen_cells(config, emb).to(emb.dtype)
    p = torch.sigmoid(detections[:, :, 0])
    classes = (detections[:, :, 1:8], detections[:, :, 8:13])  # colour and shape logits
    entropy = sum(-(F.softmax(d, 2) * F.log_softmax(d, 2)).sum(2) for d in classes)
    return torch.cat([memory, seen, p, entropy], 1)


class ViewScorer(nn.Module):
    def __init__(self, config: ModelConfig, moves: tuple[int, ...] = ACTIONS) -> None:
        super().__init__()
        self.config = config
        L, D, C = config.scene_map.levels, config.scene_map.cell_channels, config.q_channels
        self.register_buffer("moves", torch.tensor(moves, dtype=torch.float32), persistent=False)
        self.net = nn.Sequential(
            he_conv(L * (D + 3), C, 3),
            nn.LeakyReLU(0.1),
            he_conv(C, C, 3),
            nn.LeakyReLU(0.1),
            nn.AdaptiveAvgPool2d(4),
            nn.Flatten(),
        )
        self.move = nn.Embedding(len(moves), 16 * C)
        nn.init.zeros_(self.move.weight)
        self.register_buffer("bins", torch.linspace(0, math.pi, HISTORY_BINS), persistent=False)
        self.history = nn.Linear(HISTORY_BINS, 16 * C)
        h = config.head_hidden
        self.head = nn.Sequential(nn.Linear(16 * C, h), nn.LeakyReLU(0.1), nn.Linear(h, 1))

    def novelty(self, emb: torch.Tensor, history: torch.Tensor | None, angles: torch.Tensor) -> torch.Tensor:
        """(B, A, HISTORY_BINS) per move, the frames seen so far by the angle between their azimuth and the
        move's target (soft bins from 0 to 180 degrees); ``history`` (B, T, POSE_SIZE) the pose part of each frame's
        embedding (the current one included), or None for the current frame alone."""
        past = emb[:, None, -POSE_SIZE:] if history is None else history
        looked = heading_of(past)  # (B, T): on the ring, the azimuth plus 180 degrees
        target = heading_of(emb[:, -POSE_SIZE:])[:, None] + angles  # (B, A)
        diff = torch.remainder(target[:, :, None] - looked[:, None] + math.pi, 2 * math.pi) - math.pi  # (B, A, T)
        width = math.pi / (HISTORY_BINS - 1)
        soft = torch.exp(-0.5 * ((diff.abs()[..., None] - self.bins) / width) ** 2)  # (B, A, T, bins)
        return soft.sum(2)

    def forward(
        self, emb: torch.Tensor, detections: torch.Tensor, num_views: int, history: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Embeddings (B, E), the enumerate stream's detection maps (B, L, 15, G, G), the ring's views and the
        pose part of every embedding so far (B, T, POSE_SIZE) -> (B, 7) values of the moves."""
        B, A = emb.shape[0], len(self.moves)
        angles = self.moves * (2 * math.pi / num_views)
        x = cell_features(self.config, emb, detections)
        grids = view_grids(self.config, emb, angles)  # (B, A, G, G, 2)
        seen_from_there = F.grid_sample(
            x.repeat_interleave(A, 0), grids.flatten(0, 1), align_corners=False, padding_mode="zeros"
        )
        features = self.net(seen_from_there) + self.move.weight.repeat(B, 1)
        features = features + self.history(self.novelty(emb, history, angles)).flatten(0, 1)
        return self.head(features).view(B, A)
