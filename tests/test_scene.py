"""Scene sampler invariants, JSON round trip, validation and config refusal."""

from __future__ import annotations

import copy
import itertools
import math

import numpy as np
import pytest

from activescene.config import from_dict, to_dict
from activescene.errors import ConfigError, SceneValidationError
from activescene.scene import Scene, SceneConfig, sample_scene, scene_seed
from activescene.scene.config import CameraConfig, max_ground_objects
from activescene.scene.sample import polygon_distance
from activescene.scene.types import rectangle_corners
from activescene.scene.world import NUM_CLASSES, class_index, class_name
from conftest import tiny_scene_config

CONFIG = SceneConfig()


def scenes(split: str, n: int = 150, part: str = "train"):
    return [sample_scene(CONFIG, 7, split, part, i) for i in range(n)]


@pytest.mark.parametrize("split", ["clear", "occluded"])
def test_sampler_invariants(split):
    counts = set()
    for s in scenes(split):
        objs = s.objects
        counts.add(len(objs))
        assert CONFIG.min_objects <= len(objs) <= CONFIG.max_objects
        assert len({(o.shape, o.color) for o in objs}) == len(objs), "classes must be unique"
        assert [o.id for o in objs] == list(range(1, len(objs) + 1))
        by_id = {o.id: o for o in objs}
        ground = [o for o in objs if o.below is None]
        for o in objs:
            if o.below is not None:  # stacked: exactly on top, symmetric links, at most two high
                base = by_id[o.below]
                assert base.above == o.id and base.below is None
                assert np.allclose(o.position, np.add(base.position, (0, 0, 0.2)))
            else:
                assert o.position[2] == 0.0
                assert math.hypot(*o.position[:2]) <= CONFIG.placement_radius
            if o.above is not None:
                assert by_id[o.above].below == o.id
        for a, b in itertools.combinations(ground, 2):
            assert math.dist(a.position[:2], b.position[:2]) >= CONFIG.min_center_distance
        if split == "occluded":
            assert s.obstacle is not None and s.obstacle.size == CONFIG.obstacle_size
            for o in ground:
                footprint = rectangle_corners(o.position, 0.2, 0.2, o.yaw)
                assert polygon_distance(footprint, s.obstacle.footprint()) >= CONFIG.obstacle_clearance
        else:
            assert s.obstacle is None
        assert abs(s.camera.tilt_deg) <= 12.5
        elevation = math.degrees(math.asin(s.light_direction[2]))
        assert 30 - 1e-9 <= elevation <= 75 + 1e-9
        assert np.isclose(np.linalg.norm(s.light_direction), 1.0)
    assert len(counts) >= 5, f"object counts should spread over [4, 10], saw {sorted(counts)}"


def test_stacking_happens_about_half_the_time():
    ground = stacked = 0
    for s in scenes("clear", 300):
        ground += sum(o.below is None for o in s.objects)
        stacked += sum(o.below is not None for o in s.objects)
    # Stacking is drawn after each ground object unless the scene is full.
    assert 0.3 < stacked / ground < 0.55


def test_sampler_is_a_pure_function_of_its_arguments():
    a = sample_scene(CONFIG, 3, "occluded", "train", 17)
    b = sample_scene(CONFIG, 3, "occluded", "train", 17)
    assert a == b and a.to_dict() == b.to_dict()
    others = [
        sample_scene(CONFIG, 3, "occluded", "train", 18),
        sample_scene(CONFIG, 4, "occluded", "train", 17),
        sample_scene(CONFIG, 3, "occluded", "test", 17),
    ]
    assert all(o.seed != a.seed and o.objects != a.objects for o in others)


def test_train_and_test_seeds_never_collide():
    train = {scene_seed(0, s, "train", i) for s in ("clear", "occluded") for i in range(5000)}
    test = {scene_seed(0, s, "test", i) for s in ("clear", "occluded") for i in range(1000)}
    assert len(train) == 10000 and len(test) == 2000 and not train & test


def test_json_round_trip():
    for s in scenes("occluded", 10):
        assert Scene.from_dict(s.to_dict()) == s


def test_class_index():
    assert class_index("cube", "red") == 0
    assert class_index("cone", "red") == 21
    assert class_index("cylinder", "purple") == NUM_CLASSES - 1
    assert all(class_index(*class_name(k)[::-1][::-1]) == k for k in range(NUM_CLASSES))


def _bad(mutate):
    data = sample_scene(CONFIG, 0, "occluded", "train", 5).to_dict()
    data = copy.deepcopy(data)
    mutate(data)
    return data


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: d["objects"][0].update(shape="pyramid"), "objects[0].shape: unknown shape 'pyramid'"),
        (lambda d: d["objects"][1].update(color="pink"), "objects[1].color: unknown colour 'pink'"),
        (lambda d: d["objects"][0].pop("yaw"), "objects[0]: missing key 'yaw'"),
        (lambda d: d.pop("camera"), "missing key 'camera'"),
        (lambda d: d["objects"][0].update(position=[5.0, 0.0, 0.0]), "outside the placement disc"),
        (lambda d: d.update(schema="other/v2"), "scene.schema"),
        (lambda d: d.update(obstacle=None), "occluded split needs an obstacle"),
    ],
)
def test_validation_names_the_bad_field(mutate, message):
    with pytest.raises(SceneValidationError, match=message.replace("[", r"\[").replace("]", r"\]")):
        Scene.from_dict(_bad(mutate))


