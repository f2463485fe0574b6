"""Where the views of the ring look, on a ``scene_map`` model's map: for next-best-view heuristics and the
learned view scorer (``activescene.models.view_scorer``).

Everything here is placed with the model's own pose estimate (the embedding's last numbers,
``geometry.POSE_FIELDS``), never with the dataset's poses: a move of ``k`` views turns the camera about the
room's centre by ``k`` times the ring's angle between views, its distance from the centre, height and the way
it faces the centre kept.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from activescene.models.config import ModelConfig
from activescene.models.geometry import (
    HEIGHT,
    POSE_SIZE,
    POSITION,
    ego_to_world,
    tan_half_fov,
    turn_about_centre,
    world_to_ego,
)

ENTROPY_MAX = math.log(2) + math.log(7) + math.log(5)
"""The uncertainty of a cell never seen: is there an object (one bit), which of 7 colours and 5 shapes."""


def turned_poses(emb: torch.Tensor, angles: torch.Tensor) -> torch.Tensor:
    """The pose estimate of embeddings (B, E) turned about the room's centre by ``angles`` (A,) radians ->
    (B, A, POSE_SIZE)."""
    return turn_about_centre(emb[:, -POSE_SIZE:], angles.to(emb.device, emb.dtype))


def cell_centres(config: ModelConfig, device=None) -> torch.Tensor:
    """(G, G, 2) room xy (metres) of every map cell's centre, rows y and columns x as the map is stored."""
    G = config.scene_map.size
    c = ((torch.arange(G, device=device, dtype=torch.float32) + 0.5) / G * 2 - 1) * config.scene_map.extent
    return torch.stack(torch.meshgrid(c, c, indexing="xy"), -1)


def frustum_cells(
    config: ModelConfig, emb: torch.Tensor, angles: torch.Tensor, far: float | None = None
) -> torch.Tensor:
    """(B, A, G, G) 1 where a map cell's centre lies in the view reached by turning ``angles`` (A,) radians from
    the pose estimate of ``emb`` (B, E): in front of the camera, within the horizontal field of view, beyond
    the floor's near edge (the camera's height over the half field of view) and nearer than ``far`` metres
    (default: the camera's distance from the centre plus 0.2 m, the near half of the room and a little beyond
    its centre).

    Occlusion is not modelled; the range stands in for it: from the ring, a 90 degree view spans the whole
    object disc, but what lies beyond the room's centre is often behind the occluded split's wall."""
    pose = turned_poses(emb, angles)  # (B, A, POSE_SIZE)
    centres = cell_centres(config, emb.device)  # (G, G, 2)
    ego = world_to_ego(centres[None, None], pose[:, :, None, None])  # (B, A, G, G, 2)
    tan_half = tan_half_fov(config.fov_deg)
    x, y = ego[..., 0], ego[..., 1]
    near = (pose[..., HEIGHT] / tan_half)[..., None, None]
    far = (pose[..., POSITION].norm(dim=-1) + 0.2)[..., None, None] if far is None else far
    return ((y > near) & (y < far) & (x.abs() <= y * tan_half)).to(emb.dtype)


def memory_grid(config: ModelConfig, emb: torch.Tensor) -> torch.Tensor:
    """The map memory of embeddings (..., E) as (..., L, D, G, G): the one reader of the layout the encoder
    writes (``SceneMapConfig.map_numbers``; the pose is the embedding's last ``POSE_SIZE`` numbers)."""
    m = config.scene_map
    cells = emb[..., : m.map_numbers].reshape(*emb.shape[:-1], m.levels, m.size, m.size, m.cell_channels)
    return cells.movedim(-1, -3)


def view_depth(config: ModelConfig, emb: torch.Tensor) -> torch.Tensor | None:
    """The current view's depth input kept in embeddings (..., E) as (..., V, V) (``SceneMapConfig.view_depth``
    V; it follows the map and the orientation memory), or None where the model keeps none."""
    m = config.scene_map
    if not m.view_depth:
        return None
    side, start = m.view_depth, m.map_numbers + m.orientation_numbers
    return emb[..., start : start + side * side].reshape(*emb.shape[:-1], side, side)


def orientation_grid(config: ModelConfig, emb: torch.Tensor) -> torch.Tensor | None:
    """The orientation memory of embeddings (..., E) as (..., L, 2 * periods + 1, G, G) (``scene_map.orientation``;
    it follows the map): each cell's mean room-frame orientation pairs and log(1 + points); None without it."""
    m = config.scene_map
    if not m.orientation:
        return None
    cells = emb[..., m.map_numbers : m.map_numbers + m.orientation_numbers]
    return cells.reshape(*emb.shape[:-1], m.levels, m.size, m.size, -1).movedim(-1, -3)


def seen_cells(config: ModelConfig, emb: torch.Tensor) -> torch.Tensor:
    """(B, L, G, G) True where some frame has written into the cell: the memory starts at zero and only the
    cells a frame sees are updated, so a cell never seen holds exactly zero."""
    return memory_grid(config, emb).abs().amax(2) > 0


def detection_maps(model, emb: torch.Tensor) -> torch.Tensor:
    """The enumerate stream's detection maps of embeddings (B, E): (B, L, 1 + 7 + 5 + 2, G, G) logits."""
    return model.streams["enumerate"]._maps(model.read(emb[:, None]))[:, 0]


def map_beliefs(model, emb: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``seen`` (B, L, G, G) and the uncertainty of every cell (B, L, G, G), in nats: for a cell seen, the
    entropy of its detection (object or not) plus the object's probability times the entropy of its colour
    and shape; for a cell never seen, ``ENTROPY_MAX``."""
    seen = seen_cells(model.config, emb)
    maps = detection_maps(model, emb)
    p = torch.sigmoid(maps[:, :, 0])
    binary = -(p * torch.log(p.clamp_min(1e-6)) + (1 - p) * torch.log((1 - p).clamp_min(1e-6)))
    colour, shape = maps[:, :, 1:8], maps[:, :, 8:13]
    classes = _entropy(colour) + _entropy(shape)
    uncertainty = torch.where(seen, binary + p * classes, torch.full_like(p, ENTROPY_MAX))
    return seen, uncertainty


def _entropy(logits: torch.Tensor, dim: int = 2) -> torch.Tensor:
    logp = F.log_softmax(logits, dim)
    return -(logp.exp() * logp).sum(dim)


def view_grids(config: ModelConfig, emb: torch.Tensor, angles: torch.Tensor, size: int | None = None) -> torch.Tensor:
    """Sampling grids (B, A, S, S, 2) in map units ([-1, 1] across the map, ``F.grid_sample``'s convention) that
    show the map as the view reached by each turn would see it: the camera at the bottom centre, looking up
    the grid; row i, column j is the ego point x = (j + 0.5) / S * 2 - 1, y = R - ((i + 0.5) / S * 2 - 1)
    times the map's extent, R the camera's distance from the room's centre. ``S`` is the map's size unless
    told."""
    S = size or config.scene_map.size
    pose = turned_poses(emb, angles)  # (B, A, POSE_SIZE)
    t = (torch.arange(S, device=emb.device, dtype=emb.dtype) + 0.5) / S * 2 - 1
    gy, gx = torch.meshgrid(t, t, indexing="ij")
    reach = pose[..., POSITION].norm(dim=-1)[..., None, None]  # (B, A, 1, 1)
    ego = torch.stack([(gx * config.scene_map.extent).expand_as(reach * gx), reach - gy * config.scene_map.extent], -1)
    room = ego_to_world(ego, pose[:, :, None, None])
    return room / config.scene_map.extent
