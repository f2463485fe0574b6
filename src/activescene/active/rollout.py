"""Batched episodes over pre-rendered views: a policy moves, the model watches.

``rollout`` runs B episodes at once, frame by frame: after each frame it
records every supervised stream's loss for that frame's targets (the
uncertainty), the enumerate stream's success rate, and the Q values, and the
policy picks the next move from a ``Situation``: the step, the views, the
embedding, the model's Q values and, for an oracle, the true outcome of every
move (``lookahead``). The input is a batch of *all-view* clips (``make_clip``
over every view of a scene), so that any move finds its frame and targets.

The encoder's per-frame work (``Encoder.observe``: for ``scene_map`` the
backbone, the lifting and the splat) is done once per view of each scene
(``Observations``) when no gradient is needed; a path, and every move it did
not take, then costs only the memory update and the streams. With
``train=True`` the frames of the path are observed as they are reached, with
their gradients.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from activescene.data.clips import ACTIONS, PER_FRAME_KEYS
from activescene.errors import ConfigError
from activescene.models.geometry import POSE_SIZE
from activescene.models.model import SceneModel

if TYPE_CHECKING:
    from activescene.active.policies import Policy


def view_batch(batch: dict[str, torch.Tensor], views: torch.Tensor) -> dict[str, torch.Tensor]:
    """Targets of one view per episode, as a T = 1 clip: views (B,) index the all-view batch."""
    return select_views(batch, torch.arange(len(views), device=views.device), views)


def select_views(batch: dict[str, torch.Tensor], rows: torch.Tensor, views: torch.Tensor) -> dict[str, torch.Tensor]:
    """Targets of view ``views[i]`` of scene ``rows[i]`` of the all-view batch, as a T = 1 clip of len(rows)."""
    return {k: (v[rows, views][:, None] if k in PER_FRAME_KEYS else v[rows]) for k, v in batch.items()}


def check_no_odometry(model: SceneModel) -> None:
    """Active vision and its environments observe views by index and do not pass the agent's motion yet."""
    if model.config.scene_map.odometry:
        raise ConfigError(
            "this model places its frames by the agent's motion (model.scene_map.odometry), which active "
            "vision does not pass yet; use a model without odometry"
        )


class Observations:
    """``Encoder.observe`` of the views of an all-view batch (B, V, 4, H, W).

    With ``cache`` every view is observed once, up front, without gradient (``chunk`` frames at a time);
    otherwise each ``at`` observes the frames it is asked for, with gradient where it is enabled.
    """

    def __init__(self, model: SceneModel, frames: torch.Tensor, cache: bool = True, chunk: int = 144) -> None:
        check_no_odometry(model)
        self.model, self.frames = model, frames
        self.B, self.V = frames.shape[:2]
        self.cached: dict[str, torch.Tensor] | None = None
        if cache:
            with torch.no_grad():
                flat = frames.flatten(0, 1)
                parts = [model.encoder.observe(flat[i : i + chunk]) for i in range(0, len(flat), chunk)]
            self.cached = {
                k: torch.cat([p[k] for p in parts]).view(self.B, self.V, *parts[0][k].shape[1:]) for k in parts[0]
            }

    def at(self, rows: torch.Tensor, views: torch.Tensor) -> dict[str, torch.Tensor]:
        """The observation of view ``views[i]`` of scene ``rows[i]``: a dict of (len(rows), ...) tensors."""
        if self.cached is not None:
            return {k: v[rows, views] for k, v in self.cached.items()}
        return self.model.encoder.observe(self.frames[rows, views])


@dataclass
class Outcomes:
    """What each move would bring, measured against the truth (``lookahead``): (B, A) per move."""

    success: torch.Tensor
    """The enumerate stream's success rate after the move's frame."""
    loss: torch.Tensor
    """The summed supervised loss (the uncertainty) after the move's frame."""
    views: torch.Tensor
    """The view each move leads to."""
    embedding: torch.Tensor
    """(B, A, E) the embedding after the move's frame."""
    detections: torch.Tensor | None = None
    """(B, A, L, 15, G, G) the enumerate stream's detection maps after it (map models)."""


