"""Active vs. passive vision (thesis figure 4.1): enumeration success after each frame, per policy.

Every policy watches the same episodes: the first ``episodes`` scenes of the
test split (cycled if there are fewer), each from a start view drawn from
(seed, episode). After each of the ``frames`` frames the enumerate stream
lists the objects it believes are there and is scored as in docs/evaluation.md. The
result is a PNG with 95% bootstrap bands over episodes, a CSV (policy,
frame, mean, low, high) and a Markdown summary (peak, frames to the peak,
values at frames 5 and 14).
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import DataLoader

from activescene.active.policies import make_policy
from activescene.active.rollout import rollout
from activescene.data.clips import ACTIONS, ClipDataset, collate
from activescene.data.read import evaluation_parts
from activescene.errors import ConfigError
from activescene.evaluate.metrics import bootstrap_interval
from activescene.models.io import load_model_weights

DEFAULT_POLICIES = ("greedy", "random", "static+1", "static+2", "static+5")
START_STREAM, RANDOM_MOVES_STREAM = 4711, 99
"""Seed-sequence words that keep the episodes' start views and the random policy's moves apart from every
other draw of the same seed (the values are arbitrary, fixed so that published curves can be remade)."""


def episode_starts(episodes: int, views: int, seed: int) -> np.ndarray:
    return np.random.default_rng([seed, START_STREAM]).integers(views, size=episodes)


@torch.no_grad()
def evaluate_active(
    run: Path | str, data: Path | str, episodes: int = 500, frames: int = 14,
    policies: tuple[str, ...] = DEFAULT_POLICIES, seed: int = 0, batch_size: int = 50, resamples: int = 1000,
    device: str = "cpu", num_workers: int = 0, allow_incomplete: bool = False,
) -> dict[str, Any]:  # fmt: skip
    parts = evaluation_parts(data, allow_incomplete=allow_incomplete)
    if not (Path(data) / "manifest.json").exists():
        raise ConfigError(f"--data {data}: name one part (e.g. {next(iter(parts.values()))}), not a dataset root")
    model = load_model_weights(run, device)
    mc = model.config
    if "greedy" in policies and model.q_values is None:
        raise ConfigError(
            f"{run}: the greedy policy needs a Q stream; train with model.q_values=true train.active=true"
        )
    dataset = ClipDataset(data, 1, mc.max_objects, resolution=mc.resolution, depth_scale=mc.depth_scale, all_views=True)
    scenes = [i % len(dataset) for i in range(episodes)]
    items = [(s, int(np.random.SeedSequence([seed, e]).generate_state(1)[0])) for e, s in enumerate(scenes)]
    V = dataset.index.read(0).rgb.shape[0]
    starts = episode_starts(episodes, V, seed)
    batches = [list(range(i, min(episodes, i + batch_size))) for i in range(0, episodes, batch_size)]
    curves: dict[str, np.ndarray] = {}
    behaviour: dict[str, dict[str, Any]] = {}  # what each policy did: different views seen, share of each move
    for name in policies:
        policy = make_policy(name)
        rng = np.random.default_rng([seed, RANDOM_MOVES_STREAM])  # the random policy's moves, the same for every model
        rows, seen, taken = [], [], np.zeros(len(ACTIONS), dtype=np.int64)
        loader = DataLoader(dataset, batch_sampler=[[items[e] for e in b] for b in batches], collate_fn=collate,
                            num_workers=num_workers)  # fmt: skip
        for idx, batch in zip(batches, loader, strict=True):
            batch = {k: v.to(device) for k, v in batch.items()}
            start = torch.as_tensor(starts[idx], device=device)
            result = rollout(model, batch, start, frames, policy, rng, train=False, score=True)
            rows.append(result.success.cpu().numpy())
            seen += [len(set(row)) for row in result.views.cpu().tolist()]
            taken += np.bincount(result.actions.cpu().numpy().ravel(), minlength=len(ACTIONS))
        curves[name] = np.concatenate(rows)  # (episodes, frames)
        shares = (taken / max(1, taken.sum())).tolist()
        behaviour[name] = {"distinct_views": float(np.mean(seen)),
                           "moves": dict(zip((f"{a:+d}" for a in ACTIONS), shares, strict=True))}  # fmt: skip
    summary = {}
    for name, success in curves.items():
        ones = np.ones(len(success))
        bands = [bootstrap_interval(success[:, f], ones, resamples, seed) for f in range(frames)]
        mean = success.mean(0)
        summary[name] = {
            "mean": mean.tolist(),
            "low": [b[0] for b in bands],
            "high": [b[1] for b in bands],
            "peak": float(mean.max()),
            "frames_to_peak": int(mean.argmax()) + 1,
            "at_5": float(mean[min(4, frames - 1)]),
            "at_14": float(mean[min(13, frames - 1)]),
            **behaviour[name],
        }
    return {"run": str(run), "data": str(data), "episodes": episodes, "frames": frames, "seed": seed,
            "policies": summary}  # fmt: skip


def commonest(moves: dict[str, float], top: int = 2) -> str:
    """The ``top`` most frequent moves and their shares, e.g. ``+5 (81%), -5 (12%)``."""
    ranked = sorted(moves.items(), key=lambda kv: -kv[1])[:top]
    return ", ".join(f"{move} ({share:.0%})" for move, share in ranked if share > 0) or "-"


def write_active_report(result: dict[str, Any], out: Path | str) -> dict[str, Path]:
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "active.json", "csv": out / "active.csv", "png": out / "active.png", "md": out / "active.md"}
    paths["json"].write_text(json.dumps(result, indent=1) + "\n")
    with open(paths["csv"], "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["policy", "frame", "mean", "low", "high"])
        for name, s in result["policies"].items():
            for i, (m, lo, hi) in enumerate(zip(s["mean"], s["low"], s["high"], strict=True)):
                writer.writerow([name, i + 1, f"{m:.4f}", f"{lo:.4f}", f"{hi:.4f}"])
    fig, ax = plt.subplots(figsize=(7, 4.5))
    frames = np.arange(1, result["frames"] + 1)
    for name, s in result["policies"].items():
        ax.plot(frames, s["mean"], marker="o", ms=3, label=name)
        ax.fill_between(frames, s["low"], s["high"], alpha=0.2)
    ax.set_xlabel("frame")
    ax.set_ylabel("enumeration success rate")
    ax.set_title(f"active vs. passive vision, {result['episodes']} test episodes (95% bands)")
    ax.set_xticks(frames)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(paths["png"], dpi=120)
    plt.close(fig)
    lines = [
        f"Enumeration success rate after each frame, {result['episodes']} episodes of {result['frames']} frames on",
        f"`{result['data']}` (the same scenes and start views for every policy; 95% bootstrap intervals).",
        "Thesis (figure 4.1): greedy peaked at 0.87 after 5 frames; static +2 reached about 0.81 by frame 14.",
        "",
        "| policy | peak | frames to peak | frame 5 | frame 14 | different views seen | commonest moves |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, s in result["policies"].items():
        f5, f14 = min(4, result["frames"] - 1), min(13, result["frames"] - 1)
        lines.append(
            f"| {name} | {s['peak']:.3f} | {s['frames_to_peak']} | {s['at_5']:.3f} [{s['low'][f5]:.3f}, "
            f"{s['high'][f5]:.3f}] | {s['at_14']:.3f} [{s['low'][f14]:.3f}, {s['high'][f14]:.3f}] | "
            f"{s.get('distinct_views', float('nan')):.1f} | {commonest(s.get('moves', {}))} |"
        )
    paths["md"].write_text("\n".join(lines) + "\n")
    return paths
