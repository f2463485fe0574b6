"""The best open-loop plan: one fixed sequence of moves for every scene, searched on a val part.

A closed-loop policy chooses each move from what it has seen; an open-loop
plan cannot. If a learned policy does not beat the best plan, it has learned a
good trajectory, not anything about the scene in front of it. ``search_plan``
finds that plan by beam search over the 7 moves per step: every candidate
prefix is run on the same val episodes (``activescene.evaluate.active``), and
the ``beam`` prefixes with the highest success summed over their frames (the
area under the curve from frame 2) go on to the next step. The views of the
episodes are observed once; each candidate costs only the memory update and
the enumerate stream.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import torch

from activescene.active.rollout import Observations, enumerate_success, select_views
from activescene.data.clips import ACTIONS
from activescene.data.read import check_part
from activescene.devices import resolve_device
from activescene.errors import ConfigError
from activescene.models.model import SceneModel
from activescene.protocol import EPISODE_FRAMES


def check_val_part(data: Path | str) -> None:
    """A plan is chosen on one finished val part: a test part (read once, for the final tables), a train part and
    a dataset root are refused."""
    check_part(data, ("val",), "--data")


@torch.no_grad()
def search_plan(
    model: SceneModel,
    data: Path | str,
    episodes: int = 300,
    frames: int = EPISODE_FRAMES,
    beam: int = 8,
    seed: int = 0,
    batch_size: int = 100,
    device: str = "cpu",
    progress: bool = False,
) -> dict[str, Any]:
    """The best fixed sequence of ``frames - 1`` moves on ``episodes`` episodes of a val part: ``moves``, the
    mean success after each frame (``mean``) and its mean over frames 2 to ``frames`` (``score``)."""
    from activescene.active.episodes import episode_batches

    device = resolve_device(device)
    check_val_part(data)
    from activescene.protocol import MAX_FRAMES

    if not (1 <= beam <= 1000 and 2 <= frames <= MAX_FRAMES):
        raise ConfigError(f"search_plan: beam must be 1 to 1000 and frames 2 to {MAX_FRAMES}, got {beam} and {frames}")
    model.eval()
    groups = [
        (batch, Observations(model, batch["frames"]), start)  # per chunk: batch, observations, start views
        for batch, start in episode_batches(model, data, episodes, seed, batch_size, device)
    ]
    V = groups[0][0]["frames"].shape[1]  # every view of each scene: (B, V, 4, H, W)

    def advance(states, views_list):
        """One frame for every chunk: (new states, success per episode)."""
        new_states, rates = [], []
        for (batch, obs, _), state, views in zip(groups, states, views_list, strict=True):
            rows = torch.arange(len(views), device=device)
            emb, state = model.encoder.integrate(obs.at(rows, views), state)
            new_states.append(state)
            rates.append(enumerate_success(model, emb, select_views(batch, rows, views)))
        return new_states, torch.cat(rates)

    start_views = [g[2] for g in groups]
    states, first = advance([model.encoder.init_state(len(v), device) for v in start_views], start_views)
    # A beam entry: (summed mean success from frame 2, moves, per-frame means, states, views).
    beams = [(0.0, (), [float(first.mean())], states, start_views)]
    moves = torch.tensor(ACTIONS, device=device)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=(frames - 1), desc="search-plan", unit="step", file=sys.stderr)
    for _ in range(frames - 1):
        candidates = []
        for score, prefix, means, states, views in beams:
            for a, move in enumerate(ACTIONS):
                nxt = [(v + moves[a]) % V for v in views]
                new_states, rate = advance(states, nxt)
                m = float(rate.mean())
                candidates.append((score + m, (*prefix, move), [*means, m], new_states, nxt))
        candidates.sort(key=lambda c: -c[0])
        beams = candidates[:beam]
        if bar is not None:
            bar.update(1)
            bar.set_postfix(best=" ".join(f"{m:+d}" for m in beams[0][1]))
    if bar is not None:
        bar.close()
    score, best, means, _, _ = beams[0]
    return {
        "moves": list(best),
        "mean": means,
        "score": score / (frames - 1),
        "episodes": episodes,
        "frames": frames,
        "beam": beam,
        "seed": seed,
        "data": str(data),
    }


def write_plan(result: dict[str, Any], path: Path | str) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=1) + "\n")
    return path
