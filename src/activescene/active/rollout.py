"""Batched episodes over pre-rendered views: a policy moves, the model watches.

``rollout`` runs B episodes at once, frame by frame through the encoder's
``step``: after each frame it records every supervised stream's loss for
that frame's targets (the uncertainty), the enumerate stream's success rate,
and the Q values, and the policy picks the next move. The input is a batch of
*all-view* clips (``make_clip`` over every view of a scene), so that any
move finds its frame and targets.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from activescene.active.policies import Policy
from activescene.data.clips import ACTIONS, PER_STEP_KEYS
from activescene.models.model import SceneModel


def view_batch(batch: dict[str, torch.Tensor], views: torch.Tensor) -> dict[str, torch.Tensor]:
    """Targets of one view per episode, as a T = 1 clip: views (B,) index the all-view batch."""
    rows = torch.arange(len(views), device=views.device)
    return {k: (v[rows, views][:, None] if k in PER_STEP_KEYS else v) for k, v in batch.items()}


@dataclass
class Episodes:
    views: torch.Tensor  # (B, L) view index of every frame
    actions: torch.Tensor  # (B, L - 1) action index of every move
    losses: torch.Tensor  # (B, L) summed supervised loss per frame (graph kept when ``train``)
    stream_losses: dict[str, torch.Tensor]  # (B, L) per stream
    q: torch.Tensor | None  # (B, L - 1, 7) Q values where each move was chosen
    success: torch.Tensor | None  # (B, L) enumerate success rate after each frame (``score``)


def rollout(
    model: SceneModel, batch: dict[str, torch.Tensor], starts: torch.Tensor, frames: int, policy: Policy,
    rng: np.random.Generator, train: bool = False, score: bool = False,
) -> Episodes:  # fmt: skip
    """Run ``len(starts)`` episodes of ``frames`` frames from the start views ``starts`` (B,)."""
    V = batch["frames"].shape[1]
    B = len(starts)
    device = batch["frames"].device
    state = model.encoder.init_state(B, device)
    views = starts.to(device).long()
    moves = torch.tensor(ACTIONS, device=device)
    seen, acts, losses, qs, success = [views], [], [], [], []
    per_stream: dict[str, list[torch.Tensor]] = {}
    with torch.set_grad_enabled(train):
        for i in range(frames):
            current = view_batch(batch, views)
            emb, state = model.encoder.step(current["frames"][:, 0], state)
            step_losses = model.stream_losses(emb[:, None], current, per_step=True)
            for name, value in step_losses.items():
                per_stream.setdefault(name, []).append(value[:, 0])
            losses.append(torch.stack([v[:, 0] for v in step_losses.values()]).sum(0))
            if score and "enumerate" in model.streams:
                stream = model.streams["enumerate"]
                was = stream.training
                stream.eval()
                with torch.no_grad():
                    pred = stream(model.read(emb[:, None].detach()), current)
                stream.train(was)
                success.append(stream.success_rates(pred, current).to(device))
            if i == frames - 1:
                break
            q = model.q_values(emb) if model.q_values is not None else None
            if q is not None:
                qs.append(q)
            action = torch.as_tensor(policy.select(None if q is None else q.detach(), rng, B), device=device).long()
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
