"""Configuration of the scene-understanding model: encoder, embedding and streams."""

from __future__ import annotations

from dataclasses import dataclass

from activescene.errors import ConfigError

ALL_STREAMS = (
    "class_to_position",
    "position_to_class",
    "pixel_to_class",
    "stacking",
    "neighbour_class",
    "enumerate",
)

RECURRENT_CNNS = ("shared", "separate", "both")
"""Values of ``ModelConfig.recurrent_cnn`` (``activescene.models.encoders.CNNLSTMEncoder``)."""

CONV_STYLES = ("strided", "pooled")
"""Values of ``ModelConfig.conv_style`` (built by ``activescene.models.encoders.conv_layer``)."""


@dataclass(frozen=True)
class ModelConfig:
    """Sizes are fields; the thesis sizes are the ``configs/thesis.yaml`` preset."""

    encoder: str = "cnn_lstm"
    """Registered encoder: ``cnn``, ``cnn_lstm``, ``convlstm`` (see ``activescene.models.ENCODERS``)."""
    resolution: int = 128
    """Square input frames of this many pixels; a dataset of another size is refused."""
    channels: int = 128
    """Width of every convolution."""
    conv_layers: int = 5
    """Stride-2 convolutions of the frame CNN (kernels 7, 5, ..., 5, 3); 5 flattens 128 px to 4 x 4."""
    convlstm_conv_layers: int = 3
    """Convolutions before the ConvLSTM cell (the rest of ``conv_layers`` follow it)."""
    recurrent_size: int = 2048
    """Hidden size of the LSTM (``cnn_lstm``)."""
    recurrent_skip: bool = False
    """``cnn_lstm``: feed the current frame's CNN features to the fully connected layers beside the LSTM's
    output (a path around the LSTM). Off in the thesis's architecture."""
    recurrent_grad_scale: float = 1.0
    """``cnn_lstm``: the share of the LSTM's gradient that reaches the CNN (1: all of it, the thesis's; 0: the
    CNN learns only through the path around the LSTM, which then reads its features as they are)."""
    recurrent_cnn: str = "shared"
    """What the ``cnn_lstm``'s LSTM reads: ``shared`` (the CNN's features, which also take the path around
    it); ``separate`` (a second CNN of the same size, trained by the LSTM alone, so that the path around it
    keeps features trained for the current frame, as the cnn's are); ``both`` (the second CNN's features and
    the shared ones, with ``recurrent_grad_scale`` of their gradient). The last two double the convolutions."""
    embedding: int = 2048
    """Size of the scene embedding."""
    fc_layers: int = 4
    """Fully connected layers that produce the embedding."""
    conv_style: str = "strided"
    """How each convolution halves the map: ``strided`` (stride 2, the thesis's) or ``pooled`` (kernel 3 at
    stride 1, then 2 x 2 max pooling; shift-tolerant, so shape is learned from whole frames, see README)."""
    conv_norm: str = "group"
    """Normalisation after each convolution: ``group`` (per sample), ``batch`` or ``none`` (the original)."""
    norm: str = "batch"
    """Normalisation between the fully connected layers: ``batch`` (the original), ``layer`` or ``none``.
    BatchNorm removes what all scenes share; with LayerNorm the class streams sat at chance twice as long."""
    head_hidden: int = 512
    """Hidden width of every stream's MLP."""
    query_frequencies: int = 4
    """Fourier frequencies of position and pixel queries (0: the raw coordinates)."""
    streams: tuple[str, ...] = ALL_STREAMS
    """Supervised streams to build and train."""
    max_objects: int = 10
    """Object slots per scene in the targets (scenes with more are refused)."""
    enumerate_cap: int = 12
    """The enumerate stream stops after this many objects."""
    matching: str = "hungarian"
    """Pairing of enumerated and true objects: ``hungarian`` (SciPy) or ``closest_first``."""
    match_class_weight: float = 1.0
    """Weight of the class term in the matching cost (0: position only, as in the thesis)."""
    depth_scale: float = 0.2
    """Depth input is tanh(depth_scale * depth)."""
    q_values: bool = False
    """Add the active-vision head: 7 action values from the embedding (trained by ``train.active``)."""
    q_detach_embedding: bool = True
    """Keep the Q loss out of the encoder, so that the supervised streams alone shape the embedding."""

    def validate(self) -> None:
        from activescene.models.registry import ENCODERS

        if self.encoder not in ENCODERS:
            raise ConfigError(f"model.encoder: unknown encoder {self.encoder!r}; registered: {sorted(ENCODERS)}")
        unknown = [s for s in self.streams if s not in ALL_STREAMS]
        if unknown:
            raise ConfigError(f"model.streams: unknown stream(s) {unknown}; known: {list(ALL_STREAMS)}")
        if self.resolution < 8 or self.resolution % (2**self.conv_layers):
            raise ConfigError(
                f"model.resolution: {self.resolution} must be a multiple of 2^conv_layers = {2**self.conv_layers}"
            )
        if not 1 <= self.convlstm_conv_layers <= self.conv_layers:
            raise ConfigError("model.convlstm_conv_layers must lie in 1..conv_layers")
        if self.conv_style not in CONV_STYLES:
            raise ConfigError(f"model.conv_style: expected {' or '.join(CONV_STYLES)}, got {self.conv_style!r}")
        if self.conv_norm not in ("group", "batch", "none"):
            raise ConfigError(f"model.conv_norm: expected group, batch or none, got {self.conv_norm!r}")
        if self.norm not in ("batch", "layer", "none"):
            raise ConfigError(f"model.norm: expected batch, layer or none, got {self.norm!r}")
        if self.matching not in ("hungarian", "closest_first"):
            raise ConfigError(f"model.matching: expected hungarian or closest_first, got {self.matching!r}")
        if not 0.0 <= self.recurrent_grad_scale <= 1.0:
            raise ConfigError(f"model.recurrent_grad_scale: must lie in [0, 1], got {self.recurrent_grad_scale}")
        if self.encoder == "cnn_lstm" and self.recurrent_grad_scale == 0.0 and not self.recurrent_skip:
            raise ConfigError(
                "model.recurrent_grad_scale: 0 without model.recurrent_skip would leave the CNN untrained"
            )
        if self.recurrent_cnn not in RECURRENT_CNNS:
            raise ConfigError(f"model.recurrent_cnn: expected {', '.join(RECURRENT_CNNS)}, got {self.recurrent_cnn!r}")
        if self.encoder == "cnn_lstm" and self.recurrent_cnn == "separate":
            if not self.recurrent_skip:
                raise ConfigError(
                    "model.recurrent_cnn: separate needs model.recurrent_skip (the frame CNN would feed nothing)"
                )
            if self.recurrent_grad_scale != 1.0:
                raise ConfigError(
                    "model.recurrent_grad_scale: has no effect with model.recurrent_cnn=separate (the LSTM reads"
                    " only its own CNN); leave it at 1"
                )
        for name in ("channels", "embedding", "fc_layers", "head_hidden", "recurrent_size", "max_objects"):
            if getattr(self, name) < 1:
                raise ConfigError(f"model.{name}: must be positive, got {getattr(self, name)}")
