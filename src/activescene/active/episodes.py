"""The ring's episode protocol (docs/active.md): which scene, start view and clip seed each evaluation episode
has, a pure function of the part's size and the seed, and the episodes in batches of clips. ``evaluate-active``
(``activescene.evaluate.active``), the plan search (``activescene.active.planning``) and the environments that
replay an evaluation episode read them through this.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader

from activescene.data.clips import ClipDataset, collate
from activescene.models.model import SceneModel

START_STREAM, RANDOM_MOVES_STREAM = 4711, 99
"""Seed-sequence words that keep the episodes' start views and the random policy's moves apart from every
other draw of the same seed (the values are arbitrary, fixed so that published curves can be remade)."""


def episode_starts(episodes: int, views: int, seed: int) -> np.ndarray:
    return np.random.default_rng([seed, START_STREAM]).integers(views, size=episodes)


def episode_batches(
    model: SceneModel,
    data: Path | str,
    episodes: int,
    seed: int,
    batch_size: int,
    device: torch.device,
    num_workers: int = 0,
):
    """The protocol's episodes of a part (``active_episodes``) in batches of ``batch_size``: yields each batch
    of clips (every view of its scenes, on ``device``) with its episodes' start views (B,). Evaluation and
    the plan search read the same episodes through this."""
    mc = model.config
    dataset = ClipDataset(data, 1, mc.max_objects, spec=mc.input_spec(), all_views=True)
    plan = active_episodes(len(dataset), dataset.index.read(0).rgb.shape[0], episodes, seed)
    chunks = [plan[i : i + batch_size] for i in range(0, episodes, batch_size)]
    loader = DataLoader(
        dataset,
        batch_sampler=[[(e["scene"], e["clip_seed"]) for e in c] for c in chunks],
        collate_fn=collate,
        num_workers=num_workers,
    )
    for chunk, batch in zip(chunks, loader, strict=True):
        yield {k: v.to(device) for k, v in batch.items()}, torch.tensor([e["start"] for e in chunk], device=device)


def active_episodes(num_scenes: int, num_views: int, episodes: int, seed: int = 0) -> list[dict[str, int]]:
    """The episodes every policy watches: ``scene`` (index in the part), ``start`` (view) and ``clip_seed`` (the
    seed of the scene's targets) of each; a pure function of its arguments."""
    starts = episode_starts(episodes, num_views, seed)
    seeds = [int(np.random.SeedSequence([seed, e]).generate_state(1)[0]) for e in range(episodes)]
    return [{"scene": e % num_scenes, "start": int(starts[e]), "clip_seed": seeds[e]} for e in range(episodes)]
