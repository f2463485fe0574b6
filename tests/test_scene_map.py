"""The scene map: geometry against the renderer's ground truth, the scatter by hand, memory, read-outs, losses."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from activescene.config import from_dict
from activescene.data.clips import ClipDataset, collate
from activescene.data.generate import render_scene
from activescene.data.read import read_scenes
from activescene.data.spec import InputSpec
from activescene.data.targets import (
    ego_from_world,
    odometry,
    pixel_depths,
    pixel_labels,
    view_poses,
)
from activescene.errors import ConfigError
from activescene.models import ModelConfig, build_model, last_step
from activescene.models.dense import labels_at, pose_loss
from activescene.models.geometry import (
    HEADING,
    HEIGHT,
    POSE_SIZE,
    POSITION,
    TILT,
    azimuth_of,
    camera_rays,
    cell_index,
    ego_points,
    ego_to_world,
    ring_pose,
    splat,
    track_poses,
    true_pose,
    turn_about_centre,
    world_to_ego,
)
from activescene.models.map_reader import MapView
from activescene.models.map_streams import MapEnumerate, focal_loss
from activescene.scene.world import EXTENDED
from conftest import tiny_dataset_config, tiny_model


def tiny_map(**kw) -> ModelConfig:
    """The tiny scene_map config with ``kw`` over it (``model.scene_map`` fields by their own names)."""
    return from_dict(ModelConfig, tiny_model(**{"encoder": "scene_map", **kw}))


@pytest.fixture(scope="module")
def record(tiny_data):
    return next(iter(read_scenes(tiny_data / "occluded" / "test")))


def test_lifted_pixels_land_on_their_objects(record):
    """With the true tilt and azimuth, every object's pixels lift to points on the object: heights within its
    0.2 m, room xy within its half-diagonal of its centre."""
    meta = record.meta
    size = record.rgb.shape[1]
    rays = camera_rays(size, 1, meta["camera"]["fov_deg"])
    checked = 0
    poses = true_pose(view_poses(meta, np.arange(len(meta["views"]))))
    for v in range(len(meta["views"])):
        depth = torch.from_numpy(record.depth[v][None].astype(np.float32))
        pose = poses[v]
        ego = ego_points(depth, rays, pose[TILT], pose[HEIGHT])[0]
        room = ego_to_world(ego[..., :2], pose)
        for obj in meta["objects"]:
            pixels = torch.from_numpy(record.mask[v] == obj["id"])
            if pixels.sum() < 3:
                continue
            z = ego[pixels][:, 2]
            assert z.min() > obj["position"][2] - 0.02 and z.max() < obj["position"][2] + 0.22
            dist = (room[pixels] - torch.tensor(obj["position"][:2])).norm(dim=-1)
            assert dist.max() < 0.1 * np.sqrt(2) + 0.02
            checked += 1
    assert checked > 5


def test_world_and_ego_frames_agree_with_the_scene_json(record):
    points = np.array([o["position"] for o in record.meta["objects"]])
    for view in record.meta["views"]:
        ego = ego_from_world(np.asarray(view["base_to_world"]), points)
        az = torch.tensor(np.radians(view["azimuth_deg"]), dtype=torch.float64)
        radius = record.meta["camera"]["radius"]
        pose = ring_pose(torch.stack([az.cos(), az.sin()]), torch.tensor(0.0, dtype=torch.float64), radius, 0.4)
        ours = world_to_ego(torch.from_numpy(points[:, :2]), pose)
        np.testing.assert_allclose(ours.numpy(), ego[:, :2], atol=1e-9)
        back = ego_to_world(ours, pose)
        np.testing.assert_allclose(back.numpy(), points[:, :2], atol=1e-9)


@pytest.mark.parametrize("rig", ["free", "path"])
def test_free_poses_place_the_ego_frame_as_the_scene_json_does(rig, ray_renderer):
    """Off the ring, the true pose (foot point, heading) maps the room to every view's ego frame exactly as its
    base_to_world does, and lifted pixels land on their objects with the view's own height and tilt."""
    config = tiny_dataset_config(48, 6)
    config = dataclasses.replace(
        config, scene=dataclasses.replace(config.scene, camera=dataclasses.replace(config.scene.camera, rig=rig))
    )
    _, meta, out = render_scene(config, 3, "occluded", "test", 0, ray_renderer)
    depth, mask = out.depth, out.mask
    points = np.array([o["position"] for o in meta["objects"]])
    poses = true_pose(view_poses(meta, np.arange(6))).double()
    for v, view in enumerate(meta["views"]):
        ego = ego_from_world(np.asarray(view["base_to_world"]), points)
        np.testing.assert_allclose(
            world_to_ego(torch.from_numpy(points[:, :2]), poses[v]).numpy(), ego[:, :2], atol=1e-6
        )
    rays = camera_rays(48, 1, meta["camera"]["fov_deg"])
    checked = 0
    for v in range(6):
        pose = poses[v].float()
        lifted = ego_points(torch.from_numpy(depth[v].astype(np.float32)), rays, pose[TILT], pose[HEIGHT])
        room = ego_to_world(lifted[..., :2], pose)
        for obj in meta["objects"]:
            pixels = torch.from_numpy(mask[v] == obj["id"])
            if pixels.sum() < 3:
                continue
            z = lifted[pixels][:, 2]
            assert z.min() > obj["position"][2] - 0.02 and z.max() < obj["position"][2] + 0.22
            assert (room[pixels] - torch.tensor(obj["position"][:2])).norm(dim=-1).max() < 0.1 * np.sqrt(2) + 0.02
            checked += 1
    assert checked > 3


