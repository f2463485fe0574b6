"""Every registered encoder x stream, matching, metrics on hand-made cases."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch

from activescene.config import from_dict
from activescene.data.clips import ClipDataset, collate
from activescene.data.spec import InputSpec
from activescene.errors import ConfigError
from activescene.models import ENCODERS, STREAMS, ModelConfig, SceneMapConfig, build_model
from activescene.models.encoders import conv_input
from activescene.models.matching import enumeration_counts, match_closest_first, match_hungarian, success_rate
from activescene.models.streams import NC, Enumerate
from conftest import TINY_MODEL


@pytest.fixture(scope="module")
def batch(tiny_data):
    ds = ClipDataset(tiny_data / "clear" / "train", length=4, max_objects=10, spec=InputSpec(resolution=32))
    return collate([ds[(i, 100 + i)] for i in range(3)])


def tiny_config(**kw) -> ModelConfig:
    return from_dict(ModelConfig, {**TINY_MODEL, **kw})


@pytest.mark.parametrize("encoder", sorted(ENCODERS))
@pytest.mark.parametrize("stream", sorted(STREAMS))
def test_every_encoder_and_stream_trains_without_nans(batch, encoder, stream):
    torch.manual_seed(0)
    model = build_model(tiny_config(encoder=encoder, streams=(stream,)))
    losses = model(batch)
    assert set(losses) == {stream, "loss"} | ({"pose"} if encoder == "scene_map" else set())
    assert torch.isfinite(losses["loss"]) and losses["loss"] > 0
    losses["loss"].backward()
    grads = [p.grad for p in model.parameters() if p.requires_grad]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    assert any(g.abs().sum() > 0 for g in grads)
    model.eval()
    num, den = model.score(batch)[stream]
    assert num.shape == den.shape == (3,) and torch.isfinite(num).all()


VARIANTS = {
    **{name: {"encoder": name} for name in ENCODERS},
    **{f"{name}+dense": {"encoder": name, "dense_weight": 1.0} for name in ENCODERS},
    "cnn_lstm+skip": {"encoder": "cnn_lstm", "recurrent_skip": True},
    "scene_map+memoryless": {"encoder": "scene_map", "scene_map": {**TINY_MODEL["scene_map"], "memory": False}},
}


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


def test_conv_input_centres_and_only_changes_the_memory_layout():
    frames = torch.rand(2, 3, 4, 8, 8)
    x = conv_input(frames)
    assert x.shape == (6, 4, 8, 8) and x.is_contiguous(memory_format=torch.channels_last)
    assert torch.equal(x, frames.reshape(6, 4, 8, 8) * 2 - 1)


def test_cnn_has_no_memory_and_lstm_has(batch):
    torch.manual_seed(0)
    frames = batch["frames"].clone()
    for encoder, remembers in (
        ("cnn", False),
        ("cnn_lstm", True),
        ("cnn_lstm+skip", True),
        ("convlstm", True),
        ("scene_map", True),
        ("scene_map+memoryless", False),
    ):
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


def test_thesis_sizes_flatten_to_2048():
    config = ModelConfig(encoder="cnn_lstm")  # defaults are the thesis sizes
    model = build_model(config)
    assert model.encoder.lstm.input_size == 2048 and model.encoder.lstm.hidden_size == 2048
    with torch.no_grad():
        assert model.embed(torch.zeros(1, 2, 4, 128, 128)).shape == (1, 2, 2048)


def test_unknown_encoder_and_stream_are_refused():
    with pytest.raises(
        ConfigError, match=r"unknown encoder 'transformer'; registered: \['cnn', 'cnn_lstm', 'convlstm', 'scene_map'\]"
    ):
        build_model(ModelConfig(encoder="transformer"))
    with pytest.raises(ConfigError, match="unknown stream"):
        build_model(ModelConfig(streams=("telepathy",)))
    with pytest.raises(ConfigError, match="a weight of 0 would leave the pose head untrained"):
        build_model(ModelConfig(encoder="scene_map", scene_map=SceneMapConfig(pose_weight=0.0)))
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


def test_listed_instances_are_placed_by_set_matching_by_hand():
    """enumerate/instance_l2: per class, the listed instances and the true ones are paired one to one (Hungarian),
    so two red cubes listed in swapped order still score their own distances; a class the scene lacks is the
    success rate's to count, not this metric's."""
    import math

    from activescene.models.streams import Enumerate

    stream = Enumerate(ModelConfig(**{**TINY_MODEL, "streams": ("enumerate",)}))
    logit = torch.tensor([5.0, 5.0, 5.0, -5.0])  # three listed, then has-more below one half
    pred = {
        "more": logit.view(1, 1, 4),
        "color": torch.nn.functional.one_hot(torch.tensor([0, 0, 1, 0]), 7).float().view(1, 1, 4, 7) * 9,
        "shape": torch.nn.functional.one_hot(torch.tensor([0, 0, 1, 0]), 5).float().view(1, 1, 4, 5) * 9,
        "position": torch.tensor([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [5.0, 5.0, 0.0], [0.0, 0.0, 0.0]]).view(1, 1, 4, 3),
    }
    batch = {
        "color": torch.tensor([[0, 0, 2]]),
        "shape": torch.tensor([[0, 0, 2]]),
        "valid": torch.tensor([[True, True, True]]),
        "position": torch.tensor([[1.1, 0.0, 0.0], [0.0, 0.1, 0.0], [3.0, 3.0, 0.0]]).view(1, 1, 3, 3),
    }
    total, pairs = stream.extra_scores(pred, batch)["enumerate/instance_l2"]
    assert pairs.tolist() == [2.0] and total.item() == pytest.approx(0.2, abs=1e-6)  # 0.1 each, not 1.1 + 1.0
    assert math.isclose(stream.score(pred, batch)[0].item(), 2 / 4)  # 2 right, 1 wrong, 1 missed


def test_success_rate_by_hand():
    truth = {1, 2, 3}
    # 1 correct, 1 duplicate, 5 wrong, 2 correct; 3 missed: 2 / (2 + 1 + 1 + 1).
    assert enumeration_counts([1, 1, 5, 2], truth) == {"correct": 2, "wrong": 1, "duplicates": 1, "missed": 1}
    assert success_rate([1, 1, 5, 2], truth) == pytest.approx(2 / 5)
    assert success_rate([3, 2, 1], truth) == 1.0
    assert success_rate([], truth) == 0.0
    assert success_rate([7, 8], truth) == 0.0
    # A class the scene holds twice takes two listings; a third is a duplicate (docs/world.md, "Duplicates").
    twice = [1, 1, 2]
    assert enumeration_counts([1, 1, 1, 2], twice) == {"correct": 3, "wrong": 0, "duplicates": 1, "missed": 0}
    assert enumeration_counts([1, 2], twice) == {"correct": 2, "wrong": 0, "duplicates": 0, "missed": 1}
    assert success_rate([1, 2], twice) == pytest.approx(2 / 3) and success_rate([2, 1, 1], twice) == 1.0


def _query_batch(classes, positions):
    """One scene, one step: objects of ``classes`` (shape * 7 + colour) at ``positions``, padded to 4 slots."""
    n = len(classes)
    pad = 4 - n
    cls = torch.tensor(list(classes) + [0] * pad)
    return {
        "shape": (cls // NC)[None],
        "color": (cls % NC)[None],
        "valid": torch.tensor([True] * n + [False] * pad)[None],
        "position": torch.tensor(list(positions) + [[9.0, 9.0, 9.0]] * pad, dtype=torch.float32)[None, None],
        "stack": torch.tensor([1, 1, 2, 0])[None],
        "neighbour_color": torch.zeros(1, 4, dtype=torch.int64),
        "neighbour_shape": torch.zeros(1, 4, dtype=torch.int64),
    }


def test_with_every_class_unique_class_to_position_trains_as_before():
    """The nearest object of the asked class is the object itself: the same distances and the same gradients,
    bit for bit, as the per-object distance the thesis's world was trained with."""
    from activescene.models.streams import nearest_of_class

    torch.manual_seed(0)
    B, T, N = 6, 5, 10
    cls = torch.stack([torch.randperm(35)[:N] for _ in range(B)])
    valid = torch.arange(N)[None] < torch.randint(4, N + 1, (B, 1))
    batch = {"shape": cls // NC, "color": cls % NC, "valid": valid, "position": torch.randn(B, T, N, 3)}
    mask = valid[:, None].expand(-1, T, -1)
    old, new = (torch.randn(B, T, N, 3, requires_grad=True) for _ in range(2))
    with torch.no_grad():
        new.copy_(old)
    before = (old - batch["position"]).norm(dim=-1)
    after = nearest_of_class(new, batch)
    assert torch.equal(before[mask], after[mask])
    (before * mask).sum().backward()
    (after * mask).sum().backward()
    assert torch.equal(old.grad, new.grad)


def test_class_queries_of_a_repeated_class_by_hand():
    """Class -> position is scored against the nearest object of the asked class (the only one where the class
    is unique, so the thesis's world scores as before); stacking and neighbour class skip a repeated class."""
    from activescene.models.streams import ClassToPosition, Stacking, nearest_of_class, unique_class

    config = tiny_config()
    # Objects 0 and 1 share class 3, object 2 is class 5 alone; slot 3 is padding.
    batch = _query_batch([3, 3, 5], [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    answer = torch.tensor([[0.9, 0.0, 0.0], [0.9, 0.0, 0.0], [0.0, 2.5, 0.0], [0.0, 0.0, 0.0]])[None, None]
    assert nearest_of_class(answer, batch)[0, 0, :3].tolist() == pytest.approx([0.1, 0.1, 0.5])
    num, den = ClassToPosition(config).score({"position": answer}, batch)
    assert num.item() == pytest.approx(0.7) and den.item() == 3
    assert ClassToPosition(config).loss({"position": answer}, batch).item() == pytest.approx(0.7 / 3)
    assert unique_class(batch)[0].tolist() == [False, False, True, False]
    logits = torch.zeros(1, 1, 4, 3)
    logits[0, 0, :, 1] = 5.0  # says "has an object below" for every query: right for 0 and 1, wrong for 2
    num, den = Stacking(config).score({"stack": logits}, batch)
    assert (num.item(), den.item()) == (0.0, 1.0)  # only object 2, the unique class, is asked
    # With every class unique, both are the plain per-object figures.
    unique = _query_batch([3, 4, 5], [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    assert nearest_of_class(answer, unique)[0, 0, :3].tolist() == pytest.approx([0.9, 0.1, 0.5])
    assert unique_class(unique)[0].tolist() == [True, True, True, False]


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


def test_a_stream_registered_outside_the_package_is_built_trained_and_scored(batch, monkeypatch):
    """A user's stream: how many objects the scene holds, from the flat embedding."""
    from activescene.models.registry import STREAMS, register_stream
    from activescene.models.streams import Stream, masked_mean

    monkeypatch.setitem(STREAMS, "count", {})  # removed again after the test

    @register_stream("count")
    class Count(Stream):
        def __init__(self, config):
            super().__init__(config)
            self.head = torch.nn.Linear(config.embedding, config.max_objects + 1)

        def forward(self, emb, batch):
            return {"count": self.head(emb)}

        def loss(self, pred, batch, per_step=False):
            n = batch["valid"].sum(-1)[:, None].expand(-1, pred["count"].shape[1])
            ce = torch.nn.functional.cross_entropy(pred["count"].flatten(0, 1), n.flatten(), reduction="none")
            return masked_mean(ce.view(n.shape)[..., None], torch.ones_like(n[..., None], dtype=torch.bool), per_step)

        def score(self, pred, batch):
            hit = (pred["count"][:, -1].argmax(-1) == batch["valid"].sum(-1)).float()
            return hit, torch.ones_like(hit)

    model = build_model(tiny_config(encoder="cnn", streams=("count", "stacking")))
    losses = model(batch)
    assert set(losses) == {"count", "stacking", "loss"} and losses["count"] > 0
    losses["loss"].backward()
    model.eval()
    assert model.score(batch)["count"][0].shape == (3,)
    assert "count" in build_model(tiny_config(encoder="cnn")).config.streams  # every registered stream by default


def test_yaw_errors_are_taken_modulo_the_shapes_symmetry_by_hand():
    """A cube's yaw is defined modulo 90 degrees, a hollow cube's modulo 180, a diamond's modulo 60; a cone's is
    not asked. The answer is the cosine and sine of the yaw scaled to one turn per period."""
    from activescene.models.yaw import YAW_PERIODS, yaw_errors, yaw_from_pair, yaw_pair, yaw_target

    deg = math.radians
    cube, hollow, diamond = deg(90), deg(180), deg(60)
    assert sorted(YAW_PERIODS) == sorted([cube, hollow, diamond])
    truth = torch.tensor([deg(10), deg(10), deg(10), deg(50)])
    period = torch.tensor([cube, hollow, diamond, 0.0])
    said = torch.tensor([deg(95), deg(185), deg(65), deg(0)])  # 85, 175, 55 degrees off: 5 modulo each symmetry
    asked = torch.where(period > 0, period, cube)  # the cone's pair is never read: any period will do
    pair = yaw_target(said, asked)
    assert yaw_errors(pair, truth, period).tolist() == pytest.approx([5.0, 5.0, 5.0, 0.0], abs=1e-4)
    # An answer half a period off is the worst: 45, 90 and 30 degrees.
    far = yaw_target(truth + period / 2, asked)
    assert yaw_errors(far, truth, period)[:3].tolist() == pytest.approx([45.0, 90.0, 30.0], abs=1e-3)
    assert yaw_from_pair(yaw_target(torch.tensor(deg(100)), torch.tensor(cube)), cube).item() == pytest.approx(deg(10))
    # Each object reads the pair of its own period out of an answer holding one per period.
    answer = torch.stack(
        [yaw_target(torch.tensor(deg(20.0 * (k + 1))), torch.tensor(p)) for k, p in enumerate(YAW_PERIODS)]
    )[None]
    for k, p in enumerate(YAW_PERIODS):
        assert torch.allclose(yaw_pair(answer, torch.tensor([p])), answer[:, k])


def test_the_map_yaw_stream_turns_its_room_answer_into_the_ego_frame():
    """The map is laid out in the room, so its yaw head answers in the room frame and the stream turns each
    period's pair by the pose's heading: for a camera facing room +x (ego x = room -y), an object of room yaw
    psi has ego yaw psi + 90 degrees."""
    from activescene.models.map_reader import MapView
    from activescene.models.map_streams import MapYaw
    from activescene.models.yaw import YAW_PERIODS, yaw_from_pair, yaw_target

    config = tiny_config(encoder="scene_map", streams=("yaw",))
    stream = MapYaw(config)
    psi = math.radians(20)
    room = torch.cat([yaw_target(torch.tensor(psi), torch.tensor(p)) for p in YAW_PERIODS])
    with torch.no_grad():  # a head that answers the room yaw psi wherever it is asked
        last = stream.head[-1]
        last.weight.zero_()
        last.bias.copy_(room)
    G, L, H = config.scene_map.size, config.scene_map.levels, config.scene_map.reader_channels
    pose = torch.tensor([[[1.0, 0.0, 0.0, 0.0, 0.4, 0.0]]])  # heading along room +x
    view = MapView(torch.zeros(1, 1, L, H, G, G), pose, None)
    out = stream(view, {"position": torch.zeros(1, 1, 1, 3)})["yaw"][0, 0, 0]
    for k, p in enumerate(YAW_PERIODS):
        want = (psi + math.pi / 2 + p / 2) % p - p / 2  # psi + 90 degrees, modulo the period
        assert yaw_from_pair(out[k], p).item() == pytest.approx(want, abs=1e-5)


def test_every_metric_says_which_way_is_better():
    from activescene.evaluate.report import HIGHER_IS_BETTER

    assert HIGHER_IS_BETTER["yaw"] is False and HIGHER_IS_BETTER["yaw/within_10_deg"] is True
    assert HIGHER_IS_BETTER["class_to_position"] is False and HIGHER_IS_BETTER["position_to_class/hidden"] is True


def test_an_orientation_memory_nothing_reads_is_refused():
    with pytest.raises(ConfigError, match="read by the yaw stream alone; name yaw in model.streams"):
        tiny_config(encoder="scene_map", scene_map={**TINY_MODEL["scene_map"], "orientation": True}).validate()
    with pytest.raises(ConfigError, match="only scene_map keeps a map; cnn has none"):
        tiny_config(encoder="cnn", streams=("yaw",), scene_map={**TINY_MODEL["scene_map"], "orientation": True})
    model = build_model(
        tiny_config(encoder="scene_map", streams=("yaw",), scene_map={**TINY_MODEL["scene_map"], "orientation": True})
    )
    low, high = model.encoder.embedding_bounds  # its mean pairs and point counts are not bounded by 2
    assert low < -1e30 and high > 1e30
    assert build_model(tiny_config(encoder="scene_map")).encoder.embedding_bounds == (-2.0, 2.0)


def test_the_orientation_memory_reads_the_features_or_its_own_cnn_on_the_frames(batch):
    scene_map = {**TINY_MODEL["scene_map"], "orientation": True}
    with pytest.raises(ConfigError, match="orientation_input: expected features or frames, got 'pixels'"):
        tiny_config(encoder="scene_map", streams=("yaw",), scene_map={**scene_map, "orientation_input": "pixels"})
    for source in ("features", "frames"):
        torch.manual_seed(0)
        model = build_model(
            tiny_config(encoder="scene_map", streams=("yaw",), scene_map={**scene_map, "orientation_input": source})
        )
        losses = model(batch)
        losses["loss"].backward()
        assert torch.isfinite(losses["yaw"])
        grads = [p.grad for p in model.encoder.orient.parameters()]
        assert all(g is not None and torch.isfinite(g).all() for g in grads) and any(g.abs().sum() > 0 for g in grads)
