"""Active vision: returns, policies, the Gymnasium environments, joint training, evaluation."""

from __future__ import annotations

import json
import math
import re

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import activescene.active  # noqa: F401 - registers the environments
from activescene.active import EpsilonGreedy, GreedyQ, RandomMoves, Static, make_policy
from activescene.active.env import ActiveViewContinuousEnv, ActiveViewEnv
from activescene.active.env_vector import ActiveViewVectorEnv
from activescene.active.qlearning import discounted_returns, epsilon, q_loss, rewards_from_losses
from activescene.active.rollout import rollout
from activescene.config import from_dict
from activescene.data.clips import ACTIONS, ClipDataset, collate
from activescene.errors import ActivesceneError, ConfigError, DatasetError
from activescene.evaluate.active import evaluate_active
from activescene.evaluate.active_report import write_active_report
from activescene.models import ModelConfig, build_model
from activescene.models.io import bundled_path, save_model
from activescene.train import train
from conftest import TINY_MODEL, tiny_model, tiny_run_config


def test_rewards_and_returns_by_hand():
    losses = torch.tensor([[3.0, 2.0, 2.5, 0.5]])
    rewards = rewards_from_losses(losses)
    assert rewards.tolist() == [[1.0, -0.5, 2.0]]
    # G_2 = 2; G_1 = -0.5 + 0.5 * 2 = 0.5; G_0 = 1 + 0.5 * 0.5 = 1.25
    assert discounted_returns(rewards, 0.5).tolist() == [[1.25, 0.5, 2.0]]
    assert discounted_returns(rewards, 0.0).tolist() == rewards.tolist()
    assert discounted_returns(rewards, 1.0).tolist() == [[2.5, 1.5, 2.0]]


def test_q_loss_uses_the_taken_actions():
    q = torch.zeros(1, 2, 7)
    q[0, 0, 3], q[0, 1, 6] = 1.0, 4.0
    actions = torch.tensor([[3, 6]])
    returns = torch.tensor([[0.0, 2.0]])
    assert q_loss(q, actions, returns).item() == pytest.approx(((1 - 0) ** 2 + (4 - 2) ** 2) / 2)


def test_epsilon_schedule():
    assert epsilon(0) == 1.0 and epsilon(1) == pytest.approx(0.9999)
    assert epsilon(10_000) == pytest.approx(0.9999**10_000)
    assert epsilon(10**7) == 0.01


def _situation(q=None, batch=2, step=0):
    from activescene.active.rollout import Situation

    class Stub:
        q_values = None
        config = ModelConfig()

    situation = Situation(step, torch.zeros(batch, dtype=torch.long), torch.zeros(batch, 4), Stub(), 36)
    situation._q = q
    return situation


def test_policies_share_one_interface():
    rng = np.random.default_rng(0)
    q = torch.tensor([[0.0, 1.0, 0.0, 5.0, 0.0, 0.0, 0.0], [9.0, 0, 0, 0, 0, 0, 0]])
    assert GreedyQ().select(_situation(q), rng).tolist() == [3, 0]
    assert Static(2).select(_situation(batch=3), rng).tolist() == [ACTIONS.index(2)] * 3
    moves = RandomMoves().select(_situation(batch=1000), rng)
    assert set(moves.tolist()) == set(range(7))
    assert EpsilonGreedy(0.0).select(_situation(q), rng).tolist() == [3, 0]
    assert len(set(EpsilonGreedy(1.0).select(_situation(q.repeat(100, 1), batch=200), rng).tolist())) > 3
    assert make_policy("static-5").step == -5 and make_policy("random").name == "random"
    plan = make_policy("plan:+5,-2,+1")
    assert [int(plan.select(_situation(step=t), rng)[0]) for t in range(5)] == [
        ACTIONS.index(m) for m in (5, -2, 1, 1, 1)
    ]
    assert make_policy("oracle").uses_truth and not make_policy("nbv-entropy").uses_truth
    with pytest.raises(ValueError, match="not one of the moves"):
        make_policy("static+3")
    with pytest.raises(ValueError, match="every move must be one of"):
        make_policy("plan:+5,+3")
    with pytest.raises(ValueError, match="unknown policy"):
        make_policy("clever")
    with pytest.raises(ValueError, match="needs a model with a Q stream"):
        GreedyQ().select(_situation(None), rng)


def test_greedy_with_a_margin_keeps_sweeping_unless_another_move_clearly_leads():
    rng = np.random.default_rng(0)
    q = torch.tensor([[0.30, 0, 0, 0, 0, 0, 0.25], [0.30, 0, 0, 0, 0, 0, 0.25]])
    situation = _situation(q)
    assert GreedyQ(0.1).select(situation, rng).tolist() == [6, 6]  # -5 leads +5 by 0.05 only: sweep on (+5)
    assert GreedyQ(0.01).select(situation, rng).tolist() == [0, 0]
    situation.previous = torch.tensor([ACTIONS.index(-2), ACTIONS.index(1)])  # went back, went forward
    q2 = torch.tensor([[0, 0, 0, 0.2, 0, 0, 0], [0, 0, 0, 0.2, 0, 0, 0]])
    situation._q = q2
    assert GreedyQ(0.5).select(situation, rng).tolist() == [0, 6]  # the sweep goes the way each went last
    assert GreedyQ(0.1).select(situation, rng).tolist() == [3, 3]
    assert make_policy("greedy@0.05").margin == 0.05 and make_policy("greedy").margin is None


@pytest.fixture(scope="module")
def q_model():
    torch.manual_seed(0)
    return build_model(from_dict(ModelConfig, {**TINY_MODEL, "q_values": True})).eval()


