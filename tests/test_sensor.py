"""The depth camera model: its noise has the stated size, it drops what it says, and it never touches the truth."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from activescene.data.clips import ClipDataset, make_clip
from activescene.data.sensor import SENSORS, SensorNoise, edge_pixels, incidence_deg, parse_sensor
from activescene.errors import ConfigError

QUIET = SensorNoise(edge_dropout=0, grazing_dropout=0, holes=0, quantization=0, rgb_sigma=0, exposure=0)
"""Axial noise alone."""


def wall(z: float, size: int = 64, frames: int = 8) -> tuple[np.ndarray, np.ndarray]:
    return np.full((frames, size, size, 3), 128, np.uint8), np.full((frames, size, size), z, np.float32)


@pytest.mark.parametrize("z", [0.5, 1.5, 3.0])
def test_axial_noise_grows_with_the_square_of_the_distance(z):
    rgb, depth = wall(z)
    _, noisy = QUIET.apply(rgb, depth, 60.0, np.random.default_rng(0))
    expected = 0.0012 + 0.0019 * (z - 0.4) ** 2
    assert np.std(noisy - depth) == pytest.approx(expected, rel=0.05)
    assert abs(np.mean(noisy - depth)) < expected / 10
    _, doubled = dataclasses.replace(QUIET, level=2.0).apply(rgb, depth, 60.0, np.random.default_rng(0))
    assert np.std(doubled - depth) == pytest.approx(2 * expected, rel=0.05)


def test_quantization_steps_grow_with_the_square_of_the_depth():
    sensor = dataclasses.replace(QUIET, level=0.0, quantization=0.0029)
    depth = np.linspace(0.5, 3.0, 64 * 64, dtype=np.float32).reshape(1, 64, 64)
    _, out = sensor.apply(np.zeros((1, 64, 64, 3), np.uint8), depth, 60.0, np.random.default_rng(0))
    step = 0.0029 * depth**2
    assert np.all(np.abs(out - depth) <= step / 2 + 1e-4)  # rounded to the nearest step
    assert len(np.unique(out[0, -1])) < len(np.unique(depth[0, -1])) / 4  # far away: few distinct values


def test_edges_and_holes_read_no_return_and_nothing_else_does():
    depth = np.full((4, 32, 32), 1.0, np.float32)
    depth[:, :, 16:] = 2.0  # a step edge between columns 15 and 16
    edges = edge_pixels(depth, 0.05)
    assert edges[:, :, 16].all() and edges.sum() == 4 * 32  # the far side of the edge, not the near one
    sensor = dataclasses.replace(QUIET, axial_a=0, axial_b=0, edge_dropout=1.0)
    _, out = sensor.apply(np.zeros((4, 32, 32, 3), np.uint8), depth, 60.0, np.random.default_rng(0))
    assert (out[:, :, 16] == 0).all() and (out[:, :, :16] == 1.0).all() and (out[:, :, 17:] == 2.0).all()
    holes = dataclasses.replace(QUIET, axial_a=0, axial_b=0, holes=0.2)
    _, out = holes.apply(np.zeros((4, 32, 32, 3), np.uint8), depth, 60.0, np.random.default_rng(0))
    assert np.mean(out == 0) == pytest.approx(0.2, abs=0.03)
    sky = depth.copy()
    sky[:, :4] = 0  # no return stays no return, whatever the noise
    _, out = SENSORS["kinect"].apply(np.zeros((4, 32, 32, 3), np.uint8), sky, 60.0, np.random.default_rng(0))
    assert (out[:, :4] == 0).all()


def test_incidence_of_a_plane_seen_head_on_and_at_a_grazing_angle():
    size, fov = 65, 60.0
    f = (size / 2) / math.tan(math.radians(fov) / 2)
    v = (np.arange(size) + 0.5 - size / 2) / f
    head_on = np.full((1, size, size), 1.5, np.float32)
    assert incidence_deg(head_on, fov)[0, size // 2, size // 2] < 1.0
    # A plane through (0, 0, 1.5) whose normal is turned 80 degrees from the optical axis about the x axis:
    # z (1 + v tan 80) = 1.5, so at the centre ray the angle to the normal is 80 degrees.
    tilt = math.radians(80)
    plane = 1.5 / (1 + v[:, None] * math.tan(tilt)) * np.ones((1, size, size))
    plane = np.where(plane > 0, plane, 0).astype(np.float32)
    assert incidence_deg(plane, fov)[0, size // 2, size // 2] == pytest.approx(80.0, abs=1.0)


def test_the_camera_changes_the_input_and_not_the_truth(tiny_data):
    ds = ClipDataset(tiny_data / "occluded" / "test", 4, max_objects=10, moves=(1,))
    record = ds.index.read(0)
    views = np.array([0, 1, 2, 3])
    clean = make_clip(record, views, 10, np.random.default_rng(3))
    noisy = make_clip(record, views, 10, np.random.default_rng(3), sensor=SENSORS["kinect"])
    again = make_clip(record, views, 10, np.random.default_rng(3), sensor=SENSORS["kinect"])
    for key in clean:
        if key != "frames":
            assert np.array_equal(clean[key], noisy[key]), key
        assert np.array_equal(noisy[key], again[key]), f"{key}: the same seed gives the same noise"
    assert not np.array_equal(clean["frames"], noisy["frames"])
    assert np.abs(clean["frames"] - noisy["frames"]).mean() < 0.05  # noise, not another picture
    noisy_ds = ClipDataset(tiny_data / "occluded" / "test", 4, max_objects=10, moves=(1,), sensor="kinect@0.5")
    assert noisy_ds.sensor.level == 0.5 and ClipDataset(tiny_data / "occluded" / "test", sensor="none").sensor is None


def test_a_level_range_draws_one_level_per_clip():
    sensor = parse_sensor("kinect@0-2")
    assert (sensor.min_level, sensor.level) == (0.0, 2.0)
    quiet = dataclasses.replace(QUIET, min_level=0.0, level=2.0)
    rgb, depth = wall(2.0, size=16, frames=1)
    spreads = [np.std(quiet.apply(rgb, depth, 60.0, np.random.default_rng(i))[1] - depth) for i in range(40)]
    full = 0.0012 + 0.0019 * 1.6**2
    assert min(spreads) < 0.5 * full and max(spreads) > 1.5 * full  # some clips near clean, some near twice


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("kinekt", "expected none, kinect"),
        ("kinect@loud", "a level or a range"),
        ("kinect@-1", "a level or a range"),
        ("kinect@300", "at most 1"),
        ("kinect@2-1", "must not be larger"),
        ("kinect@nan", "finite"),
        ("kinect,loud=1", "not FIELD=VALUE"),
        ("kinect,holes=x", "holes must be a number"),
        ("kinect,clean_share=2", "clean_share: must lie in 0..1"),
    ],
)
def test_bad_sensor_names_are_refused(spec, message):
    with pytest.raises(ConfigError, match=message):
        parse_sensor(spec, "--sensor-noise")


def test_evaluate_through_the_sensor_writes_its_own_tables(tiny_data, tmp_path, capsys):
    from activescene.cli import main
    from activescene.config import from_dict
    from activescene.models import ModelConfig, build_model
    from activescene.models.io import save_model
    from conftest import tiny_model

    save_model(build_model(from_dict(ModelConfig, tiny_model(encoder="scene_map"))), tmp_path / "run" / "checkpoint")
    args = [
        "evaluate",
        str(tmp_path / "run"),
        "--data",
        str(tiny_data / "occluded" / "test"),
        "--quiet",
        "--bootstrap",
        "10",
    ]
    assert main([*args, "--sensor-noise", "kinect@2"]) == 0
    noisy = (tmp_path / "run" / "eval-kinect@2" / "metrics.json").read_text()
    assert '"sensor_noise": "kinect@2"' in noisy and not (tmp_path / "run" / "eval").exists()
    assert main([*args, "--sensor-noise", "loud"]) == 2
    assert "--sensor-noise 'loud'" in capsys.readouterr().err


def test_a_clean_share_leaves_that_share_of_clips_as_rendered():
    sensor = parse_sensor("kinect@0-2,clean_share=0.5,holes=0.01")
    assert (sensor.clean_share, sensor.holes, sensor.level) == (0.5, 0.01, 2.0)
    rgb, depth = wall(1.5, size=16, frames=1)
    clean = [np.array_equal(sensor.apply(rgb, depth, 60.0, np.random.default_rng(i))[1], depth) for i in range(200)]
    assert 0.4 < np.mean(clean) < 0.6
