"""Encoders: a sequence of RGB-D frames to one scene embedding per step, never told the pose.

Every encoder honours one contract: ``forward(frames)`` maps (B, T, 4, H, W)
to (B, T, E); ``init_state(batch)`` and ``step(frame, state)`` run the same
network one frame at a time (for active vision), so that running ``step``
over a clip equals ``forward`` on it.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from activescene.models.config import ModelConfig
from activescene.models.dense import DenseHead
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


def conv_layer(in_channels: int, out_channels: int, kernel: int, norm: str) -> list[nn.Module]:
    """One layer that halves the map: a stride-2 convolution, normalisation and LeakyReLU."""
    return [he_conv(in_channels, out_channels, kernel), conv_norm(norm, out_channels), nn.LeakyReLU(0.1)]


def conv_stack(
    in_channels: int, channels: int, layers: int, norm: str = "group", first_kernel: int = 7
) -> nn.Sequential:
    """``layers`` layers that each halve the map (``conv_layer``); kernels 7 first, 3 last, 5 between (the
    thesis's CNN).

    He initialisation and the normalisation keep the features of different
    scenes apart; with PyTorch's default initialisation and no normalisation,
    the signal shrank about tenfold per layer and training stalled at chance.
    """
    mods: list[nn.Module] = []
    for i in range(layers):
        k = first_kernel if i == 0 else 3 if i == layers - 1 and layers > 1 else 5
        mods += conv_layer(in_channels if i == 0 else channels, channels, k, norm)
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
    embedding_kind = "vector"
    """What the streams read: ``vector`` (one flat embedding) or ``map`` (``activescene.models.scene_map``)."""
    embedding_bounds = (float(-np.finfo(np.float32).max), float(np.finfo(np.float32).max))
    """The range of the embedding's values: a linear layer's output is any finite float."""

    def encode(self, frames: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """(B, T, 4, H, W) -> embeddings (B, T, E) and the encoder's dense predictions for the auxiliary losses
        (``activescene.models.dense``): ``seg`` (B, T, labels, h, w), ``pose`` (B, T, 3); empty when none."""
        raise NotImplementedError

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        return self.encode(frames)[0]

    def init_state(self, batch: int, device: torch.device | str = "cpu"):
        return None

    def step(self, frame: torch.Tensor, state):
        """One frame (B, 4, H, W) and the state -> embedding (B, E) and the new state."""
        raise NotImplementedError

    def observe(self, frames: torch.Tensor) -> dict[str, torch.Tensor]:
        """The per-frame part of ``step``, for frames (N, 4, H, W) at once: a dict of (N, ...) tensors.

        ``integrate(observe(frame), state)`` equals ``step(frame, state)``. Where the per-frame work (a
        backbone) is heavy and the memory cheap (``scene_map``), active vision observes every view of a scene
        once and then integrates any path over them, and the moves it did not take (``activescene.active``).
        Here: the frames themselves, and ``integrate`` runs ``step``.
        """
        return {"frames": frames}

    def integrate(self, observed: dict[str, torch.Tensor], state):
        """One row of ``observe`` per episode (B, ...) and the state -> embedding (B, E) and the new state."""
        return self.step(observed["frames"], state)

    def select_state(self, state, index: torch.Tensor):
        """The state of the episodes ``index`` (B',) of a batch, e.g. each repeated once per move to try."""
        return None if state is None else state[index]

    def stack_states(self, states: list):
        """The states of several batches as one, episodes in order (the inverse of ``select_state``)."""
        return None if states[0] is None else torch.cat(states)


@register_encoder("cnn")
class CNNEncoder(Encoder):
    """Baseline: each frame alone through CNN + fully connected layers; no memory.

    With ``model.dense_weight`` > 0 a per-pixel class head reads the map after ``model.dense_layer``
    convolutions (``activescene.models.dense``).
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.cnn = conv_stack(4, config.channels, config.conv_layers, config.conv_norm)
        side = config.resolution // 2**config.conv_layers
        self.features_size = config.channels * side * side
        self.fc = FullyConnected(self.features_size, config)
        self.dense = DenseHead(config.channels, config.world.num_classes) if config.dense_weight > 0 else None
        self.tap = 3 * config.dense_layer  # modules per conv layer: convolution, normalisation, activation

    def features(self, frames: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """(B, T, 4, H, W) -> the CNN's flattened maps (B, T, F) and, with a dense head, its per-pixel class
        logits ``seg`` (B, T, labels, h, w)."""
        B, T = frames.shape[:2]
        x = conv_input(frames)
        if self.dense is None:
            return self.cnn(x).reshape(B, T, -1), {}
        early = self.cnn[: self.tap](x)
        seg = self.dense(early)
        return self.cnn[self.tap :](early).reshape(B, T, -1), {"seg": seg.view(B, T, *seg.shape[1:])}

    def encode(self, frames: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        features, aux = self.features(frames)
        return self.fc(features), aux

    def step(self, frame: torch.Tensor, state):
        return self.forward(frame[:, None])[:, 0], state


@register_encoder("cnn_lstm")
class CNNLSTMEncoder(CNNEncoder):
    """Per-frame CNN, an LSTM over time, then fully connected layers (the thesis's best).

    With ``recurrent_skip`` the current frame's CNN features also go around the LSTM, straight to the fully
    connected layers.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__(config)
        self.lstm = nn.LSTM(self.features_size, config.recurrent_size, batch_first=True)
        forget_bias_one(self.lstm.bias_ih_l0, self.lstm.bias_hh_l0)
        self.skip = config.recurrent_skip
        self.fc = FullyConnected(config.recurrent_size + (self.features_size if self.skip else 0), config)
        self.hidden = config.recurrent_size

    def init_state(self, batch: int, device: torch.device | str = "cpu"):
        zeros = torch.zeros(1, batch, self.hidden, device=device)
        return (zeros, zeros.clone())

    def _head(self, out: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        return self.fc(torch.cat([out, features], -1) if self.skip else out)

    def encode(self, frames: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        features, aux = self.features(frames)
        out, _ = self.lstm(features)
        return self._head(out, features), aux

    def step(self, frame: torch.Tensor, state):
        features, _ = self.features(frame[:, None])
        out, state = self.lstm(features, state)
        return self._head(out, features)[:, 0], state

    def select_state(self, state, index):
        return tuple(part[:, index] for part in state)

    def stack_states(self, states):
        return tuple(torch.cat(parts, 1) for parts in zip(*states, strict=True))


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
    """Fewer convolutions, a ConvLSTM cell over time, the remaining convolutions, fully connected layers.

    With ``model.dense_weight`` > 0 a per-pixel class head reads the map the ConvLSTM cell reads.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        pre = config.convlstm_conv_layers
        self.pre = conv_stack(4, config.channels, pre, config.conv_norm)
        self.side = config.resolution // 2**pre
        self.cell = ConvLSTMCell(config.channels, config.channels)
        post = [
            conv_layer(config.channels, config.channels, 3, config.conv_norm) for _ in range(config.conv_layers - pre)
        ]
        self.post = nn.Sequential(*[m for layer in post for m in layer])
        side = config.resolution // 2**config.conv_layers
        self.fc = FullyConnected(config.channels * side * side, config)
        self.channels = config.channels
        self.dense = DenseHead(config.channels, config.world.num_classes) if config.dense_weight > 0 else None

    def init_state(self, batch: int, device: torch.device | str = "cpu"):
        zeros = torch.zeros(batch, self.channels, self.side, self.side, device=device)
        return (zeros, zeros.clone())

    def encode(self, frames: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        B, T = frames.shape[:2]
        maps = self.pre(conv_input(frames))
        aux = {}
        if self.dense is not None:
            seg = self.dense(maps)
            aux["seg"] = seg.view(B, T, *seg.shape[1:])
        x = maps.reshape(B, T, self.channels, self.side, self.side)
        state = self.init_state(B, frames.device)
        hs = []
        for t in range(T):
            h, state = self.cell(x[:, t], state)
            hs.append(h)
        h = self.post(torch.stack(hs, 1).flatten(0, 1))
        return self.fc(h.reshape(B, T, -1)), aux

    def step(self, frame: torch.Tensor, state):
        h, state = self.cell(self.pre(conv_input(frame)), state)
        return self.fc(self.post(h).flatten(1)), state

    def select_state(self, state, index):
        return tuple(part[index] for part in state)

    def stack_states(self, states):
        return tuple(torch.cat(parts) for parts in zip(*states, strict=True))