def test_cell_index_and_splat_by_hand():
    # Two frames, 3 points each, a 2 x 2 grid with 2 levels: cell k's centre at k.
    cells = torch.tensor([[[0.2, 0.1], [0.9, 1.2], [2.0, 0.0]], [[1.0, 0.0], [0.0, 0.0], [0.3, -0.4]]])
    level = torch.tensor([[0, 1, 0], [1, 0, 0]])
    keep = torch.tensor([[True, True, True], [True, False, True]])
    index = cell_index(cells, level, keep, size=2, levels=2)
    # frame 0: (x 0, y 0, level 0) -> 0; (x 1, y 1, level 1) -> 4 + 3 = 7; x = 2 is outside -> -1.
    # frame 1: (x 1, y 0, level 1) -> 8 + 4 + 1 = 13; dropped -> -1; (x 0, y 0) -> 8.
    assert index.tolist() == [[0, 7, -1], [13, -1, 8]]
    values = torch.tensor([1.0, 2.0, 4.0, 8.0, 16.0, 32.0])[:, None]
    kept = index.flatten() >= 0
    sums, counts = splat(values[kept], index.flatten()[kept], 16)
    assert sums[:, 0].tolist() == [1, 0, 0, 0, 0, 0, 0, 2, 32, 0, 0, 0, 0, 8, 0, 0]
    assert counts.tolist() == [1, 0, 0, 0, 0, 0, 0, 1, 1, 0, 0, 0, 0, 1, 0, 0]


def test_pixel_labels_by_hand():
    meta = {"objects": [{"id": 1, "class": 17}, {"id": 3, "class": 4}]}
    mask = np.array([[0, 1, 3], [255, 0, 0]], np.uint8)
    depth = np.array([[2.0, 1.0, 1.0], [1.0, 0.0, 3.0]], np.float32)
    room, obstacle, sky = 35, 36, 37  # past the thesis's 35 classes
    assert pixel_labels(meta, mask, depth).tolist() == [[room, 17, 4], [obstacle, sky, room]]
    extended = {**meta, "world": EXTENDED.to_dict()}  # 56 classes: the background labels move past them
    assert pixel_labels(extended, mask, depth).tolist() == [[56, 17, 4], [57, 58, 56]]
    assert labels_at(torch.arange(16).view(4, 4), 2).tolist() == [[5, 7], [13, 15]]


def test_pose_loss_is_zero_at_the_truth_and_grows_with_the_error():
    truth = {
        "heading": torch.tensor([[0.3, 2.0]]),
        "camera_x": torch.tensor([[1.0, -0.5]]),
        "camera_y": torch.tensor([[0.2, 1.1]]),
        "camera_height": torch.tensor([[0.4, 0.3]]),
        "tilt": torch.tensor([[0.1, 0.1]]),
    }
    exact = true_pose(truth)
    assert pose_loss(exact, truth).item() == pytest.approx(0.0, abs=1e-6)
    assert pose_loss(exact, truth, full=True).item() == pytest.approx(0.0, abs=1e-6)
    off = true_pose(
        {
            **truth,
            "heading": truth["heading"] + 0.5,
            "tilt": truth["tilt"] + 0.2,
            "camera_x": truth["camera_x"] - 0.1,
            "camera_height": truth["camera_height"] + 0.05,
        }
    )
    assert pose_loss(off, truth).item() == pytest.approx(1 - np.cos(0.5) + 0.2, abs=1e-6)  # a ring model's terms
    assert pose_loss(off, truth, full=True).item() == pytest.approx(1 - np.cos(0.5) + 0.2 + 0.1 + 0.05, abs=1e-6)


