"""Viewpoint policies behind one interface, used by the environment, training and evaluation.

``policy.select(situation, rng)`` takes a ``Situation`` (``activescene.active.rollout``: the step, the
views, the embedding, the model's Q values on demand and, for an oracle, the truth of every move) and a
NumPy generator, and returns action indices (B,) into ``ACTIONS`` = (-5, -2, -1, 0, +1, +2, +5) views.

- ``greedy``: the move with the highest Q value (the learned policy); ``greedy@M`` keeps sweeping unless another
  move leads by more than M (the model's own ``q_margin`` for plain ``greedy``);
- ``random``, ``static+K``: the thesis's baselines;
- ``plan:+5,+5,-2,...``: a fixed sequence of moves, the same for every scene (an open-loop plan;
  ``activescene.active.planning`` searches the best one on a val part);
- ``nbv-coverage``, ``nbv-entropy``: next-best-view heuristics with no learning and no ground truth: the
  move whose target view's frustum, placed with the model's own pose estimate, holds the most map cells no
  earlier view held, or the most uncertainty of the map's own detections;
- ``oracle``: tries every move against the truth and keeps the one whose listing scores best (ties: the
  lowest summed loss): an upper reference, not a policy a robot can run.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from activescene.data.clips import ACTIONS
from activescene.errors import ConfigError


class Policy:
    name = "policy"
    uses_truth = False
    """An oracle reads the true outcome of its moves: a reference, never a result."""

    def select(self, situation, rng: np.random.Generator) -> np.ndarray:
        raise NotImplementedError


def sweep_move(previous: torch.Tensor | None, batch: int, device=None) -> torch.Tensor:
    """(B,) the index of the largest move (5 views) the way each episode last went (forward at the start)."""
    forward, back = ACTIONS.index(max(ACTIONS)), ACTIONS.index(min(ACTIONS))
    if previous is None:
        return torch.full((batch,), forward, dtype=torch.long, device=device)
    went_back = torch.as_tensor(ACTIONS, device=previous.device)[previous] < 0
    return torch.where(went_back, back, forward)


class GreedyQ(Policy):
    """The move with the highest Q value; with a ``margin`` (default: the model's ``q_margin``), the largest
    move the way the camera last went (a sweep) unless another move's Q value beats it by more than that."""

    def __init__(self, margin: float | None = None) -> None:
        self.margin = margin
        self.name = "greedy" if margin is None else f"greedy@{margin:g}"

    def select(self, situation, rng):
        q = situation.q_values()
        if q is None:
            raise ConfigError("the greedy policy needs a model with a Q stream (model.q_values: true)")
        q = q.detach()
        best = q.argmax(-1)
        margin = situation.model.config.q_margin if self.margin is None else self.margin
        if margin > 0:
            sweep = sweep_move(situation.previous, len(best), q.device)
            lead = q.gather(1, best[:, None])[:, 0] - q.gather(1, sweep[:, None])[:, 0]
            best = torch.where(lead > margin, best, sweep)
        return best.cpu().numpy()


class EpsilonGreedy(GreedyQ):
    """Greedy with probability 1 - epsilon, a uniformly random move otherwise (training)."""

    def __init__(self, eps: float) -> None:
        super().__init__(margin=0.0)
        self.eps = eps
        self.name = "epsilon_greedy"

    def select(self, situation, rng):
        greedy = super().select(situation, rng)
        explore = rng.random(len(greedy)) < self.eps
        return np.where(explore, rng.integers(len(ACTIONS), size=len(greedy)), greedy)


class RandomMoves(Policy):
    """A uniformly random move each step."""

    name = "random"

    def select(self, situation, rng):
        return rng.integers(len(ACTIONS), size=situation.batch_size)


class Static(Policy):
    """Always the same move, e.g. +2 views."""

    def __init__(self, step: int) -> None:
        if step not in ACTIONS:
            raise ConfigError(f"static step {step} is not one of the moves {ACTIONS}")
        self.step = step
        self.name = f"static{step:+d}"

    def select(self, situation, rng):
        return np.full(situation.batch_size, ACTIONS.index(self.step))


class OpenLoop(Policy):
    """A fixed sequence of moves, applied unchanged whatever the camera sees (the last one repeats if the
    episode is longer than the plan)."""

    def __init__(self, moves: tuple[int, ...] | list[int], name: str | None = None) -> None:
        moves = tuple(int(m) for m in moves)
        if not moves or any(m not in ACTIONS for m in moves):
            raise ConfigError(f"plan {moves}: every move must be one of {ACTIONS}")
        self.moves = moves
        self.name = name or "plan:" + ",".join(f"{m:+d}" for m in moves)

    def select(self, situation, rng):
        move = self.moves[min(situation.step, len(self.moves) - 1)]
        return np.full(situation.batch_size, ACTIONS.index(move))


class NextBestView(Policy):
    """Next best view from the map (``scene_map`` models), as a robot's planner would pick it, with no learning
    and no ground truth. For each move, the cells its target view would look at: a frustum on the ring, placed
    with the model's own pose estimate and cut at a range (``activescene.models.view_geometry.frustum_cells``;
    occlusion is not modelled). Then the move whose frustum holds

    - ``coverage``: the most cells that no earlier view's frustum held (frontier-style coverage);
    - ``entropy``: the most uncertainty (expected information gain): a cell some frame has written into counts
      the entropy of the map's own detection there (is there an object, which colour and shape); a cell never
      written counts the most entropy a cell can have, times how new the move's direction is to it: 0 from an
      azimuth it was already looked at from, 1 from the opposite side, (1 - cos) / 2 between (what stood in the
      way from one side may not from another).

    Ties go to the first move in ``ACTIONS`` order."""

    def __init__(self, criterion: str = "entropy") -> None:
        if criterion not in ("coverage", "entropy"):
            raise ConfigError(f"next-best-view criterion {criterion!r}: expected coverage or entropy")
        self.criterion = criterion
        self.name = f"nbv-{criterion}"

    def select(self, situation, rng):
        from activescene.models.geometry import POSE_SIZE, azimuth_of
        from activescene.models.view_geometry import ENTROPY_MAX, frustum_cells, map_beliefs

        model = situation.model
        if model.encoder.embedding_kind != "map":
            raise ConfigError(
                f"{self.name} reads the map of a scene_map model; this model's encoder is {model.config.encoder}"
            )
        step_rad = 2 * math.pi / situation.num_views
        moves = torch.tensor(ACTIONS, dtype=torch.float32) * step_rad
        emb, past = situation.embedding, situation.history  # past: (B, t + 1, POSE_SIZE) pose estimates so far
        inside = frustum_cells(model.config, emb, moves)  # (B, A, G, G)
        B, T = past.shape[:2]
        past_emb = torch.cat([emb.new_zeros(B * T, 1), past.flatten(0, 1)], -1)  # a pose-only "embedding"
        earlier = frustum_cells(model.config, past_emb, moves.new_zeros(1)).view(B, T, *inside.shape[2:])
        if self.criterion == "coverage":
            fresh = 1.0 - earlier.amax(1)  # (B, G, G) cells no earlier frustum held
            score = (inside * fresh[:, None]).flatten(2).sum(-1)
            return score.argmax(-1).cpu().numpy()
        seen, uncertainty = map_beliefs(model, emb)  # (B, L, G, G)
        azimuth = azimuth_of(emb[:, -POSE_SIZE:])[:, None] + moves[None]  # (B, A) the moves' azimuths
        looked = azimuth_of(past)  # (B, T)
        newness = (1 - torch.cos(azimuth[:, :, None] - looked[:, None])) / 2  # (B, A, T)
        # Per cell and move: how new the move's direction is to the cell, over the earlier views that held it.
        held = earlier[:, None] > 0  # (B, 1, T, G, G)
        novelty = torch.where(held, newness[..., None, None], torch.ones_like(newness[..., None, None])).amin(2)
        unwritten = (~seen).to(emb.dtype)  # (B, L, G, G)
        written = uncertainty * seen.to(emb.dtype)
        per_move = (written.sum(1)[:, None] + ENTROPY_MAX * unwritten.sum(1)[:, None] * novelty) * inside
        return per_move.flatten(2).sum(-1).argmax(-1).cpu().numpy()


class Oracle(Policy):
    """Renders every move (the pre-rendered views), scores each against the truth and takes the best: the
    highest enumerate success after it, ties broken by the lowest summed supervised loss (``criterion=
    "success"``), or the lowest loss alone (``"loss"``). An upper reference: it reads the ground truth."""

    uses_truth = True

    def __init__(self, criterion: str = "success") -> None:
        if criterion not in ("success", "loss"):
            raise ConfigError(f"oracle criterion {criterion!r}: expected success or loss")
        self.criterion = criterion
        self.name = "oracle" if criterion == "success" else "oracle-loss"

    def select(self, situation, rng):
        out = situation.outcomes()
        if self.criterion == "loss":
            return out.loss.argmin(-1).cpu().numpy()
        # Success first; among the moves that reach the best success, the lowest loss.
        best = out.success >= out.success.max(-1, keepdim=True).values - 1e-6
        return torch.where(best, out.loss, torch.full_like(out.loss, math.inf)).argmin(-1).cpu().numpy()


POLICY_NAMES = "greedy, greedy@MARGIN, random, static+K, plan:M1,M2,..., nbv-coverage, nbv-entropy, oracle, oracle-loss"


def make_policy(name: str) -> Policy:
    """A policy by name: ``greedy``, ``greedy@MARGIN``, ``random``, ``static+K`` / ``static-K``,
    ``plan:+5,+5,-2`` (moves in views), ``nbv-coverage``, ``nbv-entropy``, ``oracle`` or ``oracle-loss``."""
    if name == "greedy":
        return GreedyQ()
    if name.startswith("greedy@"):
        try:
            return GreedyQ(float(name.removeprefix("greedy@")))
        except ValueError as exc:
            raise ConfigError(f"policy {name!r}: expected greedy@MARGIN, e.g. greedy@0.05") from exc
    if name == "random":
        return RandomMoves()
    if name in ("oracle", "oracle-loss"):
        return Oracle("success" if name == "oracle" else "loss")
    if name in ("nbv-coverage", "nbv-entropy"):
        return NextBestView(name.removeprefix("nbv-"))
    if name.startswith("plan:"):
        try:
            moves = [int(m) for m in name.removeprefix("plan:").split(",")]
        except ValueError as exc:
            raise ConfigError(f"policy {name!r}: expected moves like plan:+5,+5,-2") from exc
        return OpenLoop(moves)
    if name.startswith("static"):
        try:
            step = int(name.removeprefix("static"))
        except ValueError as exc:
            raise ConfigError(f"policy {name!r}: expected e.g. static+2; moves are {ACTIONS}") from exc
        return Static(step)
    raise ConfigError(f"unknown policy {name!r}; expected one of {POLICY_NAMES}")
