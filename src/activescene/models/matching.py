"""Pairing listed objects with the scene's: the set matchings and the enumerate stream's counts (docs/evaluation.md)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable

import numpy as np
from scipy.optimize import linear_sum_assignment


def match_hungarian(cost: np.ndarray) -> np.ndarray:
    """perm[k] = true object paired with prediction k, minimising the summed cost (n x n)."""
    rows, cols = linear_sum_assignment(cost)
    perm = np.empty(len(rows), np.int64)
    perm[rows] = cols
    return perm


def match_closest_first(cost: np.ndarray) -> np.ndarray:
    """Prediction k in order takes the cheapest true object still left (the thesis's closest first)."""
    left = list(range(cost.shape[1]))
    perm = np.empty(cost.shape[0], np.int64)
    for k in range(cost.shape[0]):
        j = min(left, key=lambda c: cost[k, c])
        perm[k] = j
        left.remove(j)
    return perm


def enumeration_counts(pred_classes: list[int], true_classes: Iterable[int]) -> dict[str, int]:
    """docs/evaluation.md: a prediction is correct when its class is in the scene and not predicted before as
    often as the scene holds it (``true_classes`` counts each object: a class twice takes two listings; each
    further one is a duplicate)."""
    left = Counter(true_classes)
    counts = {"correct": 0, "wrong": 0, "duplicates": 0}
    for c in pred_classes:
        if c not in left:
            counts["wrong"] += 1
        elif left[c] == 0:
            counts["duplicates"] += 1
        else:
            counts["correct"] += 1
            left[c] -= 1
    counts["missed"] = sum(left.values())
    return counts


def success_rate(pred_classes: list[int], true_classes: Iterable[int]) -> float:
    """correct / (correct + wrong + duplicates + missed) for one scene."""
    c = enumeration_counts(pred_classes, true_classes)
    total = c["correct"] + c["wrong"] + c["duplicates"] + c["missed"]
    return c["correct"] / total if total else 1.0