def test_a_ring_pose_model_places_its_estimate_on_the_ring_and_a_free_one_anywhere():
    torch.manual_seed(0)
    ring = build_model(tiny_map()).encoder
    free = build_model(tiny_map(pose_model="free")).encoder
    context = torch.randn(5, ring.backbone.global_channels, 8, 8)
    frames = torch.rand(5, 4, 32, 32)
    pose = ring.pose_head(context, frames)
    torch.testing.assert_close(pose[:, POSITION].norm(dim=-1), torch.full((5,), 1.2))
    torch.testing.assert_close(pose[:, HEADING], -pose[:, POSITION] / 1.2)  # facing the centre
    assert torch.equal(pose[:, HEIGHT], torch.full((5,), 0.4))
    pose = free.pose_head(context * 50, frames)
    torch.testing.assert_close(pose[:, HEADING].norm(dim=-1), torch.ones(5))
    assert (pose[:, POSITION].abs() <= 2).all() and (pose[:, HEIGHT] >= -0.1).all() and (pose[:, HEIGHT] <= 0.9).all()
    assert (pose[:, TILT].abs() <= 0.5).all()
    assert pose[:, HEIGHT].std() > 0.01  # estimated, not given
    free_spec, ring_spec = tiny_map(pose_model="free").input_spec(), tiny_map().input_spec()
    assert (free_spec.rig, free_spec.radius, free_spec.fov_deg, free_spec.resolution) == (None, None, 90.0, 32)
    assert (ring_spec.rig, ring_spec.radius, ring_spec.mount_height) == ("ring", 1.2, 0.4)
    with pytest.raises(ConfigError, match="pose_model"):
        tiny_map(pose_model="sphere").validate()


def test_turning_about_the_centre_is_a_move_on_the_ring():
    az = torch.tensor([0.3, 2.0])
    pose = ring_pose(torch.stack([az.cos(), az.sin()], -1), torch.tensor([0.1, -0.1]), 1.2, 0.4)
    turned = turn_about_centre(pose, torch.tensor([0.0, 0.5]))
    torch.testing.assert_close(turned[:, 0], pose)
    moved = az + 0.5
    expected = ring_pose(torch.stack([moved.cos(), moved.sin()], -1), torch.tensor([0.1, -0.1]), 1.2, 0.4)
    torch.testing.assert_close(turned[:, 1], expected)
    torch.testing.assert_close(azimuth_of(turned[:, 1]), moved)


def test_map_embedding_layout_and_cells_unseen_keep_their_memory(tiny_data):
    torch.manual_seed(0)
    config = tiny_map()
    model = build_model(config).eval()
    G, L, D = config.scene_map.size, config.scene_map.levels, config.scene_map.cell_channels
    assert model.embedding_size == L * G * G * D + POSE_SIZE
    ds = ClipDataset(tiny_data / "occluded" / "test", length=3, max_objects=10, spec=InputSpec(resolution=32))
    frames = collate([ds[(0, 1)]])["frames"]
    blind = frames.clone()
    blind[:, 1:, 3] = 0.0  # no depth after the first frame: nothing lifts, nothing is seen
    with torch.no_grad():
        emb = model.embed(blind)
    grid = emb[..., :-POSE_SIZE]
    assert grid[0, 0].abs().sum() > 0
    assert torch.equal(grid[0, 1], grid[0, 0]) and torch.equal(grid[0, 2], grid[0, 0])


