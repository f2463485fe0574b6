"""Every registered encoder x stream, matching, metrics on hand-made cases."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

from activescene.config import from_dict
from activescene.data.clips import ClipDataset, collate
from activescene.errors import ConfigError
from activescene.models import ENCODERS, STREAMS, ModelConfig, build_model
from activescene.models.encoders import conv_input
from activescene.models.streams import (
    NC,
    Enumerate,
    enumeration_counts,
    match_closest_first,
    match_hungarian,
    success_rate,
)
from conftest import TINY_MODEL


@pytest.fixture(scope="module")
def batch(tiny_data):
    ds = ClipDataset(tiny_data / "clear" / "train", length=4, max_objects=10, resolution=32)
    return collate([ds[(i, 100 + i)] for i in range(3)])


def tiny_config(**kw) -> ModelConfig:
    return from_dict(ModelConfig, {**TINY_MODEL, **kw})


@pytest.mark.parametrize("encoder", sorted(ENCODERS))
@pytest.mark.parametrize("stream", sorted(STREAMS))
def test_every_encoder_and_stream_trains_without_nans(batch, encoder, stream):
    torch.manual_seed(0)
    model = build_model(tiny_config(encoder=encoder, streams=(stream,)))
    losses = model(batch)
    assert set(losses) == {stream, "loss"}
    assert torch.isfinite(losses["loss"]) and losses["loss"] > 0
    losses["loss"].backward()
    grads = [p.grad for p in model.parameters() if p.requires_grad]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    assert any(g.abs().sum() > 0 for g in grads)
    model.eval()
    num, den = model.score(batch)[stream]
    assert num.shape == den.shape == (3,) and torch.isfinite(num).all()


VARIANTS = {**{name: {"encoder": name} for name in ENCODERS},
            **{f"{name}+pooled": {"encoder": name, "conv_style": "pooled"} for name in ENCODERS},
            "cnn_lstm+skip": {"encoder": "cnn_lstm", "recurrent_skip": True},
            **{f"cnn_lstm+{reads}": {"encoder": "cnn_lstm", "recurrent_skip": True, "recurrent_cnn": reads}
               for reads in ("separate", "both")}}  # fmt: skip


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_step_by_step_equals_the_whole_clip(batch, variant):
    torch.manual_seed(0)
    model = build_model(tiny_config(**VARIANTS[variant])).eval()
    frames = batch["frames"]
    with torch.no_grad():
        whole = model.embed(frames)
        state = model.encoder.init_state(frames.shape[0])
        steps = []
        for t in range(frames.shape[1]):
            emb, state = model.encoder.step(frames[:, t], state)
            steps.append(emb)
    assert torch.allclose(torch.stack(steps, 1), whole, atol=1e-5)


@pytest.mark.parametrize("encoder", sorted(ENCODERS))
def test_pooled_style_halves_the_map_like_strided(batch, encoder):
    """Same feature-map sizes and embedding either way; every convolution of ``pooled`` is kernel 3, stride 1."""
    torch.manual_seed(0)
    strided = build_model(tiny_config(encoder=encoder))
    pooled = build_model(tiny_config(encoder=encoder, conv_style="pooled"))
    width = TINY_MODEL["channels"]  # the stack's convolutions, not the ConvLSTM cell's gates
    convs = [m for m in pooled.encoder.modules() if isinstance(m, torch.nn.Conv2d) and m.out_channels == width]
    assert convs and all(c.kernel_size == (3, 3) and c.stride == (1, 1) for c in convs)
    pools = [m for m in pooled.encoder.modules() if isinstance(m, torch.nn.MaxPool2d)]
    assert len(pools) == sum(isinstance(m, torch.nn.Conv2d) and m.stride == (2, 2) for m in strided.encoder.modules())
    loss = pooled(batch)["loss"]
    loss.backward()
    assert torch.isfinite(loss) and all(torch.isfinite(p.grad).all() for p in pooled.parameters() if p.grad is not None)
    with torch.no_grad():
        assert pooled.embed(batch["frames"]).shape == strided.embed(batch["frames"]).shape


def test_conv_input_centres_and_only_changes_the_memory_layout():
    frames = torch.rand(2, 3, 4, 8, 8)
    x = conv_input(frames)
    assert x.shape == (6, 4, 8, 8) and x.is_contiguous(memory_format=torch.channels_last)
    assert torch.equal(x, frames.reshape(6, 4, 8, 8) * 2 - 1)


def test_cnn_has_no_memory_and_lstm_has(batch):
    torch.manual_seed(0)
    frames = batch["frames"].clone()
    for encoder, remembers in (("cnn", False), ("cnn_lstm", True), ("cnn_lstm+skip", True),
                               ("cnn_lstm+separate", True), ("cnn_lstm+both", True), ("convlstm", True)):  # fmt: skip
        model = build_model(tiny_config(**VARIANTS[encoder])).eval()
        with torch.no_grad():
            a = model.embed(frames)
            changed = frames.clone()
            changed[:, 0] = 0.0  # blank the first frame only
            b = model.embed(changed)
        assert not torch.allclose(a[:, 0], b[:, 0])
        assert torch.allclose(a[:, -1], b[:, -1]) != remembers, encoder


def test_recurrent_cells_start_with_forget_bias_one():
    lstm = build_model(tiny_config(encoder="cnn_lstm")).encoder.lstm
    n = lstm.hidden_size
    total = (lstm.bias_ih_l0 + lstm.bias_hh_l0).detach()
    assert torch.equal(total[n : 2 * n], torch.ones(n)) and total[:n].abs().sum() == total[2 * n :].abs().sum() == 0
    cell = build_model(tiny_config(encoder="convlstm")).encoder.cell
    bias = cell.gates.bias.detach()
    assert torch.equal(bias[cell.hidden : 2 * cell.hidden], torch.ones(cell.hidden))
    skip = build_model(tiny_config(encoder="cnn_lstm", recurrent_skip=True)).encoder
    assert skip.fc.net[0].in_features == n + lstm.input_size  # the frame's features beside the LSTM's output


def test_recurrent_grad_scale_scales_only_the_lstms_gradient_into_the_cnn(batch):
    """Without the path around the LSTM, all of the CNN's gradient comes through it: scale s gives s times
    the full gradient; the answers do not change. With the path, scale 0 leaves the CNN the path's gradient."""
    torch.manual_seed(0)
    grads, losses = {}, {}
    weights = {s: build_model(tiny_config(encoder="cnn_lstm", recurrent_skip=s)).state_dict() for s in (False, True)}
    for skip, scale in ((False, 1.0), (False, 0.5), (True, 1.0), (True, 0.0)):
        model = build_model(tiny_config(encoder="cnn_lstm", recurrent_skip=skip, recurrent_grad_scale=scale))
        model.load_state_dict(weights[skip])
        losses[skip, scale] = model(batch)["loss"]
        losses[skip, scale].backward()
        grads[skip, scale] = [p.grad for p in model.encoder.cnn.parameters()]
        assert model.encoder.lstm.weight_ih_l0.grad.abs().sum() > 0
    assert losses[False, 1.0] == losses[False, 0.5] and losses[True, 1.0] == losses[True, 0.0]
    for g1, g5 in zip(grads[False, 1.0], grads[False, 0.5], strict=True):
        assert g1.abs().sum() > 0
        torch.testing.assert_close(g5, 0.5 * g1)
    assert any(not torch.allclose(g1, g0) for g1, g0 in zip(grads[True, 1.0], grads[True, 0.0], strict=True))
    with pytest.raises(ConfigError, match=r"model.recurrent_grad_scale: must lie in \[0, 1\], got 1.5"):
        ModelConfig(recurrent_grad_scale=1.5).validate()
    with pytest.raises(ConfigError, match="0 without model.recurrent_skip would leave the CNN untrained"):
        ModelConfig(recurrent_grad_scale=0.0).validate()


