"""Training objectives as modules, so that DDP wraps the whole computation of the loss.

``SupervisedObjective``: clips along random trajectories, every stream's loss
summed. ``ActiveObjective`` (docs/active.md, the thesis's joint training): episodes
whose moves the Q stream picks epsilon-greedily, supervised losses on every
frame of them, rewards from those losses, and the Q stream regressed (MSE) on
the Monte-Carlo discounted returns. Exploration and start views come from
(seed, step), so a resumed run repeats them exactly.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from activescene.active.policies import EpsilonGreedy
from activescene.active.qlearning import discounted_returns, epsilon, q_loss, rewards_from_losses
from activescene.active.rollout import rollout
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
