"""The scene map: a top-down memory of the room that every stream addresses by place.

Each frame goes through a small convolutional backbone that keeps a dense
feature map (half the input resolution) and learns, from per-pixel labels,
what every pixel shows. A pose head estimates, from the same frame, where the
camera stands and how it is turned (``model.scene_map.pose_model``): on the ring of the
thesis's rig its azimuth and tilt, or on any rig its full pose (foot point,
heading, height, tilt); no pose is ever an input. With those estimates and
the frame's own depth, every feature is lifted to a point in the room and
splatted into a grid of cells over the object disc,
``size`` x ``size`` cells and ``levels`` height levels of one
object height each (a stack is two objects high). A gated recurrent cell per
cell merges what the frame saw there into the memory; cells the frame does not
see keep what they held, so objects that leave the view or hide behind the
obstacle stay on the map.

The scene embedding is the map (``levels * size**2 * cell_channels``
numbers), the orientation memory (``scene_map.orientation``: per cell the mean
room-frame yaw pairs and log(1 + points)), the current view's depth
(``view_depth``) and the current pose estimate (``geometry.POSE_FIELDS``), so it
answers in the ego frame of the latest view (``activescene.models.map_streams``).

The intrinsics are the dataset's (``ModelConfig.fov_deg``, checked against its
manifest); a ``ring`` pose model also takes the ring's radius and camera height
as given (``ring_radius``, ``mount_height``), a ``free`` one estimates them.

Every field this encoder alone reads is in ``model.scene_map`` (``SceneMapConfig``).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from activescene.errors import ConfigError
from activescene.models.config import ORIENTATION_WIDTH, ModelConfig
from activescene.models.dense import DenseHead
from activescene.models.encoders import Encoder, centre, conv_norm, he_conv
from activescene.models.geometry import (
    HEIGHT,
    MAX_TILT,
    MOTION_SIZE,
    POSE_SIZE,
    TILT,
    camera_rays,
    cell_index,
    depth_from_input,
    ego_points,
    ego_to_world,
    place_step,
    ring_pose,
    splat,
    track_poses,
)
from activescene.models.registration import ScanMatcher
from activescene.models.registry import register_encoder
from activescene.models.streams import fourier_features
from activescene.models.yaw import YAW_PERIODS, ego_x_angle, turn_yaw_pairs
from activescene.scene.world import OBJECT_SIZE

REGISTER_STRIDE = 4
"""``model.scene_map.register`` matches every 4th pixel's depth each way (256 points of a 64-px frame)."""

# ----------------------------------------------------------------------------- backbone


