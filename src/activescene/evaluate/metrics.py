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
    (na, da), (nb, db) = a, b
    if len(na) != len(nb):
        raise ValueError(f"paired_difference: {len(na)} scenes against {len(nb)}; both must score the same scenes")
    rng = np.random.default_rng(seed)
    idx = rng.integers(len(na), size=(resamples, len(na)))
    with np.errstate(invalid="ignore", divide="ignore"):
        stats = na[idx].sum(1) / da[idx].sum(1) - nb[idx].sum(1) / db[idx].sum(1)
    stats = stats[np.isfinite(stats)]
    alpha = (1 - level) / 2
    return {"value": ratio(na, da) - ratio(nb, db), "low": float(np.quantile(stats, alpha)),
            "high": float(np.quantile(stats, 1 - alpha)), "scenes": int(len(na))}  # fmt: skip


def summarize(num: np.ndarray, den: np.ndarray, resamples: int = 1000, seed: int = 0) -> dict[str, float]:
    low, high = bootstrap_interval(num, den, resamples, seed)
    return {"value": ratio(num, den), "low": low, "high": high, "scenes": int(len(num)), "queries": float(den.sum())}


def intervals_overlap(a: dict[str, float], b: dict[str, float]) -> bool:
    return not (a["high"] < b["low"] or b["high"] < a["low"])