def test_the_view_depth_rides_in_the_embedding_and_the_pixel_stream_reads_each_pixels_surface(tiny_data):
    """model.scene_map.view_depth: the embedding is the map, the current frame's depth, the pose; every other
    stream answers as the model without it (same weights); the pixel stream reads back each queried pixel's true
    depth (at full resolution, up to the depth's 16-bit storage and float rounding)."""
    torch.manual_seed(0)
    plain = build_model(tiny_map()).eval()
    model = build_model(tiny_map(view_depth=32)).eval()
    own = model.state_dict()
    model.load_state_dict(
        {k: v for k, v in plain.state_dict().items() if k in own and own[k].shape == v.shape}, strict=False
    )
    assert model.embedding_size == plain.embedding_size + 32 * 32
    ds = ClipDataset(tiny_data / "occluded" / "test", length=3, max_objects=10, spec=InputSpec(resolution=32))
    batch = collate([ds[(0, 1)], ds[(1, 2)]])
    with torch.no_grad():
        emb, base = model.embed(batch["frames"]), plain.embed(batch["frames"])
        m = model.config.scene_map.map_numbers
        assert torch.equal(emb[..., :m], base[..., :m]) and torch.equal(emb[..., -POSE_SIZE:], base[..., -POSE_SIZE:])
        assert torch.equal(emb[..., m:-POSE_SIZE].view(2, 3, 32, 32), batch["frames"][:, :, 3])
        step = last_step(batch)
        view, base_view = model.read(emb[:, -1:]), plain.read(base[:, -1:])
        for name in ("position_to_class", "stacking", "enumerate"):
            a, b = model.streams[name](view, step), plain.streams[name](base_view, step)
            assert all(torch.equal(a[k], b[k]) for k in a), name
        pred = model.streams["pixel_to_class"](model.read(emb[:, -1:]), step)
    valid = step["pixel_valid"]
    assert valid.any()
    assert torch.allclose(pred["stop"][valid], step["pixel_depth"][valid], atol=2e-3)
    with pytest.raises(ConfigError, match="view_depth: 5 must divide the resolution"):
        tiny_map(view_depth=5).validate()


def test_enumerate_lists_the_peaks_of_the_detection_map_in_the_ego_frame():
    """One confident peak per object, built by hand: the listing gives their classes and ego positions."""
    config = tiny_map()
    stream = MapEnumerate(config)
    G, L = config.scene_map.size, config.scene_map.levels
    maps = torch.full((1, 1, L, stream.outputs, G, G), -8.0)
    maps[:, :, :, -2:] = 0.0  # no offsets: at the cell centres
    for level, gy, gx, color, shape, logit in ((0, 2, 5, 3, 1, 4.0), (1, 2, 5, 0, 4, 2.0), (0, 6, 1, 6, 2, -3.0)):
        maps[0, 0, level, 0, gy, gx] = logit
        maps[0, 0, level, 1 + color, gy, gx] = 5.0
        maps[0, 0, level, 1 + 7 + shape, gy, gx] = 5.0
    stream._maps = lambda view: maps  # the detection map, as built above
    az = torch.tensor(0.7)
    pose = ring_pose(torch.stack([az.cos(), az.sin()]), torch.tensor(0.0), 1.2, 0.4)[None, None]
    view = MapView(torch.zeros(1, 1, L, config.scene_map.reader_channels, G, G), pose)
    pred = stream(view, {})
    assert stream.listed(pred) == [[1 * 7 + 3, 4 * 7 + 0]]  # the third peak is below 0.5
    room = torch.tensor([[5.5, 2.5], [5.5, 2.5]]) / G * 2 - 1
    expected = world_to_ego(room * config.scene_map.extent, pose[0, 0])
    torch.testing.assert_close(pred["position"][0, 0, :2, :2], expected)
    assert pred["position"][0, 0, :2, 2].tolist() == pytest.approx([0.0, 0.2])


def test_focal_loss_prefers_confident_peaks_and_quiet_background():
    target = torch.zeros(1, 4, 4)
    target[0, 1, 2] = 1.0
    peaks = target > 0.5
    good = torch.full((1, 4, 4), -6.0)
    good[0, 1, 2] = 6.0
    bad = -good
    assert focal_loss(good, target, peaks).item() < 0.01 < focal_loss(bad, target, peaks).item()


def test_every_map_stream_learns_a_fixed_batch(tiny_data):
    """A few dozen updates on one batch lower every stream's loss and the dense losses."""
    torch.manual_seed(0)
    ds = ClipDataset(tiny_data / "clear" / "train", length=3, max_objects=10, spec=InputSpec(resolution=32))
    batch = collate([ds[(i, i)] for i in range(4)])
    model = build_model(tiny_map(dense_weight=1.0))
    opt = torch.optim.AdamW(model.parameters(), 3e-3)
    with torch.no_grad():
        first = {k: float(v) for k, v in model(batch).items()}
    for _ in range(40):
        losses = model(batch)
        opt.zero_grad()
        losses["loss"].backward()
        opt.step()
    with torch.no_grad():
        last = {k: float(v) for k, v in model(batch).items()}
    assert set(first) == {*model.streams, "seg", "pose", "loss"}
    for name in first:
        assert last[name] < first[name], name


def test_pixel_depths_by_hand():
    depth = np.arange(2 * 2 * 3, dtype=np.float32).reshape(2, 2, 3)  # T = 2 views of 2 x 3 pixels
    pixel = np.array([[[0.5 / 3, 0.25], [2.5 / 3, 0.75]], [[1.5 / 3, 0.75], [0.0, 0.0]]], np.float32)
    valid = np.array([[True, True], [True, False]])
    assert pixel_depths(depth, pixel, valid).tolist() == [[0.0, 5.0], [10.0, 0.0]]