def test_separate_recurrent_cnn_trains_its_own_cnn_from_the_lstm_alone(batch):
    """With ``recurrent_cnn: separate`` the LSTM reads a second CNN of the same shape. Given the first CNN's
    weights, the model computes what the shared one does; the first CNN's gradient is then the shared one's
    with ``recurrent_grad_scale=0`` (the path around the LSTM only) and the two CNNs' gradients add up to the
    shared one's with scale 1."""
    torch.manual_seed(0)
    config = tiny_config(encoder="cnn_lstm", recurrent_skip=True, recurrent_cnn="separate")
    separate = build_model(config)
    assert not torch.equal(separate.encoder.cnn[0].weight, separate.encoder.recurrent_cnn[0].weight)
    separate.encoder.recurrent_cnn.load_state_dict(separate.encoder.cnn.state_dict())
    weights = {k: v for k, v in separate.state_dict().items() if ".recurrent_cnn." not in k}
    losses, grads = {}, {}
    for name, model in (("separate", separate),
                        *((s, build_model(tiny_config(encoder="cnn_lstm", recurrent_skip=True, recurrent_grad_scale=s)))
                          for s in (0.0, 1.0))):  # fmt: skip
        if name != "separate":
            model.load_state_dict(weights)
        losses[name] = model(batch)["loss"]
        losses[name].backward()
        grads[name] = [p.grad for p in model.encoder.cnn.parameters()]
    rec = [p.grad for p in separate.encoder.recurrent_cnn.parameters()]
    torch.testing.assert_close(losses["separate"], losses[1.0])
    for own, skip_only, other, shared in zip(grads["separate"], grads[0.0], rec, grads[1.0], strict=True):
        assert own.abs().sum() > 0 and other.abs().sum() > 0
        torch.testing.assert_close(own, skip_only)
        torch.testing.assert_close(own + other, shared)
    with pytest.raises(ConfigError, match="separate needs model.recurrent_skip"):
        ModelConfig(recurrent_cnn="separate").validate()
    with pytest.raises(ConfigError, match="has no effect with model.recurrent_cnn=separate"):
        ModelConfig(recurrent_cnn="separate", recurrent_skip=True, recurrent_grad_scale=0.5).validate()
    with pytest.raises(ConfigError, match="model.recurrent_cnn: expected shared, separate, both, got 'all'"):
        ModelConfig(recurrent_cnn="all").validate()


