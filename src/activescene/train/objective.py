"""Training objectives as modules, so that DDP wraps the whole computation of the loss.

``SupervisedObjective``: clips along random trajectories, every stream's loss
summed. ``ActiveObjective`` (docs/active.md, the thesis's joint training): episodes
whose moves the Q stream picks epsilon-greedily, supervised losses on every
frame of them, rewards from those losses, and the Q stream regressed (MSE) on
the Monte-Carlo discounted returns. ``RolloutObjective`` (``train.q_target:
rollout``): the scene model frozen, episodes chosen epsilon-greedily by the
Q stream, and at some frames of them *every* move tried on the pre-rendered
views and followed by a fixed continuation, so each of the 7 Q values is
regressed on the return its own move really brings.
Exploration and start views come from (seed, step), so a resumed run repeats
them exactly.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from activescene.active.policies import EpsilonGreedy, sweep_move
from activescene.active.qlearning import discounted_returns, epsilon, q_loss, rewards_from_losses
from activescene.active.rollout import Observations, enumerate_success, rollout, select_views
from activescene.data.clips import ACTIONS
from activescene.models.geometry import POSE_SIZE
from activescene.models.model import SceneModel
from activescene.train.config import TrainConfig


class SupervisedObjective(nn.Module):
    def __init__(self, model: SceneModel) -> None:
        super().__init__()
        self.model = model

    def forward(self, batch: dict[str, torch.Tensor], step: int) -> dict[str, torch.Tensor]:
        return self.model(batch)


EPISODE_STREAM = 7
"""Seed-sequence word of the episodes' start views and exploration, apart from the batches' draws."""


class ActiveObjective(nn.Module):
    def __init__(self, model: SceneModel, config: TrainConfig, rank: int = 0) -> None:
        super().__init__()
        self.model, self.config, self.rank = model, config, rank

    def forward(self, batch: dict[str, torch.Tensor], step: int) -> dict[str, torch.Tensor]:
        tc = self.config
        B, V = batch["frames"].shape[:2]
        rng = np.random.default_rng([tc.seed, step, self.rank, EPISODE_STREAM])
        starts = torch.as_tensor(rng.integers(V, size=B), device=batch["frames"].device)
        eps = epsilon(step * tc.batch_size, tc.epsilon_start, tc.epsilon_decay, tc.epsilon_floor)
        episodes = rollout(self.model, batch, starts, tc.episode_frames, EpsilonGreedy(eps), rng, train=True)
        losses = {name: value.mean() for name, value in episodes.stream_losses.items()}
        returns = discounted_returns(rewards_from_losses(episodes.losses.detach()), tc.gamma)
        losses["q_values"] = q_loss(episodes.q, episodes.actions, returns)
        losses["loss"] = sum(v for k, v in losses.items() if k != "q_values") + tc.q_weight * losses["q_values"]
        losses["epsilon"] = torch.tensor(eps)
        losses["mean_return"] = returns[:, 0].mean()
        return losses


class RolloutObjective(nn.Module):
    """Q values regressed on what every move brings, the scene model frozen (``train.q_target: rollout``).

    Each scene of the batch is watched in ``train.episodes_per_scene`` episodes from different starts (its
    views are observed once); each episode takes epsilon-greedy moves of the greedy policy as it will be run
    (with the model's ``q_margin``). At ``train.target_frames``
    frames of each episode (drawn at random), every move a is tried on the pre-rendered views and followed by
    ``train.horizon - 1`` moves of the ``train.continuation`` (``follow``: the largest move, 5 views, in the
    direction of a, forward after 0; or a ``static+K`` policy), and Q(s, a) is
    regressed (MSE) on the discounted sum of what the frames of that rollout bring,
    G(s, a) = sum_k gamma^(k-1) (m_(t+k) - m_t), with m the enumerate stream's success rate (``train.reward:
    success``; ``soft_success``: averaged over listing thresholds around the model's, less noisy) or minus the
    summed supervised loss (``loss``, the thesis's uncertainty), both sides centred over
    the 7 moves of the state (only the differences choose a move; what all moves of a state share is not
    learned). So each Q value is its move's advantage under the continuation policy, and acting greedily on it
    improves on that policy (one step of policy iteration, a "rollout" policy). ``horizon: 1`` regresses on
    the next frame alone.
    """

    def __init__(self, model: SceneModel, config: TrainConfig, rank: int = 0) -> None:
        super().__init__()
        from activescene.active.policies import Static, make_policy

        self.model, self.config, self.rank = model, config, rank
        if config.continuation == "follow":
            self.follow = max(ACTIONS)
        else:
            policy = make_policy(config.continuation)
            if not isinstance(policy, Static):
                raise ValueError(f"train.continuation: follow or a static+K policy, got {config.continuation!r}")
            self.follow, self.step = None, policy.step

    def measure(self, emb, current) -> torch.Tensor:
        """m of the rewards: the success rate, or minus the summed supervised loss."""
        if self.config.reward in ("success", "soft_success"):
            return enumerate_success(self.model, emb, current, soft=self.config.reward == "soft_success")
        losses = self.model.stream_losses(emb[:, None], current, per_step=True)
        return -torch.stack([v[:, 0] for v in losses.values()]).sum(0)

    @torch.no_grad()
    def returns(self, observations, batch, state, views, scenes, now, frames_left: int) -> torch.Tensor:
        """(n, A) the discounted return of each move from the states of n episodes, then the continuation."""
        model, tc = self.model, self.config
        n, A, V = len(views), len(ACTIONS), observations.V
        episode = torch.arange(n, device=views.device).repeat_interleave(A)
        rows = scenes[episode]
        st = model.encoder.select_state(state, episode)
        first = torch.as_tensor(ACTIONS, device=views.device).repeat(n)
        v = (views[episode] + first) % V
        # The continuation: the largest move in the first move's direction (forward after 0), or a fixed step.
        then = torch.where(first < 0, -self.follow, self.follow) if self.follow else torch.full_like(first, self.step)
        base, total, weight = now[episode], torch.zeros(n * A, device=views.device), 1.0
        for k in range(min(tc.horizon, frames_left)):
            if k:
                v = (v + then) % V
            emb, st = model.encoder.integrate(observations.at(rows, v), st)
            total += weight * (self.measure(emb, select_views(batch, rows, v)) - base)
            weight *= tc.gamma
        return total.view(n, A)

    def forward(self, batch: dict[str, torch.Tensor], step: int) -> dict[str, torch.Tensor]:
        tc, model = self.config, self.model
        model.eval()  # the scene model is frozen (no dropout or batch statistics move); the Q stream learns
        model.q_values.train()
        device = batch["frames"].device
        B, V = batch["frames"].shape[:2]
        E, M = B * tc.episodes_per_scene, tc.episode_frames - 1  # episodes, moves per episode
        rng = np.random.default_rng([tc.seed, step, self.rank, EPISODE_STREAM])
        scenes = torch.arange(B, device=device).repeat_interleave(tc.episodes_per_scene)
        views = torch.as_tensor(rng.integers(V, size=E), device=device)
        # Which frames of each episode get targets: target_frames of its M decision frames, drawn without repeats.
        chosen = np.argsort(rng.random((E, M)), 1)[:, : min(tc.target_frames, M)]
        marked = np.zeros((E, M), bool)
        np.put_along_axis(marked, chosen, True, 1)
        eps = epsilon(step * E, tc.epsilon_start, tc.epsilon_decay, tc.epsilon_floor)
        moves = torch.tensor(ACTIONS, device=device)
        observations = Observations(model, batch["frames"])
        state = model.encoder.init_state(E, device)
        predicted, targets, poses, previous = [], [], [], None
        for t in range(M):
            with torch.no_grad():
                emb, state = model.encoder.integrate(observations.at(scenes, views), state)
                poses.append(emb[:, -POSE_SIZE:])
                history = torch.stack(poses, 1)
                success, detections = enumerate_success(model, emb, select_views(batch, scenes, views), detections=True)
                q_all = model.action_values(emb, V, detections, history)
            idx = torch.as_tensor(np.flatnonzero(marked[:, t]), device=device)
            if len(idx):
                sub = model.encoder.select_state(state, idx)
                if tc.reward == "success":
                    now = success[idx]
                else:
                    now = self.measure(emb[idx], select_views(batch, scenes[idx], views[idx]))
                targets.append(self.returns(observations, batch, sub, views[idx], scenes[idx], now, M - t))
                predicted.append(model.action_values(emb[idx], V, detections[idx], history[idx]))
            explore = torch.as_tensor(rng.random(E) < eps, device=device)
            random_moves = torch.as_tensor(rng.integers(len(ACTIONS), size=E), device=device)
            greedy = q_all.argmax(-1)
            if model.config.q_margin > 0:  # the episodes go where the deployed rule would (on-policy states)
                sweep = sweep_move(previous, E, device)
                lead = q_all.gather(1, greedy[:, None])[:, 0] - q_all.gather(1, sweep[:, None])[:, 0]
                greedy = torch.where(lead > model.config.q_margin, greedy, sweep)
            previous = torch.where(explore, random_moves, greedy)
            views = (views + moves[previous]) % V
        target, q = torch.cat(targets), torch.cat(predicted)
        # Only the differences between the moves of a state choose one: both sides are centred per state, so the
        # stream does not spend itself on how good the state is (what every move of it shares).
        centred = torch.nn.functional.mse_loss
        q_loss_value = centred(q - q.mean(-1, keepdim=True), target - target.mean(-1, keepdim=True))
        return {
            "q_values": q_loss_value,
            "loss": tc.q_weight * q_loss_value,
            "epsilon": torch.tensor(eps),
            "mean_return": target.amax(-1).mean(),
        }