def test_hidden_and_in_view_scores_split_the_position_to_class_accuracy(tiny_data):
    torch.manual_seed(0)
    ds = ClipDataset(tiny_data / "occluded" / "test", length=3, max_objects=10, spec=InputSpec(resolution=32))
    batch = collate([ds[(i, i)] for i in range(4)])
    model = build_model(tiny_map()).eval()
    scores = model.score(batch)
    num, den = scores["position_to_class"]
    in_num, in_den = scores["position_to_class/in_view"]
    hid_num, hid_den = scores["position_to_class/hidden"]
    assert torch.equal(in_num + hid_num, num) and torch.equal(in_den + hid_den, den)
    assert in_den.sum() == batch["pixel_valid"][:, -1].sum()


def test_a_pixel_ray_runs_where_the_camera_looks():
    """The image centre's ray with no tilt runs straight ahead at the camera's height; with a tilt t the point
    at planar depth d rises by d sin t."""
    from activescene.models.map_streams import MapPixelToClass

    stream = MapPixelToClass(tiny_map())
    view = MapView(torch.zeros(1, 1, 2, 8, 8, 8), ring_pose(torch.tensor([[[1.0, 0.0]]]), torch.zeros(1, 1), 1.2, 0.4))
    points = stream.ray_points(view, torch.tensor([[[[0.5, 0.5]]]]))[0, 0, 0]  # (K, 3)
    torch.testing.assert_close(points[:, 1], stream.depths)
    torch.testing.assert_close(points[:, [0, 2]], torch.tensor([0.0, 0.4]).expand(len(stream.depths), 2))
    view.pose[..., TILT] = 0.1
    points = stream.ray_points(view, torch.tensor([[[[0.5, 0.5]]]]))[0, 0, 0]
    torch.testing.assert_close(points[:, 2], 0.4 + stream.depths * np.sin(0.1), atol=1e-6, rtol=0)


def test_sampling_reads_each_level_and_blends_between_them():
    """Level 0 holds 1.0 everywhere, level 1 holds 3.0: a point at level 0 reads 1, at level 1 reads 3, half way
    reads 2, and below the floor or above the top the nearest level."""
    features = torch.stack([torch.ones(1, 4, 4), torch.full((1, 4, 4), 3.0)])[None, None]  # (1, 1, L=2, C=1, 4, 4)
    view = MapView(features, ring_pose(torch.tensor([[[1.0, 0.0]]]), torch.zeros(1, 1), 1.2, 0.4))
    grid = torch.zeros(1, 1, 5, 2)  # the map's centre
    level = torch.tensor([[[0.0, 1.0, 0.5, -3.0, 7.0]]])
    assert view.sample(grid, level)[0, 0, :, 0].tolist() == pytest.approx([1.0, 3.0, 2.0, 1.0, 3.0])


def test_class_attention_spans_every_cell_of_every_level():
    """With nothing on the map every token is alike: the attention is uniform, so its expected place is the map's
    centre and its expected level the middle one; the value holds a cell, the one below and the one above."""
    from activescene.models.map_streams import ClassAttention

    config = tiny_map()
    attend = ClassAttention(config)
    L, G, H = config.scene_map.levels, config.scene_map.size, config.scene_map.reader_channels
    assert attend.where.shape == (L * G * G, 3) and attend.where[:, 2].unique().tolist() == list(range(L))
    view = MapView(torch.zeros(2, 3, L, H, G, G), torch.zeros(2, 3, POSE_SIZE))
    value, where, level = attend(view, torch.zeros(2, 3, 4, 12))
    assert value.shape == (2, 3, 4, 3 * H)
    torch.testing.assert_close(where, torch.zeros(2, 3, 4, 2), atol=1e-6, rtol=0)
    torch.testing.assert_close(level, torch.full((2, 3, 4), (L - 1) / 2))


