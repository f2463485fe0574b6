"""Configuration of the scene-understanding model: encoder, embedding and streams."""

from __future__ import annotations

from dataclasses import dataclass

from activescene.errors import ConfigError
from activescene.models.registry import ENCODERS, STREAMS


@dataclass(frozen=True)
class ModelConfig:
    """Sizes are fields; the thesis sizes are the ``configs/thesis.yaml`` preset."""

    encoder: str = "cnn_lstm"
    """Registered encoder: the thesis's ``cnn``, ``cnn_lstm``, ``convlstm``, and ``scene_map`` (a top-down map
    memory, ``activescene.models.scene_map``); see ``activescene.models.ENCODERS``."""
    resolution: int = 128
    """Square input frames of this many pixels; a dataset of another size is refused."""
    channels: int = 128
    """Width of every convolution (``scene_map``: of the quarter-resolution part of its backbone)."""
    conv_layers: int = 5
    """Stride-2 convolutions of the frame CNN (kernels 7, 5, ..., 5, 3); 5 flattens 128 px to 4 x 4."""
    convlstm_conv_layers: int = 3
    """Convolutions before the ConvLSTM cell (the rest of ``conv_layers`` follow it)."""
    recurrent_size: int = 2048
    """Hidden size of the LSTM (``cnn_lstm``)."""
    recurrent_skip: bool = False
    """``cnn_lstm``: feed the current frame's CNN features to the fully connected layers beside the LSTM's
    output (a path around the LSTM). Off in the thesis's architecture."""
    embedding: int = 2048
    """Size of the scene embedding."""
    fc_layers: int = 4
    """Fully connected layers that produce the embedding."""
    conv_norm: str = "group"
    """Normalisation after each convolution: ``group`` (per sample), ``batch`` or ``none`` (the original)."""
    norm: str = "batch"
    """Normalisation between the fully connected layers: ``batch`` (the original), ``layer`` or ``none``.
    BatchNorm removes what all scenes share; with LayerNorm the class streams sat at chance twice as long."""
    head_hidden: int = 512
    """Hidden width of every stream's MLP."""
    query_frequencies: int = 4
    """Fourier frequencies of position and pixel queries (0: the raw coordinates)."""
    streams: tuple[str, ...] = ()
    """Supervised streams to build and train; empty: every registered one (``activescene.models.STREAMS``),
    which the built model's config then lists by name."""
    max_objects: int = 10
    """Object slots per scene in the targets (scenes with more are refused)."""
    enumerate_cap: int = 12
    """The enumerate stream stops after this many objects."""
    list_threshold: float = 0.5
    """The has-more probability below which the enumerate stream's listing stops (the thesis's 0.5): a decoding
    choice, not a weight, so ``activescene calibrate`` chooses it for a trained model on a val part."""
    matching: str = "hungarian"
    """Pairing of enumerated and true objects: ``hungarian`` (SciPy) or ``closest_first``."""
    match_class_weight: float = 1.0
    """Weight of the class term in the matching cost (0: position only, as in the thesis)."""
    depth_scale: float = 0.2
    """Depth input is tanh(depth_scale * depth)."""
    dense_weight: float = 0.0
    """Weight of the per-pixel class loss (``activescene.models.dense``; 0: no dense head, the thesis's)."""
    dense_layer: int = 2
    """``cnn``, ``cnn_lstm``: the dense head reads the map after this many convolutions (``convlstm``: the
    map its cell reads; ``scene_map``: its half-resolution map)."""
    pose_weight: float = 1.0
    """``scene_map``: weight of the loss of its pose head (the camera's azimuth and tilt as targets)."""
    map_memory: bool = True
    """``scene_map``: keep the map from frame to frame (false: each frame's map alone, the memoryless twin)."""
    map_size: int = 16
    """``scene_map``: cells along each side of the map."""
    map_extent: float = 1.0
    """``scene_map``: the map covers [-extent, extent]^2 metres around the room's centre (objects lie within
    0.85 m of it)."""
    map_levels: int = 2
    """``scene_map``: height levels of one object height each (stacks are two high)."""
    map_cell_channels: int = 8
    """``scene_map``: numbers per cell and level: the embedding is levels x size^2 x these, plus 3 for the pose."""
    map_stem_channels: int = 32
    """``scene_map``: width of the backbone's half-resolution stem."""
    map_feature_channels: int = 32
    """``scene_map``: width of the dense feature map that is lifted into the room."""
    map_blocks: int = 2
    """``scene_map``: residual blocks at a quarter of the resolution."""
    map_evidence_channels: int = 32
    """``scene_map``: width of what a frame writes into a cell, before the memory's gated update."""
    map_reader_channels: int = 32
    """``scene_map``: width of the decoded map the streams read."""
    fov_deg: float = 90.0
    """The rig's horizontal field of view (docs/world.md): ``scene_map`` lifts pixels with it."""
    mount_height: float = 0.4
    """The rig's camera height above the floor, metres."""
    ring_radius: float = 1.2
    """The radius of the rig's ring of views, metres."""
    q_values: bool = False
    """Add the active-vision head: 7 action values from the embedding (trained by ``train.active``)."""
    q_detach_embedding: bool = True
    """Keep the Q loss out of the encoder, so that the supervised streams alone shape the embedding."""
    q_head: str = "mlp"
    """The Q stream's design: ``mlp`` (the thesis's: an MLP over the flat embedding) or ``views``
    (``scene_map`` only: each move scored by the map as its target view would see it,
    ``activescene.models.view_scorer``)."""
    q_channels: int = 32
    """``q_head: views``: width of the scorer's convolutions."""
    q_margin: float = 0.0
    """The greedy policy keeps sweeping (the largest move, the way it last went) unless another move's Q value
    leads by more than this (0: plain argmax). A decision rule, not a weight: chosen on a val part
    (docs/active.md)."""

    def rig(self) -> dict[str, float]:
        """The cameras this model is built for, as the scene JSON names them (``data.clips.check_camera``)."""
        return {"fov_deg": self.fov_deg, "radius": self.ring_radius, "mount_height": self.mount_height}

    def validate(self) -> None:
        # The registries are full here: importing this module ran ``activescene.models``' __init__, which imports
        # every module that registers (models/model.py and what it imports), before any config can exist.
        if self.encoder not in ENCODERS:
            raise ConfigError(f"model.encoder: unknown encoder {self.encoder!r}; registered: {sorted(ENCODERS)}")
        if not 0.0 < self.list_threshold < 1.0:
            raise ConfigError(f"model.list_threshold: must lie in (0, 1), got {self.list_threshold}")
        unknown = [s for s in self.streams if s not in STREAMS]
        if unknown:
            raise ConfigError(f"model.streams: unknown stream(s) {unknown}; registered: {list(STREAMS)}")
        if self.resolution < 8 or self.resolution % (2**self.conv_layers):
            raise ConfigError(
                f"model.resolution: {self.resolution} must be a multiple of 2^conv_layers = {2**self.conv_layers}"
            )
        if not 1 <= self.convlstm_conv_layers <= self.conv_layers:
            raise ConfigError("model.convlstm_conv_layers must lie in 1..conv_layers")
        if self.conv_norm not in ("group", "batch", "none"):
            raise ConfigError(f"model.conv_norm: expected group, batch or none, got {self.conv_norm!r}")
        if self.norm not in ("batch", "layer", "none"):
            raise ConfigError(f"model.norm: expected batch, layer or none, got {self.norm!r}")
        if self.matching not in ("hungarian", "closest_first"):
            raise ConfigError(f"model.matching: expected hungarian or closest_first, got {self.matching!r}")
        if self.encoder == "scene_map":
            if self.resolution % 4:
                raise ConfigError(f"model.resolution: scene_map needs a multiple of 4, got {self.resolution}")
            if self.pose_weight <= 0:
                raise ConfigError("model.pose_weight: scene_map places what it sees with its pose estimate; "
                                  "a weight of 0 would leave the pose head untrained")  # fmt: skip
        if self.q_head not in ("mlp", "views"):
            raise ConfigError(f"model.q_head: expected mlp or views, got {self.q_head!r}")
        if self.q_head == "views" and self.encoder != "scene_map":
            raise ConfigError(f"model.q_head: views reads a scene_map model's map; {self.encoder} has none (use mlp)")
        if not self.q_margin >= 0:
            raise ConfigError(f"model.q_margin: must be 0 or more, got {self.q_margin}")
        if self.q_channels < 1:
            raise ConfigError(f"model.q_channels: must be positive, got {self.q_channels}")
        if self.dense_weight < 0 or self.pose_weight < 0:
            raise ConfigError("model.dense_weight and model.pose_weight must not be negative")
        if not 1 <= self.dense_layer <= self.conv_layers:
            raise ConfigError(
                f"model.dense_layer: must lie in 1..conv_layers ({self.conv_layers}), got {self.dense_layer}"
            )
        for name in ("map_size", "map_levels", "map_cell_channels", "map_stem_channels", "map_feature_channels",
                     "map_evidence_channels", "map_reader_channels"):  # fmt: skip
            if getattr(self, name) < 1:
                raise ConfigError(f"model.{name}: must be positive, got {getattr(self, name)}")
        if self.map_extent <= 0:
            raise ConfigError(f"model.map_extent: must be positive, got {self.map_extent}")
        for name in ("channels", "embedding", "fc_layers", "head_hidden", "recurrent_size", "max_objects"):
            if getattr(self, name) < 1:
                raise ConfigError(f"model.{name}: must be positive, got {getattr(self, name)}")