def test_rollout_follows_the_policy(tiny_data, q_model):
    ds = ClipDataset(tiny_data / "clear" / "train", max_objects=10, all_views=True)
    batch = collate([ds[(i, i)] for i in range(3)])
    starts = torch.tensor([0, 2, 5])
    result = rollout(q_model, batch, starts, 5, Static(1), np.random.default_rng(0), score=True)
    assert result.views.tolist() == [[(s + k) % 6 for k in range(5)] for s in (0, 2, 5)]
    assert result.losses.shape == (3, 5) and result.success.shape == (3, 5) and result.q.shape == (3, 4, 7)
    assert ((result.success >= 0) & (result.success <= 1)).all()


def test_discrete_environment_passes_the_checker(tiny_data, q_model):
    env = ActiveViewEnv(tiny_data / "clear" / "train", q_model, frames=5)
    check_env(env, skip_render_check=True)
    env_e = ActiveViewEnv(tiny_data / "clear" / "train", q_model, frames=5, include_embedding=True)
    check_env(env_e, skip_render_check=True)


def _rollout(env, seed, actions):
    obs, info = env.reset(seed=seed)
    trace = [(obs.copy(), info["loss"])]
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        trace.append((obs.copy(), reward, terminated, truncated, info["scene"], info["loss"]))
    return trace


def test_identically_seeded_rollouts_are_identical(tiny_data, q_model):
    env = gym.make("activescene/ActiveView-v0", data=tiny_data / "clear" / "train", model=q_model, frames=4)
    a = _rollout(env, 7, [1, 6, 3])
    b = _rollout(env, 7, [1, 6, 3])
    assert len(a) == len(b) == 4
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x[0], y[0]) and x[1:] == y[1:]
    assert a[-1][3] is True and a[-2][3] is False, "the 4th frame truncates the episode"
    c = _rollout(env, 8, [1, 6, 3])
    assert any(not np.array_equal(x[0], y[0]) for x, y in zip(a, c, strict=True))


def test_rewards_are_the_decrease_of_the_loss(tiny_data, q_model):
    env = ActiveViewEnv(tiny_data / "clear" / "train", q_model, frames=4)
    _, info = env.reset(seed=1, options={"scene": 2, "start": 3})
    assert env.view == 3
    before = info["loss"]
    _, reward, _, _, info = env.step(ACTIONS.index(+2))
    assert env.view == 5 and reward == pytest.approx(before - info["loss"])
    assert set(info["losses"]) == set(q_model.config.streams) and 0.0 <= info["success_rate"] <= 1.0


def test_bad_use_fails_clearly(tiny_data, q_model):
    env = ActiveViewEnv(tiny_data / "clear" / "train", q_model, frames=2)
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not in the action space"):
        env.step(7)
    env.step(0)
    with pytest.raises(RuntimeError, match="episode is over"):
        env.step(0)
    with pytest.raises(DatasetError, match="the model expects 64 x 64"):
        ActiveViewEnv(
            tiny_data / "clear" / "train", build_model(from_dict(ModelConfig, {**TINY_MODEL, "resolution": 64}))
        )


def test_continuous_environment_renders_views_on_the_fly(tiny_data, q_model):
    env = gym.make("activescene/ActiveViewContinuous-v0", data=tiny_data / "clear" / "train", model=q_model, frames=3)
    check_env(env.unwrapped, skip_render_check=True)
    base = env.unwrapped
    obs, _ = env.reset(seed=3, options={"scene": 1, "azimuth_deg": base.index.read(1).meta["views"][2]["azimuth_deg"]})
    # At the azimuth of a pre-rendered view, the rendered frame is that view's.
    discrete = ActiveViewEnv(tiny_data / "clear" / "train", q_model)
    d_obs, _ = discrete.reset(seed=3, options={"scene": 1, "start": 2})
    assert np.abs(obs - d_obs).max() < 1e-3
    turned, *_ = env.step(np.array([0.5], np.float32))  # half of the 50 deg maximum
    assert base.azimuth == pytest.approx((base.index.read(1).meta["views"][2]["azimuth_deg"] + 25) % 360)
    assert not np.array_equal(turned, obs)
    env.close()


def test_continuous_environment_adds_a_randomised_looks_pixel_noise_frame_by_frame(tmp_path, q_model):
    """The reader adds a randomised look's pixel noise to stored views; a view rendered on the fly gets it too, at
    the stored view's pose the same view plus noise of its own, and each frame's noise is its own."""
    import dataclasses

    from activescene.data.generate import generate
    from activescene.render.appearance import RANDOMISED
    from conftest import tiny_dataset_config

    config = tiny_dataset_config(resolution=32, views=6, scenes_per_shard=4)
    config = dataclasses.replace(config, render=dataclasses.replace(config.render, appearance=RANDOMISED))
    generate(tmp_path, "clear", "train", 2, config, base_seed=1, progress=False)
    env = ActiveViewContinuousEnv(tmp_path / "clear" / "train", q_model, frames=3, render_mode="rgb_array")
    meta = env.index.read(1).meta
    assert meta["appearance"]["pixel_noise"] > 1.0
    stored = env.index.read(1).rgb[2]  # as read: with the noise
    env.reset(seed=0, options={"scene": 1, "azimuth_deg": meta["views"][2]["azimuth_deg"]})
    first = env.render().astype(int)
    hit = env.index.read(1).depth[2] > 0
    assert 0 < np.abs(first - stored)[hit].mean() < 3 * meta["appearance"]["pixel_noise"]
    assert np.abs(first - stored)[~hit].max() <= 2, "the sky stays clean"
    env.step(np.array([0.0], np.float32))  # no turn: the same view, another frame
    assert not np.array_equal(env.render(), first), "each frame draws its own noise"
    env.close()


