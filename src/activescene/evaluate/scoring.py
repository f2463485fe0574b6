"""Scoring a model on clips: every stream's per-scene (numerator, denominator) at the last frame.

The one scorer behind ``activescene evaluate`` (the final tables, on the test
parts) and the training run's validation curves (on the val parts), so that
both count alike.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader

from activescene.data.clips import ClipDataset, collate, evaluation_dataset, evaluation_items
from activescene.devices import resolve_device
from activescene.models.model import SceneModel
from activescene.progress import bar


def to_device(batch: dict[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
    return {k: v.to(device, non_blocking=True) for k, v in batch.items()}


@torch.no_grad()
def score_dataset(
    model: SceneModel,
    dataset: ClipDataset,
    items: list[tuple[int, int]],
    device: torch.device,
    batch_size: int = 16,
    num_workers: int = 0,
    progress: str | None = None,
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per-scene (numerator, denominator) arrays of every stream's metric over ``items``; ``progress``: the
    label of a progress bar (scenes, rate, ETA), none without it."""
    was_training = model.training
    model.eval()
    batches = [items[i : i + batch_size] for i in range(0, len(items), batch_size)]
    loader = DataLoader(dataset, batch_sampler=batches, collate_fn=collate, num_workers=num_workers)
    parts: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    with bar(len(items), progress or "", progress is not None, "scene") as shown:
        for batch in loader:
            for name, (num, den) in model.score(to_device(batch, device)).items():
                parts.setdefault(name, []).append((num.float().cpu().numpy(), den.float().cpu().numpy()))
            shown.update(len(batch["frames"]))
    model.train(was_training)
    return {k: (np.concatenate([a for a, _ in v]), np.concatenate([b for _, b in v])) for k, v in parts.items()}


def score_split(
    model: SceneModel,
    folder: Path | str,
    seed: int = 0,
    max_scenes: int | None = None,
    batch_size: int = 32,
    num_workers: int = 0,
    device: str | torch.device = "cpu",
    progress: str | None = None,
    sensor: str | None = None,
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per-scene (numerator, denominator) of every stream on one part's evaluation clips (docs/evaluation.md),
    the frames seen through the ``sensor`` model (``activescene.data.sensor``; None: clean)."""
    mc = model.config
    dataset = evaluation_dataset(folder, mc.max_objects, mc.input_spec(), sensor)
    n = len(dataset) if max_scenes is None else min(max_scenes, len(dataset))
    return score_dataset(
        model, dataset, evaluation_items(n, seed), resolve_device(device), batch_size, num_workers, progress
    )
