"""Metrics with 95% bootstrap intervals over scenes.

Each stream scores a scene as (numerator, denominator) at the last frame of
its evaluation clip; a metric is ``sum(num) / sum(den)`` over scenes (pooled
accuracy over the queried objects, mean L2 error for class_to_position, mean
per-scene success rate for enumerate). The interval resamples scenes with
replacement, so objects of one scene stay together.
"""

from __future__ import annotations

import numpy as np

HIGHER_IS_BETTER = {
    "class_to_position": False,
    "position_to_class": True,
    "pixel_to_class": True,
    "stacking": True,
    "neighbour_class": True,
    "enumerate": True,
}


def ratio(num: np.ndarray, den: np.ndarray) -> float:
    return float(num.sum() / den.sum()) if den.sum() > 0 else float("nan")


def bootstrap_interval(
    num: np.ndarray, den: np.ndarray, resamples: int = 1000, seed: int = 0, level: float = 0.95
) -> tuple[float, float]:
    """Percentile interval of ``sum(num) / sum(den)`` over scenes resampled with replacement."""
    n = len(num)
    if n == 0:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    idx = rng.integers(n, size=(resamples, n))
    with np.errstate(invalid="ignore", divide="ignore"):
        stats = num[idx].sum(1) / den[idx].sum(1)
    stats = stats[np.isfinite(stats)]
    alpha = (1 - level) / 2
    return float(np.quantile(stats, alpha)), float(np.quantile(stats, 1 - alpha))


def summarize(num: np.ndarray, den: np.ndarray, resamples: int = 1000, seed: int = 0) -> dict[str, float]:
    low, high = bootstrap_interval(num, den, resamples, seed)
    return {"value": ratio(num, den), "low": low, "high": high, "scenes": int(len(num)), "queries": float(den.sum())}


def intervals_overlap(a: dict[str, float], b: dict[str, float]) -> bool:
    return not (a["high"] < b["low"] or b["high"] < a["low"])
