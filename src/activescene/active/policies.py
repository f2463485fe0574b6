"""Viewpoint policies behind one interface, used by the environment, training and evaluation.

``policy.select(q_values, rng)`` takes the current Q values (B, 7) (None for
policies that need none) and a NumPy generator, and returns action indices
(B,) into ``ACTIONS`` = (-5, -2, -1, 0, +1, +2, +5) views.
"""

from __future__ import annotations

import numpy as np
import torch

from activescene.data.clips import ACTIONS
from activescene.errors import ConfigError


class Policy:
    name = "policy"

    def select(self, q_values: torch.Tensor | None, rng: np.random.Generator, batch: int = 1) -> np.ndarray:
        raise NotImplementedError


class GreedyQ(Policy):
    """The move with the highest Q value."""

    name = "greedy"

    def select(self, q_values, rng, batch=1):
        if q_values is None:
            raise ConfigError("the greedy policy needs a model with a Q stream (model.q_values: true)")
        return q_values.argmax(-1).cpu().numpy()


class EpsilonGreedy(GreedyQ):
    """Greedy with probability 1 - epsilon, a uniformly random move otherwise (training)."""

    name = "epsilon_greedy"

    def __init__(self, eps: float) -> None:
        self.eps = eps

    def select(self, q_values, rng, batch=1):
        greedy = super().select(q_values, rng, batch)
        explore = rng.random(len(greedy)) < self.eps
        return np.where(explore, rng.integers(len(ACTIONS), size=len(greedy)), greedy)


class RandomMoves(Policy):
    """A uniformly random move each step."""

    name = "random"

    def select(self, q_values, rng, batch=1):
        return rng.integers(len(ACTIONS), size=batch)


class Static(Policy):
    """Always the same move, e.g. +2 views."""

    def __init__(self, step: int) -> None:
        if step not in ACTIONS:
            raise ConfigError(f"static step {step} is not one of the moves {ACTIONS}")
        self.step = step
        self.name = f"static{step:+d}"

    def select(self, q_values, rng, batch=1):
        return np.full(batch, ACTIONS.index(self.step))


def make_policy(name: str) -> Policy:
    """``greedy``, ``random`` or ``static+K`` / ``static-K``."""
    if name == "greedy":
        return GreedyQ()
    if name == "random":
        return RandomMoves()
    if name.startswith("static"):
        try:
            step = int(name.removeprefix("static"))
        except ValueError as exc:
            raise ConfigError(f"policy {name!r}: expected e.g. static+2; moves are {ACTIONS}") from exc
        return Static(step)
    raise ConfigError(f"unknown policy {name!r}; expected greedy, random or static+K")
