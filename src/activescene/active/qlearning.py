"""Monte-Carlo Q-learning pieces of docs/active.md: returns, targets, exploration.

Uncertainty at frame i is the sum of the supervised stream losses; the reward
of the move that led to frame i is r_i = loss_{i-1} - loss_i, the gain in
certainty. Q(s_i, u_i) is regressed (MSE) on the discounted return
G_i = sum_f gamma^f r_{i+1+f} of the rest of the episode.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def rewards_from_losses(losses: torch.Tensor) -> torch.Tensor:
    """(B, L) uncertainty per frame -> (B, L - 1) rewards r_i = loss_{i-1} - loss_i of the L - 1 moves."""
    return losses[:, :-1] - losses[:, 1:]


def discounted_returns(rewards: torch.Tensor, gamma: float) -> torch.Tensor:
    """(B, M) rewards of M moves -> (B, M) returns G_m = sum_{f >= 0} gamma^f r_{m + f} (Monte-Carlo)."""
    returns = torch.zeros_like(rewards)
    running = torch.zeros_like(rewards[:, 0])
    for m in range(rewards.shape[1] - 1, -1, -1):
        running = rewards[:, m] + gamma * running
        returns[:, m] = running
    return returns


def q_loss(q: torch.Tensor, actions: torch.Tensor, returns: torch.Tensor) -> torch.Tensor:
    """MSE between Q of the actions taken, q (B, M, 7) at actions (B, M), and their returns (B, M)."""
    taken = q.gather(-1, actions[..., None])[..., 0]
    return F.mse_loss(taken, returns)


def epsilon(episodes: int, start: float = 1.0, decay: float = 0.9999, floor: float = 0.01) -> float:
    """Exploration after ``episodes`` episodes: start x decay^episodes, never below ``floor``."""
    return max(floor, start * decay**episodes)
