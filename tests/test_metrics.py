"""Bootstrap intervals over scenes, alone and paired, on hand-made per-scene scores."""

from __future__ import annotations

import numpy as np
import pytest

from activescene.evaluate.metrics import bootstrap_interval, paired_difference, summarize


def test_paired_difference_cancels_what_the_scenes_share():
    # Scene difficulty varies widely, and model A gets exactly one more of each scene's 10 queries right.
    rng = np.random.default_rng(0)
    den = np.full(40, 10.0)
    b = rng.integers(0, 9, size=40).astype(float)
    a = b + 1.0
    d = paired_difference((a, den), (b, den), resamples=200)
    assert d["value"] == pytest.approx(0.1) and d["scenes"] == 40
    assert d["low"] == pytest.approx(0.1) and d["high"] == pytest.approx(0.1)
    # Each model's own interval is wide, and the two overlap, although A is better on every scene.
    alone_a, alone_b = summarize(a, den, resamples=200), summarize(b, den, resamples=200)
    assert alone_a["low"] < alone_b["high"]


def test_paired_difference_by_hand_and_its_errors():
    # Two scenes: A right on scene 0 only, B on scene 1 only; a resample is (0, 0), (0, 1), (1, 0) or (1, 1).
    a, b, den = np.array([1.0, 0.0]), np.array([0.0, 1.0]), np.ones(2)
    d = paired_difference((a, den), (b, den), resamples=2000)
    assert d["value"] == 0.0
    assert d["low"] == -1.0 and d["high"] == 1.0  # both extremes come up in a quarter of the resamples each
    with pytest.raises(ValueError, match="2 scenes against 3"):
        paired_difference((a, den), (np.zeros(3), np.ones(3)))


def test_intervals_of_a_few_scenes_are_nan_where_no_resample_asks_the_question():
    # one scene that asks nothing (den 0): every resample is 0/0; a handful of scenes where only some ask
    assert all(np.isnan(bootstrap_interval(np.zeros(1), np.zeros(1))))
    low, high = bootstrap_interval(np.array([1.0, 0.0, 0.0]), np.array([2.0, 0.0, 0.0]), resamples=200)
    assert low == high == 0.5  # the resamples that draw the asking scene all give 1/2; the rest are 0/0, left out
    d = paired_difference((np.zeros(2), np.zeros(2)), (np.zeros(2), np.zeros(2)), resamples=50)
    assert np.isnan(d["value"]) and np.isnan(d["low"]) and np.isnan(d["high"])
