"""Configuration of the scene-understanding model: encoder, embedding and streams."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

from activescene.config import from_dict
from activescene.data.spec import DEPTH_SCALE, InputSpec
from activescene.data.targets import ODOMETRY_NOISE
from activescene.errors import ConfigError
from activescene.models.registry import ENCODERS, STREAMS
from activescene.scene.config import MAX_PER_CLASS, is_per_class
from activescene.scene.world import THESIS, YAW_SYMMETRY_DEG, Shape, World

WIDTH_LIMIT = 8192
"""The widest layer a model may ask for (``ModelConfig.validate``): the bundled models use at most 2,048."""


ORIENTATION_WIDTH = 7
"""Numbers per cell of the orientation memory: a (cos, sin) pair for each of the three yaw symmetry periods and
log(1 + points written)."""


@dataclass(frozen=True)
class SceneMapConfig:
    """``model.scene_map``: what only the ``scene_map`` encoder reads (``activescene.models.scene_map``): the map's
    size and widths, the backbone's, and how each frame's camera pose is found."""

    memory: bool = True
    """Keep the map from frame to frame (false: each frame's map alone, the memoryless twin)."""
    size: int = 16
    """Cells along each side of the map."""
    extent: float = 1.0
    """The map covers [-extent, extent]^2 metres around the room's centre (objects lie within 0.85 m of it)."""
    levels: int = 2
    """Height levels of one object height each (stacks are two high)."""
    cell_channels: int = 8
    """Numbers per cell and level: the embedding is levels x size^2 x these, plus the pose
    (``geometry.POSE_SIZE``)."""
    stem_channels: int = 32
    """Width of the backbone's half-resolution stem."""
    feature_channels: int = 32
    """Width of the dense feature map that is lifted into the room."""
    blocks: int = 2
    """Residual blocks at a quarter of the resolution."""
    evidence_channels: int = 32
    """Width of what a frame writes into a cell, before the memory's gated update."""
    reader_channels: int = 32
    """Width of the decoded map the streams read."""
    ray_samples: int = 24
    """Points along each queried pixel's ray at which the pixel -> class stream reads the map, evenly over
    0.2 to 2.8 m of depth, composited front to back (``map_streams.MapPixelToClass``)."""
    view_depth: int = 0
    """Keep the current view's depth in the embedding, subsampled to this many pixels a side (0: none, the map and
    the pose alone). The pixel -> class stream then reads the map where the queried pixel's surface is instead
    of along its whole ray; no other stream reads it."""
    orientation: bool = False
    """Keep an orientation memory beside the map: a 1 x 1 convolution gives every lifted feature, per yaw symmetry
    period (``yaw.YAW_PERIODS``), a (cos, sin) pair of its orientation in the frame's ego frame; the pairs
    are turned into the room frame by the pose's heading (exactly) and every cell keeps their running mean over
    the frames and the log of how many points it holds. The yaw stream reads that mean where the object is, a
    short path from the pixels (docs/world.md, "Orientation"). What a frame writes into the map itself does not
    depend on which way the frame faced, so the map alone cannot hold a room-frame yaw."""
    orientation_input: str = "features"
    """What the orientation memory's pairs are read from: ``features``, a 1 x 1 convolution on the backbone's
    half-resolution features; ``frames``, a small CNN of its own (four 3 x 3 convolutions, one of stride 2) on
    the RGB-D frame, as the crop probe reads the object's pixels (docs/world.md, "Orientation")."""
    pose_weight: float = 1.0
    """Weight of the loss of its pose head (the camera's pose as targets)."""
    pose_model: str = "ring"
    """What its pose head estimates from each frame. ``ring`` (the thesis's rig): the azimuth on a ring of
    ``ring_radius`` at ``mount_height`` and the tilt; such a model reads ring data only. ``free``: the full pose
    (foot point, heading, height, tilt), so it reads any rig with its field of view (ring, free, path;
    docs/world.md)."""
    odometry: bool = False
    """Take the agent's own motion into each frame as an input (a clip's ``odometry``, with its error,
    ``data.targets.ODOMETRY_NOISE``), as a robot has it: every frame after the first is placed from the last by
    the motion (``geometry.place_step``), so the map needs no room that tells where the camera stands (uniform
    walls). False: each frame is placed by its own estimate."""
    pose_sigma: tuple[float, ...] = ()
    """With ``odometry``: the error of the pose head's own heading and foot point, (degrees, metres). Each frame
    is then placed by a Kalman filter of the dead-reckoned pose and the head's estimate, so long moves lean on
    the estimate and the drift stays bounded; empty (the default): pure dead reckoning. Measured on a val part
    (docs/world.md, "Odometry"); a decision rule, not a weight: set it on a trained model's model.json."""
    register: bool = False
    """With ``odometry``: after each frame is placed (dead reckoning or the filter), move its foot point and
    heading to where its depth meets the earlier frames' (``activescene.models.registration``: scan matching,
    no weights). A decision rule, not a weight, chosen on a val part (docs/evaluation.md)."""
    mount_height: float = 0.4
    """``pose_model: ring``: the ring's camera height above the floor, metres (a ``free`` model estimates it)."""
    ring_radius: float = 1.2
    """``pose_model: ring``: the radius of the ring of views, metres (a ``free`` model estimates where it
    stands)."""

    @property
    def map_numbers(self) -> int:
        """How many numbers of an embedding the map memory is: its first ``levels * size**2 * cell_channels``, laid
        out as (levels, size, size, cell_channels) (``view_geometry.memory_grid`` reads them back)."""
        return self.levels * self.size * self.size * self.cell_channels

    @property
    def orientation_numbers(self) -> int:
        """How many numbers of an embedding the orientation memory is (``orientation``; 0 without it): after the
        map, laid out as (levels, size, size, 2 * periods + 1), each cell's mean pairs and log(1 + points)
        (``view_geometry.orientation_grid``)."""
        return self.levels * self.size * self.size * ORIENTATION_WIDTH if self.orientation else 0

    def check(self, encoder: str) -> None:
        """Refuse what cannot be built; ``encoder``: the model's (the pose fields are scene_map's alone)."""
        if self.pose_model not in ("ring", "free"):
            raise ConfigError(f"model.scene_map.pose_model: expected ring or free, got {self.pose_model!r}")
        if encoder != "scene_map" and (self.pose_model != "ring" or self.pose_sigma or self.odometry):
            raise ConfigError(
                f"model.scene_map.pose_model / odometry / pose_sigma: only scene_map estimates a "
                f"pose; {encoder} has none (leave them at their defaults)"
            )
        if self.orientation_input not in ("features", "frames"):
            raise ConfigError(
                f"model.scene_map.orientation_input: expected features or frames, got {self.orientation_input!r}"
            )
        if encoder != "scene_map" and self.orientation:
            raise ConfigError(f"model.scene_map.orientation: only scene_map keeps a map; {encoder} has none")
        if self.register and not self.odometry:
            raise ConfigError(
                "model.scene_map.register: scan matching corrects the placement by odometry; this "
                "model takes none (model.scene_map.odometry: false)"
            )
        if self.pose_sigma and (len(self.pose_sigma) != 2 or min(self.pose_sigma) <= 0 or not self.odometry):
            raise ConfigError(
                f"model.scene_map.pose_sigma: expected (degrees, metres), both positive, for a model "
                f"with odometry; got {list(self.pose_sigma)} (odometry {self.odometry})"
            )
        if encoder == "scene_map" and self.pose_weight <= 0:
            raise ConfigError(
                "model.scene_map.pose_weight: scene_map places what it sees with its pose estimate; "
                "a weight of 0 would leave the pose head untrained"
            )
        for name in (
            "size",
            "levels",
            "cell_channels",
            "stem_channels",
            "feature_channels",
            "evidence_channels",
            "reader_channels",
            "ray_samples",
        ):
            if getattr(self, name) < 1:
                raise ConfigError(f"model.scene_map.{name}: must be positive, got {getattr(self, name)}")
        if self.view_depth < 0:
            raise ConfigError(f"model.scene_map.view_depth: must be 0 (off) or positive, got {self.view_depth}")
        if self.extent <= 0:
            raise ConfigError(f"model.scene_map.extent: must be positive, got {self.extent}")


@dataclass(frozen=True)
class ModelConfig:
    """Sizes are fields; the thesis sizes are the ``configs/thesis.yaml`` preset."""

    RENAMED: ClassVar[dict[str, str]] = {
        **{
            f"map_{name}": f"scene_map.{name}"
            for name in (
                "size",
                "extent",
                "levels",
                "cell_channels",
                "blocks",
                "stem_channels",
                "feature_channels",
                "evidence_channels",
                "reader_channels",
            )
        },
        "map_memory": "scene_map.memory",
        **{
            name: f"scene_map.{name}"
            for name in ("pose_model", "pose_weight", "odometry", "pose_sigma", "ring_radius", "mount_height")
        },
    }
    """Names of earlier versions, named in the error that refuses them (nothing is read under them)."""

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
    """Supervised streams to build and train; empty: every registered one but the optional ones (``yaw``;
    ``activescene.models.registry.default_streams``), which the built model's config then lists by name."""
    max_objects: int = 10
    """Object slots per scene in the targets (scenes with more are refused)."""
    max_per_class: int = 1
    """Most objects of one class the model reads in a scene (data generated with a larger
    ``scene.max_per_class`` is refused): 1, the thesis's world; up to 3, where class -> position is trained and
    scored against the nearest object of the asked class and stacking and neighbour class skip repeated classes
    (docs/world.md, "Duplicates"). Changes no weight."""
    world: World | str = THESIS
    """The shapes the class heads name, in class order: a preset's name (``thesis``, the default, or
    ``extended``; ``scene.world``), a catalogue file's path (``scene.catalogue``: its names and symmetries are
    kept, not its meshes), or the world as a model's config.json records it. Data of another world is refused
    (docs/world.md, "Worlds")."""
    enumerate_cap: int = 12
    """The enumerate stream stops after this many objects."""
    list_threshold: float = 0.5
    """The has-more probability below which the enumerate stream's listing stops (the thesis's 0.5): a decoding
    choice, not a weight, so ``activescene calibrate`` chooses it for a trained model on a val part."""
    matching: str = "hungarian"
    """Pairing of enumerated and true objects: ``hungarian`` (SciPy) or ``closest_first``."""
    match_class_weight: float = 1.0
    """Weight of the class term in the matching cost (0: position only, as in the thesis)."""
    depth_scale: float = DEPTH_SCALE
    """Depth input is tanh(depth_scale * depth)."""
    dense_weight: float = 0.0
    """Weight of the per-pixel class loss (``activescene.models.dense``; 0: no dense head, the thesis's)."""
    dense_layer: int = 2
    """``cnn``, ``cnn_lstm``: the dense head reads the map after this many convolutions (``convlstm``: the
    map its cell reads; ``scene_map``: its half-resolution map)."""
    fov_deg: float = 90.0
    """The rig's horizontal field of view (docs/world.md): ``scene_map`` lifts pixels with it."""
    scene_map: SceneMapConfig = field(default_factory=lambda: SceneMapConfig())
    """``encoder: scene_map`` only: its map, backbone and pose (``model.scene_map.*``)."""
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

    def __post_init__(self) -> None:
        if isinstance(self.scene_map, dict):  # ModelConfig(scene_map={...}), as a config file gives it
            object.__setattr__(self, "scene_map", from_dict(SceneMapConfig, self.scene_map, "model.scene_map"))
        if isinstance(self.world, str | dict):
            object.__setattr__(self, "world", model_world(self.world))

    @property
    def num_shapes(self) -> int:
        """Shapes the class heads name (``world``): 5 in the thesis's world."""
        return self.world.num_shapes

    def motion_noise(self) -> float:
        """The error of the motion this model's clips tell it (``data.clips.make_clip``'s ``odometry_noise``): the
        odometry error for a model that takes odometry, 0 (nothing drawn) for one that does not."""
        return ODOMETRY_NOISE if self.scene_map.odometry else 0.0

    def input_spec(self) -> InputSpec:
        """The input this model is built for (``activescene.data.spec``): its image size, field of view and depth
        encoding always; the ring, its radius and height unless the model estimates its full pose; the error of
        the motion it is told (``motion_noise``)."""
        ring = not (self.encoder == "scene_map" and self.scene_map.pose_model == "free")
        sm = self.scene_map
        return InputSpec(
            resolution=self.resolution,
            fov_deg=self.fov_deg,
            depth_scale=self.depth_scale,
            rig="ring" if ring else None,
            radius=sm.ring_radius if ring else None,
            mount_height=sm.mount_height if ring else None,
            odometry_noise=self.motion_noise(),
            max_per_class=self.max_per_class,
            max_objects=self.max_objects,
            shapes=self.world.shape_names,
            symmetries=tuple(s.symmetry_deg for s in self.world.shapes),
        )

    def validate(self) -> None:
        # The registries are full here: importing this module ran ``activescene.models``' __init__, which imports
        # every module that registers (models/model.py and what it imports), before any config can exist.
        if self.encoder not in ENCODERS:
            raise ConfigError(f"model.encoder: unknown encoder {self.encoder!r}; registered: {sorted(ENCODERS)}")
        if not 0.0 < self.list_threshold < 1.0:
            raise ConfigError(f"model.list_threshold: must lie in (0, 1), got {self.list_threshold}")
        if not self.depth_scale > 0.0:  # tanh(0 * depth) is 0: a model blind to depth
            raise ConfigError(
                f"model.depth_scale: must be positive (depth input tanh(depth_scale * d)), got {self.depth_scale}"
            )
        if self.enumerate_cap < 1:
            raise ConfigError(
                f"model.enumerate_cap: must be at least 1 (the listing's length), got {self.enumerate_cap}"
            )
        if len(set(self.streams)) != len(self.streams):
            raise ConfigError(f"model.streams: each stream once, got {list(self.streams)}")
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
        self.scene_map.check(self.encoder)
        periods = {d for d in YAW_SYMMETRY_DEG.values() if d is not None}  # the yaw stream's answer pairs
        other = sorted({d for d in self.world.symmetry.values() if d is not None} - periods)
        if "yaw" in self.streams and other:
            raise ConfigError(
                f"model.streams: the yaw stream answers for symmetries of {sorted(periods)} degrees; world "
                f"{self.world.name!r} has shapes of {other} (leave yaw out, or give those shapes one of them)"
            )
        if self.scene_map.orientation and "yaw" not in self.streams:
            raise ConfigError(
                "model.scene_map.orientation: the orientation memory is read by the yaw stream alone; "
                "name yaw in model.streams (or leave orientation off)"
            )
        if self.encoder == "scene_map":
            if self.resolution % 4:
                raise ConfigError(f"model.resolution: scene_map needs a multiple of 4, got {self.resolution}")
            side = self.scene_map.view_depth
            if side and (side > self.resolution or self.resolution % side):
                raise ConfigError(f"model.scene_map.view_depth: {side} must divide the resolution ({self.resolution})")
            if self.scene_map.odometry and (self.q_values or self.q_head != "mlp"):
                raise ConfigError(
                    "model.scene_map.odometry: active vision does not pass the agent's motion yet; a "
                    "model with odometry has no Q stream"
                )
        if self.q_head not in ("mlp", "views"):
            raise ConfigError(f"model.q_head: expected mlp or views, got {self.q_head!r}")
        if self.q_head == "views" and self.encoder != "scene_map":
            raise ConfigError(f"model.q_head: views reads a scene_map model's map; {self.encoder} has none (use mlp)")
        if not self.q_margin >= 0:
            raise ConfigError(f"model.q_margin: must be 0 or more, got {self.q_margin}")
        if self.q_channels < 1:
            raise ConfigError(f"model.q_channels: must be positive, got {self.q_channels}")
        if self.dense_weight < 0:
            raise ConfigError("model.dense_weight must not be negative")
        if not 1 <= self.dense_layer <= self.conv_layers:
            raise ConfigError(
                f"model.dense_layer: must lie in 1..conv_layers ({self.conv_layers}), got {self.dense_layer}"
            )
        if not is_per_class(self.max_per_class):
            raise ConfigError(f"model.max_per_class: need an integer 1..{MAX_PER_CLASS}, got {self.max_per_class!r}")
        for name in ("channels", "embedding", "fc_layers", "head_hidden", "recurrent_size", "max_objects"):
            if getattr(self, name) < 1:
                raise ConfigError(f"model.{name}: must be positive, got {getattr(self, name)}")
        m = self.scene_map
        for where, value, most in [  # far above any model this project trains: a width past them is a typo or damage
            *(
                (f"model.{n}", getattr(self, n), WIDTH_LIMIT)
                for n in ("channels", "embedding", "head_hidden", "recurrent_size", "q_channels")
            ),
            *(
                (f"model.scene_map.{n}", getattr(m, n), WIDTH_LIMIT)
                for n in ("cell_channels", "stem_channels", "feature_channels", "evidence_channels", "reader_channels")
            ),
            ("model.resolution", self.resolution, 1024),
            ("model.conv_layers", self.conv_layers, 10),
            ("model.fc_layers", self.fc_layers, 32),
            ("model.max_objects", self.max_objects, 100),
            ("model.enumerate_cap", self.enumerate_cap, 100),
            ("model.query_frequencies", self.query_frequencies, 64),
            ("model.scene_map.size", m.size, 256),
            ("model.scene_map.levels", m.levels, 16),
            ("model.scene_map.blocks", m.blocks, 32),
            ("model.scene_map.ray_samples", m.ray_samples, 512),
        ]:
            if value > most:
                raise ConfigError(
                    f"{where}: {value} is past the most this model takes ({most}); a typo, or a damaged model.json?"
                )


def model_world(world: World | str | dict) -> World:
    """``model.world`` as a model keeps it: a preset by name, a catalogue file's shapes (names and symmetries, not
    the meshes: a model reads names), or a world as config.json records it."""
    if isinstance(world, World):
        return world
    if isinstance(world, dict):
        try:
            world = World.from_dict(world)
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"model.world: expected a name and a list of shapes, got {world!r:.80}") from exc
        if not world.shapes or len(set(world.shape_names)) != world.num_shapes:
            raise ConfigError(f"model.world: expected shapes of distinct names, got {list(world.shape_names)}")
        return world
    from activescene.scene.catalogue import resolve_world
    from activescene.scene.world import WORLDS

    if world in WORLDS:
        return WORLDS[world]
    if not world.endswith((".yaml", ".yml", ".json")):
        raise ConfigError(f"model.world: unknown world {world!r}; presets: {', '.join(WORLDS)}, or a catalogue file")
    found = resolve_world("thesis", world, "model.world")
    return World(found.name, tuple(Shape(s.name, s.symmetry_deg) for s in found.shapes))