def test_continuous_environment_tells_an_odometry_model_the_motion(tiny_data):
    """A model that places its frames by odometry (as cpu-small-free, scan matching included) drives the free rig:
    ``info["motion"]`` is the move's true motion with the model's 5% error (exact where the move has none), and
    what the model embeds step by step is what it embeds for the same frames and motions as one clip."""
    torch.manual_seed(0)
    config = tiny_model(encoder="scene_map", pose_model="free", odometry=True, register=True)
    model = build_model(from_dict(ModelConfig, config)).eval()
    data = tiny_data / "clear" / "train"
    env = ActiveViewContinuousEnv(data, model, frames=3, rig="free", include_embedding=True)
    obs, info = env.reset(seed=0, options={"scene": 1, "pose": (1.2, 0.0, 180.0)})
    assert info["motion"] == (0.0, 0.0, 0.0)
    frames, motions, embs = [obs["frame"]], [info["motion"]], [obs["embedding"]]
    obs, _, _, _, info = env.step(np.array([0.0, 0.4, 0.0], np.float32))  # 0.1 m forward, towards the centre
    right, forward, turn = info["motion"]
    assert right == 0.0 and turn == 0.0 and forward == pytest.approx(0.1, rel=0.25) and forward != 0.1
    assert info["pose"][:2] == pytest.approx((1.1, 0.0))
    frames.append(obs["frame"]), motions.append(info["motion"]), embs.append(obs["embedding"])
    obs, _, _, _, info = env.step(np.array([0.4, 0.0, 0.5], np.float32))  # 0.1 m to the right, turn 25 degrees
    right, forward, turn = info["motion"]
    assert right == pytest.approx(0.1, rel=0.25) and abs(forward) < 1e-9 and turn == pytest.approx(0.436, rel=0.25)
    frames.append(obs["frame"]), motions.append(info["motion"]), embs.append(obs["embedding"])
    with torch.no_grad():
        whole = model.embed(torch.from_numpy(np.stack(frames))[None], torch.tensor(motions, dtype=torch.float32)[None])
    torch.testing.assert_close(torch.from_numpy(np.stack(embs)), whole[0], atol=1e-4, rtol=1e-4)
    ring = ActiveViewContinuousEnv(data, model, frames=2)
    with pytest.raises(ConfigError, match=r"options\['pose'\]: the ring rig keeps its ring"):
        ring.reset(seed=0, options={"scene": 0, "pose": (1.0, 0.0, 180.0)})
    ring.reset(seed=0, options={"scene": 0, "azimuth_deg": 0.0})
    _, _, _, _, info = ring.step(np.array([0.5], np.float32))  # 25 degrees along the ring, turning to the centre
    assert info["motion"][2] == pytest.approx(np.radians(25.0), rel=0.25)
    env.close(), ring.close()


def test_continuous_environment_drives_a_free_pose_model_off_the_ring(tiny_data, q_model):
    """rig='free': a step forward and a turn move the rendered camera as the pose says (the frame at a pose on
    the ring facing the centre is the ring's view), the foot point stays between the free rig's distances, and a
    ring-pose model is refused."""
    free_model = build_model(from_dict(ModelConfig, tiny_model(encoder="scene_map", pose_model="free")))
    data = tiny_data / "clear" / "train"
    env = gym.make("activescene/ActiveViewContinuous-v0", data=data, model=free_model.eval(), frames=4, rig="free")
    check_env(env.unwrapped, skip_render_check=True)
    meta = env.unwrapped.index.read(1).meta
    az = meta["views"][2]["azimuth_deg"]
    r = meta["camera"]["radius"]
    start = (r * np.cos(np.radians(az)), r * np.sin(np.radians(az)), (az + 180) % 360)
    obs, info = env.reset(seed=0, options={"scene": 1, "pose": start})
    discrete = ActiveViewEnv(data, free_model)
    d_obs, _ = discrete.reset(seed=3, options={"scene": 1, "start": 2})
    assert np.abs(obs - d_obs).max() < 1e-3
    _, _, _, _, info = env.step(np.array([0.0, 0.4, 0.0], np.float32))  # 0.1 m towards the centre: inside 1.0
    assert np.hypot(*info["pose"][:2]) == pytest.approx(1.1, abs=1e-6)
    assert info["pose"][2] == pytest.approx(start[2])
    _, _, _, _, info = env.step(np.array([0.0, 1.0, 0.5], np.float32))  # 0.25 m more: held at 1.0 m
    assert np.hypot(*info["pose"][:2]) == pytest.approx(1.0, abs=1e-6)
    assert info["pose"][2] == pytest.approx((start[2] + 25) % 360)
    env.close()
    with pytest.raises(ConfigError, match="pose_model: ring"):
        ActiveViewContinuousEnv(data, q_model, rig="free")
    with pytest.raises(ConfigError, match="rig 'orbit'"):
        ActiveViewContinuousEnv(data, free_model, rig="orbit")


@pytest.mark.slow
def test_active_training_runs_and_logs_the_q_loss(tiny_data, tmp_path):
    supervised = train(tiny_run_config(tiny_data, updates=2), tmp_path / "supervised", progress=False).model
    config = tiny_run_config(
        tiny_data,
        updates=3,
        active=True,
        episode_frames=4,
        model={"q_values": True},
        init_from=str(tmp_path / "supervised"),
        lr=0.0,
    )
    result = train(config, tmp_path / "run", progress=False)
    assert (tmp_path / "run" / "config.json").exists()
    assert np.isfinite(result.metrics["q_values"]) and result.metrics["epsilon"] == pytest.approx(0.9999 ** (2 * 4))
    assert result.model.q_values is not None
    # With lr 0 the encoder keeps the weights it started from: those of the supervised run (BatchNorm's
    # running statistics are buffers, not weights, and go on moving).
    start = dict(supervised.named_parameters())
    assert all(torch.equal(v, start[k]) for k, v in result.model.named_parameters() if k in start)
    with pytest.raises(Exception, match="needs the Q stream"):
        tiny_run_config(tiny_data, active=True)


