"""The scene map: geometry against the renderer's ground truth, the scatter by hand, memory, read-outs, losses."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from activescene.config import from_dict
from activescene.data.clips import (
    SEG_OBSTACLE,
    SEG_ROOM,
    SEG_SKY,
    ClipDataset,
    collate,
    ego_from_world,
    pixel_depths,
    pixel_labels,
)
from activescene.data.read import read_scenes
from activescene.models import ModelConfig, build_model
from activescene.models.dense import labels_at, pose_loss
from activescene.models.geometry import camera_rays, cell_index, ego_points, ego_to_world, splat, world_to_ego
from activescene.models.map_streams import MapEnumerate, MapView, focal_loss
from conftest import TINY_MODEL


def tiny_map(**kw) -> ModelConfig:
    return from_dict(ModelConfig, {**TINY_MODEL, "encoder": "scene_map", **kw})


@pytest.fixture(scope="module")
def record(tiny_data):
    return next(iter(read_scenes(tiny_data / "occluded" / "test")))


def test_lifted_pixels_land_on_their_objects(record):
    """With the true tilt and azimuth, every object's pixels lift to points on the object: heights within its
    0.2 m, room xy within its half-diagonal of its centre."""
    meta = record.meta
    size = record.rgb.shape[1]
    rays = camera_rays(size, 1, meta["camera"]["fov_deg"])
    tilt = torch.tensor([np.radians(meta["camera"]["tilt_deg"])], dtype=torch.float32)
    checked = 0
    for v, view in enumerate(meta["views"]):
        depth = torch.from_numpy(record.depth[v][None].astype(np.float32))
        ego = ego_points(depth, rays, tilt[:, None, None], meta["camera"]["mount_height"])[0]
        az = np.radians(view["azimuth_deg"])
        pose = torch.tensor([np.cos(az), np.sin(az)], dtype=torch.float32)
        room = ego_to_world(ego[..., :2], pose, meta["camera"]["radius"])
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
        az = np.radians(view["azimuth_deg"])
        pose = torch.tensor([np.cos(az), np.sin(az)], dtype=torch.float64)
        ours = world_to_ego(torch.from_numpy(points[:, :2]), pose, record.meta["camera"]["radius"])
        np.testing.assert_allclose(ours.numpy(), ego[:, :2], atol=1e-9)
        back = ego_to_world(ours, pose, record.meta["camera"]["radius"])
        np.testing.assert_allclose(back.numpy(), points[:, :2], atol=1e-9)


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
    assert pixel_labels(meta, mask, depth).tolist() == [[SEG_ROOM, 17, 4], [SEG_OBSTACLE, SEG_SKY, SEG_ROOM]]
    assert labels_at(torch.arange(16).view(4, 4), 2).tolist() == [[5, 7], [13, 15]]


def test_pose_loss_is_zero_at_the_truth_and_grows_with_the_error():
    azimuth = torch.tensor([[0.3, 2.0]])
    tilt = torch.tensor([0.1])
    exact = torch.stack([torch.cos(azimuth), torch.sin(azimuth), torch.full_like(azimuth, 0.1)], -1)
    assert pose_loss(exact, azimuth, tilt).item() == pytest.approx(0.0, abs=1e-6)
    off = torch.stack([torch.cos(azimuth + 0.5), torch.sin(azimuth + 0.5), torch.full_like(azimuth, 0.3)], -1)
    assert pose_loss(off, azimuth, tilt).item() == pytest.approx(1 - np.cos(0.5) + 0.2, abs=1e-6)


def test_map_embedding_layout_and_cells_unseen_keep_their_memory(tiny_data):
    torch.manual_seed(0)
    config = tiny_map()
    model = build_model(config).eval()
    G, L, D = config.map_size, config.map_levels, config.map_cell_channels
    assert model.embedding_size == L * G * G * D + 3
    ds = ClipDataset(tiny_data / "occluded" / "test", length=3, max_objects=10, resolution=32)
    frames = collate([ds[(0, 1)]])["frames"]
    blind = frames.clone()
    blind[:, 1:, 3] = 0.0  # no depth after the first frame: nothing lifts, nothing is seen
    with torch.no_grad():
        emb = model.embed(blind)
    grid = emb[..., :-3]
    assert grid[0, 0].abs().sum() > 0
    assert torch.equal(grid[0, 1], grid[0, 0]) and torch.equal(grid[0, 2], grid[0, 0])


def test_enumerate_lists_the_peaks_of_the_detection_map_in_the_ego_frame():
    """One confident peak per object, built by hand: the listing gives their classes and ego positions."""
    config = tiny_map()
    stream = MapEnumerate(config)
    G, L = config.map_size, config.map_levels
    maps = torch.full((1, 1, L, stream.outputs, G, G), -8.0)
    maps[:, :, :, -2:] = 0.0  # no offsets: at the cell centres
    for level, gy, gx, color, shape, logit in ((0, 2, 5, 3, 1, 4.0), (1, 2, 5, 0, 4, 2.0), (0, 6, 1, 6, 2, -3.0)):
        maps[0, 0, level, 0, gy, gx] = logit
        maps[0, 0, level, 1 + color, gy, gx] = 5.0
        maps[0, 0, level, 1 + 7 + shape, gy, gx] = 5.0
    stream._maps = lambda view: maps  # the detection map, as built above
    az = 0.7
    pose = torch.tensor([[[np.cos(az), np.sin(az)]]], dtype=torch.float32)
    view = MapView(torch.zeros(1, 1, L, config.map_reader_channels, G, G), pose, torch.zeros(1, 1))
    pred = stream(view, {})
    assert stream.listed(pred) == [[1 * 7 + 3, 4 * 7 + 0]]  # the third peak is below 0.5
    room = torch.tensor([[5.5, 2.5], [5.5, 2.5]]) / G * 2 - 1
    expected = world_to_ego(room * config.map_extent, pose[0, 0], config.ring_radius)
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
    ds = ClipDataset(tiny_data / "clear" / "train", length=3, max_objects=10, resolution=32)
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
    ds = ClipDataset(tiny_data / "occluded" / "test", length=3, max_objects=10, resolution=32)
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
    view = MapView(torch.zeros(1, 1, 2, 8, 8, 8), torch.tensor([[[1.0, 0.0]]]), torch.zeros(1, 1))
    points = stream.ray_points(view, torch.tensor([[[[0.5, 0.5]]]]))[0, 0, 0]  # (K, 3)
    torch.testing.assert_close(points[:, 1], stream.depths)
    torch.testing.assert_close(points[:, [0, 2]], torch.tensor([0.0, 0.4]).expand(len(stream.depths), 2))
    view.tilt[:] = 0.1
    points = stream.ray_points(view, torch.tensor([[[[0.5, 0.5]]]]))[0, 0, 0]
    torch.testing.assert_close(points[:, 2], 0.4 + stream.depths * np.sin(0.1), atol=1e-6, rtol=0)


def test_sampling_reads_each_level_and_blends_between_them():
    """Level 0 holds 1.0 everywhere, level 1 holds 3.0: a point at level 0 reads 1, at level 1 reads 3, half way
    reads 2, and below the floor or above the top the nearest level."""
    features = torch.stack([torch.ones(1, 4, 4), torch.full((1, 4, 4), 3.0)])[None, None]  # (1, 1, L=2, C=1, 4, 4)
    view = MapView(features, torch.tensor([[[1.0, 0.0]]]), torch.zeros(1, 1))
    grid = torch.zeros(1, 1, 5, 2)  # the map's centre
    level = torch.tensor([[[0.0, 1.0, 0.5, -3.0, 7.0]]])
    assert view.sample(grid, level)[0, 0, :, 0].tolist() == pytest.approx([1.0, 3.0, 2.0, 1.0, 3.0])


def test_class_attention_spans_every_cell_of_every_level():
    """With nothing on the map every token is alike: the attention is uniform, so its expected place is the map's
    centre and its expected level the middle one; the value holds a cell, the one below and the one above."""
    from activescene.models.map_streams import ClassAttention

    config = tiny_map()
    attend = ClassAttention(config)
    L, G, H = config.map_levels, config.map_size, config.map_reader_channels
    assert attend.where.shape == (L * G * G, 3) and attend.where[:, 2].unique().tolist() == list(range(L))
    view = MapView(torch.zeros(2, 3, L, H, G, G), torch.zeros(2, 3, 2), torch.zeros(2, 3))
    value, where, level = attend(view, torch.zeros(2, 3, 4, 12))
    assert value.shape == (2, 3, 4, 3 * H)
    torch.testing.assert_close(where, torch.zeros(2, 3, 4, 2), atol=1e-6, rtol=0)
    torch.testing.assert_close(level, torch.full((2, 3, 4), (L - 1) / 2))