@pytest.mark.parametrize("rig", ["ring", "free", "path"])
def test_dead_reckoning_from_the_true_motion_retraces_every_rig(rig, ray_renderer):  # and the filter too
    """The motion a clip tells, chained from the first view's true pose, gives every later view's true pose; with
    its error, each component is off by a share of its own size."""
    config = tiny_dataset_config(32, 8)
    config = dataclasses.replace(
        config, scene=dataclasses.replace(config.scene, camera=dataclasses.replace(config.scene.camera, rig=rig))
    )
    _, meta, _ = render_scene(config, 5, "occluded", "test", 0, ray_renderer)
    views = np.array([0, 2, 3, 7, 5, 1])
    truth = true_pose(view_poses(meta, views)).double()
    motion = torch.from_numpy(odometry(meta, views)).double()
    assert torch.equal(motion[0], torch.zeros(3))
    placed = track_poses(truth[None], motion[None])[0]
    torch.testing.assert_close(placed, truth, atol=1e-5, rtol=0)
    # The Kalman filter with true estimates and the true motion stays on the truth; with estimates off by a
    # constant, it sits between the dead reckoning and them, nearer them for a long move than for a short one.
    torch.testing.assert_close(track_poses(truth[None], motion[None], 0.05, (5.0, 0.1))[0], truth, atol=1e-5, rtol=0)
    off = truth.clone()
    off[:, 2] += 0.3
    fused = track_poses(off[None], motion[None], 0.05, (5.0, 0.1))[0]
    pulled = (fused[1:, 2] - truth[1:, 2]) / 0.3  # 0: the dead reckoning from the first (off) estimate... 1: off
    assert ((pulled > -1e-4) & (pulled < 1 + 1e-4)).all()
    noisy = odometry(meta, views, np.random.default_rng(0), noise=0.05)
    error = np.abs(noisy - motion.numpy())
    assert (error <= 0.25 * np.abs(motion.numpy()) + 1e-7).all() and error.max() > 0  # 5 sigma at most
    assert np.array_equal(noisy, odometry(meta, views, np.random.default_rng(0), noise=0.05))


def perceived_one_by_one(model, record, clip):
    """The query API's scene after perceiving the clip's views of ``record`` one at a time, each with the clip's
    odometry: its embedding is what ``encode`` gives for the clip's last frame, if the two paths agree."""
    from activescene.query import Model

    scene = Model(model, "tiny").observe()
    for t, v in enumerate(clip["views"]):
        scene.perceive(record.rgb[v], record.depth[v], clip["odometry"][t])
    return scene


def test_an_odometry_model_places_frames_by_the_motion_and_the_query_api_agrees(tiny_data):
    from activescene.query import Model

    torch.manual_seed(0)
    model = build_model(tiny_map(odometry=True)).eval()
    ds = ClipDataset(tiny_data / "occluded" / "test", length=4, max_objects=10, spec=InputSpec(resolution=32))
    clip = ds[(1, 3)]
    batch = collate([clip])
    with pytest.raises(ConfigError, match="model.scene_map.odometry"):
        model.embed(batch["frames"])
    with torch.no_grad():
        emb = model.embed_batch(batch)
        _, aux = model.encoder.encode(batch["frames"], batch["odometry"])
    expected = track_poses(aux["pose"], batch["odometry"])
    torch.testing.assert_close(emb[0, :, -POSE_SIZE:], expected[0])
    assert not torch.allclose(emb[0, 1:, -POSE_SIZE:], aux["pose"][0, 1:])  # not the per-frame estimates
    record = ds.index.read(1)
    scene = perceived_one_by_one(model, record, clip)
    torch.testing.assert_close(torch.from_numpy(scene.embedding), emb[0, -1], atol=1e-5, rtol=1e-4)
    with pytest.raises(ConfigError, match="pass motion"):
        scene.perceive(record.rgb[0], record.depth[0])
    plain = Model(build_model(tiny_map()).eval(), "tiny").observe()
    with pytest.raises(ConfigError, match="takes no motion"):
        plain.perceive(record.rgb[0], record.depth[0], (0.0, 0.1, 0.0))
    with pytest.raises(ConfigError, match="odometry"):
        tiny_map(odometry=True, q_values=True, q_head="views").validate()


def test_the_pose_filter_leans_on_the_motion_for_short_moves_and_on_the_estimate_for_long_ones():
    """One frame after a perfectly known start: the estimate is 0.2 m off the dead-reckoned place. After a 2 cm
    move the filter keeps the dead reckoning; after a 2 m move (free poses), whose 5% error per axis (variance
    0.5 (0.05 x 2)^2 = 0.005) is half the estimate's (0.1^2), it goes a third of the way to the estimate."""
    from activescene.models.geometry import place_step

    start = ring_pose(torch.tensor([[1.0, 0.0]]), torch.zeros(1), 1.2, 0.4)  # at (1.2, 0) facing -x
    first = (start, torch.zeros(1, 2))  # a start known exactly
    for forward, expected in ((0.02, 0.5 * 0.001**2 / (0.5 * 0.001**2 + 0.01)), (2.0, 1 / 3)):
        motion = torch.tensor([[0.0, forward, 0.0]])
        reckoned = place_step(first, motion, start)[0]  # pure dead reckoning: the estimate is not read
        assert reckoned[0, 2].item() == pytest.approx(1.2 - forward)
        estimate = reckoned.clone()
        estimate[0, 3] += 0.2
        pose, variance = place_step(first, motion, estimate, 0.05, (5.0, 0.1))
        assert (pose[0, 3] / 0.2).item() == pytest.approx(expected, rel=1e-3)
        assert (variance >= 0).all() and variance[0, 1] < 0.1**2  # the update never makes it less sure
    with pytest.raises(ConfigError, match="pose_sigma"):
        tiny_map(pose_sigma=(5.0,)).validate()
    with pytest.raises(ConfigError, match="pose_sigma"):
        tiny_map(pose_sigma=(5.0, 0.1)).validate()  # without odometry