def test_both_recurrent_cnns_scale_only_the_shared_features_gradient(batch):
    """``recurrent_cnn: both``: the LSTM reads its own CNN's features and the shared ones. Scale 0 changes no
    value and not the LSTM's own CNN's gradient, only the shared CNN's."""
    torch.manual_seed(0)
    configs = {s: tiny_config(encoder="cnn_lstm", recurrent_skip=True, recurrent_cnn="both", recurrent_grad_scale=s)
               for s in (0.0, 1.0)}  # fmt: skip
    weights = build_model(configs[1.0]).state_dict()
    losses, shared, own = {}, {}, {}
    for scale, config in configs.items():
        model = build_model(config)
        model.load_state_dict(weights)
        assert model.encoder.lstm.input_size == 2 * model.encoder.fc.net[0].in_features - 2 * model.encoder.hidden
        losses[scale] = model(batch)["loss"]
        losses[scale].backward()
        shared[scale] = [p.grad for p in model.encoder.cnn.parameters()]
        own[scale] = [p.grad for p in model.encoder.recurrent_cnn.parameters()]
    assert losses[0.0] == losses[1.0]
    for a, b in zip(own[0.0], own[1.0], strict=True):
        assert a.abs().sum() > 0
        torch.testing.assert_close(a, b)
    assert any(not torch.allclose(a, b) for a, b in zip(shared[0.0], shared[1.0], strict=True))


def test_thesis_sizes_flatten_to_2048():
    config = ModelConfig(encoder="cnn_lstm")  # defaults are the thesis sizes
    model = build_model(config)
    assert model.encoder.lstm.input_size == 2048 and model.encoder.lstm.hidden_size == 2048
    with torch.no_grad():
        assert model.embed(torch.zeros(1, 2, 4, 128, 128)).shape == (1, 2, 2048)