def test_evaluate_active_gives_curves_for_every_policy(tiny_data, q_model, tmp_path):
    save_model(q_model, tmp_path / "run" / "checkpoint")
    result = evaluate_active(
        tmp_path / "run",
        tiny_data / "occluded" / "test",
        episodes=6,
        frames=4,
        policies=("greedy", "random", "static+1", "static+2"),
        batch_size=4,
        resamples=50,
    )
    for s in result["policies"].values():
        assert len(s["mean"]) == 4 and all(
            lo <= m <= hi for m, lo, hi in zip(s["mean"], s["low"], s["high"], strict=True)
        )
        assert 1 <= s["frames_to_peak"] <= 4
    # The first frame is the same start view for every policy, so its score is too.
    firsts = {round(s["mean"][0], 9) for s in result["policies"].values()}
    assert len(firsts) == 1
    # The tiny scenes have 6 views: +1 for 4 frames sees 4 of them, +2 only 3 (0, 2, 4, then 0 again).
    static1, static2 = result["policies"]["static+1"], result["policies"]["static+2"]
    assert static1["distinct_views"] == 4 and static2["distinct_views"] == 3
    assert static2["moves"]["+2"] == 1 and sum(result["policies"]["random"]["moves"].values()) == pytest.approx(1)
    paths = write_active_report(result, tmp_path / "report")
    assert all(p.exists() for p in paths.values())
    assert "| static+1 |" in paths["md"].read_text() and paths["csv"].read_text().count("\n") == 1 + 4 * 4
    assert "| 3.0 | +2 (100%) |" in paths["md"].read_text()


def test_make_wraps_the_environment_in_a_time_limit_of_one_episode(tiny_data, q_model):
    env = gym.make("activescene.active:activescene/ActiveView-v0", data=tiny_data / "clear" / "train", model=q_model)
    assert env.spec.max_episode_steps == 13
    env.reset(seed=0)
    ends = [env.step(1)[3] for _ in range(13)]
    assert ends == [False] * 12 + [True]


@pytest.mark.parametrize("encoder", ["cnn", "scene_map"])
def test_the_embedding_space_holds_the_embeddings(tiny_data, encoder):
    torch.manual_seed(0)
    model = build_model(from_dict(ModelConfig, {**TINY_MODEL, "encoder": encoder})).eval()
    env = ActiveViewEnv(tiny_data / "clear" / "train", model, frames=3, include_embedding=True)
    obs, _ = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    assert np.isfinite(env.observation_space["embedding"].low).all()


# -- the scene_map policies: cached views, lookahead, oracle, plans, heuristics, the learned view scorer ---------


@pytest.fixture(scope="module")
def map_model():
    torch.manual_seed(0)
    config = {**TINY_MODEL, "encoder": "scene_map", "q_values": True, "q_head": "views", "q_channels": 4}
    return build_model(from_dict(ModelConfig, config)).eval()


@pytest.mark.parametrize("encoder", ["cnn", "cnn_lstm", "convlstm", "scene_map"])
def test_observe_then_integrate_is_a_step_and_states_split_and_join(tiny_data, encoder):
    torch.manual_seed(0)
    model = build_model(from_dict(ModelConfig, {**TINY_MODEL, "encoder": encoder})).eval()
    ds = ClipDataset(tiny_data / "clear" / "train", max_objects=10, all_views=True)
    frames = collate([ds[(i, i)] for i in range(3)])["frames"]
    enc = model.encoder
    with torch.no_grad():
        a, sa = enc.step(frames[:, 0], enc.init_state(3))
        a2, sa = enc.step(frames[:, 1], sa)
        b, sb = enc.integrate(enc.observe(frames[:, 0]), enc.init_state(3))
        b2, sb = enc.integrate(enc.observe(frames[:, 1]), sb)
        assert torch.allclose(a2, b2, atol=1e-5)
        # Episode 2 alone, then episodes 0 and 1 joined back, step on as the batch of three did.
        parts = [enc.select_state(sb, torch.tensor([i])) for i in range(3)]
        joined = enc.stack_states(parts)
        c, _ = enc.step(frames[:, 2], joined)
        d, _ = enc.step(frames[:, 2], sb)
        assert torch.allclose(c, d, atol=1e-5)


def test_cached_observations_give_the_same_episodes(tiny_data, map_model):
    from activescene.active.rollout import Observations

    ds = ClipDataset(tiny_data / "occluded" / "test", max_objects=10, all_views=True)
    batch = collate([ds[(i, i)] for i in range(4)])
    starts = torch.tensor([0, 1, 2, 5])
    cached = rollout(map_model, batch, starts, 4, Static(1), np.random.default_rng(0), score=True)
    lazy = rollout(
        map_model,
        batch,
        starts,
        4,
        Static(1),
        np.random.default_rng(0),
        score=True,
        observations=Observations(map_model, batch["frames"], cache=False),
    )
    assert torch.allclose(cached.losses, lazy.losses, atol=1e-5) and torch.equal(cached.success, lazy.success)