@torch.no_grad()
def lookahead(
    model: SceneModel,
    observations: Observations,
    batch: dict[str, torch.Tensor],
    state: Any,
    views: torch.Tensor,
    scenes: torch.Tensor | None = None,
    moves: tuple[int, ...] = ACTIONS,
    losses: bool = True,
) -> Outcomes:
    """Try every move from the current ``state`` of B episodes at ``views`` (B,) of the batch's scenes ``scenes``
    (B,; default episode i in scene i): integrate each move's frame and score it against the truth (the summed
    loss only with ``losses``, else NaN). The state itself is left as it is."""
    B, A, V = len(views), len(moves), observations.V
    device = views.device
    episode = torch.arange(B, device=device).repeat_interleave(A)
    rows = episode if scenes is None else scenes[episode]
    target = (views.repeat_interleave(A) + torch.as_tensor(moves, device=device).repeat(B)) % V
    emb, _ = model.encoder.integrate(observations.at(rows, target), model.encoder.select_state(state, episode))
    current = select_views(batch, rows, target)
    if losses:
        loss = torch.stack([v[:, 0] for v in model.stream_losses(emb[:, None], current, per_step=True).values()]).sum(0)
    else:
        loss = torch.full((B * A,), float("nan"), device=device)
    maps = model.encoder.embedding_kind == "map"
    success, detections = (
        enumerate_success(model, emb, current, True) if maps else (enumerate_success(model, emb, current), None)
    )
    return Outcomes(
        success.view(B, A),
        loss.view(B, A),
        target.view(B, A),
        emb.view(B, A, -1),
        None if detections is None else detections.view(B, A, *detections.shape[1:]),
    )


SOFT_BAND = (-0.2, -0.1, 0.0, 0.1, 0.2)
"""Listing thresholds of the ``soft`` success rate, as offsets from the model's ``list_threshold``."""


def enumerate_success(
    model: SceneModel,
    emb: torch.Tensor,
    current: dict[str, torch.Tensor],
    detections: bool = False,
    soft: bool = False,
) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
    """(B,) the enumerate stream's success rate on embeddings (B, E) against the targets of a T = 1 clip; with
    ``detections`` (map models) also its detection maps (B, L, 15, G, G), which a view-scoring Q head reads.

    ``soft``: the success rate averaged over the listing thresholds ``list_threshold + SOFT_BAND`` (kept inside
    0.01..0.99). An object whose confidence rises towards the threshold then counts in part before it is
    listed, so a move's gain is a less noisy signal of what it showed (``train.reward: soft_success``)."""
    stream = model.streams["enumerate"]
    was = stream.training
    stream.eval()
    with torch.no_grad():
        pred = stream(model.read(emb[:, None].detach()), current)
    stream.train(was)
    if soft:
        t = model.config.list_threshold
        rates = [stream.success_rates(pred, current, threshold=min(max(t + d, 0.01), 0.99)) for d in SOFT_BAND]
        success = torch.stack(rates).mean(0).to(emb.device)
    else:
        success = stream.success_rates(pred, current).to(emb.device)
    return (success, pred["maps"][:, 0]) if detections else success


