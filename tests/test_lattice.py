"""The cluttered split, the pose lattice and its moves, the seek and census tasks, the planners and the gate."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from activescene.active.explore import FREE, OCCUPIED, UNKNOWN, RayTable, colour_labels, information_gain
from activescene.active.lattice import paths, sequences
from activescene.active.tasks import (
    PRESENT_SHARE,
    Recognition,
    SeekEpisode,
    census_recall,
    seek_episodes,
    seek_success,
    spl,
)
from activescene.errors import ConfigError
from activescene.evaluate.gate import gate
from activescene.render import view_annotations
from activescene.scene import sample_scene
from activescene.scene.config import CameraConfig, ClutterConfig, SceneConfig
from activescene.scene.lattice import LATTICE_MOVES, move_distances, move_table
from activescene.scene.sample import polygon_distance
from activescene.scene.types import Scene, rectangle_corners
from activescene.scene.world import COLORS, OBJECT_SIZE

LATTICE = CameraConfig(width=32, height=32, rig="lattice", views=128)
CLUTTER = SceneConfig(camera=LATTICE)
SMALL = CameraConfig(width=32, height=32, rig="lattice", lattice_points=2, lattice_headings=4, views=16)


def test_lattice_poses_and_moves_by_hand():
    scene = sample_scene(CLUTTER, 0, "cluttered", "val", 0)
    poses = scene.camera.view_poses()
    assert poses.shape == (128, 5) and np.allclose(poses[:, 2], 0.4) and np.allclose(poses[:, 4], 0.0)
    assert np.allclose(poses[0], [-1.5, -1.5, 0.4, 0.0, 0.0]) and np.allclose(poses[9, :4], [-0.5, -1.5, 0.4, 45.0])
    table = move_table(LATTICE)
    m = {name: k for k, name in enumerate(LATTICE_MOVES)}
    # View 0: the -x, -y corner facing +x. Forward is the next foot point along x, left is +y, back and right
    # leave the grid (the robot stays), turns change the heading only.
    assert table[0, m["forward"]] == 8 and table[0, m["left"]] == 32
    assert table[0, m["back"]] == 0 and table[0, m["right"]] == 0 and table[0, m["stay"]] == 0
    assert table[0, m["turn_left"]] == 1 and table[0, m["turn_right"]] == 7
    assert table[1, m["forward"]] == 5 * 8 + 1  # facing 45 degrees: a diagonal step, the heading kept
    # Every move is undone by its opposite where it is not blocked, so distances are symmetric.
    dist = move_distances(table)
    assert (dist >= 0).all() and (dist == dist.T).all() and (np.diag(dist) == 0).all()
    assert dist[0, 4] == 4 and dist[0, 8] == 1  # a half turn is four turns of 45 degrees; one step forward


def test_cluttered_sampler_invariants():
    clutter = ClutterConfig()
    feet = LATTICE.lattice_feet()
    for index in range(30):
        scene = sample_scene(CLUTTER, 3, "cluttered", "train", index)
        assert scene.obstacle is None and clutter.occluders[0] <= len(scene.occluders) <= clutter.occluders[1]
        assert clutter.objects[0] <= len(scene.objects) <= clutter.objects[1]
        assert len({o.color for o in scene.objects}) <= clutter.colours
        assert len({o.shape for o in scene.objects}) <= clutter.shapes
        assert len({(o.shape, o.color) for o in scene.objects}) == len(scene.objects)
        for box in scene.occluders:
            assert clutter.occluder_length[0] <= box.size[0] <= clutter.occluder_length[1]
            assert clutter.occluder_height[0] <= box.size[2] <= clutter.occluder_height[1]
        for obj in scene.objects:
            if obj.below is None:
                assert max(abs(obj.position[0]), abs(obj.position[1])) <= clutter.area
                assert np.hypot(*(feet - obj.position[:2]).T).min() >= clutter.camera_clearance
                square = rectangle_corners(obj.position[:2], OBJECT_SIZE, OBJECT_SIZE, obj.yaw)
                assert all(
                    polygon_distance(square, b.footprint()) >= CLUTTER.obstacle_clearance - 1e-9
                    for b in scene.occluders
                )
        again = Scene.from_dict(json.loads(json.dumps(scene.to_dict())))
        assert again == scene
    assert sample_scene(CLUTTER, 3, "cluttered", "train", 4) == sample_scene(CLUTTER, 3, "cluttered", "train", 4)


@pytest.mark.parametrize(
    "split, rig, digest",
    [
        ("clear", "ring", "05e10f6e9510e724"),
        ("clear", "free", "8ea1ce952a27817f"),
        ("occluded", "ring", "df01aae0a5dab5ba"),
        ("occluded", "free", "7e4ada4312af4a4c"),
    ],
)
def test_the_thesis_splits_draw_as_before(split, rig, digest):
    """Adding a split and a rig moved no draw of the others: these digests of a scene's JSON (without the
    generator's record of its config) were taken from the code before the cluttered split existed."""
    import hashlib

    config = SceneConfig(camera=CameraConfig(width=32, height=32, views=4, rig=rig))
    data = sample_scene(config, 0, split, "test", 5).to_dict()
    data.pop("generator")
    assert "occluders" not in data
    assert hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16] == digest


def test_split_and_rig_go_together():
    with pytest.raises(ConfigError, match="cluttered split is seen from the lattice"):
        sample_scene(SceneConfig(camera=CameraConfig(width=32, height=32, views=4)), 0, "cluttered", "val", 0)
    with pytest.raises(ConfigError, match="lattice only sees cluttered"):
        sample_scene(CLUTTER, 0, "occluded", "val", 0)
    with pytest.raises(ConfigError, match="has 128 views, got 36"):
        CameraConfig(rig="lattice").validate()
    with pytest.raises(ConfigError, match="multiple of 4"):
        CameraConfig(rig="lattice", lattice_headings=6, views=96).validate()
    with pytest.raises(ConfigError, match="colours x shapes"):
        SceneConfig(clutter=ClutterConfig(colours=2, shapes=2)).validate()
    # A class up to three times leaves room for three times the objects, read from a file as built in Python.
    from activescene.config import from_dict

    many = {"max_per_class": 3, "clutter": {"objects": [14, 20]}}
    assert from_dict(SceneConfig, many).clutter.objects == (14, 20)
    with pytest.raises(ConfigError, match=r"colours x shapes x scene.max_per_class \(24\)"):
        from_dict(SceneConfig, {"max_per_class": 2, "clutter": {"objects": [14, 30]}})