def test_bad_motion_and_the_wrong_rig_are_refused_in_one_line(tiny_data):
    from activescene.errors import DatasetError
    from activescene.query import Model

    torch.manual_seed(0)
    record = next(iter(read_scenes(tiny_data / "occluded" / "test")))
    scene = Model(build_model(tiny_map(odometry=True)).eval(), "tiny").observe()
    with pytest.raises(ConfigError, match="motion: expected three finite numbers"):
        scene.perceive(record.rgb[0], record.depth[0], motion="abc")  # checked even where it is not read
    scene.perceive(record.rgb[0], record.depth[0])
    for bad in ("abc", {"dx": 1}, (1j, 0, 0), [0.1, [0.2], 0.0], (np.nan, 0, 0), (True, False, True), (1, 2)):
        with pytest.raises(ConfigError, match="motion: expected"):
            scene.perceive(record.rgb[1], record.depth[1], motion=bad)
    with pytest.raises(ConfigError, match="motion: expected 2 rows"):
        scene.perceive(record.rgb[:2], record.depth[:2], motion=[None, (0, 0, 0)])
    free_meta = {**record.meta, "camera": {**record.meta["camera"], "rig": "free"}}
    ring = Model(build_model(tiny_map()).eval(), "tiny").observe()
    with pytest.raises(DatasetError, match="free rig, the model was built for the ring"):
        ring.perceive_record(dataclasses.replace(record, meta=free_meta), [0, 1])
    for bad in (
        {"encoder": "cnn", "pose_model": "free"},
        {"encoder": "cnn", "pose_sigma": (5.0, 0.1)},
        {"pose_model": "banana"},
    ):
        with pytest.raises(ConfigError, match="pose_model"):
            from_dict(ModelConfig, tiny_model(**bad)).validate()


def test_scan_matching_moves_a_displaced_frame_back_and_the_query_api_agrees(tiny_data):
    """A view seen again, displaced by 6 cm and 3 degrees, is moved back to within a grid step of where it was
    (and one not displaced stays); a view of another side of the room, which overlaps too little, is not moved;
    a clip's placement (``encode``) and the query API's, frame by frame, agree."""
    import math

    from activescene.models.geometry import camera_rays, depth_from_input, heading_of, true_pose
    from activescene.models.registration import ScanMatcher, _moved

    ds = ClipDataset(tiny_data / "occluded" / "test", length=4, max_objects=10, fixed_stride=3)
    batch = collate([ds[(i, 5)] for i in range(4)])
    pose, depth = true_pose(batch), depth_from_input(batch["frames"][:, :, 3], 0.2)
    matcher = ScanMatcher(4, camera_rays(32, 1, 90.0), stride=2)
    torch.testing.assert_close(matcher.refine(depth[:, 0], pose[:, 0]), pose[:, 0])  # the first: as it is
    torch.testing.assert_close(matcher.refine(depth[:, 0], pose[:, 0]), pose[:, 0], atol=0.011, rtol=0)
    shift = torch.tensor([[0.06, -0.04, math.radians(3.0)]]).expand(4, 3)
    moved = matcher.refine(depth[:, 0], _moved(pose[:, 0], shift[:, None])[:, 0])
    off = (moved[:, 2:4] - pose[:, 0, 2:4]).norm(dim=-1)
    turn = (heading_of(moved) - heading_of(pose[:, 0])).abs()
    assert (off < 0.02).all() and (turn < math.radians(1.0)).all(), (off, turn)
    opposite = _moved(pose[:, 1], shift[:, None])[:, 0]  # 180 degrees round the ring: other faces of everything
    torch.testing.assert_close(matcher.refine(depth[:, 1], opposite), opposite)

    torch.manual_seed(0)
    model = build_model(tiny_map(odometry=True, register=True)).eval()
    clips = ClipDataset(tiny_data / "occluded" / "test", length=4, max_objects=10, spec=model.config.input_spec())
    clip = clips[(1, 3)]
    with torch.no_grad():
        emb = model.embed_batch(collate([clip]))
        plain = build_model(tiny_map(odometry=True)).eval()
        plain.load_state_dict(model.state_dict())
        assert not torch.equal(emb, plain.embed_batch(collate([clip])))  # the matcher moved some frame
    record = clips.index.read(1)
    scene = perceived_one_by_one(model, record, clip)
    torch.testing.assert_close(torch.from_numpy(scene.embedding), emb[0, -1], atol=1e-5, rtol=1e-4)
    with pytest.raises(ConfigError, match="register"):
        tiny_map(register=True).validate()  # without odometry


