"""The map part of a ``scene_map`` embedding decoded for the map streams: ``MapReader`` turns it into a ``MapView``
of features per cell and height level, beside the pose estimate, the view depth and the orientation memory when the
model keeps them; ``MapView.sample`` reads the features at room points and continuous levels."""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from activescene.models.config import ModelConfig
from activescene.models.encoders import conv_norm, he_conv
from activescene.models.geometry import HEIGHT, POSE_SIZE, TILT
from activescene.models.view_geometry import memory_grid, orientation_grid, view_depth


@dataclass
class MapView:
    """The decoded map of every step: ``features`` (B, T, L, C, G, G), per height level, over the room (rows
    y, columns x, as the grid is stored), and the pose estimate ``pose`` (B, T, POSE_SIZE)
    (``geometry.POSE_FIELDS``)."""

    features: torch.Tensor
    pose: torch.Tensor
    depth: torch.Tensor | None = None
    """With ``model.scene_map.view_depth`` V: the current view's depth input (tanh(depth_scale * d)), (B, T, V, V)."""
    orientation: torch.Tensor | None = None
    """With ``model.scene_map.orientation``: each cell's mean room-frame yaw pairs, (B, T, L, 2 * periods, G, G)."""

    @property
    def tilt(self) -> torch.Tensor:
        return self.pose[..., TILT]

    @property
    def height(self) -> torch.Tensor:
        return self.pose[..., HEIGHT]

    def sample(self, grid: torch.Tensor, level: torch.Tensor, of: torch.Tensor | None = None) -> torch.Tensor:
        """Features (or the per-level cells ``of``, (B, T, L, C, G, G)) at room points given in map units (B, T,
        ..., 2), [-1, 1] spanning the map (bilinear, zero outside), and at continuous levels (B, T, ...) (linear
        between the levels, clamped to them). Returns (B, T, ..., C)."""
        cells = self.features if of is None else of
        B, T, L, C, G, _ = cells.shape
        points = grid.reshape(B * T, -1, 1, 2)
        out = F.grid_sample(cells.reshape(B * T, L * C, G, G), points, align_corners=False, padding_mode="zeros")
        per_level = out[..., 0].view(B * T, L, C, -1).permute(0, 3, 1, 2)  # (BT, points, L, C)
        level = level.reshape(B * T, -1, 1).clamp(0, L - 1)
        weights = F.relu(1 - (level - torch.arange(L, device=level.device, dtype=level.dtype)).abs())  # sum 1
        picked = (per_level * weights[..., None]).sum(2)
        return picked.reshape(*grid.shape[:-1], C)


class MapReader(nn.Module):
    """Embedding (B, T, E) of a ``scene_map`` encoder -> ``MapView``: three convolutions over the cells, which
    see every level and give features per level."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        m = config.scene_map
        G, L, D, H = m.size, m.levels, m.cell_channels, m.reader_channels
        self.size, self.levels, self.cell = G, L, D
        centres = (torch.arange(G, dtype=torch.float32) + 0.5) / G * 2 - 1
        self.register_buffer("coords", torch.stack(torch.meshgrid(centres, centres, indexing="xy"), 0), False)
        self.net = nn.Sequential(
            he_conv(L * D + 2, H, 3, stride=1),
            conv_norm(config.conv_norm, H),
            nn.LeakyReLU(0.1),
            he_conv(H, H, 3, stride=1),
            conv_norm(config.conv_norm, H),
            nn.LeakyReLU(0.1),
            he_conv(H, L * H, 3, stride=1),
        )

    def forward(self, emb: torch.Tensor) -> MapView:
        B, T, _ = emb.shape
        G, L, D = self.size, self.levels, self.cell
        grid = memory_grid(self.config, emb).reshape(B * T, L * D, G, G)
        x = torch.cat([grid, self.coords.expand(B * T, -1, -1, -1)], 1)
        pose = emb[..., -POSE_SIZE:].detach()  # the pose head learns from its own loss only
        oriented = orientation_grid(self.config, emb)
        oriented = None if oriented is None else oriented[:, :, :, :-1]  # the mean pairs, not the point counts
        return MapView(self.net(x).view(B, T, L, -1, G, G), pose, view_depth(self.config, emb), oriented)