def test_cluttered_renders_agree_and_annotate(gl_renderer, ray_renderer):
    config = dataclasses.replace(CLUTTER, camera=SMALL)
    scene = sample_scene(config, 1, "cluttered", "val", 2)
    gl, ray = gl_renderer.render(scene), ray_renderer.render(scene)
    both = (gl.depth > 0) & (ray.depth > 0)
    assert np.abs(gl.depth - ray.depth)[both].mean() <= 1e-3
    assert (gl.mask == ray.mask).mean() >= 0.99 and (gl.mask == 255).any()
    views = view_annotations(scene, gl)
    assert all(v["heading_deg"] in (0.0, 90.0, 180.0, 270.0) for v in views)
    for v, view in enumerate(views):
        for obj in view["objects"]:
            assert obj["pixels"] == int((gl.mask[v] == obj["id"]).sum())


def _meta(pixels, shape="cube", yaw=0.0, feet=((0.0, 0.0), (1.0, 1.0))):
    """A scene JSON of one object at (1, 0) seen by views standing on ``feet`` with these pixel counts."""
    views = []
    for (x, y), p in zip(feet, pixels, strict=True):
        pose = np.eye(4)
        pose[:2, 3] = (x, y)
        views.append({"cam_to_world": pose.tolist(), "objects": [{"id": 1, "pixels": p}]})
    return {"objects": [{"shape": shape, "yaw": yaw, "position": [1.0, 0.0, 0.0], "class": 0}], "views": views}


def test_recognition_rule_by_hand():
    rule = Recognition(min_pixels=30, hollow_axis_deg=30.0)
    assert rule.table(_meta([30, 29]))[:, 0].tolist() == [True, False]
    # A hollow cube whose open axis points along x: from (0, 0) the view looks along it, from (1, 1) across it.
    assert rule.table(_meta([50, 50], "hollow_cube", yaw=0.0))[:, 0].tolist() == [True, False]
    assert rule.table(_meta([50, 50], "hollow_cube", yaw=np.pi / 2))[:, 0].tolist() == [False, True]


def test_seek_success_census_recall_and_spl_by_hand():
    rec = np.array([[0, 0], [1, 0], [0, 1], [1, 1]], bool)  # 4 views, 2 objects
    present = SeekEpisode(scene=0, start=0, shape="cube", colour="red", target=1)
    absent = SeekEpisode(scene=0, start=0, shape="cube", colour="blue", target=None)
    assert seek_success(rec, present, [0, 1, 2, 0]).tolist() == [0, 0, 1, 1]
    assert seek_success(rec, absent, [0, 1]).tolist() == [1, 1]
    assert census_recall(rec, [0, 1, 2]).tolist() == [0.0, 0.5, 1.0]
    distances = np.array([[0, 1, 1, 2], [1, 0, 2, 1], [1, 2, 0, 1], [2, 1, 1, 0]])
    # Views 0 -> 1 -> 2 -> 3: target first recognised at frame 3 after 2 moves; the shortest way was 1 move.
    assert spl(present, rec, distances, [0, 1, 2, 3], [1, 2, 3]) == pytest.approx(0.5)
    assert spl(present, rec, distances, [0, 0, 0, 0], [0, 0, 0]) == 0.0
    assert spl(absent, rec, distances, [0, 0], [0]) == 1.0


def test_seek_queries_are_balanced_per_class():
    metas = []
    rng = np.random.default_rng(0)
    for _ in range(60):
        classes = rng.choice(12, size=int(rng.integers(3, 7)), replace=False)  # a palette of 12 classes
        metas.append({"objects": [{"class": int(c)} for c in classes], "views": [{}] * 16})
    episodes = seek_episodes(metas, 3000, seed=1)
    present = np.array([e.present for e in episodes])
    assert abs(present.mean() - PRESENT_SHARE) < 0.01
    from activescene.scene.world import class_index

    share = {}
    for e in episodes:
        c = class_index(e.shape, e.colour)
        if e.target is None:
            assert c not in {o["class"] for o in metas[e.scene]["objects"]}
        else:
            assert metas[e.scene]["objects"][e.target]["class"] == c
        share.setdefault(c, []).append(e.present)
    for c, values in share.items():  # every class is present in about the same share of its episodes
        assert abs(np.mean(values) - PRESENT_SHARE) < 0.06, (c, np.mean(values), len(values))


def test_colour_labels_follow_the_palette():
    from activescene.render.base import linear_to_srgb
    from activescene.scene.world import COLOR_RGB

    for name in COLORS:
        for shade in (0.35, 1.0):  # shading scales brightness, not hue
            linear = np.asarray(COLOR_RGB[name]) * (shade if name not in ("white", "grey") else 1.0)
            rgb = np.rint(linear_to_srgb(linear) * 255).astype(np.uint8)
            assert COLORS[int(colour_labels(rgb[None])[0])] == name, (name, shade)


def _flat_meta(V=4):
    cam = {"width": 32, "height": 32, "fov_deg": 90.0, "poses": [[0.0, 0.0, 0.4, 90.0 * k, 0.0] for k in range(V)]}
    return {"camera": cam, "views": [{"cam_to_world": np.eye(4).tolist()} for _ in range(V)]}


def test_scans_and_occupancy_by_hand():
    rays = RayTable.build(_flat_meta(), columns=8)
    # A wall 2 m ahead of view 0, seen in every pixel above the horizon... and the floor below it.
    depth = np.zeros((4, 32, 32), np.float32)
    depth[0] = 2.0
    rows = np.arange(32) + 0.5 - 16
    floor = rows > 0
    depth[0][floor] = np.minimum(0.4 / (rows[floor] / 16.0), 2.0)[:, None]
    scans = rays.scans(depth)
    centre = np.sqrt(1 + (((rays.columns + 0.5) - 16) / 16.0) ** 2) * 2.0
    assert np.allclose(scans[0], centre, atol=1e-5) and np.isinf(scans[1:]).all()
    grid = np.zeros(rays.grid**2, np.int8)
    rays.observe(grid, 0, scans[0])
    cells = rays.cells[0, 3]  # one ray's cells, a sample every 5 cm
    hit = int(np.ceil(scans[0, 3] / 0.05)) - 1
    assert grid[cells[19]] == FREE and grid[cells[hit]] == OCCUPIED and grid[cells[69]] == UNKNOWN
    # Looking again where everything is known gains nothing; looking the other way gains unknown cells.
    assert information_gain(rays, grid, 0) < information_gain(rays, grid, 2)


