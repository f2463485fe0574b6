"""Metrics with 95% bootstrap intervals over scenes.

Each stream scores a scene as (numerator, denominator) at the last frame of
its evaluation clip; a metric is ``sum(num) / sum(den)`` over scenes (pooled
accuracy over the queried objects, mean L2 error for class_to_position, mean
per-scene success rate for enumerate). The interval resamples scenes with
replacement, so objects of one scene stay together.
"""

from __future__ import annotations

import numpy as np


def ratio(num: np.ndarray, den: np.ndarray) -> float:
    return float(num.sum() / den.sum()) if den.sum() > 0 else float("nan")


def _resampled_ratios(scores: list[tuple[np.ndarray, np.ndarray]], resamples: int, seed: int) -> list[np.ndarray]:
    """``sum(num) / sum(den)`` of each (num, den) on the same ``resamples`` draws of scenes with replacement."""
    n = len(scores[0][0])
    idx = np.random.default_rng(seed).integers(n, size=(resamples, n))
    with np.errstate(invalid="ignore", divide="ignore"):
        return [num[idx].sum(1) / den[idx].sum(1) for num, den in scores]


def _percentiles(stats: np.ndarray, level: float) -> tuple[float, float]:
    """The central ``level`` percentile interval of the finite ``stats``; (nan, nan) when no resample has one
    (a handful of scenes, none of which asks this question)."""
    stats = stats[np.isfinite(stats)]
    if stats.size == 0:
        return float("nan"), float("nan")
    alpha = (1 - level) / 2
    return float(np.quantile(stats, alpha)), float(np.quantile(stats, 1 - alpha))


def bootstrap_interval(
    num: np.ndarray, den: np.ndarray, resamples: int = 1000, seed: int = 0, level: float = 0.95
) -> tuple[float, float]:
    """Percentile interval of ``sum(num) / sum(den)`` over scenes resampled with replacement."""
    if len(num) == 0:
        return float("nan"), float("nan")
    (stats,) = _resampled_ratios([(num, den)], resamples, seed)
    return _percentiles(stats, level)


def paired_difference(
    a: tuple[np.ndarray, np.ndarray],
    b: tuple[np.ndarray, np.ndarray],
    resamples: int = 1000,
    seed: int = 0,
    level: float = 0.95,
) -> dict[str, float]:
    """Metric of ``a`` minus that of ``b`` on the same scenes, with a paired percentile interval.

    ``a`` and ``b`` are per-scene (numerator, denominator) arrays of two models on the same clips. Each
    resample draws one set of scenes for both, so what the scenes share (how hard they are) cancels and
    the interval is that of the difference, usually much narrower than the two models' own intervals.
    """
    if len(a[0]) != len(b[0]):
        raise ValueError(f"paired_difference: {len(a[0])} scenes against {len(b[0])}; both must score the same scenes")
    stats_a, stats_b = _resampled_ratios([a, b], resamples, seed)
    low, high = _percentiles(stats_a - stats_b, level)
    return {"value": ratio(*a) - ratio(*b), "low": low, "high": high, "scenes": int(len(a[0]))}


def summarize(num: np.ndarray, den: np.ndarray, resamples: int = 1000, seed: int = 0) -> dict[str, float]:
    low, high = bootstrap_interval(num, den, resamples, seed)
    return {"value": ratio(num, den), "low": low, "high": high, "scenes": int(len(num)), "queries": float(den.sum())}
