"""Bootstrap intervals over scenes, alone and paired, on hand-made per-scene scores."""

from __future__ import annotations

import numpy as np
import pytest

from activescene.evaluate.metrics import bootstrap_interval, paired_difference, summarize


def test_a_median_from_per_scene_histograms_by_hand():
    """A numerator of counts per scene is a histogram of errors (K bins over [0, 90] degrees): its metric is the
    median of the pooled errors, linear within the bin, resampled scene by scene."""
    from activescene.evaluate.metrics import histogram_median

    counts = np.zeros((3, 360))  # quarter-degree bins
    counts[0, [4, 200]] = 1  # scene 0: an error in [1, 1.25) and one in [50, 50.25)
    counts[1, 40] = 2  # scene 1: two in [10, 10.25)
    counts[2, 40] = 1  # scene 2: one more there
    pooled = counts.sum(0)  # 5 errors: 1.x, 10.x (3 of them), 50.x: the median is the third, in [10, 10.25)
    assert 10.0 <= histogram_median(pooled) <= 10.25
    flat = np.zeros(4)
    flat[[0, 3]] = 1  # one error in [0, 22.5), one in [67.5, 90): the median lies at half of the pooled count
    assert histogram_median(flat) == pytest.approx(22.5)
    assert np.isnan(histogram_median(np.zeros(8)))
    summary = summarize(counts, counts.sum(1), resamples=500)
    assert summary["value"] == histogram_median(pooled) and summary["low"] <= summary["value"] <= summary["high"]
    assert summary["low"] >= 1.0 and summary["high"] <= 50.25 and summary["queries"] == 5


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


def test_the_renderer_gap_is_paired_per_scene(tmp_path, capsys):
    """``evaluate MODEL --data A --against B``: the same scenes drawn by two renderers (here OpenGL and the exact
    ray caster) give per stream A minus B, equal to the difference of the two scores computed alone; parts of
    other scenes (another seed) are refused in one line, naming the first scene that differs."""
    import dataclasses
    import json

    import torch

    from activescene.cli import main
    from activescene.config import from_dict
    from activescene.data.generate import generate
    from activescene.evaluate.metrics import ratio
    from activescene.evaluate.scoring import score_split
    from activescene.models import ModelConfig, build_model
    from activescene.models.io import save_model
    from activescene.render.base import RenderConfig
    from conftest import tiny_dataset_config, tiny_model

    config = tiny_dataset_config()
    for name, backend, seed in (("gl", "opengl", 0), ("ray", "raycast", 0), ("other", "opengl", 5)):
        drawn = dataclasses.replace(config, render=RenderConfig(backend=backend))
        generate(tmp_path / name, "occluded", "test", 3, drawn, seed, progress=False)
    torch.manual_seed(0)
    model = build_model(from_dict(ModelConfig, tiny_model(encoder="scene_map")))
    save_model(model, tmp_path / "model")
    gl, ray = (tmp_path / n / "occluded" / "test" for n in ("gl", "ray"))
    argv = [
        "evaluate",
        str(tmp_path / "model"),
        "--data",
        str(gl),
        "--against",
        str(ray),
        "--bootstrap",
        "20",
        "--out",
        str(tmp_path / "out"),
    ]
    assert main(argv) == 0
    rows = {r["stream"]: r for r in json.loads((tmp_path / "out" / "renderings.json").read_text())[0]["rows"]}
    a, b = score_split(model.eval(), gl), score_split(model.eval(), ray)
    for stream, row in rows.items():
        expected = ratio(*a[stream]) - ratio(*b[stream])  # nan where neither asks (an untrained model lists nothing)
        assert (np.isnan(expected) and np.isnan(row["value"])) or row["value"] == pytest.approx(expected, abs=1e-9)
        assert row["scenes"] == 3
    assert "minus on" in capsys.readouterr().out
    other = tmp_path / "other" / "occluded" / "test"
    assert main(["evaluate", str(tmp_path / "model"), "--data", str(gl), "--against", str(other)]) == 2
    assert "its scene 0" in capsys.readouterr().err