@pytest.fixture(scope="module")
def small_lattice_part(tmp_path_factory):
    """Three cluttered val scenes on the small lattice (2 x 2 foot points, 4 headings)."""
    from activescene.data.config import DatasetConfig
    from activescene.data.generate import generate

    root = tmp_path_factory.mktemp("lattice")
    config = DatasetConfig(scene=dataclasses.replace(CLUTTER, camera=SMALL), scenes_per_shard=3)
    generate(root, "cluttered", "val", 3, config, 0, progress=False)
    return root / "cluttered" / "val"


def test_gate_oracle_bounds_every_baseline(small_lattice_part):
    part = small_lattice_part
    for task in ("seek", "census"):
        result = gate(part, task, episodes=12, frames=3, recognition=Recognition(min_pixels=5))
        oracle = np.array(result["policies"]["oracle"]["mean"])
        for name, p in result["policies"].items():
            # The oracle tries every sequence, so it is at least as good as any policy in every episode.
            assert (np.array(p["mean"]) <= oracle + 1e-9).all(), name
            assert p["mean"][0] == pytest.approx(oracle[0])  # the first frame is the start view for everyone
        assert set(result["policies"]) >= {"oracle", "open-loop", "random", "frontier", "info-gain"}
    assert "query" in gate(part, "seek", episodes=4, frames=2)["policies"]


def test_sequences_and_paths():
    seqs = sequences(3)
    assert seqs.shape == (49, 2) and len({tuple(s) for s in seqs}) == 49
    table = move_table(SMALL)
    p = paths(table, 0, seqs)
    assert (p[:, 0] == 0).all() and (p[:, 1] == table[0, seqs[:, 0]]).all()