def test_lookahead_scores_each_move_as_taking_it_would(tiny_data, map_model):
    from activescene.active.rollout import Observations, lookahead

    ds = ClipDataset(tiny_data / "occluded" / "test", max_objects=10, all_views=True)
    batch = collate([ds[(i, i)] for i in range(3)])
    obs = Observations(map_model, batch["frames"])
    starts = torch.tensor([0, 3, 4])
    first = rollout(map_model, batch, starts, 1, Static(0), np.random.default_rng(0), observations=obs)
    with torch.no_grad():
        state = map_model.encoder.integrate(obs.at(torch.arange(3), starts), map_model.encoder.init_state(3))[1]
    out = lookahead(map_model, obs, batch, state, starts)
    assert out.success.shape == (3, 7) and torch.equal(out.views[:, 3], starts)
    for a, move in enumerate(ACTIONS):
        taken = rollout(
            map_model, batch, starts, 2, Static(move), np.random.default_rng(0), score=True, observations=obs
        )
        assert torch.allclose(taken.success[:, 1], out.success[:, a]) and torch.allclose(
            taken.losses[:, 1], out.loss[:, a], atol=1e-5
        )
    assert torch.allclose(first.losses[:, 0], taken.losses[:, 0])


def test_the_oracle_is_best_at_the_second_frame_and_says_it_uses_the_truth(tiny_data, map_model, tmp_path):
    save_model(map_model, tmp_path / "run" / "checkpoint")
    names = ("oracle", "static+1", "static-1", "static+2", "random", "nbv-entropy", "nbv-coverage", "greedy")
    result = evaluate_active(
        tmp_path / "run",
        tiny_data / "occluded" / "test",
        episodes=8,
        frames=3,
        policies=names,
        batch_size=4,
        resamples=50,
        explicit=True,
    )
    oracle = np.array(result["policies"]["oracle"]["episodes_success"])
    for name in names[1:]:
        other = np.array(result["policies"][name]["episodes_success"])
        assert (oracle[:, 1] >= other[:, 1] - 1e-6).all(), name  # every episode, one step after the same start
        assert np.array_equal(oracle[:, 0], other[:, 0])
    assert result["policies"]["oracle"]["uses_truth"] and not result["policies"]["greedy"]["uses_truth"]
    diff = result["policies"]["oracle"]["reference_minus"]
    assert diff["value"][1] <= 0 and diff["low"][1] <= diff["value"][1] <= diff["high"][1]
    paths = write_active_report(result, tmp_path / "report", pictures=2)
    assert paths["episodes"].exists() and "oracle (uses the truth)" in paths["md"].read_text()


def test_the_best_plan_is_the_best_fixed_sequence(tiny_data, map_model, tmp_path):
    from activescene.active.planning import check_val_part, search_plan
    from activescene.data.generate import generate
    from conftest import tiny_dataset_config

    val = tmp_path / "data"
    generate(
        val,
        "occluded",
        "val",
        3,
        tiny_dataset_config(resolution=32, views=6, scenes_per_shard=4),
        base_seed=5,
        progress=False,
    )
    part = val / "occluded" / "val"
    # Beam 49 keeps every two-move prefix: the search is exhaustive, so no fixed sequence scores more.
    plan = search_plan(map_model, part, episodes=5, frames=3, beam=49)
    assert len(plan["moves"]) == 2 and len(plan["mean"]) == 3
    save_model(map_model, tmp_path / "run" / "checkpoint")
    every = [f"plan:{a:+d},{b:+d}" for a in ACTIONS for b in ACTIONS]
    result = evaluate_active(
        tmp_path / "run",
        part,
        episodes=5,
        frames=3,
        policies=tuple(every),
        batch_size=5,
        resamples=10,
        explicit=True,
        reference=None,
    )
    best = max(np.mean(s["mean"][1:]) for s in result["policies"].values())
    assert plan["score"] == pytest.approx(best, abs=1e-6)
    with pytest.raises(ActivesceneError, match="is a test part; expected val"):
        check_val_part(tiny_data / "occluded" / "test")
    with pytest.raises(ActivesceneError, match="is a dataset root"):
        check_val_part(tiny_data)


def test_frustum_and_view_grids_match_the_ring(map_model):
    from activescene.models.geometry import ring_pose
    from activescene.models.view_geometry import cell_centres, frustum_cells, view_grids

    config = map_model.config  # 8 x 8 cells over [-1, 1] m, ring radius 1.2 m, 90 degree field of view
    pose = ring_pose(torch.tensor([[1.0, 0.0]]), torch.zeros(1), 1.2, 0.4)  # at (1.2, 0) looking along -x
    inside = frustum_cells(config, pose, torch.tensor([0.0, math.pi]), far=3.0)[0]
    centres = cell_centres(config)
    x, y = centres[..., 0], centres[..., 1]
    # In front (x < 1.2 - near) and within 45 degrees of the axis: |y| <= 1.2 - x.
    expected = ((1.2 - x) > 0.4) & (y.abs() <= 1.2 - x)
    assert torch.equal(inside[0].bool(), expected)
    # Turned by 180 degrees the camera stands at (-1.2, 0): the mirror image.
    assert torch.equal(inside[1].bool(), torch.flip(expected, dims=[1]))
    # The view grid puts the camera at the bottom: its bottom row is nearest to (1.2, 0), its top row farthest.
    grid = view_grids(config, pose, torch.zeros(1))[0, 0] * config.scene_map.extent  # (G, G, 2) room points
    assert (grid[-1, :, 0] > grid[0, :, 0]).all() and torch.allclose(grid[:, 4, 1], -grid[:, 3, 1], atol=1e-6)
    assert grid[0, -1, 1] > 0, "the camera's right, looking along -x from (1.2, 0), is +y"


