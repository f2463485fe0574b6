"""Metrics with 95% bootstrap intervals over scenes.

Each stream scores a scene as (numerator, denominator) at the last frame of
its evaluation clip; a metric is ``sum(num) / sum(den)`` over scenes (pooled
accuracy over the queried objects, mean L2 error for class_to_position, mean
per-scene success rate for enumerate). The interval resamples scenes with
replacement, so objects of one scene stay together.

A metric whose per-scene numerator is a row of counts (scenes, K) instead of a
number is a median (``HISTOGRAM_SPAN``): the yaw stream's median error.
"""

from __future__ import annotations

import numpy as np

from activescene.protocol import HISTOGRAM_SPAN


def histogram_median(counts: np.ndarray) -> np.ndarray:
    """The median (...,) of errors counted in bins (..., K) over [0, ``HISTOGRAM_SPAN``], linear within a bin;
    nan where nothing is counted."""
    counts = np.asarray(counts, dtype=np.float64)
    cum = counts.cumsum(-1)
    half = cum[..., -1:] / 2
    k = (cum < half).sum(-1)  # the first bin whose cumulative count reaches half
    k = np.minimum(k, counts.shape[-1] - 1)
    below = np.take_along_axis(np.concatenate([np.zeros_like(cum[..., :1]), cum], -1), k[..., None], -1)[..., 0]
    inside = np.take_along_axis(counts, k[..., None], -1)[..., 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(inside > 0, (half[..., 0] - below) / inside, 0.0)
        value = (k + frac) * HISTOGRAM_SPAN / counts.shape[-1]
    return np.where(cum[..., -1] > 0, value, np.nan)


def ratio(num: np.ndarray, den: np.ndarray) -> float:
    if num.ndim == 2:
        return float(histogram_median(num.sum(0)))
    return float(num.sum() / den.sum()) if den.sum() > 0 else float("nan")


def _resampled_ratios(scores: list[tuple[np.ndarray, np.ndarray]], resamples: int, seed: int) -> list[np.ndarray]:
    """``sum(num) / sum(den)`` of each (num, den) on the same ``resamples`` draws of scenes with replacement (a
    histogram's median for a numerator of counts)."""
    n = len(scores[0][0])
    idx = np.random.default_rng(seed).integers(n, size=(resamples, n))
    out = []
    with np.errstate(invalid="ignore", divide="ignore"):
        for num, den in scores:
            if num.ndim == 2:  # each draw's pooled counts: how often each scene was drawn, times its counts
                weights = np.zeros((resamples, n))
                np.add.at(weights, (np.arange(resamples)[:, None], idx), 1.0)
                out.append(histogram_median(weights @ num))
            else:
                out.append(num[idx].sum(1) / den[idx].sum(1))
    return out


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