def test_gate_command_writes_its_tables_and_refuses_a_ring_part(small_lattice_part, tmp_path, capsys):
    from activescene.cli import main

    out = tmp_path / "gate"
    code = main(
        [
            "gate",
            "--data",
            str(small_lattice_part),
            "--task",
            "census",
            "--episodes",
            "6",
            "--frames",
            "2",
            "--min-pixels",
            "5",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    result = json.loads((out / "gate-census-2.json").read_text())
    assert code == (0 if result["passed"] else 1)
    assert result["episodes"] == 6 and len(result["policies"]["oracle"]["low"]) == 2
    assert (out / "gate-census-2.md").read_text().startswith("census on ")
    assert (out / "gate-census-2.png").read_bytes()[:4] == b"\x89PNG"
    from activescene.data.config import DatasetConfig
    from activescene.data.generate import generate

    ring = tmp_path / "ring"
    cam = CameraConfig(width=16, height=16, views=4)
    generate(ring, "clear", "val", 1, DatasetConfig(scene=SceneConfig(camera=cam)), 0, progress=False)
    capsys.readouterr()
    assert main(["gate", "--data", str(ring / "clear" / "val"), "--task", "seek", "--out", str(out)]) == 2
    assert "moves on the lattice need a lattice rig" in capsys.readouterr().err


def test_training_clips_walk_the_lattice(small_lattice_part, tiny_data):
    """trajectory lattice: every step of a clip is one of the lattice's moves (never stay), the clip is a pure
    function of its seed, and a ring part is refused with the scene named."""
    from activescene.data.clips import ClipDataset
    from activescene.errors import DatasetError

    ds = ClipDataset(small_lattice_part, length=6, trajectory="lattice")
    table = move_table(SMALL)
    for seed in range(5):
        views = ds[(seed % 3, seed)]["views"]
        for a, b in zip(views[:-1], views[1:], strict=True):
            assert b in table[a, 1:]  # a move (a step off the grid stays put: b == a is then allowed)
        assert (ds[(seed % 3, seed)]["views"] == views).all()
    from activescene.data.clips import evaluation_dataset

    views = evaluation_dataset(small_lattice_part, 10)[(0, 7)]["views"]  # the evaluation's clips walk it too
    assert len(views) == 18 and all(b in table[a] for a, b in zip(views[:-1], views[1:], strict=True))
    with pytest.raises(DatasetError, match="trajectory lattice: scene clear-train-000000: moves on the lattice"):
        ClipDataset(tiny_data / "clear" / "train", length=3, trajectory="lattice")[(0, 0)]


class _Seen:
    """A stand-in for the query API's scene watching views 0, 1, 2, ...: it 'finds' objects from its second frame
    on, at their true positions (``offset`` metres off along the room's x) in the latest view's ego frame, and
    lists every object it was told about."""

    def __init__(self, meta, offset):
        self.meta, self.frames, self.offset = meta, 0, offset

    def perceive(self, rgb, depth, motion=None):
        self.frames += 1

    def position_of(self, shape, colour):
        from activescene.query import SceneObject

        for o in self.meta["objects"]:
            if (o["shape"], o["color"]) == (shape, colour) and self.frames >= 2:
                base = np.asarray(self.meta["views"][self.frames - 1]["base_to_world"])
                room = np.asarray(o["position"]) + [self.offset, 0.0, 0.0]
                ego = base[:3, :3].T @ (room - base[:3, 3])
                return SceneObject(shape, colour, o["class"], tuple(ego), 1.0)
        return None

    def objects(self):
        from activescene.query import SceneObject

        return [
            SceneObject(o["shape"], o["color"], o["class"], tuple(o["position"]), 1.0)
            for o in self.meta["objects"][: self.frames]
        ]


class _Reader:
    def __init__(self, meta, offset=0.0):
        self.meta, self.offset = meta, offset
        self.config = type("C", (), {"scene_map": type("S", (), {"odometry": False})(), "motion_noise": lambda s: 0})()

    def observe(self):
        return _Seen(self.meta, self.offset)


def test_the_model_reader_is_scored_by_hand(small_lattice_part):
    """seek: right once the answer lands within 0.3 m (never when it is 0.4 m off), an absent query right while
    nothing is answered; census: recall and precision of the listing by class."""
    from activescene.active.lattice import load_scenes
    from activescene.evaluate.lattice import census_answers, seek_answers

    scenes, _ = load_scenes(small_lattice_part, 1, Recognition(min_pixels=5), keep_frames=True)
    scene = scenes[0]
    obj = scene.meta["objects"][1]
    present = SeekEpisode(0, 0, obj["shape"], obj["color"], 1)
    rng = np.random.default_rng(0)
    assert seek_answers(_Reader(scene.meta), scene, present, [0, 1, 2], rng).tolist() == [0.0, 1.0, 1.0]
    assert seek_answers(_Reader(scene.meta, 0.25), scene, present, [0, 1, 2], rng).tolist() == [0.0, 1.0, 1.0]
    assert seek_answers(_Reader(scene.meta, 0.4), scene, present, [0, 1, 2], rng).tolist() == [0.0, 0.0, 0.0]
    absent = SeekEpisode(0, 0, obj["shape"], obj["color"], None)  # the reader finds it from frame 2: wrong then
    assert seek_answers(_Reader(scene.meta), scene, absent, [0, 1, 2], rng).tolist() == [1.0, 0.0, 0.0]
    recall, precision = census_answers(_Reader(scene.meta), scene, [0, 1, 2], rng)
    n = len(scene.meta["objects"])
    assert recall.tolist() == pytest.approx([1 / n, 2 / n, min(3, n) / n]) and precision.tolist() == [1.0] * 3


def test_evaluate_active_seek_and_census_on_a_lattice_part(small_lattice_part, tmp_path, tiny_data, capsys):
    """The command on a lattice part: every policy on the same episodes, the oracle's path labelled as reading
    the truth, SPL for seek, precision for census, paired differences to info-gain; seek on a ring part is
    refused in one line."""
    from activescene.cli import main
    from activescene.config import from_dict
    from activescene.models import ModelConfig, build_model
    from activescene.models.io import save_model
    from conftest import tiny_model

    torch = pytest.importorskip("torch")
    torch.manual_seed(0)
    model = build_model(from_dict(ModelConfig, tiny_model(encoder="scene_map", pose_model="free")))
    save_model(model, tmp_path / "model")
    for task, frames in (("seek", 3), ("census", 2)):
        out = tmp_path / task
        assert (
            main(
                [
                    "evaluate-active",
                    str(tmp_path / "model"),
                    "--data",
                    str(small_lattice_part),
                    "--task",
                    task,
                    "--episodes",
                    "4",
                    "--frames",
                    str(frames),
                    "--bootstrap",
                    "20",
                    "--out",
                    str(out),
                    "--quiet",
                ]
            )
            == 0
        )
        result = json.loads((out / "active.json").read_text())
        assert result["task"] == task and result["rig"] == "lattice" and result["reference"] == "info-gain"
        assert set(result["policies"]) >= {"random", "frontier", "info-gain", "oracle-reader"}
        assert ("query" in result["policies"]) == (task == "seek")
        for name, p in result["policies"].items():
            assert len(p["mean"]) == frames and all(0.0 <= v <= 1.0 for v in p["mean"])
            assert p["uses_truth"] == (name == "oracle-reader")
            assert ("spl" in p) == (task == "seek") and ("precision" in p) == (task == "census")
            assert ("reference_minus" in p) == (name != "info-gain")
        from activescene.evaluate.active_report import load_active_result
        from activescene.evaluate.metrics import paired_difference

        kept = load_active_result(out)["policies"]
        assert all(len(p["episodes_moves"]) == 4 for p in kept.values())
        if task == "seek":  # each episode's SPL is kept, and the paired SPL difference is computed from it
            ones, ref = np.ones(4), np.array(kept["info-gain"]["episodes_spl"])
            for name, p in kept.items():
                value = np.array(p["episodes_spl"])
                assert p["spl"]["value"] == pytest.approx(value.mean(), abs=1e-4)
                if name != "info-gain":
                    want = paired_difference((ref, ones), (value, ones), 20, 0)["value"]
                    assert p["spl"]["reference_minus"]["value"] == pytest.approx(want, abs=1e-3)
        assert "| oracle-reader (reads the truth) |" in (out / "active.md").read_text()
        assert (out / "paths.png").stat().st_size > 0 and len(result["pictures"]) == 4  # the rooms from above
        pic = result["pictures"][0]
        assert len(pic["policies"]["info-gain"]["poses"]) == frames
        assert ("answers" in pic["policies"]["info-gain"]) == (task == "seek") == ("query" in pic)
    capsys.readouterr()
    code = main(
        [
            "evaluate-active",
            str(tmp_path / "model"),
            "--data",
            str(tiny_data / "clear" / "train"),
            "--task",
            "seek",
            "--episodes",
            "2",
        ]
    )
    assert code == 2 and "--task seek: needs one lattice part" in capsys.readouterr().err


def test_review_faults_are_refused_or_fixed(small_lattice_part, tmp_path, capsys):
    """What a fresh-clone review found: verify passes a cluttered part (its occluders are in the mask); a
    one-frame gate runs; an absurd episode count, a folder of parts and a bad recognition rule are refused in
    one line; a ring-pose model is refused on a lattice part before any work; a plan of the wrong length too;
    a cluttered split from the ring rig is refused before any folder is made."""
    from activescene.cli import main
    from activescene.config import from_dict
    from activescene.data.verify import verify
    from activescene.models import ModelConfig, build_model
    from activescene.models.io import save_model
    from conftest import tiny_model

    assert verify(small_lattice_part).ok, verify(small_lattice_part).problems
    one = gate(small_lattice_part, "census", episodes=3, frames=1, recognition=Recognition(min_pixels=5))
    assert len(one["policies"]["oracle"]["mean"]) == 1
    for args, message in [
        (["--episodes", "1000000000"], "--episodes: expected 1 to 100000"),
        (["--frames", "9"], "--frames: an exact oracle"),
        (["--hollow-axis-deg", "-5"], "hollow_axis_deg: expected degrees in (0, 90]"),
        (["--hollow-axis-deg", "nan"], "hollow_axis_deg: expected degrees in (0, 90]"),
    ]:
        capsys.readouterr()
        assert (
            main(["gate", "--data", str(small_lattice_part), "--task", "seek", "--out", str(tmp_path / "g"), *args])
            == 2
        )
        assert message in capsys.readouterr().err
    assert main(["gate", "--data", str(small_lattice_part.parent), "--task", "seek", "--out", str(tmp_path)]) == 2
    assert "not a part (no manifest.json)" in capsys.readouterr().err
    import torch

    torch.manual_seed(0)
    save_model(build_model(from_dict(ModelConfig, tiny_model(encoder="scene_map"))), tmp_path / "ring-model")
    assert (
        main(
            [
                "evaluate-active",
                str(tmp_path / "ring-model"),
                "--data",
                str(small_lattice_part),
                "--task",
                "seek",
                "--episodes",
                "2",
            ]
        )
        == 2
    )
    assert "pose_model" in capsys.readouterr().err
    save_model(
        build_model(from_dict(ModelConfig, tiny_model(encoder="scene_map", pose_model="free"))), tmp_path / "free-model"
    )
    assert (
        main(
            [
                "evaluate-active",
                str(tmp_path / "free-model"),
                "--data",
                str(small_lattice_part),
                "--task",
                "seek",
                "--episodes",
                "2",
                "--policies",
                "plan:back",
            ]
        )
        == 2
    )
    assert "1 moves, but 4 frames take 3" in capsys.readouterr().err
    assert (
        main(["evaluate-active", str(tmp_path / "free-model"), "--data", str(tmp_path / "nope"), "--task", "seek"]) == 2
    )
    assert "is not a part (no manifest.json)" in capsys.readouterr().err
    assert (
        main(
            [
                "generate",
                "--out",
                str(tmp_path / "ring"),
                "--split",
                "cluttered",
                "--part",
                "val",
                "--scenes",
                "1",
                "--rig",
                "ring",
                "--quiet",
            ]
        )
        == 2
    )
    assert "the cluttered split is seen from the lattice rig" in capsys.readouterr().err
    assert not (tmp_path / "ring").exists()
    with pytest.raises(ConfigError, match="min_pixels"):
        Recognition(min_pixels=0)


def test_seek_env_replays_the_lattice_and_rewards_the_answers_change(small_lattice_part):
    """activescene/Seek-v0: Gymnasium's checker passes; a move goes where the move table says; the rewards of an
    episode sum to its last success minus its first; a pinned query that is absent is 'present: False'; bad
    options and actions are refused in one line."""
    import gymnasium as gym
    import torch
    from gymnasium.utils.env_checker import check_env

    import activescene.active  # noqa: F401 - registers the environments
    from activescene.active.seek_env import SeekEnv
    from activescene.config import from_dict
    from activescene.models import ModelConfig, build_model
    from activescene.query import Model
    from conftest import tiny_model

    torch.manual_seed(0)
    net = build_model(from_dict(ModelConfig, tiny_model(encoder="scene_map", pose_model="free", odometry=True)))
    model = Model(net, "tiny")
    env = SeekEnv(small_lattice_part, model, frames=3)
    check_env(env, skip_render_check=True)
    table = move_table(SMALL)
    obs, info = env.reset(seed=0, options={"scene": 1, "start": 5})
    assert obs["image"].dtype == np.uint8 and obs["image"].shape == (4, 32, 32) and info["view"] == 5
    first, total = info["success"], 0.0
    for move in (1, 5):
        obs, reward, terminated, truncated, info = env.step(move)
        assert info["view"] == table[5 if move == 1 else table[5, 1], move]
        total += reward
    assert truncated and not terminated and total == pytest.approx(info["success"] - first)
    meta = env.index.read(0).meta
    absent = next(c for c in range(35) if c not in {o["class"] for o in meta["objects"]})
    from activescene.scene.world import class_name

    _, info = env.reset(options={"scene": 0, "query": class_name(absent)})
    assert info["present"] is False
    with pytest.raises(ConfigError, match="options\\['query'\\]: expected \\(shape, colour\\) names"):
        env.reset(options={"query": ("sphere", "red")})
    with pytest.raises(ConfigError, match="not an option of this environment"):
        env.reset(options={"target": 1})
    with pytest.raises(ConfigError, match="is not in the action space"):
        env.step(True)
    for bad, message in [
        (dict(frames=1), "frames: expected a whole number >= 2"),
        (dict(data=small_lattice_part.parent), "not a part"),
        (dict(data=None), "data: expected"),
        (dict(model=None), "model: expected"),
    ]:
        with pytest.raises(ConfigError, match=message):
            SeekEnv(**{"data": small_lattice_part, "model": model, **bad})
    env.close()
    made = gym.make("activescene/Seek-v0", data=small_lattice_part, model=model)
    assert made.spec.max_episode_steps == 3


def test_seek_vector_env_replays_single_episodes(small_lattice_part):
    """The vector Seek-v0 (one batched model call per step): episode i after reset(seed=s) is the single Seek-v0
    seeded s + i, through an autoreset, with the same views, queries, successes and rewards and answers equal
    to float rounding; gym.make_vec builds it; bad actions and options are refused in one line."""
    import gymnasium as gym
    import torch

    import activescene.active  # noqa: F401 - registers the environments
    from activescene.active.seek_env import SeekEnv
    from activescene.active.seek_env_vector import SeekVectorEnv
    from activescene.config import from_dict
    from activescene.models import ModelConfig, build_model
    from activescene.query import Model
    from conftest import tiny_model

    torch.manual_seed(0)
    # list_threshold 0.001: most slots listed, so most answers are positions, which the test compares
    config = tiny_model(encoder="scene_map", pose_model="free", odometry=True, list_threshold=0.001)
    model = Model(build_model(from_dict(ModelConfig, config)), "tiny")
    n, frames = 3, 3
    vec = SeekVectorEnv(small_lattice_part, model, num_envs=n, frames=frames)
    actions = np.random.default_rng(0).integers(7, size=(5, n))
    _, first = vec.reset(seed=10)
    infos, rewards = [first], []
    for a in actions:
        obs, reward, terminated, truncated, info = vec.step(a)
        infos.append(info)
        rewards.append(reward)
    assert obs["image"].shape == (n, 4, 32, 32) and obs["image"].dtype == np.uint8 and obs["query"].shape == (n, 2)
    single = SeekEnv(small_lattice_part, model, frames=frames)
    for i in range(n):
        _, info = single.reset(seed=10 + i)
        assert (info["view"], info["success"]) == (first["view"][i], first["success"][i])
        for k, a in enumerate(actions):
            if infos[k]["frame"][i] == frames:  # the vector env begins the next episode in this step
                _, info = single.reset()
                reward = 0.0
            else:
                _, reward, _, _, info = single.step(int(a[i]))
            got = infos[k + 1]
            assert info["view"] == got["view"][i] and info["success"] == got["success"][i]
            assert reward == rewards[k][i] and info["present"] == got["present"][i]
            answer = np.full(3, np.nan) if info["answer"] is None else np.array(info["answer"])
            assert np.allclose(answer, got["answer"][i], atol=1e-4, equal_nan=True)
    assert any(infos[k]["frame"][0] == 1 for k in range(1, len(infos)))  # an autoreset happened
    assert np.isfinite(np.stack([info["answer"] for info in infos])).any()  # some answers are positions
    for bad, message in [
        (np.zeros(n + 1, int), "expected 3 whole-number actions"),
        (np.full(n, 7), "each must lie in 0..6"),
        (np.zeros(n), "whole-number actions"),
    ]:
        with pytest.raises(ConfigError, match=message):
            vec.step(bad)
    with pytest.raises(ConfigError, match="options\\['query'\\]: a \\(shape, colour\\) pair, or one per episode"):
        vec.reset(options={"query": [("cube", "red")]})
    _, info = vec.reset(options={"query": ("cube", "red"), "scene": 0})
    assert (info["scene"] == 0).all()
    vec.close()
    made = gym.make_vec(
        "activescene/Seek-v0", num_envs=2, vectorization_mode="vector_entry_point", data=small_lattice_part, model=model
    )
    assert made.num_envs == 2 and made.frames == 4
    made.close()


def test_census_env_rewards_the_listings_recall_single_and_vector(small_lattice_part):
    """activescene/Census-v0: Gymnasium's checker passes; the recall and precision are the listing's, counted by
    hand from the query API's objects(); the rewards sum to the last recall minus the first; the vector version
    replays the single one episode by episode; a query option is refused."""
    import gymnasium as gym
    import torch
    from gymnasium.utils.env_checker import check_env

    import activescene.active  # noqa: F401 - registers the environments
    from activescene.active.census_env import CensusEnv, CensusVectorEnv
    from activescene.config import from_dict
    from activescene.models import ModelConfig, build_model
    from activescene.query import Model
    from conftest import tiny_model

    torch.manual_seed(0)
    config = tiny_model(encoder="scene_map", pose_model="free", odometry=True, list_threshold=0.001)
    model = Model(build_model(from_dict(ModelConfig, config)), "tiny")
    env = CensusEnv(small_lattice_part, model)
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=3)
    assert set(obs) == {"image"} and env.frames == 3
    total, first, recalls = 0.0, info["recall"], []
    for move in (1, 4):
        _, reward, _, truncated, info = env.step(move)
        total += reward
        recalls.append(info["recall"])
    truth = {o["class"] for o in env._record.meta["objects"]}
    listed = {o.class_index for o in env.seen.objects()}
    assert info["listed"] == sorted(listed) and info["recall"] == len(listed & truth) / len(truth)
    assert info["precision"] == (len(listed & truth) / len(listed) if listed else 1.0)
    assert truncated and total == pytest.approx(info["recall"] - first)
    with pytest.raises(ConfigError, match="not an option of this environment"):
        env.reset(options={"query": ("cube", "red")})
    vec = CensusVectorEnv(small_lattice_part, model, num_envs=2)
    _, got = vec.reset(seed=3)
    _, _, _, _, got = vec.step(np.array([1, 0]))
    _, _, _, _, got = vec.step(np.array([4, 0]))
    env.reset(seed=3)
    env.step(1)
    _, _, _, _, info = env.step(4)
    assert (got["recall"][0], got["precision"][0], got["listed"][0]) == (
        info["recall"],
        info["precision"],
        len(info["listed"]),
    )
    assert got["recall"][0] == recalls[-1] and 0 < len(info["listed"]) < 35  # a listing, not all or nothing
    vec.close()
    made = gym.make("activescene/Census-v0", data=small_lattice_part, model=model)
    assert made.spec.max_episode_steps == 2


# -- the learned seek policy (active.greedy) --------------------------------------------------------------------------
def test_greedy_teacher_utility_by_hand():
    """A move's utility is the best view quality still reachable after it: over the views taken, and every view
    within the moves left of the move's view (it can be reached and stayed at)."""
    from activescene.active.greedy import move_utility

    # four views on a line 0 - 1 - 2 - 3 (one move apart); only view 3 shows the target, half well
    distances = np.abs(np.subtract.outer(np.arange(4), np.arange(4)))
    quality = np.array([0.0, 0.0, 0.0, 0.5])
    nxt = np.array([0, 1, 0, 1, 0, 0, 0])  # from view 0: stay, or step to 1
    assert move_utility(quality, distances, nxt, [0], 2).tolist() == [0.0, 0.5, 0.0, 0.5, 0.0, 0.0, 0.0]
    assert move_utility(quality, distances, nxt, [0], 1).tolist() == [0.0] * 7  # 3 is out of reach either way
    seen = np.array([0.0, 0.0, 0.0, 0.5])
    assert move_utility(seen, distances, nxt, [3, 0], 0).tolist() == [0.5] * 7  # already seen: nothing to gain


def _teacher_setup(part):
    """A tiny untrained odometry model, the recognition rule at 5 px, and the small part's scenes and moves."""
    import torch

    from activescene.active.lattice import load_scenes
    from activescene.config import from_dict
    from activescene.models import ModelConfig, build_model
    from activescene.query import Model
    from conftest import tiny_model

    torch.manual_seed(0)
    net = build_model(from_dict(ModelConfig, tiny_model(encoder="scene_map", pose_model="free", odometry=True)))
    rec = Recognition(min_pixels=5)
    scenes, rays = load_scenes(part, 3, rec, keep_frames=True)
    table = move_table(SMALL)
    return Model(net, "tiny"), rec, scenes, rays, table, move_distances(table)


def test_greedy_teacher_finds_what_the_oracle_finds(small_lattice_part, monkeypatch):
    """Without its exploration moves the teacher recognises the target in every present episode where the exact
    oracle over all move sequences does (quality > 0 exactly where the rule recognises), and its features are
    finite numbers of the advertised width."""
    import activescene.active.greedy as greedy
    from activescene.active.lattice import sequence_curves

    monkeypatch.setattr(greedy, "EXPLORE", 0.0)
    model, rec, scenes, rays, table, distances = _teacher_setup(small_lattice_part)
    episodes = [e for e in seek_episodes([s.meta for s in scenes], 24, 0) if e.present]
    rng = np.random.default_rng(0)
    for i, e in enumerate(episodes):
        scene = scenes[e.scene]
        oracle = sequence_curves("seek", e, scene.recognised, paths(table, e.start, sequences(3)))[:, -1].max()
        watch, data = greedy.run_episode(model, None, scene, rays, table, distances, e, 3, rec, [0, i], rng, True)
        assert len(watch.views) == 3 and len(watch.success) == 3
        assert bool(scene.recognised[watch.views, e.target].any()) == bool(oracle), i
        for features, utility in data:
            assert features.shape == (7, len(greedy.FEATURES["seek"])) and np.isfinite(features).all()
            assert utility.shape == (7,) and np.ptp(utility) > 0


def test_greedy_census_teacher_reaches_the_best_sequence(small_lattice_part, monkeypatch):
    """census's teacher acts on the exact value to go, so without exploration its episode ends at the best mean
    view quality of every move sequence (brute force), and its utilities by hand on a two-view toy."""
    import activescene.active.greedy as greedy

    toy = np.array([[0, 1, 0, 0, 0, 0, 0], [1] * 7])  # view 0 stays or goes forward to 1; 1 stays
    quality = np.array([[0.5, 0.0], [0.0, 1.0]])  # view 0 shows object 0 half, view 1 object 1 fully
    assert greedy.census_utility(quality, toy, toy[0], [0], 0).tolist() == [0.25, 0.75, 0.25, 0.25, 0.25, 0.25, 0.25]
    monkeypatch.setattr(greedy, "EXPLORE", 0.0)
    model, rec, scenes, rays, table, distances = _teacher_setup(small_lattice_part)
    rng = np.random.default_rng(0)
    for i, start in enumerate((0, 5, 11)):
        scene = scenes[i]
        q = greedy.view_quality(scene)
        best = q[paths(table, start, sequences(3))].max(axis=1).mean(axis=1).max()
        watch, _ = greedy.run_episode(model, None, scene, rays, table, distances, (i, start), 3, rec, [0, i], rng)
        assert q[watch.views].max(axis=0).mean() == pytest.approx(best)
        assert len(watch.success) == 3 and all(0.0 <= r <= 1.0 for r in watch.success)


@pytest.mark.slow  # DAgger rounds, a kill and a resume: about 6 s
def test_greedy_trains_resumes_and_is_run_by_evaluate_active(small_lattice_part, tmp_path, capsys):
    """train-greedy on a tiny model: every round recorded, a rerun resumes to the same weights (and a fresh run
    makes the same bytes), the record
    checks its weights (a flipped byte is refused), evaluate-active runs it as ``greedy`` beside the baselines,
    and asking a model without one for greedy is one line."""
    import torch

    from activescene.active.greedy import file_stem
    from activescene.active.greedy_store import load_scorer
    from activescene.cli import main
    from activescene.config import from_dict
    from activescene.errors import CheckpointError
    from activescene.models import ModelConfig, build_model
    from activescene.models.io import save_model
    from conftest import tiny_model

    STEM = file_stem("seek")
    torch.manual_seed(0)
    save_model(
        build_model(from_dict(ModelConfig, tiny_model(encoder="scene_map", pose_model="free", odometry=True))),
        tmp_path / "model",
    )
    part = str(small_lattice_part)
    import shutil

    train_part = str(shutil.copytree(part, tmp_path / "train-part"))  # a second part (the same scenes elsewhere)
    assert main(["train-greedy", str(tmp_path / "model"), "--data", part, "--val", part]) == 2
    assert "the same part as --data" in capsys.readouterr().err
    args = [
        "train-greedy",
        str(tmp_path / "model"),
        "--data",
        train_part,
        "--val",
        part,
        "--out",
        str(tmp_path / "p"),
        "--rounds",
        "2",
        "--episodes",
        "8",
        "--scenes",
        "3",
        "--val-episodes",
        "3",
        "--quiet",
    ]
    assert main(args) == 0
    record = json.loads((tmp_path / "p" / f"{STEM}.json").read_text())
    assert [r["round"] for r in record["rounds"]] == [0, 1] and record["policy"] == "greedy"
    first = (tmp_path / "p" / f"{STEM}.safetensors").read_bytes()
    (tmp_path / "p" / f"{STEM}.safetensors").unlink()
    assert main(args) == 0  # both rounds done: the chosen scorer is rewritten from their files, the same
    assert (tmp_path / "p" / f"{STEM}.safetensors").read_bytes() == first
    again = [*args[:6], "--out", str(tmp_path / "p2"), *args[8:]]
    assert main(again) == 0 and (tmp_path / "p2" / f"{STEM}.safetensors").read_bytes() == first  # reproducible
    scorer, _ = load_scorer(tmp_path / "p")
    capsys.readouterr()  # a resumed run must be the same run; typos make no folder
    assert main([*args[:11], "9", *args[12:]]) == 2
    assert "started with other settings (episodes 8)" in capsys.readouterr().err
    assert main([*args[:5], str(tmp_path / "nope"), "--out", str(tmp_path / "q"), "--quiet"]) == 2
    assert "--val " in capsys.readouterr().err and not (tmp_path / "q").exists()
    record_path = tmp_path / "p" / f"{STEM}.json"
    good_record = record_path.read_text()
    for change, message in (
        (lambda r: {**r, "task": "census"}, "is a 'census' policy"),
        (lambda r: {**r, "features": 5}, "unreadable seek policy record"),
        (lambda r: {**r, "hidden": -1}, "no scorer width"),
        (lambda r: {**r, "model_sha256": "0" * 64}, "other scene-model weights"),
    ):
        record_path.write_text(json.dumps(change(json.loads(good_record))))
        with pytest.raises(CheckpointError, match=message):
            load_scorer(tmp_path / "p", model_for=tmp_path / "model")
    record_path.write_text(good_record)
    npz = tmp_path / "p" / STEM / "round-0.npz"
    npz.write_bytes(npz.read_bytes()[:100])
    assert main(args) == 2 and "round 0's files are damaged" in capsys.readouterr().err
    for name in (f"{STEM}.safetensors", f"{STEM}.json"):
        (tmp_path / "m2").mkdir(exist_ok=True)
        (tmp_path / "m2" / name).write_bytes((tmp_path / "p" / name).read_bytes())
    weights = tmp_path / "m2" / f"{STEM}.safetensors"
    raw = bytearray(weights.read_bytes())
    raw[-3] ^= 1
    weights.write_bytes(bytes(raw))
    with pytest.raises(CheckpointError, match="not matching its SHA-256"):
        load_scorer(tmp_path / "m2")
    for name in (f"{STEM}.safetensors", f"{STEM}.json"):  # the policy beside the model: greedy runs
        (tmp_path / "model" / name).write_bytes((tmp_path / "p" / name).read_bytes())
    out = tmp_path / "eval"
    assert (
        main(
            [
                "evaluate-active",
                str(tmp_path / "model"),
                "--data",
                part,
                "--task",
                "seek",
                "--episodes",
                "4",
                "--frames",
                "3",
                "--bootstrap",
                "20",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    result = json.loads((out / "active.json").read_text())
    assert {"greedy", "info-gain", "query", "oracle-reader"} <= set(result["policies"])
    assert result["policies"]["greedy"]["uses_truth"] is False
    census = [
        "train-greedy",
        str(tmp_path / "model"),
        "--task",
        "census",
        "--data",
        train_part,
        "--val",
        part,
        "--rounds",
        "1",
        "--episodes",
        "4",
        "--scenes",
        "3",
        "--val-episodes",
        "2",
        "--quiet",
    ]
    assert main(census) == 0 and (tmp_path / "model" / f"{file_stem('census')}.json").exists()
    assert (
        main(
            [
                "evaluate-active",
                str(tmp_path / "model"),
                "--data",
                part,
                "--task",
                "census",
                "--episodes",
                "3",
                "--bootstrap",
                "20",
                "--out",
                str(tmp_path / "eval-c"),
                "--quiet",
            ]
        )
        == 0
    )
    assert "greedy" in json.loads((tmp_path / "eval-c" / "active.json").read_text())["policies"]
    capsys.readouterr()
    save_model(
        build_model(from_dict(ModelConfig, tiny_model(encoder="scene_map", pose_model="free"))), tmp_path / "bare"
    )
    assert (
        main(
            [
                "evaluate-active",
                str(tmp_path / "bare"),
                "--data",
                part,
                "--task",
                "seek",
                "--episodes",
                "2",
                "--frames",
                "3",
                "--policies",
                "greedy",
            ]
        )
        == 2
    )
    assert "carries no learned seek policy" in capsys.readouterr().err


def test_greedy_scorer_fit_lowers_its_loss():
    """The scorer's regression: on utilities that are a function of one feature, full-batch Adam brings the MSE
    well below what predicting their mean gives."""
    from activescene.active.greedy import FEATURES, Scorer
    from activescene.active.greedy_train import fit

    rng = np.random.default_rng(0)
    x = rng.uniform(size=(64, 7, len(FEATURES["seek"]))).astype(np.float32)
    y = (x[..., 8] > 0.5).astype(np.float32)  # info_gain above a level
    scorer = Scorer(x.shape[-1], 16)
    loss = fit(scorer, x, y, epochs=300, lr=1e-2, seed=0)
    assert loss < 0.25 * float(((y - y.mean()) ** 2).mean())


def _bundled(name: str) -> bool:
    from activescene.models.io import bundled_path

    return (bundled_path(name) / "model.safetensors").exists()


@pytest.mark.slow  # the bundled model on episodes of both tasks: about 4 s
@pytest.mark.skipif(not _bundled("cpu-small-seek"), reason="no bundled cpu-small-seek")
def test_the_bundled_seek_model_runs_both_learned_policies_offline(tmp_path, capsys):
    """cpu-small-seek from the package: its two policies load against its own weights, and evaluate-active runs
    greedy for seek and census on two fresh 64 x 64 cluttered scenes, every answer a probability-like figure."""
    from activescene.active.greedy_store import find_scorer, load_scorer
    from activescene.cli import main
    from activescene.data.config import DatasetConfig
    from activescene.data.generate import generate

    for task in ("seek", "census"):
        folder = find_scorer("cpu-small-seek", task)
        assert folder is not None and load_scorer(folder, task, model_for="cpu-small-seek")[1]["task"] == task
    config = DatasetConfig(scene=dataclasses.replace(CLUTTER, camera=dataclasses.replace(LATTICE, width=64, height=64)))
    generate(tmp_path / "d", "cluttered", "val", 2, config, 4242, progress=False)
    for task in ("seek", "census"):
        out = tmp_path / task
        part = str(tmp_path / "d" / "cluttered" / "val")
        assert (
            main(
                [
                    "evaluate-active",
                    "cpu-small-seek",
                    "--data",
                    part,
                    "--task",
                    task,
                    "--episodes",
                    "4",
                    "--bootstrap",
                    "20",
                    "--out",
                    str(out),
                    "--quiet",
                ]
            )
            == 0
        )
        result = json.loads((out / "active.json").read_text())
        assert "greedy" in result["policies"] and all(0 <= v <= 1 for v in result["policies"]["greedy"]["mean"])
    capsys.readouterr()


def test_the_evaluation_tables_show_a_split_the_thesis_has_no_table_for():
    """evaluate's tables.md on a cluttered part: one table of every stream it scored (the thesis's tables are for
    clear and occluded only; before, such a part gave a header and no table)."""
    from activescene.evaluate.report import markdown_tables

    metric = {"value": 0.5, "low": 0.4, "high": 0.6, "scenes": 10, "queries": 80.0}
    run = {
        "run": "r",
        "encoder": "scene_map",
        "step": 3,
        "splits": {"cluttered": {"position_to_class": metric, "enumerate": metric, "_part": "test"}},
    }
    text = markdown_tables([run])
    assert "### Every stream, cluttered - cluttered scenes (10 test scenes)" in text
    assert "| scene_map | 3 | 0.500 [0.400, 0.600] | 0.500 [0.400, 0.600] |" in text


@pytest.mark.skipif(not _bundled("cpu-small-seek"), reason="no bundled cpu-small-seek")
def test_the_cluttered_model_answers_class_at_across_its_whole_map(tmp_path):
    """cpu-small-seek's room is +-1.7 m of objects: class_at answers at every object's place there (the
    thesis's 0.85 m disc would refuse most of them), and still refuses a point off its +-2 m map."""
    import activescene
    from activescene.data.config import DatasetConfig
    from activescene.data.generate import generate
    from activescene.data.read import read_scenes

    config = DatasetConfig(scene=dataclasses.replace(CLUTTER, camera=dataclasses.replace(LATTICE, width=64, height=64)))
    generate(tmp_path / "d", "cluttered", "val", 1, config, 4243, progress=False)
    record = next(iter(read_scenes(tmp_path / "d" / "cluttered" / "val")))
    scene = activescene.load_model("cpu-small-seek").observe().perceive(record.rgb[0], record.depth[0])
    base = np.linalg.inv(np.asarray(record.meta["views"][0]["base_to_world"]))
    far = [o for o in record.meta["objects"] if np.hypot(*o["position"][:2]) > 0.9]
    assert far, "no object beyond the thesis's disc in this scene"
    for obj in far:
        assert scene.class_at(tuple((base @ np.array([*obj["position"], 1.0]))[:3])) is not None
    assert scene.class_at(tuple((base @ np.array([3.5, 0.0, 0.0, 1.0]))[:3])) is None