def test_the_view_scorer_turns_with_the_room(map_model):
    """Rotating the whole map and the pose estimate by 90 degrees leaves every move's value as it was: the scorer
    sees the map only from where each move's view would stand."""
    from activescene.models.geometry import ring_pose
    from activescene.models.view_geometry import detection_maps, memory_grid

    torch.manual_seed(1)
    config = map_model.config
    G, L, D = config.scene_map.size, config.scene_map.levels, config.scene_map.cell_channels
    memory = torch.randn(1, L, G, G, D) * (torch.rand(1, L, G, G, 1) > 0.5)
    azimuth = torch.tensor(0.3)
    pose = ring_pose(torch.stack([azimuth.cos(), azimuth.sin()])[None], torch.tensor([0.05]), 1.2, 0.4)
    emb = torch.cat([memory.flatten(1), pose], -1)
    # The room turned by +90 degrees, (x, y) -> (-y, x): on the grid (rows y, columns x) cell [i, j] goes to
    # [j, G - 1 - i], a clockwise quarter turn of the array. The detections turn with it (the map reader itself
    # reads absolute cell coordinates, so they are turned, not recomputed).
    turned_memory = torch.rot90(memory, -1, dims=(2, 3))
    turned_azimuth = torch.stack([(azimuth + math.pi / 2).cos(), (azimuth + math.pi / 2).sin()])[None]
    turned = torch.cat([turned_memory.flatten(1), ring_pose(turned_azimuth, torch.tensor([0.05]), 1.2, 0.4)], -1)
    assert torch.equal(memory_grid(config, turned)[0, 0, 0, 2, G - 1 - 5], memory_grid(config, emb)[0, 0, 0, 5, 2])
    with torch.no_grad():
        detections = detection_maps(map_model, emb)
        q = map_model.action_values(emb, 36, detections)
        q_turned = map_model.action_values(turned, 36, torch.rot90(detections, -1, dims=(3, 4)))
        q_wrong = map_model.action_values(turned, 36, detections)
    assert torch.allclose(q, q_turned, atol=1e-4), (q, q_turned)
    assert not torch.allclose(q, q_wrong, atol=1e-3), "the detections are read where they lie"


def test_soft_success_averages_the_listing_over_thresholds(tiny_data, map_model):
    import copy

    from activescene.active.rollout import SOFT_BAND, enumerate_success, view_batch
    from activescene.models.matching import success_rate
    from activescene.models.streams import NC

    model = copy.deepcopy(map_model)
    with torch.no_grad():  # objectness near 0.5 everywhere, so what is listed depends on the threshold
        model.streams["enumerate"].head[-1].bias[0] = 0.0
    ds = ClipDataset(tiny_data / "occluded" / "test", max_objects=10, all_views=True)
    batch = collate([ds[(i, i)] for i in range(4)])
    views = torch.tensor([0, 1, 2, 3])
    current = view_batch(batch, views)
    with torch.no_grad():
        emb, _ = model.encoder.step(current["frames"][:, 0], model.encoder.init_state(4))
        pred = model.streams["enumerate"](model.read(emb[:, None]), current)
    soft = enumerate_success(model, emb, current, soft=True)
    by_hand = np.zeros(4)
    for threshold in (0.5 + d for d in SOFT_BAND):
        for b in range(4):
            listed = []
            for k in range(pred["more"].shape[2]):  # the peaks by confidence, up to the first below the threshold
                if pred["more"][b, 0, k].sigmoid() < threshold:
                    break
                listed.append(int(pred["shape"][b, 0, k].argmax() * NC + pred["color"][b, 0, k].argmax()))
            truth = {
                int(s * NC + c)
                for s, c, v in zip(current["shape"][b], current["color"][b], current["valid"][b], strict=True)
                if v
            }
            by_hand[b] += success_rate(listed, truth) / len(SOFT_BAND)
    assert np.allclose(soft.numpy(), by_hand, atol=1e-6)
    assert not np.allclose(by_hand, enumerate_success(model, emb, current).numpy())  # the band changes the listing