@dataclass
class Situation:
    """What a policy may look at before its move: ``step`` (the index of the frame just seen), ``views`` (B,)
    where each episode stands, the ``embedding`` (B, E), the model; ``q_values()`` and, for an oracle only,
    ``outcomes()`` (the truth of every move) are computed when first asked for."""

    step: int
    views: torch.Tensor
    embedding: torch.Tensor
    model: SceneModel
    num_views: int
    history: torch.Tensor | None = None
    """(B, step + 1, E') the pose part of every embedding so far (``scene_map``: cos, sin, tilt), for
    policies that remember where they looked."""
    previous: torch.Tensor | None = None
    """(B,) the index of each episode's last move (None before the first)."""
    state: Any = None
    observations: Observations | None = None
    batch: dict[str, torch.Tensor] | None = None
    _q: torch.Tensor | None = field(default=None, repr=False)
    _outcomes: Outcomes | None = field(default=None, repr=False)

    @property
    def batch_size(self) -> int:
        return len(self.views)

    def q_values(self) -> torch.Tensor | None:
        """(B, 7) the model's action values, or None without a Q stream."""
        if self._q is None and self.model.q_values is not None:
            self._q = self.model.action_values(self.embedding, self.num_views, history=self.history)
        return self._q

    def outcomes(self) -> Outcomes:
        if self._outcomes is None:
            if self.observations is None or self.batch is None:
                raise RuntimeError("no lookahead here: an oracle needs the pre-rendered views and their truth")
            self._outcomes = lookahead(self.model, self.observations, self.batch, self.state, self.views)
        return self._outcomes


@dataclass
class Episodes:
    views: torch.Tensor  # (B, L) view index of every frame
    actions: torch.Tensor  # (B, L - 1) action index of every move
    losses: torch.Tensor  # (B, L) summed supervised loss per frame (graph kept when ``train``)
    stream_losses: dict[str, torch.Tensor]  # (B, L) per stream
    q: torch.Tensor | None  # (B, L - 1, 7) Q values where each move was chosen
    success: torch.Tensor | None  # (B, L) enumerate success rate after each frame (``score``)


def rollout(
    model: SceneModel,
    batch: dict[str, torch.Tensor],
    starts: torch.Tensor,
    frames: int,
    policy: Policy,
    rng: np.random.Generator,
    train: bool = False,
    score: bool = False,
    observations: Observations | None = None,
) -> Episodes:
    """Run ``len(starts)`` episodes of ``frames`` frames from the start views ``starts`` (B,).

    ``observations`` (of this batch) may be shared between the rollouts of several policies; by default they
    are made here, cached unless ``train``."""
    V = batch["frames"].shape[1]
    B = len(starts)
    device = batch["frames"].device
    if observations is None:
        observations = Observations(model, batch["frames"], cache=not train)
    state = model.encoder.init_state(B, device)
    rows = torch.arange(B, device=device)
    views = starts.to(device).long()
    moves = torch.tensor(ACTIONS, device=device)
    seen, acts, losses, qs, success, poses = [views], [], [], [], [], []
    per_stream: dict[str, list[torch.Tensor]] = {}
    with torch.set_grad_enabled(train):
        for i in range(frames):
            current = select_views(batch, rows, views)
            emb, state = model.encoder.integrate(observations.at(rows, views), state)
            step_losses = model.stream_losses(emb[:, None], current, per_step=True)
            for name, value in step_losses.items():
                per_stream.setdefault(name, []).append(value[:, 0])
            losses.append(torch.stack([v[:, 0] for v in step_losses.values()]).sum(0))
            if score and "enumerate" in model.streams:
                success.append(enumerate_success(model, emb, current))
            if i == frames - 1:
                break
            poses.append(emb[:, -POSE_SIZE:].detach())
            situation = Situation(
                i, views, emb, model, V, torch.stack(poses, 1), acts[-1] if acts else None, state, observations, batch
            )
            q = situation.q_values()
            if q is not None:
                qs.append(q)
            action = torch.as_tensor(policy.select(situation, rng), device=device).long()
            acts.append(action)
            views = (views + moves[action]) % V
            seen.append(views)
    return Episodes(
        views=torch.stack(seen, 1),
        actions=torch.stack(acts, 1) if acts else torch.zeros(B, 0, dtype=torch.long),
        losses=torch.stack(losses, 1),
        stream_losses={k: torch.stack(v, 1) for k, v in per_stream.items()},
        q=torch.stack(qs, 1) if qs else None,
        success=torch.stack(success, 1) if success else None,
    )
