"""Encoders: a sequence of RGB-D frames to one scene embedding per step, never told the pose.

Every encoder honours one contract: ``forward(frames)`` maps (B, T, 4, H, W)
to (B, T, E); ``init_state(batch)`` and ``step(frame, state)`` run the same
network one frame at a time (for active vision), so that running ``step``
over a clip equals ``forward`` on it.
"""

from __future__ import annotations

import torch
from torch import nn

from activescene.models.config import ModelConfig
from activescene.models.registry import register_encoder


def conv_norm(kind: str, channels: int) -> nn.Module:
    """Per-sample GroupNorm (safe for frame-by-frame use), BatchNorm, or nothing."""
    if kind == "group":
        return nn.GroupNorm(min(8, channels), channels)
    if kind == "batch":
        return nn.BatchNorm2d(channels)
    return nn.Identity()


def he_conv(in_channels: int, out_channels: int, kernel: int, stride: int = 2) -> nn.Conv2d:
    """Convolution (stride 2 unless told) with He initialisation for LeakyReLU(0.1)."""
    conv = nn.Conv2d(in_channels, out_channels, kernel, stride=stride, padding=kernel // 2)
    nn.init.kaiming_normal_(conv.weight, a=0.1, nonlinearity="leaky_relu")
    nn.init.zeros_(conv.bias)
    return conv


def conv_layer(in_channels: int, out_channels: int, kernel: int, norm: str, style: str) -> list[nn.Module]:
    """One layer that halves the map: a stride-2 convolution (``strided``, the thesis's), or a kernel-3
    stride-1 convolution and 2 x 2 max pooling (``pooled``), then normalisation and LeakyReLU.

    ``pooled`` pools first: the LeakyReLU commutes with the maximum, the normalisation's statistics are
    taken over the pooled map, and both touch a quarter of the values.
    """
    if style == "pooled":
        conv: list[nn.Module] = [he_conv(in_channels, out_channels, 3, stride=1), nn.MaxPool2d(2)]
    else:
        conv = [he_conv(in_channels, out_channels, kernel)]
    return [*conv, conv_norm(norm, out_channels), nn.LeakyReLU(0.1)]


def conv_stack(
    in_channels: int,
    channels: int,
    layers: int,
    norm: str = "group",
    first_kernel: int = 7,
    style: str = "strided",
) -> nn.Sequential:
    """``layers`` layers that each halve the map (``conv_layer``); strided kernels 7 first, 3 last, 5 between
    (the thesis's CNN).

    He initialisation and the normalisation keep the features of different
    scenes apart; with PyTorch's default initialisation and no normalisation,
    the signal shrank about tenfold per layer and training stalled at chance.
    """
    mods: list[nn.Module] = []
    for i in range(layers):
        k = first_kernel if i == 0 else 3 if i == layers - 1 and layers > 1 else 5
        mods += conv_layer(in_channels if i == 0 else channels, channels, k, norm, style)
    return nn.Sequential(*mods)


def centre(frames: torch.Tensor) -> torch.Tensor:
    """Network inputs in [0, 1] to [-1, 1]."""
    return frames * 2.0 - 1.0


def conv_input(frames: torch.Tensor) -> torch.Tensor:
    """Frames (..., 4, H, W) to one centred batch (N, 4, H, W), channels-last in memory.

    The layout changes no value, only which kernels run; on CPU the channels-last
    convolutions are the faster ones (``benchmarks/train.py``, README "Speed and size").
    """
    return centre(frames.reshape(-1, *frames.shape[-3:])).contiguous(memory_format=torch.channels_last)


def _norm(kind: str, size: int) -> nn.Module:
    return {"batch": lambda: nn.BatchNorm1d(size), "layer": lambda: nn.LayerNorm(size), "none": nn.Identity}[kind]()


class FullyConnected(nn.Module):
    """``fc_layers`` Linear layers to the embedding; normalisation and LeakyReLU between them."""

    def __init__(self, in_features: int, config: ModelConfig) -> None:
        super().__init__()
        mods: list[nn.Module] = []
        size = in_features
        for i in range(config.fc_layers):
            mods.append(nn.Linear(size, config.embedding))
            if i < config.fc_layers - 1:
                mods += [_norm(config.norm, config.embedding), nn.LeakyReLU(0.1)]
            size = config.embedding
        self.net = nn.Sequential(*mods)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        shape = x.shape[:-1]
        return self.net(x.reshape(-1, x.shape[-1])).reshape(*shape, -1)


class Encoder(nn.Module):
    name = "encoder"

    def init_state(self, batch: int, device: torch.device | str = "cpu"):
        return None

    def step(self, frame: torch.Tensor, state):
        """One frame (B, 4, H, W) and the state -> embedding (B, E) and the new state."""
        raise NotImplementedError


@register_encoder("cnn")
class CNNEncoder(Encoder):
    """Baseline: each frame alone through CNN + fully connected layers; no memory."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.cnn = conv_stack(4, config.channels, config.conv_layers, config.conv_norm, style=config.conv_style)
        side = config.resolution // 2**config.conv_layers
        self.fc = FullyConnected(config.channels * side * side, config)

    def features(self, frames: torch.Tensor) -> torch.Tensor:
        """(B, T, 4, H, W) -> the CNN's flattened maps (B, T, F)."""
        B, T = frames.shape[:2]
        return self.cnn(conv_input(frames)).reshape(B, T, -1)

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        return self.fc(self.features(frames))

    def step(self, frame: torch.Tensor, state):
        return self.forward(frame[:, None])[:, 0], state


@register_encoder("cnn_lstm")
class CNNLSTMEncoder(CNNEncoder):
    """Per-frame CNN, an LSTM over time, then fully connected layers (the thesis's best).

    With ``recurrent_skip`` the current frame's features (``self.cnn``) also go around the LSTM. The LSTM
    reads them too (``recurrent_cnn: shared``), or instead (``separate``) or as well (``both``) the features of
    its own ``self.recurrent_cnn``, which only the LSTM's gradient trains.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__(config)
        side = config.resolution // 2**config.conv_layers
        features = config.channels * side * side
        self.reads = config.recurrent_cnn
        self.recurrent_cnn = None
        if self.reads != "shared":
            self.recurrent_cnn = conv_stack(
                4, config.channels, config.conv_layers, config.conv_norm, style=config.conv_style
            )
        self.lstm = nn.LSTM(features * (2 if self.reads == "both" else 1), config.recurrent_size, batch_first=True)
        forget_bias_one(self.lstm.bias_ih_l0, self.lstm.bias_hh_l0)
        self.skip = config.recurrent_skip
        self.grad_scale = config.recurrent_grad_scale
        self.fc = FullyConnected(config.recurrent_size + (features if self.skip else 0), config)
        self.hidden = config.recurrent_size

    def init_state(self, batch: int, device: torch.device | str = "cpu"):
        zeros = torch.zeros(1, batch, self.hidden, device=device)
        return (zeros, zeros.clone())

    def _head(self, out: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        return self.fc(torch.cat([out, features], -1) if self.skip else out)

    def _features(self, frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The frame CNN's flattened maps (B, T, F) and what the LSTM reads (``recurrent_cnn``): the same
        maps with ``recurrent_grad_scale`` of the LSTM's gradient passed back (the values unchanged), its own
        CNN's, or both. Both CNNs take one conv input."""
        B, T = frames.shape[:2]
        x = conv_input(frames)
        features = self.cnn(x).reshape(B, T, -1)
        if self.reads == "separate":
            return features, self.recurrent_cnn(x).reshape(B, T, -1)
        shared = features
        if self.grad_scale != 1.0:
            kept = features.detach()
            shared = kept if self.grad_scale == 0.0 else kept + self.grad_scale * (features - kept)
        if self.reads == "both":
            return features, torch.cat([self.recurrent_cnn(x).reshape(B, T, -1), shared], -1)
        return features, shared

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        features, lstm_input = self._features(frames)
        out, _ = self.lstm(lstm_input)
        return self._head(out, features)

    def step(self, frame: torch.Tensor, state):
        features, lstm_input = self._features(frame[:, None])
        out, state = self.lstm(lstm_input, state)
        return self._head(out, features)[:, 0], state


def forget_bias_one(*biases: torch.Tensor) -> None:
    """Gate biases in PyTorch's order (input, forget, cell, output): forget gate 1 in total, the rest 0.

    The usual LSTM initialisation (Jozefowicz et al., 2015): the cell starts by
    keeping what it saw instead of halving it every frame.
    """
    with torch.no_grad():
        for k, bias in enumerate(biases):
            n = bias.shape[0] // 4
            bias.zero_()
            if k == 0:
                bias[n : 2 * n] = 1.0


class ConvLSTMCell(nn.Module):
    """LSTM whose gates are convolutions over the feature map (Shi et al., 2015)."""

    def __init__(self, channels: int, hidden: int, kernel: int = 3) -> None:
        super().__init__()
        self.hidden = hidden
        self.gates = nn.Conv2d(channels + hidden, 4 * hidden, kernel, padding=kernel // 2)
        forget_bias_one(self.gates.bias)

    def forward(self, x: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor]):
        h, c = state
        i, f, g, o = self.gates(torch.cat([x, h], 1)).chunk(4, 1)
        c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        h = torch.sigmoid(o) * torch.tanh(c)
        return h, (h, c)


@register_encoder("convlstm")
class ConvLSTMEncoder(Encoder):
    """Fewer convolutions, a ConvLSTM cell over time, the remaining convolutions, fully connected layers."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        pre = config.convlstm_conv_layers
        self.pre = conv_stack(4, config.channels, pre, config.conv_norm, style=config.conv_style)
        self.side = config.resolution // 2**pre
        self.cell = ConvLSTMCell(config.channels, config.channels)
        post = [conv_layer(config.channels, config.channels, 3, config.conv_norm, config.conv_style)
                for _ in range(config.conv_layers - pre)]  # fmt: skip
        self.post = nn.Sequential(*[m for layer in post for m in layer])
        side = config.resolution // 2**config.conv_layers
        self.fc = FullyConnected(config.channels * side * side, config)
        self.channels = config.channels

    def init_state(self, batch: int, device: torch.device | str = "cpu"):
        zeros = torch.zeros(batch, self.channels, self.side, self.side, device=device)
        return (zeros, zeros.clone())

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        B, T = frames.shape[:2]
        x = self.pre(conv_input(frames)).reshape(B, T, self.channels, self.side, self.side)
        state = self.init_state(B, frames.device)
        hs = []
        for t in range(T):
            h, state = self.cell(x[:, t], state)
            hs.append(h)
        h = self.post(torch.stack(hs, 1).flatten(0, 1))
        return self.fc(h.reshape(B, T, -1))

    def step(self, frame: torch.Tensor, state):
        h, state = self.cell(self.pre(conv_input(frame)), state)
        return self.fc(self.post(h).flatten(1)), state