def test_the_orientation_memory_keeps_the_map_as_it_was_and_turns_with_the_heading(tiny_data):
    """``scene_map.orientation`` keeps, beside the map, each cell's running mean of the frames' orientation pairs
    turned into the room frame: the map and the pose of a model fine-tuned with it are exactly as before; the
    memory's mean is the points' mean over frames; and the pairs written for one feature turn with the pose's
    heading by the heading times each period's turns."""
    from activescene.models.config import ORIENTATION_WIDTH
    from activescene.models.view_geometry import orientation_grid
    from activescene.models.yaw import YAW_PERIODS

    torch.manual_seed(0)
    plain = build_model(tiny_map()).eval()
    oriented = build_model(tiny_map(orientation=True, streams=("position_to_class", "yaw"))).eval()
    missing, _ = oriented.load_state_dict(plain.state_dict(), strict=False)
    assert {"encoder.orient.weight", "encoder.orient.bias"} <= set(missing)
    sm = oriented.config.scene_map
    assert oriented.embedding_size == plain.embedding_size + sm.levels * sm.size**2 * ORIENTATION_WIDTH
    ds = ClipDataset(tiny_data / "occluded" / "test", length=3, max_objects=10, spec=InputSpec(resolution=32))
    frames = collate([ds[(0, 1)]])["frames"]
    with torch.no_grad():
        a, b = plain.embed(frames), oriented.embed(frames)
    maps = sm.map_numbers
    assert torch.equal(a[..., :maps], b[..., :maps]) and torch.equal(a[..., -POSE_SIZE:], b[..., -POSE_SIZE:])
    memory = orientation_grid(oriented.config, b)  # (B, T, L, 7, G, G)
    points = torch.expm1(memory[0, :, :, -1])
    assert (points[1:] >= points[:-1] - 1e-3).all() and points[-1].sum() > 0  # points only accumulate
    # The running mean by hand: a cell with 2 points of mean pair p, then a frame of 3 points summing to q.
    enc = oriented.encoder
    D, E = enc.cell, sm.evidence_channels + 1
    p, q = torch.arange(6.0) / 10, torch.ones(6) * 0.9
    state = torch.cat([torch.zeros(1, D), p[None], torch.log1p(torch.tensor([[2.0]]))], -1)
    evidence = torch.cat([torch.zeros(1, E), q[None], torch.tensor([[3.0]])], -1)
    after = enc._update(state, evidence, torch.ones(1, 1))
    assert torch.allclose(after[0, D:-1], (2 * p + q) / 5) and torch.allclose(
        torch.expm1(after[0, -1]), torch.tensor(5.0)
    )
    encoder = oriented.encoder
    feats = torch.randn(1, encoder.orient.in_channels, 2, 2)
    kept = torch.ones(4, dtype=torch.bool)
    pose = torch.tensor([[1.0, 0.0, 0.0, 0.0, 0.4, 0.0]])  # heading along room +x
    turned = torch.tensor([[0.0, 1.0, 0.0, 0.0, 0.4, 0.0]])  # a quarter turn anticlockwise
    with torch.no_grad():
        a = encoder._room_orientation(feats, pose, kept).view(4, len(YAW_PERIODS), 2)
        b = encoder._room_orientation(feats, turned, kept).view(4, len(YAW_PERIODS), 2)
    for k, period in enumerate(YAW_PERIODS):
        angle = torch.tensor(2 * math.pi / period * math.pi / 2)  # the quarter turn, scaled to this period
        c, s = torch.cos(angle), torch.sin(angle)
        x, y = a[:, k, 0], a[:, k, 1]
        assert torch.allclose(b[:, k], torch.stack([c * x - s * y, s * x + c * y], -1), atol=1e-5)