def test_unknown_encoder_and_stream_are_refused():
    with pytest.raises(
        ConfigError, match=r"unknown encoder 'transformer'; registered: \['cnn', 'cnn_lstm', 'convlstm'\]"
    ):
        build_model(ModelConfig(encoder="transformer"))
    with pytest.raises(ConfigError, match="unknown stream"):
        build_model(ModelConfig(streams=("telepathy",)))
    with pytest.raises(ConfigError, match="model.conv_style: expected strided or pooled, got 'dilated'"):
        build_model(ModelConfig(conv_style="dilated"))
    with pytest.raises(ConfigError, match="multiple of 2"):
        ModelConfig(resolution=100).validate()


def test_hungarian_equals_brute_force():
    rng = np.random.default_rng(0)
    for n in range(1, 7):
        for _ in range(20):
            cost = rng.random((n, n))
            perm = match_hungarian(cost)
            best = min(itertools.permutations(range(n)), key=lambda p: sum(cost[k, p[k]] for k in range(n)))
            assert sorted(perm) == list(range(n))
            assert np.isclose(sum(cost[k, perm[k]] for k in range(n)), sum(cost[k, best[k]] for k in range(n)))


def test_closest_first_by_hand():
    cost = np.array([[1.0, 0.0], [0.0, 5.0]])
    assert match_closest_first(cost).tolist() == [1, 0]
    greedy = np.array([[0.0, 1.0], [0.1, 10.0]])  # greedy takes 0 for prediction 0, leaving 1 for prediction 1
    assert match_closest_first(greedy).tolist() == [0, 1]
    assert match_hungarian(greedy).tolist() == [1, 0]


def test_success_rate_by_hand():
    truth = {1, 2, 3}
    # 1 correct, 1 duplicate, 5 wrong, 2 correct; 3 missed: 2 / (2 + 1 + 1 + 1).
    assert enumeration_counts([1, 1, 5, 2], truth) == {"correct": 2, "wrong": 1, "duplicates": 1, "missed": 1}
    assert success_rate([1, 1, 5, 2], truth) == pytest.approx(2 / 5)
    assert success_rate([3, 2, 1], truth) == 1.0
    assert success_rate([], truth) == 0.0
    assert success_rate([7, 8], truth) == 0.0


def test_enumerate_score_reads_predictions_until_has_more_drops():
    config = tiny_config()
    stream = Enumerate(config)
    K = config.enumerate_cap
    more = torch.full((2, 1, K), -5.0)
    more[0, 0, :3] = 5.0  # scene 0 lists three objects
    more[1, 0, :1] = 5.0  # scene 1 lists one
    color = torch.full((2, 1, K, NC), -5.0)
    shape = torch.full((2, 1, K, 5), -5.0)

    def put(b, k, c, s):
        color[b, 0, k, c] = 5.0
        shape[b, 0, k, s] = 5.0

    put(0, 0, 0, 0)  # red cube: correct
    put(0, 1, 0, 0)  # red cube again: duplicate
    put(0, 2, 2, 4)  # blue cylinder: wrong
    put(0, 3, 1, 1)  # after has-more < 0.5: ignored
    put(1, 0, 1, 1)  # green hollow cube: correct
    pred = {"more": more, "color": color, "shape": shape, "position": torch.zeros(2, 1, K, 3)}
    batch = {
        "valid": torch.tensor([[True, True, False], [True, False, False]]),
        "color": torch.tensor([[0, 3, 0], [1, 0, 0]]),
        "shape": torch.tensor([[0, 3, 0], [1, 0, 0]]),
    }
    num, den = stream.score(pred, batch)
    # Scene 0: correct 1, duplicate 1, wrong 1, missed 1 (yellow cone) -> 1/4. Scene 1: 1/1.
    assert num.tolist() == pytest.approx([0.25, 1.0]) and den.tolist() == [1.0, 1.0]