@pytest.mark.parametrize("reward", ["success", "soft_success"])
def test_rollout_training_fits_the_returns_and_leaves_the_scene_model(tiny_data, tmp_path, reward):
    supervised = train(
        tiny_run_config(tiny_data, updates=1, model={"encoder": "scene_map"}), tmp_path / "sup", progress=False
    ).model
    q_head = {"encoder": "scene_map", "q_values": True, "q_head": "views", "q_channels": 4}
    config = tiny_run_config(
        tiny_data,
        updates=12,
        active=True,
        q_target="rollout",
        reward=reward,
        horizon=2,
        target_frames=2,
        episode_frames=4,
        episodes_per_scene=2,
        batch_size=2,
        lr=0.01,
        init_from=str(tmp_path / "sup"),
        checkpoint_every=12,
        model=q_head,
    )
    result = train(config, tmp_path / "run", progress=False)
    start = dict(supervised.named_parameters())
    for name, value in result.model.named_parameters():
        if name in start:
            assert torch.equal(value, start[name]), f"{name} moved: the scene model must stay frozen"
    log = [json.loads(line) for line in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    q = [r["q_values"] for r in log if "q_values" in r]
    assert len(q) == 12 and np.mean(q[-4:]) < np.mean(q[:4])


@pytest.mark.parametrize("reward", ["loss", "success"])
def test_vector_env_replays_single_envs(tiny_data, map_model, reward):
    from activescene.active.env_vector import ActiveViewVectorEnv

    vec = gym.make_vec(
        "activescene/ActiveView-v0",
        num_envs=3,
        vectorization_mode="vector_entry_point",
        data=tiny_data / "occluded" / "test",
        model=map_model,
        frames=3,
        reward=reward,
    )
    assert isinstance(vec.unwrapped, ActiveViewVectorEnv)
    obs, info = vec.reset(seed=10)
    steps = [vec.step(np.array([6, 1, 3])) for _ in range(2)]
    # NEXT_STEP autoreset: the step after the last frame starts a new episode with reward 0 (its scene was
    # drawn and read ahead, in the step before).
    obs3, rewards, _, truncated, info3 = vec.step(np.array([0, 0, 0]))
    assert (rewards == 0).all() and not truncated.any() and (info3["frame"] == 1).all()
    for i in range(3):
        env = ActiveViewEnv(tiny_data / "occluded" / "test", map_model, frames=3, reward=reward)
        o, inf = env.reset(seed=10 + i)
        assert np.allclose(o, obs[i], atol=1e-6) and inf["scene"].endswith(f"{info['scene'][i]:06d}")
        for k, action in enumerate((6, 1, 3)[i : i + 1] * 2):
            o, r, term, trunc, inf = env.step(action)
            assert np.allclose(o, steps[k][0][i], atol=1e-6) and r == pytest.approx(steps[k][1][i], abs=1e-5)
            assert trunc == steps[k][3][i]
        o, inf = env.reset()  # the next episode of the same generator: the vector env's autoreset
        assert np.allclose(o, obs3[i], atol=1e-6) and inf["scene"].endswith(f"{info3['scene'][i]:06d}")
        assert env.view == info3["view"][i]
    # A reset that pins the episodes takes back what was drawn ahead: the same as a fresh environment.
    vec.step(np.array([0, 0, 0]))
    vec.step(np.array([0, 0, 0]))  # the last frames: the successors are drawn
    pinned, pinned_info = vec.reset(options={"scene": [1, 2, 3], "start": [0, 1, 2]})
    assert pinned_info["scene"].tolist() == [1, 2, 3] and pinned_info["view"].tolist() == [0, 1, 2]
    vec.close()


def test_cached_scenes_change_nothing_but_the_reads(tiny_data, map_model, monkeypatch):
    from activescene.active.env_vector import ActiveViewVectorEnv
    from activescene.data.index import SceneIndex

    data = tiny_data / "occluded" / "test"
    runs, reads = [], []
    for cache in (False, True):
        vec = ActiveViewVectorEnv(data, map_model, num_envs=3, frames=3, reward="success", cache_scenes=cache)
        if cache:
            vec.index.preload()
            monkeypatch.setattr(vec.index, "_read", lambda i: reads.append(i))  # nothing may decode any more
        out = [vec.reset(seed=4)[0]]
        out += [vec.step(np.array([6, 1, 3]))[:2] for _ in range(4)]  # through an autoreset
        vec.close()
        runs.append(out)
    assert reads == []
    assert np.array_equal(runs[0][0], runs[1][0])
    for (o0, r0), (o1, r1) in zip(runs[0][1:], runs[1][1:], strict=True):
        assert np.array_equal(o0, o1) and np.array_equal(r0, r1)
    index = SceneIndex(data, cache=True)
    record = index.read(1)
    assert index.read(1) is record and not record.rgb.flags.writeable  # one shared, read-only copy
    with pytest.raises(ConfigError, match="cache=True"):
        SceneIndex(data).preload()


@pytest.mark.parametrize(
    ("observation", "shape", "dtype"),
    [
        ("frame", (4, 32, 32), np.float32),
        ("image", (4, 32, 32), np.uint8),
        ("embedding", None, np.float32),
        ("map", (2 * (4 + 3), 8, 8), np.float32),
    ],
)
def test_observation_options(tiny_data, map_model, observation, shape, dtype):
    env = ActiveViewEnv(tiny_data / "occluded" / "test", map_model, frames=3, observation=observation, reward="success")
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert obs.dtype == dtype and obs.shape == (shape or (map_model.embedding_size,))
    if observation == "image":
        frame, _ = ActiveViewEnv(tiny_data / "occluded" / "test", map_model, frames=3).reset(seed=0)
        assert np.array_equal(obs, np.round(frame * 255).astype(np.uint8))
    _, reward, *_, after = env.step(6)
    assert reward == pytest.approx(after["success_rate"] - info["success_rate"])


def test_an_agent_replays_the_evaluation_episodes(tiny_data, map_model, tmp_path):
    from activescene.evaluate.active import run_agent

    save_model(map_model, tmp_path / "run" / "checkpoint")
    result = evaluate_active(
        tmp_path / "run",
        tiny_data / "occluded" / "test",
        episodes=5,
        frames=3,
        policies=("static+2",),
        batch_size=5,
        resamples=10,
        explicit=True,
    )
    success = run_agent(
        lambda obs, info: np.full(len(obs), ACTIONS.index(2)),
        tiny_data / "occluded" / "test",
        map_model,
        episodes=5,
        frames=3,
        num_envs=2,
    )
    assert success.shape == (5, 3)
    assert np.allclose(success, result["policies"]["static+2"]["episodes_success"], atol=1e-4)


def test_stable_baselines3_trains_on_the_batched_environment(tiny_data, map_model):
    """PPO runs its rollouts and updates on the batched environment: its weights change (192 steps are too few
    for the policy to get better, which is not what this checks) and it acts in the action space."""
    sb3 = pytest.importorskip("stable_baselines3")
    from activescene.active.sb3 import ActiveViewVecEnv

    env = ActiveViewVecEnv(
        tiny_data / "occluded" / "test", map_model, num_envs=4, frames=4, observation="image", reward="success"
    )
    # uint8 images as they are (NatureCNN needs 36 px or more: the tiny scenes' 32 px go to an MLP, scaled by 1/255)
    assert sb3.common.preprocessing.is_image_space(env.observation_space)
    agent = sb3.PPO("MlpPolicy", env, n_steps=24, batch_size=32, n_epochs=1, seed=0)
    before = [p.detach().clone() for p in agent.policy.parameters()]
    agent.learn(total_timesteps=192)
    assert agent.num_timesteps >= 192
    assert any(not torch.equal(a, b) for a, b in zip(before, agent.policy.parameters(), strict=True))
    obs = env.reset()
    actions, _ = agent.predict(obs, deterministic=True)
    assert actions.shape == (4,) and env.observation_space.dtype == np.uint8


@pytest.mark.skipif(not (bundled_path("cpu-small-active") / "model.safetensors").exists(), reason="no bundle")
def test_the_bundled_policy_keeps_the_scene_model_and_looks_around(tmp_path):
    from activescene.data.generate import generate
    from activescene.evaluate.active import load_plan
    from activescene.models.io import load
    from conftest import tiny_dataset_config

    active, scene = load("cpu-small-active").model, load("cpu-small-plain").model
    weights = active.state_dict()
    assert all(torch.equal(v, weights[k]) for k, v in scene.state_dict().items()), "the scene model moved"
    assert active.config.q_head == "views" and active.config.q_margin > 0
    plan = load_plan("cpu-small-active")
    assert plan is not None and len(plan.moves) == 13
    generate(tmp_path, "occluded", "test", 2, tiny_dataset_config(resolution=64, views=36), base_seed=3, progress=False)
    env = gym.make(
        "activescene/ActiveView-v0",
        data=tmp_path / "occluded" / "test",
        model="cpu-small-active",
        observation="map",
        reward="success",
    )
    obs, info = env.reset(seed=0)
    q = env.unwrapped.model.action_values(torch.zeros(1, active.embedding_size), 36)
    assert obs.shape[1:] == (16, 16) and q.shape == (1, 7)
    result = evaluate_active(
        "cpu-small-active",
        tmp_path / "occluded" / "test",
        episodes=2,
        frames=4,
        policies=("greedy", "open-loop", "static+5"),
        resamples=10,
        explicit=True,
    )
    assert set(result["policies"]) == {"greedy", "open-loop", "static+5"}


def test_the_free_drive_refuses_a_bad_start_in_one_line(tiny_data):
    free_model = build_model(from_dict(ModelConfig, tiny_model(encoder="scene_map", pose_model="free")))
    env = ActiveViewContinuousEnv(tiny_data / "clear" / "train", free_model.eval(), frames=2, rig="free")
    for bad in ("abc", 5, (1, 2, "x"), ("1", "1", "1"), (1, 2), (np.nan, 1, 0), (100.0, 0.0, 0.0), (0.0, 0.0, 0.0)):
        with pytest.raises(ConfigError, match=r"options\['pose'\]"):
            env.reset(seed=0, options={"pose": bad})
    with pytest.raises(ConfigError, match=r"options\['azimuth_deg'\]"):
        env.reset(seed=0, options={"azimuth_deg": "x"})
    env.close()


def test_environments_refuse_bad_arguments_options_and_actions(tiny_data, q_model):
    """Every count is a whole number, every option key known and every value checked, every action of the
    space's type and shape: each refused in one line that names it, never taken silently."""
    data = tiny_data / "clear" / "train"
    for frames in (float("nan"), 2.5, True, 0, "3"):
        with pytest.raises(ConfigError, match="frames: expected a whole number >= 1"):
            ActiveViewEnv(data, q_model, frames=frames)
    with pytest.raises(ConfigError, match="frames: at most 10,000, got 1000000000"):
        ActiveViewEnv(data, q_model, frames=10**9)
    env = ActiveViewEnv(data, q_model, frames=3)
    bad = [
        ({"scene": 1.7}, "options['scene']: expected a whole number >= 0, got 1.7"),
        ({"scene": "abc"}, "options['scene']: expected a whole number >= 0, got 'abc'"),
        ({"scene": True}, "options['scene']: expected a whole number"),
        ({"start": 0.5}, "options['start']: expected a whole number >= 0, got 0.5"),
        ({"start": -1}, "options['start']: expected a whole number >= 0, got -1"),  # never taken modulo the views
        ({"start": 6}, "options['start'] = 6 outside 0..5 (the part's views)"),
        ({"scen": 1}, "options ['scen']: not an option of this environment (it takes scene, start)"),
        ("scene", "options: expected a dict"),
    ]
    for options, message in bad:
        with pytest.raises(ConfigError, match=re.escape(message)):
            env.reset(options=options)
    env.reset(seed=0, options={"scene": np.int64(1), "start": np.int64(5)})
    assert env.view == env.num_views - 1
    for action in (True, 1.5, "1", 7):
        with pytest.raises(ConfigError, match="is not in the action space"):
            env.step(action)
    cont = ActiveViewContinuousEnv(data, q_model, frames=2)
    with pytest.raises(ConfigError, match=re.escape("options ['start']: not an option of this environment")):
        cont.reset(options={"start": 3})
    for num_envs in (0, 2.0, float("nan")):
        with pytest.raises(ConfigError, match="num_envs: expected a whole number >= 1"):
            ActiveViewVectorEnv(data, q_model, num_envs=num_envs, frames=3)
    vec = ActiveViewVectorEnv(data, q_model, num_envs=2, frames=3)
    vec.reset(seed=0)
    for actions in ([[1, 2]], [1.0, 2.0], [1, 2, 3], [True, False], 1):
        with pytest.raises(ConfigError, match=r"step: expected 2 whole-number actions, one per episode"):
            vec.step(actions)
    with pytest.raises(ConfigError, match=re.escape("options['scene']: expected a whole number >= 0, got 1.5")):
        vec.reset(options={"scene": [0, 1.5]})
    with pytest.raises(ConfigError, match=re.escape("options['start']: one value, or one per episode (2)")):
        vec.reset(options={"start": [0, 1, 2]})
    with pytest.raises(ConfigError, match=re.escape("options ['seed']: not an option")):
        vec.reset(options={"seed": 1})
    vec.reset(options={"scene": [0, 1], "start": 2})
    vec.close(), cont.close()
