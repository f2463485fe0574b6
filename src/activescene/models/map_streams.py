"""The query streams on a scene map (``activescene.models.scene_map``): every question read by place.

A ``MapReader`` decodes the map part of the embedding once per step into
features per cell and height level (a few convolutions over every level, so a
cell sees its neighbours and what lies above and below), and the streams read
those features where the question points:

- ``position_to_class``: at the queried point (bilinear), moved from the ego
  frame into the room with the embedding's own pose estimate, on the level of
  its height;
- ``pixel_to_class``: along the pixel's ray, composited front to back (each
  sample's opacity stops the ray, as in volume rendering), so the answer is the
  first thing the ray meets; the ray's expected stop is also trained against
  the pixel's depth;
- ``class_to_position``, ``stacking``, ``neighbour_class``: a class query
  attends over the cells of every level; the attention's expected cell and
  level, plus a learned offset, is the object's place; the attended cell's
  value beside those of the cells below and above it answers what lies on or
  under it;
- ``enumerate``: a detection map (objectness, class and offset per cell, the
  same head on every level), trained with a focal loss on Gaussian peaks
  (CenterNet); the listed objects are its local maxima, in order of
  confidence, until confidence drops below 0.5 (the ``has-more`` of
  docs/models.md).

Each stream keeps the loss and the metric of its vector twin in
``activescene.models.streams``, so both kinds are scored alike.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from activescene.errors import ConfigError
from activescene.models.config import ModelConfig
from activescene.models.geometry import (
    POSE_SIZE,
    depth_from_input,
    ego_points,
    ego_to_world,
    tan_half_fov,
    world_to_ego,
)
from activescene.models.map_reader import MapView
from activescene.models.registry import register_stream
from activescene.models.streams import (
    NC,
    ClassToPosition,
    Enumerate,
    NeighbourClass,
    PixelToClass,
    PositionToClass,
    Stacking,
    Stream,
    class_query,
    fourier_features,
    masked_mean,
)
from activescene.models.yaw import YAW_PERIODS, Yaw, ego_x_angle, turn_yaw_pairs
from activescene.scene.world import OBJECT_SIZE

HEIGHT_FREQUENCIES = 3


def mlp(inputs: int, hidden: int, out: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(inputs, hidden),
        nn.LeakyReLU(0.1),
        nn.Linear(hidden, hidden),
        nn.LeakyReLU(0.1),
        nn.Linear(hidden, out),
    )


def height_features(z: torch.Tensor) -> torch.Tensor:
    """Height above the floor (...,) -> Fourier features (..., 1 + 2 * HEIGHT_FREQUENCIES) in object heights."""
    return fourier_features(z[..., None] / OBJECT_SIZE, HEIGHT_FREQUENCIES, math.pi / 2)


class _MapGeometry:
    """Room <-> ego and room <-> map-unit conversions shared by the map streams."""

    def _setup_geometry(self, config: ModelConfig) -> None:
        self.extent = config.scene_map.extent

    def to_map(self, view: MapView, ego_xy: torch.Tensor) -> torch.Tensor:
        """Ego xy (B, T, ..., 2) -> map units of the room point, [-1, 1] across the map."""
        pose = view.pose.reshape(*view.pose.shape[:2], *([1] * (ego_xy.dim() - 3)), POSE_SIZE)
        return ego_to_world(ego_xy, pose) / self.extent


@register_stream("position_to_class", kind="map")
class MapPositionToClass(_MapGeometry, PositionToClass):
    """The map's features at the queried point, on the level of its height (the bottom of an object on the
    floor is at level 0, of one on another at level 1), and the height -> colour and shape."""

    def __init__(self, config: ModelConfig) -> None:
        Stream.__init__(self, config)
        self._setup_geometry(config)
        self.head = mlp(config.scene_map.reader_channels + 1 + 2 * HEIGHT_FREQUENCIES, config.head_hidden, NC + self.ns)

    def forward(self, view, batch):
        position = batch["position"]
        feats = view.sample(self.to_map(view, position[..., :2]), position[..., 2] / OBJECT_SIZE)
        out = self.head(torch.cat([feats, height_features(position[..., 2])], -1))
        return {"color": out[..., :NC], "shape": out[..., NC:]}


@register_stream("yaw", kind="map", optional=True)
class MapYaw(_MapGeometry, Yaw):
    """The map's features at the object's point, on the level of its height, and the height -> for each
    symmetry period the object's yaw in the room frame (the map's), as the cosine and sine of the yaw scaled to
    one turn per period; turned into the latest view's ego frame by the pose estimate's heading (exactly: a
    rotation of each pair by the scaled heading). With ``scene_map.orientation`` the orientation memory's mean
    pairs there are read too, and are the answer the head corrects."""

    def __init__(self, config: ModelConfig) -> None:
        Stream.__init__(self, config)
        self._setup_geometry(config)
        pairs = 2 * len(YAW_PERIODS)
        memory = pairs if config.scene_map.orientation else 0  # the orientation memory's mean pairs, read too
        self.head = mlp(
            config.scene_map.reader_channels + 1 + 2 * HEIGHT_FREQUENCIES + memory, config.head_hidden, pairs
        )

    def forward(self, view, batch):
        position = batch["position"]
        where, level = self.to_map(view, position[..., :2]), position[..., 2] / OBJECT_SIZE
        inputs = [view.sample(where, level), height_features(position[..., 2])]
        memory = None if view.orientation is None else view.sample(where, level, view.orientation)
        room = self.head(torch.cat(inputs + ([] if memory is None else [memory]), -1))
        if memory is not None:  # the memory's own mean pairs, corrected by the head: the short path to the pixels
            room = room + memory
        room = room.view(*room.shape[:-1], len(YAW_PERIODS), 2)
        axis = ego_x_angle(view.pose)[:, :, None].expand(room.shape[:3])  # (B, T, N)
        return {"yaw": turn_yaw_pairs(room, -axis)}


@register_stream("pixel_to_class", kind="map")
class MapPixelToClass(_MapGeometry, PixelToClass):
    """Samples along the pixel's ray through the map, composited front to back -> colour and shape.

    With ``model.scene_map.view_depth`` the embedding holds the current view's depth, so the ray need not be
    searched: the pixel's surface point is known, and what is at the pixel is what the position -> class
    stream answers at that point (on the floor of its height level, where that stream's queries stand). The
    stream then has no weights of its own: it reads through the position stream (``bind``), and in training its
    loss trains that stream's head too."""

    near, far = 0.2, 2.8  # metres of planar depth: the object disc lies 0.3 to 2.1 m from the camera

    def __init__(self, config: ModelConfig) -> None:
        Stream.__init__(self, config)
        self._setup_geometry(config)
        H, h = config.scene_map.reader_channels, config.head_hidden
        self.levels, self.samples = config.scene_map.levels, config.scene_map.ray_samples
        self.tan_half = tan_half_fov(config.fov_deg)
        self.register_buffer("depths", torch.linspace(self.near, self.far, self.samples), persistent=False)
        inputs = H + 1 + 2 * HEIGHT_FREQUENCIES
        self.at_surface = config.scene_map.view_depth > 0
        self._position: MapPositionToClass | None = None
        if not self.at_surface:
            self.opacity = nn.Sequential(nn.Linear(inputs, h), nn.LeakyReLU(0.1), nn.Linear(h, 1))
            self.value = nn.Linear(inputs, H)
            self.head = mlp(H, h, NC + self.ns)

    def rays(self, pixel: torch.Tensor) -> torch.Tensor:
        """Pixels (..., 2) as (u / W, v / H) -> ((u - cx) / f, (v - cy) / f) for square pixels."""
        return (pixel * 2 - 1) * self.tan_half

    def ray_points(self, view: MapView, pixel: torch.Tensor) -> torch.Tensor:
        """Pixels (B, T, N, 2) as (u / W, v / H) -> ego points (B, T, N, K, 3) at the sample depths."""
        rays = self.rays(pixel)[..., None, :]
        return ego_points(self.depths, rays, view.tilt[:, :, None, None], view.height[:, :, None, None])

    def forward(self, view, batch):
        if self.at_surface:
            return self._read_at_surface(view, batch["pixel"])
        points = self.ray_points(view, batch["pixel"])
        z = points[..., 2]
        level = z / OBJECT_SIZE - 0.5  # a point at height z lies in level floor(z / size), centred at l + 0.5
        feats = torch.cat([view.sample(self.to_map(view, points[..., :2]), level), height_features(z)], -1)
        inside = (z > -0.25 * OBJECT_SIZE) & (z < (self.levels + 0.25) * OBJECT_SIZE)
        alpha = torch.sigmoid(self.opacity(feats)[..., 0]) * inside
        # Transmittance: the share of the ray that reaches sample k; weights sum to at most 1.
        survive = torch.cumprod(torch.cat([torch.ones_like(alpha[..., :1]), 1 - alpha[..., :-1]], -1), -1)
        weights = alpha * survive
        pooled = (weights[..., None] * self.value(feats)).sum(-2) / weights.sum(-1, keepdim=True).clamp_min(1e-3)
        out = self.head(pooled)
        # Where the ray stops: the expected depth, the rest of the ray counted at the far end.
        stop = (weights * self.depths).sum(-1) + (1 - weights.sum(-1)) * self.far
        return {"color": out[..., :NC], "shape": out[..., NC:], "stop": stop}

    def bind(self, streams: dict[str, Stream]) -> None:
        """With ``view_depth``: read through the model's position -> class stream (kept out of this module's
        parameters, so its weights are saved once)."""
        if self.at_surface:
            if "position_to_class" not in streams:
                raise ConfigError(
                    "model.scene_map.view_depth: pixel_to_class then reads through position_to_class; "
                    "add that stream to model.streams"
                )
            object.__setattr__(self, "_position", streams["position_to_class"])

    def _read_at_surface(self, view: MapView, pixel: torch.Tensor) -> dict[str, torch.Tensor]:
        B, T, N = pixel.shape[:3]
        side = view.depth.shape[-1]
        at = F.grid_sample(
            view.depth.reshape(B * T, 1, side, side),
            (pixel * 2 - 1).reshape(B * T, N, 1, 2),
            mode="nearest",
            align_corners=False,
        )
        depth = depth_from_input(at.view(B, T, N), self.config.depth_scale)
        points = ego_points(depth, self.rays(pixel), view.tilt[:, :, None], view.height[:, :, None])
        floor = (points[..., 2] / OBJECT_SIZE).floor().clamp(0, self.levels - 1) * OBJECT_SIZE  # its level's floor
        out = self._position(view, {"position": torch.cat([points[..., :2], floor[..., None]], -1)})
        return {"color": out["color"], "shape": out["shape"], "stop": depth.detach()}

    def loss(self, pred, batch, per_step=False):
        """CE + CE of the class, plus how far (metres) the ray's expected stop lies from the pixel's true depth:
        that teaches the opacities where surfaces are, which the class loss alone learns slowly."""
        depth_error = (pred["stop"] - batch["pixel_depth"]).abs()
        return super().loss(pred, batch, per_step) + masked_mean(depth_error, self.mask(batch), per_step)


class ClassAttention(nn.Module):
    """A class query (B, T, N, 12) attends over the map's cells of every level. Returns the attended value
    (B, T, N, 3C): each cell's own value beside those of the cells below and above it (zero past the floor
    and the top), which tells what the object stands on and what stands on it; and the attention's expected
    cell centre (B, T, N, 2) in map units and level (B, T, N)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        H, G, L = config.scene_map.reader_channels, config.scene_map.size, config.scene_map.levels
        self.query = nn.Sequential(
            nn.Linear(NC + config.num_shapes, config.head_hidden), nn.LeakyReLU(0.1), nn.Linear(config.head_hidden, H)
        )
        self.key = nn.Conv2d(H, H, 1)
        self.val = nn.Conv2d(H, H, 1)
        centres = (torch.arange(G, dtype=torch.float32) + 0.5) / G * 2 - 1
        cells = torch.stack(torch.meshgrid(centres, centres, indexing="xy"), -1).reshape(-1, 2)
        levels = torch.arange(L, dtype=torch.float32)
        self.register_buffer(
            "where", torch.cat([cells.repeat(L, 1), levels.repeat_interleave(G * G)[:, None]], -1), False
        )  # (L * G * G, 3): x, y, level of every token
        self.scale = 1 / math.sqrt(H)

    def forward(self, view: MapView, query: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        B, T, N, _ = query.shape
        _, _, L, H, G, _ = view.features.shape
        # The 1 x 1 key and value convolutions as one matrix product over the channels, and the attention read
        # level by level: no copy of the cells into token order (at 16 episodes that copy cost more than the
        # rest of the stream).
        f = view.features.reshape(B * T, L, H, G * G)
        weight = torch.cat([self.key.weight, self.val.weight]).flatten(1)  # (2H, H)
        bias = torch.cat([self.key.bias, self.val.bias])[:, None]
        kv = torch.matmul(weight, f) + bias  # (BT, L, 2H, GG)
        keys, values = kv[:, :, :H], kv[:, :, H:]
        q = self.query(query).flatten(0, 1)  # (BT, N, H)
        logits = torch.stack([q @ keys[:, level] for level in range(L)], 2)  # (BT, N, L, GG)
        attn = torch.softmax(logits.flatten(2) * self.scale, -1)  # (BT, N, tokens)
        per_level = attn.view(B * T, N, L, G * G)

        def read(levels, offset: int) -> torch.Tensor:  # sum over levels l of attention at l times values at l + offset
            parts = [per_level[:, :, level] @ values[:, level + offset].transpose(1, 2) for level in levels]
            return torch.stack(parts).sum(0) if parts else q.new_zeros(B * T, N, H)

        own, below, above = read(range(L), 0), read(range(1, L), -1), read(range(L - 1), 1)
        value = torch.cat([own, below, above], -1)  # each cell's value beside those below and above it
        where = attn @ self.where
        return value.view(B, T, N, -1), where[..., :2].view(B, T, N, 2), where[..., 2].view(B, T, N)


@register_stream("class_to_position", kind="map")
class MapClassToPosition(_MapGeometry, ClassToPosition):
    """Where the class query's attention lands (cell and level), plus a learned offset -> ego xyz."""

    def __init__(self, config: ModelConfig) -> None:
        Stream.__init__(self, config)
        self._setup_geometry(config)
        self.attend = ClassAttention(config)
        self.head = mlp(3 * config.scene_map.reader_channels + NC + self.ns, config.head_hidden, 3)

    def forward(self, view, batch):
        query = class_query(batch, view.features.shape[1], self.ns)
        value, where, level = self.attend(view, query)
        out = self.head(torch.cat([value, query], -1))
        room = (where + 0.1 * torch.tanh(out[..., :2])) * self.extent
        z = (level + 0.5 * torch.tanh(out[..., 2])) * OBJECT_SIZE
        pose = view.pose[:, :, None]
        return {"position": torch.cat([world_to_ego(room, pose), z[..., None]], -1)}


@register_stream("stacking", kind="map")
class MapStacking(Stacking):
    """The attended cell's value and the class -> {alone, has an object below, has an object above}."""

    def __init__(self, config: ModelConfig) -> None:
        Stream.__init__(self, config)
        self.attend = ClassAttention(config)
        self.head = mlp(3 * config.scene_map.reader_channels + NC + self.ns, config.head_hidden, 3)

    def forward(self, view, batch):
        query = class_query(batch, view.features.shape[1], self.ns)
        value, _, _ = self.attend(view, query)
        return {"stack": self.head(torch.cat([value, query], -1))}


@register_stream("neighbour_class", kind="map")
class MapNeighbourClass(NeighbourClass):
    """The attended cell's value and the class -> colour and shape of the object above or below it."""

    def __init__(self, config: ModelConfig) -> None:
        Stream.__init__(self, config)
        self.attend = ClassAttention(config)
        self.head = mlp(3 * config.scene_map.reader_channels + NC + self.ns, config.head_hidden, NC + 1 + self.ns + 1)

    def forward(self, view, batch):
        query = class_query(batch, view.features.shape[1], self.ns)
        value, _, _ = self.attend(view, query)
        out = self.head(torch.cat([value, query], -1))
        return {"color": out[..., : NC + 1], "shape": out[..., NC + 1 :]}


def focal_loss(logits: torch.Tensor, target: torch.Tensor, peaks: torch.Tensor) -> torch.Tensor:
    """CenterNet's focal loss, summed over the last two axes: ``peaks`` (bool) where an object's cell is,
    ``target`` the Gaussian around every object (softens the penalty near one)."""
    p = torch.sigmoid(logits)
    log_p, log_not_p = F.logsigmoid(logits), F.logsigmoid(-logits)
    positive = (1 - p) ** 2 * log_p * peaks
    negative = (1 - target) ** 4 * p**2 * log_not_p * ~peaks
    return -(positive + negative).sum((-1, -2))


@register_stream("enumerate", kind="map")
class MapEnumerate(_MapGeometry, Enumerate):
    """A detection map over cells and levels; the listed objects are its peaks by confidence (cap 12)."""

    def __init__(self, config: ModelConfig) -> None:
        Stream.__init__(self, config)
        self._setup_geometry(config)
        G, L, H = config.scene_map.size, config.scene_map.levels, config.scene_map.reader_channels
        self.size, self.levels = G, L
        self.outputs = 1 + NC + self.ns + 2
        self.head = nn.Sequential(nn.Conv2d(H, H, 1), nn.LeakyReLU(0.1), nn.Conv2d(H, self.outputs, 1))
        nn.init.constant_(self.head[-1].bias[:1], -4.0)  # objectness starts near 0.02 (CenterNet)
        self.match = None
        self.sigma = 0.6  # cells: the Gaussian around each object's cell

    def _maps(self, view: MapView) -> torch.Tensor:
        """(B, T, L, outputs, G, G): the same 1 x 1 head on every level's features."""
        B, T, L, H, G, _ = view.features.shape
        return self.head(view.features.reshape(B * T * L, H, G, G)).view(B, T, L, self.outputs, G, G)

    def forward(self, view, batch):
        maps = self._maps(view)
        B, T, L, _, G, _ = maps.shape
        logit = maps[:, :, :, 0]  # (B, T, L, G, G)
        peak = logit == F.max_pool2d(logit.flatten(0, 2), 3, 1, 1).view_as(logit)
        score = torch.where(peak, logit, torch.full_like(logit, -30.0)).flatten(2)
        K = self.config.enumerate_cap
        top, index = score.topk(K, -1)  # (B, T, K)
        level, cell = index // (G * G), index % (G * G)
        gy, gx = cell // G, cell % G
        flat = maps.permute(0, 1, 2, 4, 5, 3).reshape(B, T, L * G * G, self.outputs)
        picked = flat.gather(2, index[..., None].expand(-1, -1, -1, self.outputs))
        offset = torch.tanh(picked[..., -2:])
        cells = torch.stack([gx, gy], -1).to(offset.dtype) + 0.5 + offset
        room = (cells / G * 2 - 1) * self.extent
        ego = world_to_ego(room, view.pose[:, :, None])
        position = torch.cat([ego, (level.to(ego.dtype) * OBJECT_SIZE)[..., None]], -1)
        return {
            "more": top,
            "color": picked[..., 1 : 1 + NC],
            "shape": picked[..., 1 + NC : 1 + NC + self.ns],
            "position": position,
            "maps": maps,
            "pose": view.pose,
        }

    def slots(self, view: MapView) -> dict[str, torch.Tensor]:
        """The ``enumerate_cap`` peaks of every step, as ``forward`` lists them (no query is needed)."""
        return self.forward(view, {})

    def loss(self, pred, batch, per_step=False):
        maps = pred["maps"]
        B, T, L, _, G, _ = maps.shape
        valid = batch["valid"][:, None].expand(-1, T, -1)  # (B, T, N)
        position = batch["position"]
        room = ego_to_world(position[..., :2], pred["pose"][:, :, None])
        cells = (room / self.extent + 1) / 2 * G - 0.5  # continuous cell coordinates, centre of cell k at k
        level = (position[..., 2] / OBJECT_SIZE).round().clamp(0, L - 1).long()
        inside = valid & (cells >= -0.5).all(-1) & (cells < G - 0.5).all(-1)
        cell = cells.round().clamp(0, G - 1).long()
        grid = torch.arange(G, device=maps.device, dtype=cells.dtype)
        dx2 = (grid - cells[..., :1]) ** 2  # (B, T, N, G) over x
        dy2 = (grid - cells[..., 1:]) ** 2
        gauss = torch.exp(-(dy2[..., :, None] + dx2[..., None, :]) / (2 * self.sigma**2))  # (B, T, N, G, G)
        on_level = F.one_hot(level, L).to(gauss.dtype) * inside[..., None]  # (B, T, N, L)
        target = (gauss[:, :, :, None] * on_level[..., None, None]).amax(2)  # (B, T, L, G, G)
        index = (level * G + cell[..., 1]) * G + cell[..., 0]  # (B, T, N)
        peaks = torch.zeros(B, T, L * G * G, dtype=torch.bool, device=maps.device)
        peaks.scatter_(2, torch.where(inside, index, 0), inside)
        peaks = peaks.view(B, T, L, G, G)
        count = inside.sum(-1).clamp_min(1).to(maps.dtype)  # (B, T)
        focal = focal_loss(maps[:, :, :, 0], target, peaks).sum(2) / count
        flat = maps.permute(0, 1, 2, 4, 5, 3).reshape(B, T, L * G * G, self.outputs)
        at = flat.gather(2, torch.where(inside, index, 0)[..., None].expand(-1, -1, -1, self.outputs))
        color = batch["color"][:, None].expand(-1, T, -1)
        shape = batch["shape"][:, None].expand(-1, T, -1)
        ce = F.cross_entropy(at[..., 1 : 1 + NC].flatten(0, 2), color.flatten(), reduction="none").view(B, T, -1)
        ce = ce + F.cross_entropy(
            at[..., 1 + NC : 1 + NC + self.ns].flatten(0, 2), shape.flatten(), reduction="none"
        ).view(B, T, -1)
        l1 = (torch.tanh(at[..., -2:]) - (cells - cell.to(cells.dtype))).abs().sum(-1)
        parts = masked_mean(ce + l1, inside, per_step)
        return (focal if per_step else focal.mean()) + parts