class ResidualBlock(nn.Module):
    def __init__(self, channels: int, norm: str) -> None:
        super().__init__()
        self.body = nn.Sequential(
            he_conv(channels, channels, 3, stride=1),
            conv_norm(norm, channels),
            nn.LeakyReLU(0.1),
            he_conv(channels, channels, 3, stride=1),
            conv_norm(norm, channels),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.leaky_relu(x + self.body(x), 0.1)


class DenseBackbone(nn.Module):
    """Frames (N, 4, H, W) -> a dense feature map (N, C, H/2, W/2) and the context map (N, C2, H/4, W/4).

    A stride-2 stem keeps half the resolution (far objects are 3 to 5 pixels wide at 64 px); a second
    stride-2 convolution and residual blocks at a quarter give context; the quarter map is upsampled and
    fused with the stem's, as in a U-Net.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        m = config.scene_map
        c1, c2, cf, norm = m.stem_channels, config.channels, m.feature_channels, config.conv_norm
        self.stem = nn.Sequential(he_conv(4, c1, 5), conv_norm(norm, c1), nn.LeakyReLU(0.1))
        self.down = nn.Sequential(he_conv(c1, c2, 3), conv_norm(norm, c2), nn.LeakyReLU(0.1))
        self.blocks = nn.Sequential(*[ResidualBlock(c2, norm) for _ in range(m.blocks)])
        self.fuse = nn.Sequential(
            nn.Conv2d(c1 + c2, cf, 1),
            conv_norm(norm, cf),
            nn.LeakyReLU(0.1),
            he_conv(cf, cf, 3, stride=1),
            conv_norm(norm, cf),
            nn.LeakyReLU(0.1),
        )
        self.global_channels = c2

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        half = self.stem(x)
        quarter = self.blocks(self.down(half))
        up = F.interpolate(quarter, scale_factor=2.0, mode="nearest")
        return self.fuse(torch.cat([half, up], 1)), quarter


# ----------------------------------------------------------------------------- the encoder


@register_encoder("scene_map")
class SceneMapEncoder(Encoder):
    """Per-frame dense CNN, lifted by depth and the estimated pose into a top-down map with a memory."""

    embedding_kind = "map"

    @property
    def embedding_bounds(self) -> tuple[float, float]:
        """The memory is a gated mix of GRU states in (-1, 1); the view's depth, where kept, in [0, 1); the pose a
        unit vector, a foot point within 2 m of the room's centre, a height within 0.9 m and a tilt within 0.5 rad:
        (-2, 2). The orientation memory (``orientation``) holds the convolution's pairs, unbounded, and
        log(1 + points): then any float32, as the thesis's encoders' embeddings."""
        if self.orient is None:
            return (-2.0, 2.0)
        return float(-np.finfo(np.float32).max), float(np.finfo(np.float32).max)

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        G, L = config.scene_map.size, config.scene_map.levels
        self.size, self.levels, self.cell = G, L, config.scene_map.cell_channels
        self.backbone = DenseBackbone(config)
        cf = config.scene_map.feature_channels
        self.seg = DenseHead(cf, config.world.num_classes) if config.dense_weight > 0 else None
        h = config.head_hidden
        self.pose_model = config.scene_map.pose_model
        c2 = self.backbone.global_channels
        if config.scene_map.pose_model == "ring":  # the azimuth and tilt from the context map's mean (cos, sin, tilt)
            self.pose_map = None
            self.pose = nn.Sequential(nn.Linear(c2, h), nn.LeakyReLU(0.1), nn.Linear(h, 3))
        else:  # where the camera stands needs where in the frame the walls are: the map itself, with its depth
            self.pose_map = nn.Sequential(
                nn.Conv2d(c2 + 1, c2, 3, 2, 1),
                nn.LeakyReLU(0.1),
                nn.Conv2d(c2, 32, 3, 2, 1),
                nn.LeakyReLU(0.1),
                nn.AdaptiveAvgPool2d(4),
                nn.Flatten(),
            )
            self.pose = nn.Sequential(nn.Linear(32 * 16, h), nn.LeakyReLU(0.1), nn.Linear(h, 7))
        self.height_frequencies = 3
        self.value = nn.Sequential(
            nn.Linear(cf + 1 + 2 * self.height_frequencies, config.scene_map.evidence_channels),
            nn.LeakyReLU(0.1),
            nn.Linear(config.scene_map.evidence_channels, config.scene_map.evidence_channels),
        )
        self.orient = None
        self.orient_width = ORIENTATION_WIDTH if config.scene_map.orientation else 0
        if config.scene_map.orientation:
            pairs = 2 * len(YAW_PERIODS)
            if config.scene_map.orientation_input == "features":  # the backbone's half-resolution features
                self.orient = nn.Conv2d(cf, pairs, 1)
            else:  # its own small CNN on the RGB-D frame, down to the features' half resolution
                self.orient = nn.Sequential(
                    nn.Conv2d(4, 32, 3, 1, 1),
                    nn.LeakyReLU(0.1),
                    nn.Conv2d(32, 32, 3, 2, 1),
                    nn.LeakyReLU(0.1),
                    nn.Conv2d(32, 32, 3, 1, 1),
                    nn.LeakyReLU(0.1),
                    nn.Conv2d(32, 32, 3, 1, 2, dilation=2),
                    nn.LeakyReLU(0.1),
                    nn.Conv2d(32, pairs, 1),
                )
        self.memory = nn.GRUCell(config.scene_map.evidence_channels + 1, self.cell)
        self.register_buffer("rays", camera_rays(config.resolution, 2, config.fov_deg), persistent=False)
        self.remember = config.scene_map.memory
        self.view_side = config.scene_map.view_depth

    @property
    def embedding_size(self) -> int:
        sm = self.config.scene_map
        return sm.map_numbers + sm.orientation_numbers + self.view_side**2 + POSE_SIZE

    def init_state(self, batch: int, device: torch.device | str = "cpu"):
        """Per cell: the map memory's ``cell_channels``, then (``orientation``) the mean pairs and log(1 + points)."""
        return torch.zeros(batch * self.levels * self.size * self.size, self.cell + self.orient_width, device=device)

    def frame_evidence(
        self, frames: torch.Tensor, place: Callable[[torch.Tensor], torch.Tensor] | None = None, dense: bool = True
    ) -> dict[str, torch.Tensor]:
        """Frames (N, 4, H, W) -> what each frame adds to the map, and its dense predictions.

        ``evidence`` (N * cells, C + 1, and with ``orientation`` 2 * periods + 1 more: the turned yaw pairs' sums
        and the points): mean lifted feature per cell and log(1 + points); ``seen`` (N * cells,)
        1 where the frame saw the cell, else 0; ``estimate`` (N, POSE_SIZE), the pose head's, and ``pose``, the
        pose the frame is placed with: the estimate, or ``place(estimate)`` (dead reckoning from odometry);
        with a dense head and ``dense``, ``seg`` (N, labels, H/2, W/2); with ``model.scene_map.view_depth`` V,
        ``view`` (N, V * V), the frame's depth input (tanh(depth_scale * d)) at every (H / V)-th pixel."""
        c = self.config
        feats, context = self.backbone(centre(frames).contiguous(memory_format=torch.channels_last))
        estimate = self.pose_head(context, frames)
        pose = estimate if place is None else place(estimate.detach())
        # Geometry from the pose estimate (no gradient through it: the pose head learns from its own loss).
        depth = depth_from_input(frames[:, 3, 1::2, 1::2], c.depth_scale)  # the pixel each feature is lifted at
        geometry_pose = pose.detach()
        ego = ego_points(depth, self.rays, geometry_pose[:, TILT, None, None], geometry_pose[:, HEIGHT, None, None])
        N = frames.shape[0]
        ego = ego.reshape(N, -1, 3)
        world = ego_to_world(ego[..., :2], geometry_pose[:, None])
        z = ego[..., 2]
        level = (z / OBJECT_SIZE).floor().clamp(0, self.levels - 1).long()
        keep = (depth.reshape(N, -1) > 0) & (z > -0.5 * OBJECT_SIZE) & (z < (self.levels + 0.25) * OBJECT_SIZE)
        cells = (world + c.scene_map.extent) / (2 * c.scene_map.extent) * self.size - 0.5
        index = cell_index(cells, level, keep, self.size, self.levels).flatten()
        kept = index >= 0  # about a third of the points: only they are worth the value MLP and the scatter
        local = fourier_features(
            (z - level * OBJECT_SIZE).flatten()[kept, None] / OBJECT_SIZE, self.height_frequencies, math.pi
        )
        point_features = feats.flatten(2).transpose(1, 2).flatten(0, 1)[kept]
        values = self.value(torch.cat([point_features, local], -1))
        sums, counts = splat(values, index[kept], N * self.levels * self.size * self.size)
        mean = sums / counts[:, None].clamp_min(1.0)
        evidence = torch.cat([mean, torch.log1p(counts)[:, None]], -1)
        if self.orient is not None:  # the orientation memory's part: the turned pairs' sums and the points
            seen_by = feats if self.config.scene_map.orientation_input == "features" else centre(frames)
            turned, _ = splat(self._room_orientation(seen_by, geometry_pose, kept), index[kept], len(counts))
            evidence = torch.cat([evidence, turned, counts[:, None]], -1)
        seen = (counts > 0).to(mean.dtype)[:, None]
        out = {"evidence": evidence, "seen": seen, "pose": pose, "estimate": estimate}
        if self.seg is not None and dense:
            out["seg"] = self.seg(feats)
        if self.view_side:
            s = frames.shape[-1] // self.view_side
            out["view"] = frames[:, 3, s // 2 :: s, s // 2 :: s].flatten(1)
        return out

    def _room_orientation(self, feats: torch.Tensor, pose: torch.Tensor, kept: torch.Tensor) -> torch.Tensor:
        """Per kept point (P, 2 * periods): the orientation pairs the ``orient`` convolution gives, from ``feats``
        (the backbone's features or the frames, ``orientation_input``), in each frame's ego frame, turned into
        the room frame by its pose's heading (an ego yaw plus the ego x axis's angle)."""
        N, periods = feats.shape[0], len(YAW_PERIODS)
        ego = self.orient(feats).flatten(2).transpose(1, 2).reshape(N, -1, periods, 2)
        room = turn_yaw_pairs(ego, ego_x_angle(pose)[:, None].expand(ego.shape[:2]))
        return room.flatten(2).flatten(0, 1)[kept]

    def pose_head(self, context: torch.Tensor, frames: torch.Tensor) -> torch.Tensor:
        """The backbone's context map (N, C, H/4, W/4) of frames (N, 4, H, W) -> pose estimates (N, POSE_SIZE).
        ``ring``: from the map's mean, the azimuth's unit vector and the tilt, placed on the ring
        (``geometry.ring_pose``); ``free``: from the map and the frame's depth at its resolution, by two strided
        convolutions, the heading's unit vector, the foot point (within 2 m of the centre), the height (within
        0.4 +- 0.5 m) and the tilt."""
        if self.pose_map is None:
            raw = self.pose(context.mean((2, 3)))
        else:
            stride = frames.shape[-1] // context.shape[-1]
            depth = frames[:, 3:4, stride // 2 :: stride, stride // 2 :: stride]
            raw = self.pose(self.pose_map(torch.cat([context, depth], 1)))
        tilt = MAX_TILT * torch.tanh(raw[:, -1] / MAX_TILT)
        unit = F.normalize(raw[:, :2], dim=-1, eps=1e-6)
        if self.pose_model == "ring":
            return ring_pose(unit, tilt, self.config.scene_map.ring_radius, self.config.scene_map.mount_height)
        position = 2.0 * torch.tanh(raw[:, 2:4] / 2.0)
        height = 0.4 + 0.5 * torch.tanh(raw[:, 4] / 0.5)
        return torch.cat([unit, position, height[:, None], tilt[:, None]], -1)

    def _update(self, memory: torch.Tensor, evidence: torch.Tensor, seen: torch.Tensor) -> torch.Tensor:
        if not self.remember:
            memory = torch.zeros_like(memory)
        rows = seen[:, 0].nonzero()[:, 0]  # a frame sees a few of the cells: the GRU runs on those alone
        kept = memory[rows]
        if self.orient is None:
            return memory.index_put((rows,), kept + (self.memory(evidence[rows], kept) - kept))
        D, E = self.cell, evidence.shape[1] - 2 * len(YAW_PERIODS) - 1  # the GRU's part, then the orientation's
        state = kept[:, :D] + (self.memory(evidence[rows, :E], kept[:, :D]) - kept[:, :D])
        before = torch.expm1(kept[:, -1:])  # points so far; their mean pairs, then this frame's sums and points
        points = before + evidence[rows, -1:]
        mean = (kept[:, D:-1] * before + evidence[rows, E:-1]) / points.clamp_min(1.0)
        return memory.index_put((rows,), torch.cat([state, mean, torch.log1p(points)], -1))

    def _embedding(self, memory: torch.Tensor, pose: torch.Tensor, view: torch.Tensor | None = None) -> torch.Tensor:
        """The embedding's layout: the map (``SceneMapConfig.map_numbers``), the orientation memory if kept
        (``orientation_numbers``), the current view's depth if kept (``view_depth``), the pose (the last
        ``POSE_SIZE``)."""
        kept = [] if view is None else [view]
        B = pose.shape[0]
        if self.orient is None:
            return torch.cat([memory.reshape(B, -1), *kept, pose], -1)
        cells = memory.view(B, -1, memory.shape[-1])
        return torch.cat(
            [cells[..., : self.cell].reshape(B, -1), cells[..., self.cell :].reshape(B, -1), *kept, pose], -1
        )

    def encode(
        self, frames: torch.Tensor, motion: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """(B, T, 4, H, W) -> embeddings (B, T, E) and the dense predictions (``seg``, ``pose``: the pose head's
        estimates) per frame. ``motion`` (B, T, MOTION_SIZE), for a model that takes odometry: the agent's own
        motion into each frame, by which every frame after the first is placed (``geometry.track_poses``)."""
        B, T = frames.shape[:2]
        self._check_motion(motion, (B, T))
        place = None
        if motion is not None:

            def place(estimate):
                return self.track(estimate.view(B, T, -1), motion, frames).reshape(B * T, -1)

        out = self.frame_evidence(frames.reshape(B * T, *frames.shape[2:]), place)
        cells = self.levels * self.size * self.size
        evidence = out["evidence"].view(B, T, cells, -1)
        seen = out["seen"].view(B, T, cells, 1)
        pose = out["pose"].view(B, T, POSE_SIZE)
        view = out["view"].view(B, T, -1) if "view" in out else None
        memory = self.init_state(B, frames.device)
        embs = []
        for t in range(T):
            memory = self._update(memory, evidence[:, t].reshape(B * cells, -1), seen[:, t].reshape(B * cells, 1))
            embs.append(self._embedding(memory, pose[:, t], None if view is None else view[:, t]))
        aux = {"pose": out["estimate"].view(B, T, POSE_SIZE)}
        if "seg" in out:
            aux["seg"] = out["seg"].view(B, T, *out["seg"].shape[1:])
        return torch.stack(embs, 1), aux

    def forward(self, frames: torch.Tensor, motion: torch.Tensor | None = None) -> torch.Tensor:
        return self.encode(frames, motion)[0]

    def track(self, estimates: torch.Tensor, motion: torch.Tensor, frames: torch.Tensor | None = None) -> torch.Tensor:
        """Where frames with these estimates (B, T, POSE_SIZE) and motions (B, T, MOTION_SIZE) are placed; with
        ``model.scene_map.register``, each also matched against the earlier frames' depth (``frames`` (B, T, 4,
        H, W), then needed)."""
        sm = self.config.scene_map
        refine = None
        if sm.register:
            if frames is None:
                raise ConfigError("model.scene_map.register matches each frame's depth: pass the frames")
            depth = depth_from_input(frames[:, :, 3], self.config.depth_scale)
            matcher = self.matcher(frames.shape[0], frames.device)

            def refine(t, pose):
                return matcher.refine(depth[:, t], pose)

        return track_poses(estimates, motion, self.config.motion_noise(), sm.pose_sigma, refine)

    def matcher(self, batch: int, device: torch.device | str = "cpu") -> ScanMatcher:
        """A scan matcher for ``batch`` clips of this model's frames (``model.scene_map.register``)."""
        rays = camera_rays(self.config.resolution, 1, self.config.fov_deg, device)
        return ScanMatcher(batch, rays, REGISTER_STRIDE)

    def place(self, previous, motion: torch.Tensor, estimate: torch.Tensor, refine=None):
        """One frame's ``geometry.place_step`` with this model's odometry error and ``pose_sigma``; ``refine``
        (pose -> pose; with ``model.scene_map.register``, the scene's ``ScanMatcher`` on this frame's depth)
        then moves the placed pose."""
        pose, variance = place_step(
            previous, motion, estimate, self.config.motion_noise(), self.config.scene_map.pose_sigma
        )
        return (pose if refine is None else refine(pose)), variance

    def _check_motion(self, motion: torch.Tensor | None, batch: tuple[int, ...]) -> None:
        if self.config.scene_map.odometry and motion is None:
            raise ConfigError(
                "this model places its frames by the agent's own motion (model.scene_map.odometry): "
                "pass the motion into each frame (odometry, (..., 3): dx, dy in metres, dheading in "
                "radians)"
            )
        if motion is not None and tuple(motion.shape) != (*batch, MOTION_SIZE):
            raise ConfigError(f"motion: expected shape {(*batch, MOTION_SIZE)}, got {tuple(motion.shape)}")

    def step(self, frame: torch.Tensor, state, place: Callable[[torch.Tensor], torch.Tensor] | None = None):
        return self.integrate(self.observe(frame, place), state)

    def observe(
        self, frames: torch.Tensor, place: Callable[[torch.Tensor], torch.Tensor] | None = None
    ) -> dict[str, torch.Tensor]:
        """Frames (N, 4, H, W) -> what each adds to the map: ``evidence`` (N, cells, C + 1, as
        ``frame_evidence``'s), ``seen`` (N, cells, 1)
        and ``pose`` (N, POSE_SIZE) (and ``view``, with ``view_depth``), the state-free part of ``step`` (the
        backbone, the lifting, the splat).
        ``place``: the pose head's estimates (N, POSE_SIZE) -> the poses to place the frames with (for a model
        that takes odometry, ``place_step`` from the last frame; default: the estimates)."""
        out = self.frame_evidence(frames, place, dense=False)  # the dense predictions are not returned
        N, cells = frames.shape[0], self.levels * self.size * self.size
        observed = {
            "evidence": out["evidence"].view(N, cells, -1),
            "seen": out["seen"].view(N, cells, 1),
            "pose": out["pose"],
        }
        if "view" in out:
            observed["view"] = out["view"]
        return observed

    def integrate(self, observed: dict[str, torch.Tensor], state):
        memory = self._update(state, observed["evidence"].flatten(0, 1), observed["seen"].flatten(0, 1))
        return self._embedding(memory, observed["pose"], observed.get("view")), memory

    def select_state(self, state, index):
        return state.view(-1, self.levels * self.size * self.size, state.shape[-1])[index].flatten(0, 1)


class FrameTracker:
    """One clip's placement, a frame at a time, for a model that takes odometry: the last placed pose and its
    variance, and (``model.scene_map.register``) the scan matcher of the frames so far. ``placer(motion, frame)``
    gives ``SceneMapEncoder.step`` its ``place`` for the next frame. The query API's ``Scene`` and the active
    environments keep one per scene they watch."""

    def __init__(self, encoder: SceneMapEncoder, device: torch.device | str) -> None:
        self.encoder, self.device = encoder, device
        self.placed: tuple[torch.Tensor, torch.Tensor] | None = None
        self.matcher: ScanMatcher | None = None

    def placer(self, motion: torch.Tensor, frame: torch.Tensor) -> Callable[[torch.Tensor], torch.Tensor]:
        """``motion`` (1, MOTION_SIZE): the agent's motion into this frame (zeros for the first); ``frame``
        (1, 4, H, W): the network's input, whose depth the scan matcher reads."""
        refine = None
        if self.encoder.config.scene_map.register:
            if self.matcher is None:
                self.matcher = self.encoder.matcher(1, self.device)
            metres = depth_from_input(frame[:, 3].to(self.device), self.encoder.config.depth_scale)

            def refine(pose: torch.Tensor) -> torch.Tensor:
                return self.matcher.refine(metres, pose)

        def place(estimate: torch.Tensor) -> torch.Tensor:
            self.placed = self.encoder.place(self.placed, motion.to(estimate.device), estimate, refine)
            return self.placed[0]

        return place
