"""Clips: ego-frame targets by hand, trajectories, step-indexed batches, bad inputs."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil

import numpy as np
import pytest

from activescene.data.clips import (
    ClipDataset,
    UpdateBatchSampler,
    evaluation_dataset,
    evaluation_items,
    fixed_trajectory,
    trajectory,
)
from activescene.data.index import SceneIndex
from activescene.data.spec import InputSpec
from activescene.data.targets import NO_COLOR, clip_targets, ego_from_world
from activescene.errors import DatasetError
from activescene.scene import SceneConfig, sample_scene


def hand_scene() -> tuple[dict, np.ndarray]:
    """Two views; a red cube with a green cone on top, and a lone blue cylinder."""
    # View 0: foot at (1.2, 0, 0) looking at the origin: forward (-1, 0, 0), right = forward x up = (0, 1, 0).
    base0 = np.eye(4)
    base0[:3, 0], base0[:3, 1], base0[:3, 3] = [0, 1, 0], [-1, 0, 0], [1.2, 0, 0]
    # View 1: foot at (0, 1.2, 0): forward (0, -1, 0), right = (-1, 0, 0).
    base1 = np.eye(4)
    base1[:3, 0], base1[:3, 1], base1[:3, 3] = [-1, 0, 0], [0, -1, 0], [0, 1.2, 0]
    objects = [
        {"id": 1, "shape": "cube", "color": "red", "position": [0.3, 0.2, 0.0], "below": None, "above": 2, "yaw": 0.5},
        {
            "id": 2,
            "shape": "cone",
            "color": "green",
            "position": [0.3, 0.2, 0.2],
            "below": 1,
            "above": None,
            "yaw": 1.0,
        },
        {
            "id": 3,
            "shape": "cylinder",
            "color": "blue",
            "position": [-0.4, 0.0, 0.0],
            "below": None,
            "above": None,
            "yaw": 2.0,
        },
    ]
    meta = {
        "id": "hand",
        "objects": objects,
        "views": [{"base_to_world": base0.tolist()}, {"base_to_world": base1.tolist()}],
    }
    mask = np.zeros((2, 4, 4), np.uint8)
    mask[0, 1, 2] = 1  # the cube covers one pixel of view 0: row 1, column 2
    mask[1, 3, 0] = 3  # the cylinder one pixel of view 1
    return meta, mask


def test_ego_targets_equal_hand_computed_values():
    meta, mask = hand_scene()
    t = clip_targets(meta, mask, np.array([0, 1]), max_objects=4, rng=np.random.default_rng(0))
    assert t["valid"].tolist() == [True, True, True, False]
    assert t["color"][:3].tolist() == [0, 1, 2] and t["shape"][:3].tolist() == [0, 3, 4]
    assert t["stack"][:3].tolist() == [2, 1, 0]  # cube has one above, cone one below, cylinder alone
    assert t["neighbour_color"][:3].tolist() == [1, 0, NO_COLOR]
    assert t["neighbour_shape"][:3].tolist() == [3, 0, 5]  # 5: none (one past the thesis's five shapes)
    # View 0: ego x = world y, ego y = 1.2 - world x (distance towards the centre), z = z.
    assert np.allclose(t["position"][0, :3], [[0.2, 0.9, 0.0], [0.2, 0.9, 0.2], [0.0, 1.6, 0.0]])
    # View 1: ego x = -world x, ego y = 1.2 - world y.
    assert np.allclose(t["position"][1, :3], [[-0.3, 1.0, 0.0], [-0.3, 1.0, 0.2], [0.4, 1.2, 0.0]])
    assert t["pixel_valid"].tolist() == [[True, False, False, False], [False, False, True, False]]
    assert np.allclose(t["pixel"][0, 0], [2.5 / 4, 1.5 / 4]) and np.allclose(t["pixel"][1, 2], [0.5 / 4, 3.5 / 4])
    # Yaw in the ego frame: the world yaw less the angle of the ego x axis (view 0: world +y, 90 degrees; view 1:
    # world -x, 180 degrees); only the cube has a symmetry period (90 degrees), the cone and cylinder none.
    assert np.allclose(t["yaw"][:, 0], [0.5 - math.pi / 2, 0.5 - math.pi])
    assert np.allclose(t["yaw"][0, 2], 2.0 - math.pi / 2)
    assert np.allclose(t["yaw_period"], [math.pi / 2, 0, 0, 0])


def test_ego_frame_of_a_sampled_scene_matches_the_camera():
    scene = sample_scene(SceneConfig(), 0, "clear", "train", 0)
    base = scene.camera.base_to_world(5)
    cam = scene.camera.cam_to_world(5)
    # The camera stands 0.4 m above the ego origin, and looks along ego +y tilted by the scene's tilt.
    assert np.allclose(ego_from_world(base, cam[:3, 3][None]), [[0, 0, 0.4]])
    forward = ego_from_world(base, (cam[:3, 3] + cam[:3, 2])[None])[0] - [0, 0, 0.4]
    assert np.allclose(
        forward, [0, math.cos(math.radians(scene.camera.tilt_deg)), math.sin(math.radians(scene.camera.tilt_deg))]
    )


def test_too_many_objects_for_the_model_is_refused():
    meta, mask = hand_scene()
    with pytest.raises(DatasetError, match="3 objects, more than the model's max_objects=2"):
        clip_targets(meta, mask, np.array([0]), max_objects=2, rng=np.random.default_rng(0))


def test_trajectories():
    rng = np.random.default_rng(0)
    views = trajectory(36, 200, rng)
    assert views.min() >= 0 and views.max() < 36
    assert set(((np.diff(views) + 18) % 36 - 18).tolist()) == {-5, -2, -1, 0, 1, 2, 5}
    assert fixed_trajectory(36, 18, 30, 2).tolist() == [(30 + 2 * i) % 36 for i in range(18)]


def test_sweeps_keep_one_direction_per_clip_and_walks_do_not():
    def moves(kind, seed):
        return (np.diff(trajectory(36, 18, np.random.default_rng(seed), kind=kind)) + 18) % 36 - 18

    signs = []
    for seed in range(40):
        sweep = moves("sweep", seed)
        assert set(np.abs(sweep).tolist()) <= {0, 1, 2, 5}
        assert (sweep >= 0).all() or (sweep <= 0).all(), sweep
        signs.append(np.sign(sweep.sum()))
        walk = moves("walk", seed)
        assert np.array_equal(np.abs(walk), np.abs(sweep))  # the same sizes, drawn the same way
    assert set(signs) == {-1, 1}  # both directions occur
    assert not all((moves("walk", s) >= 0).all() or (moves("walk", s) <= 0).all() for s in range(40))
    with pytest.raises(ValueError, match="expected walk or sweep or lattice, got 'spiral'"):
        trajectory(36, 18, np.random.default_rng(0), kind="spiral")


def test_clip_dataset_follows_its_trajectory_kind(tiny_data):
    path = tiny_data / "clear" / "train"
    sweeps, walks = ClipDataset(path, length=12, trajectory="sweep"), ClipDataset(path, length=12)
    V = sweeps.index.read(0).rgb.shape[0]
    for seed in range(5):
        for ds, kind in ((sweeps, "sweep"), (walks, "walk")):
            expected = trajectory(V, 12, np.random.default_rng(seed), kind=kind)
            assert np.array_equal(ds[(0, seed)]["views"], expected), kind
    assert any(not np.array_equal(sweeps[(0, s)]["views"], walks[(0, s)]["views"]) for s in range(5))
    with pytest.raises(DatasetError, match="trajectory: expected walk or sweep"):
        ClipDataset(path, trajectory="spiral")


def test_step_batches_are_a_function_of_the_step_and_split_over_ranks():
    full = UpdateBatchSampler(100, 8, 10, seed=3)
    assert full.batch(7) == UpdateBatchSampler(100, 8, 10, seed=3, start=7).batch(7)
    assert list(UpdateBatchSampler(100, 8, 10, seed=3, start=4))[0] == full.batch(4)
    assert full.batch(1) != full.batch(2) and full.batch(1) != UpdateBatchSampler(100, 8, 10, seed=4).batch(1)
    ranks = [UpdateBatchSampler(100, 8, 10, seed=3, rank=r, world_size=2).batch(5) for r in (0, 1)]
    assert sorted(ranks[0] + ranks[1]) == sorted(full.batch(5)) and len(ranks[0]) == 4
    with pytest.raises(ValueError, match="divisible"):
        UpdateBatchSampler(100, 7, 10, seed=0, world_size=2)


def test_clips_are_pure_functions_of_their_key(tiny_data):
    ds = ClipDataset(tiny_data / "clear" / "train", length=5, max_objects=10)
    a, b = ds[(2, 99)], ds[(2, 99)]
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert a["frames"].shape == (5, 4, 32, 32) and a["frames"].dtype == np.float32
    assert a["frames"].min() >= 0.0 and a["frames"].max() <= 1.0
    assert not np.array_equal(a["views"], ds[(2, 100)]["views"])


def test_evaluation_clips_are_fixed(tiny_data):
    ds = evaluation_dataset(tiny_data / "occluded" / "test", 10, InputSpec(resolution=32))
    items = evaluation_items(len(ds))
    # Pinned: the protocol's clip seeds may never change, or every published table would move.
    assert items[:3] == [(0, 7896617691693857887), (1, 2918264622725855778), (2, 8597659618385908031)]
    assert evaluation_items(2, seed=5) == [(0, 6315739163131927091), (1, 8998383282213416150)]
    clip = ds[items[0]]
    assert len(clip["views"]) == 18 and set(np.diff(clip["views"]) % 6) == {2}


def test_wrong_resolution_is_refused(tiny_data):
    with pytest.raises(DatasetError, match="images 32 x 32, the model expects 64 x 64"):
        ClipDataset(tiny_data / "clear" / "train", spec=InputSpec(resolution=64))


def test_input_spec_names_every_difference_in_one_line(tiny_data, tmp_path):
    part = tiny_data / "clear" / "train"
    fits = InputSpec(resolution=32, fov_deg=90.0, rig="ring", radius=1.2, mount_height=0.4)
    fits.check_part(part)
    wrong = dataclasses.replace(fits, resolution=64, fov_deg=60.0, radius=1.0)
    with pytest.raises(DatasetError) as refused:
        ClipDataset(part, spec=wrong)
    message = str(refused.value)
    assert "\n" not in message and message.startswith(f"{part}: the data do not fit the model's input")
    for phrase in (
        "images 32 x 32, the model expects 64 x 64 (model.resolution)",
        "fov_deg 90, the model was built for 60 (model.fov_deg)",
        "radius 1.2, the model was built for 1 (model.scene_map.ring_radius)",
    ):
        assert phrase in message
    assert "mount_height" not in message  # only what differs
    # A part is checked against its manifest (what the generator was told), not scene by scene.
    copy = tmp_path / "part"
    shutil.copytree(part, copy)
    manifest = json.loads((copy / "manifest.json").read_text())
    manifest["config"]["scene"]["camera"]["fov_deg"] = 45.0
    (copy / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(DatasetError, match="fov_deg 45, the model was built for 90"):
        fits.check_part(copy)
    manifest["config"] = None  # a manifest that records no cameras: the first scene's are checked
    (copy / "manifest.json").write_text(json.dumps(manifest))
    fits.check_part(copy, lambda: SceneIndex(part).read(0))
    with pytest.raises(DatasetError, match="fov_deg 90, the model was built for 60"):
        wrong.check_part(copy, lambda: SceneIndex(part).read(0))
    # Off the ring only the rig is named, and a spec without a rig takes any.
    free = {"width": 32, "height": 32, "fov_deg": 90.0, "rig": "free", "radius": 1.3, "mount_height": 0.5}
    assert fits.differences(free) == [
        "a free rig, the model was built for the ring (model.scene_map.pose_model: free reads any rig; docs/world.md)"
    ]
    assert dataclasses.replace(fits, rig=None, radius=None, mount_height=None).differences(free) == []
    with pytest.raises(DatasetError, match="odometry_noise"):
        ClipDataset(part, spec=InputSpec(odometry_noise=1.5))
