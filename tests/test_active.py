"""Active vision: returns, policies, the Gymnasium environments, joint training, evaluation."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import activescene.active  # noqa: F401 - registers the environments
from activescene.active import EpsilonGreedy, GreedyQ, RandomMoves, Static, make_policy
from activescene.active.env import ActiveViewEnv
from activescene.active.qlearning import discounted_returns, epsilon, q_loss, rewards_from_losses
from activescene.active.rollout import rollout
from activescene.config import from_dict
from activescene.data.clips import ACTIONS, ClipDataset, collate
from activescene.evaluate.active import evaluate_active, write_active_report
from activescene.models import ModelConfig, build_model
from activescene.models.io import save_model
from activescene.train import train
from conftest import TINY_MODEL, tiny_run_config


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


def test_policies_share_one_interface():
    rng = np.random.default_rng(0)
    q = torch.tensor([[0.0, 1.0, 0.0, 5.0, 0.0, 0.0, 0.0], [9.0, 0, 0, 0, 0, 0, 0]])
    assert GreedyQ().select(q, rng, 2).tolist() == [3, 0]
    assert Static(2).select(None, rng, 3).tolist() == [ACTIONS.index(2)] * 3
    moves = RandomMoves().select(None, rng, 1000)
    assert set(moves.tolist()) == set(range(7))
    assert EpsilonGreedy(0.0).select(q, rng, 2).tolist() == [3, 0]
    assert len(set(EpsilonGreedy(1.0).select(q.repeat(100, 1), rng, 200).tolist())) > 3
    assert make_policy("static-5").step == -5 and make_policy("random").name == "random"
    with pytest.raises(ValueError, match="not one of the moves"):
        make_policy("static+3")
    with pytest.raises(ValueError, match="needs a model with a Q stream"):
        GreedyQ().select(None, rng, 1)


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
    with pytest.raises(ValueError, match="the model expects 64 x 64"):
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


@pytest.mark.slow
def test_active_training_runs_and_logs_the_q_loss(tiny_data, tmp_path):
    supervised = train(tiny_run_config(tiny_data, steps=2), tmp_path / "supervised", progress=False).model
    config = tiny_run_config(tiny_data, steps=3, active=True, episode_frames=4, model={"q_values": True},
                             init_from=str(tmp_path / "supervised"), lr=0.0)  # fmt: skip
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
    result = evaluate_active(tmp_path / "run", tiny_data / "occluded" / "test", episodes=6, frames=4,
                             policies=("greedy", "random", "static+1", "static+2"), batch_size=4,
                             resamples=50)  # fmt: skip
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