def test_validation_duplicate_class_and_tall_stack():
    data = sample_scene(CONFIG, 0, "clear", "train", 0).to_dict()
    dup = copy.deepcopy(data)
    dup["objects"][1].update(
        shape=dup["objects"][0]["shape"], color=dup["objects"][0]["color"], **{"class": dup["objects"][0]["class"]}
    )
    with pytest.raises(SceneValidationError, match="duplicate class"):
        Scene.from_dict(dup)
    tall = copy.deepcopy(data)
    a, b, c = tall["objects"][:3]
    for o in (a, b, c):
        o.update(below=None, above=None)
    b.update(below=a["id"], position=[a["position"][0], a["position"][1], 0.2])
    a["above"] = b["id"]
    c.update(below=b["id"], position=[a["position"][0], a["position"][1], 0.4])
    b["above"] = c["id"]
    for o in tall["objects"][3:]:
        if o["below"] in (a["id"], b["id"], c["id"]) or o["above"] in (a["id"], b["id"], c["id"]):
            o.update(below=None, above=None, position=[o["position"][0], o["position"][1], 0.0])
    with pytest.raises(SceneValidationError, match="stack higher than two"):
        Scene.from_dict(tall)


@pytest.mark.parametrize(
    "camera, scene, message",
    [
        ({"views": 0}, {}, "camera.views"),
        ({"width": 0}, {}, "resolution must lie in 1..1024 pixels"),
        ({}, {"max_objects": 40}, "35 classes with at most 1 of each"),
        ({}, {"max_per_class": 4}, "max_per_class: need an integer 1..3"),
        ({}, {"max_per_class": 0}, "max_per_class: need an integer 1..3"),
        ({}, {"max_objects": 34, "min_objects": 30}, "cannot fit"),
        ({}, {"min_objects": 6, "max_objects": 5}, "below scene.min_objects"),
        ({}, {"stack_probability": 1.5}, "stack_probability"),
    ],
)
def test_impossible_configs_are_refused(camera, scene, message):
    with pytest.raises(ConfigError, match=message):
        from_dict(SceneConfig, {"camera": camera, **scene})


def test_config_dict_round_trip_and_unknown_keys():
    config = tiny_scene_config(48, 6, max_objects=7)
    assert from_dict(SceneConfig, to_dict(config)) == config
    with pytest.raises(ConfigError, match=r"unknown field\(s\) \['max_objcts'\]"):
        from_dict(SceneConfig, {"max_objcts": 3})
    with pytest.raises(ConfigError, match="camera.width: expected an integer"):
        from_dict(SceneConfig, {"camera": {"width": "big"}})


def test_packing_bound():
    # Discs of radius 0.155 inside radius 0.905: at most pi/sqrt(12) * (0.905/0.155)^2 = 30.9.
    assert max_ground_objects(0.75, 0.31) == 30
    assert max_ground_objects(0.0, 1.0) == 0


def test_polygon_distance_by_hand():
    square = rectangle_corners((0, 0), 1, 1, 0)
    assert polygon_distance(square, rectangle_corners((3, 0), 1, 1, 0)) == pytest.approx(2.0)
    # Diamond (square rotated 45 deg) whose corner points at the square's edge.
    diamond = rectangle_corners((2, 0), 1, 1, math.pi / 4)
    assert polygon_distance(square, diamond) == pytest.approx(2 - 0.5 - math.sqrt(0.5))
    assert polygon_distance(square, rectangle_corners((0.5, 0.5), 1, 1, 0.3)) == 0.0


def test_camera_config_validation():
    with pytest.raises(ConfigError, match="fov_deg"):
        CameraConfig(fov_deg=180).validate()


def test_a_class_may_repeat_up_to_max_per_class():
    """With ``max_per_class`` 3 a scene holds a class up to three times (and over 200 scenes some do, twice and
    three times), the bound is written in the scene JSON and checked on reading; 1 is the thesis's world, whose
    scenes draw exactly as before (their digests: test_lattice.py)."""
    config = SceneConfig(max_per_class=3)
    seen = set()
    for i in range(200):
        scene = sample_scene(config, 7, "occluded", "train", i)
        counts = np.bincount([class_index(o.shape, o.color) for o in scene.objects], minlength=NUM_CLASSES)
        assert counts.max() <= 3
        seen.update(counts[counts > 1].tolist())
        data = scene.to_dict()
        assert data["max_per_class"] == 3 and Scene.from_dict(data) == scene
    assert seen == {2, 3}
    assert "max_per_class" not in sample_scene(CONFIG, 7, "occluded", "train", 0).to_dict()
    # The same seed with the bound left at 1 gives the thesis's scene, whatever a larger bound would draw.
    assert sample_scene(SceneConfig(max_per_class=1), 7, "clear", "val", 3) == sample_scene(
        CONFIG, 7, "clear", "val", 3
    )


def test_repeated_classes_are_refused_beyond_the_scenes_bound():
    data = sample_scene(CONFIG, 0, "clear", "train", 0).to_dict()
    first = data["objects"][0]
    for k in (1, 2):
        data["objects"][k].update(shape=first["shape"], color=first["color"], **{"class": first["class"]})
    with pytest.raises(SceneValidationError, match=r"duplicate class .* the scene allows a class once"):
        Scene.from_dict(data)
    data["max_per_class"] = 2
    with pytest.raises(
        SceneValidationError,
        match=r"objects\[2\]: duplicate class .*also object id 1, 2; the scene allows a class 2 times",
    ):
        Scene.from_dict(data)
    data["max_per_class"] = 3
    assert len(Scene.from_dict(data).objects) == len(data["objects"])
    for bad in (0, 4, True, 2.0):
        data["max_per_class"] = bad
        with pytest.raises(SceneValidationError, match="max_per_class: expected an integer 1..3"):
            Scene.from_dict(data)
