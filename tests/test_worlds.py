"""Worlds beyond the thesis's five shapes (docs/world.md, "Worlds"): the extended preset's procedural shapes, a
catalogue of meshes, and the model, the data and the query API agreeing on a world's classes."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from activescene.errors import ConfigError, DatasetError, SceneValidationError
from activescene.scene.catalogue import resolve_world
from activescene.scene.sample import sample_scene
from activescene.scene.types import Scene
from activescene.scene.world import EXTENDED, THESIS, World, world_of
from conftest import tiny_dataset_config, tiny_run_config, tiny_scene_config

trimesh = pytest.importorskip("trimesh", reason="mesh shapes need the meshes extra (trimesh)")


def test_the_extended_world_keeps_the_thesis_classes_and_adds_three_shapes():
    assert EXTENDED.shape_names[:5] == THESIS.shape_names and EXTENDED.num_classes == 56
    for k in range(THESIS.num_classes):  # the thesis's 35 classes keep their ids
        assert EXTENDED.class_name(k) == THESIS.class_name(k)
    assert EXTENDED.class_index("sphere", "red") == 35 and EXTENDED.class_name(55) == ("pyramid", "purple")
    assert World.from_dict(json.loads(json.dumps(EXTENDED.to_dict()))) == EXTENDED
    with pytest.raises(ValueError, match="outside"):
        THESIS.class_name(35)


def test_extended_scenes_draw_every_shape_and_record_their_world():
    config = tiny_scene_config(world="extended")
    scenes = [sample_scene(config, 0, "clear", "train", i) for i in range(40)]
    shapes = {o.shape for s in scenes for o in s.objects}
    assert shapes == set(EXTENDED.shape_names), shapes
    data = scenes[0].to_dict()
    assert data["world"]["name"] == "extended" and world_of(data) == EXTENDED
    for obj in data["objects"]:
        assert obj["class"] == EXTENDED.class_index(obj["shape"], obj["color"])
    assert Scene.from_dict(data) == scenes[0]
    thesis = sample_scene(tiny_scene_config(), 0, "clear", "train", 0).to_dict()
    assert "world" not in thesis  # the thesis's scenes are written as they always were
    thesis["objects"][0] = {**thesis["objects"][0], "shape": "sphere"}
    with pytest.raises(SceneValidationError, match="objects\\[0\\].shape: unknown shape 'sphere'; world 'thesis'"):
        Scene.from_dict(thesis)


def test_the_new_shapes_are_rendered_alike_by_the_rasteriser_and_the_ray_caster(gl_renderer, ray_renderer):
    """Sphere, torus and pyramid: the same masks and depths from OpenGL and the exact ray caster; the sphere's
    silhouette is a disc of the object's size."""
    config = tiny_scene_config(resolution=48, views=6, world="extended")
    seen = set()
    for i in range(6):
        scene = sample_scene(config, 3, "clear", "val", i)
        a, b = gl_renderer.render(scene), ray_renderer.render(scene)
        assert (a.mask == b.mask).mean() > 0.998, scene.id
        same = (a.mask == b.mask) & (a.depth > 0)
        assert np.abs(a.depth - b.depth)[same].mean() < 2e-3
        seen |= {o.shape for o in scene.objects if (a.mask == o.id).any()}
    assert {"sphere", "torus", "pyramid"} <= seen, seen


def test_a_ray_at_the_sphere_stops_at_its_surface():
    from activescene.render.geometry import object_solid
    from activescene.render.raycast import intersect_solid
    from activescene.scene.types import SceneObject

    ball = object_solid(SceneObject(1, "sphere", "red", (0.3, -0.2, 0.0), 0.7), EXTENDED)
    origin = np.array([0.3, -2.0, 0.1])
    t, normal = intersect_solid(ball, origin, np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 0.2]]) / [[1.0], [1.0198039]])
    assert t[0] == pytest.approx(1.8 - 0.1, abs=1e-3) and normal[0] == pytest.approx([0, -1, 0], abs=0.05)
    assert math.isfinite(t[1]) is False  # 0.2 up per metre passes over it
    ring = object_solid(SceneObject(1, "torus", "red", (0.0, 0.0, 0.0), 0.0), EXTENDED)
    t, _ = intersect_solid(ring, np.array([-1.0, 0.0, 0.1]), np.array([[1.0, 0.0, 0.0]]))
    assert not math.isfinite(t[0])  # along its axis through the hole
    t, _ = intersect_solid(ring, np.array([-1.0, 0.0, 0.17]), np.array([[1.0, 0.0, 0.0]]))
    assert t[0] == pytest.approx(1 - 0.03, abs=2e-3)  # through the tube's top: its front face, 3 cm ahead of centre


def _box_obj(path, sizes=(1.0, 2.0, 4.0)) -> None:
    """An OBJ of a box ``sizes`` long in x, y, z (any units: the catalogue scales it into the object's cube)."""
    box = trimesh.creation.box(extents=sizes)
    box.export(path)


def _catalogue(tmp_path, shapes) -> str:
    path = tmp_path / "catalogue.yaml"
    path.write_text(json.dumps({"name": "boxes", "shapes": shapes}))
    return str(path)


def test_a_catalogue_of_meshes_is_drawn_rendered_and_hashed(tmp_path, gl_renderer, ray_renderer):
    (tmp_path / "meshes").mkdir()
    _box_obj(tmp_path / "meshes" / "slab.obj")
    cat = _catalogue(tmp_path, ["cube", {"name": "slab", "mesh": "meshes/slab.obj", "symmetry_deg": 180}])
    world = resolve_world("thesis", cat)
    assert world.shape_names == ("cube", "slab") and world.symmetry == {"cube": 90.0, "slab": 180.0}
    slab = world.shape("slab")
    assert slab.mesh == str((tmp_path / "meshes" / "slab.obj").resolve()) and len(slab.sha256) == 64
    config = tiny_scene_config(resolution=48, views=6, catalogue=cat, max_objects=8)
    scenes = (sample_scene(config, 0, "clear", "val", i) for i in range(20))
    scene = next(s for s in scenes if any(o.shape == "slab" for o in s.objects))
    assert scene.to_dict()["world"]["shapes"][1]["sha256"] == slab.sha256
    a, b = gl_renderer.render(scene), ray_renderer.render(scene)
    assert (a.mask == b.mask).mean() > 0.998
    from activescene.render.geometry import object_solid

    obj = next(o for o in scene.objects if o.shape == "slab")
    corners = np.concatenate([p.corners.reshape(-1, 3) for p in object_solid(obj, scene.world).parts])
    assert corners[:, 2].min() == pytest.approx(obj.position[2]) and np.ptp(corners[:, 2]) == pytest.approx(0.2)
    from activescene.scene import catalogue

    _box_obj(tmp_path / "meshes" / "slab.obj", (1.0, 2.0, 5.0))  # the file changes under the world
    catalogue._mesh_file.cache_clear()  # as a fresh process reads it
    with pytest.raises(ConfigError, match="changed since its world was made"):
        catalogue.load_mesh(slab, 0.2)


@pytest.mark.parametrize(
    ("shapes", "message"),
    [
        (["cube", "cube"], "each name once, got cube"),
        (["blob"], "'blob' is no built-in shape"),
        ([{"name": "slab", "mesh": "missing.obj"}], "missing.obj is not a file"),
        ([{"name": "slab", "mesh": "slab.txt"}], "is not one of .obj"),
        ([{"name": "slab", "mesh": "slab.obj", "symmetry_deg": 70}], "whole number of turns"),
        ([{"name": "slab", "mesh": "slab.obj", "symmetry_deg": True}], "degrees in \\(0, 360\\]"),
        ([{"name": "Slab", "mesh": "slab.obj"}], "lower-case"),
        ([{"name": "cube", "mesh": "slab.obj"}], "a built-in shape's; give the mesh another name"),
        ([{"name": "cone", "symmetry_deg": 30}], "keeps its own"),
        ([], "a list of 1 to"),
    ],
)
def test_a_bad_catalogue_is_refused_naming_the_entry(tmp_path, shapes, message):
    _box_obj(tmp_path / "slab.obj")
    (tmp_path / "slab.txt").write_text("x")
    with pytest.raises(ConfigError, match=message):
        resolve_world("thesis", _catalogue(tmp_path, shapes))
    with pytest.raises(ConfigError, match="both name the world"):
        resolve_world("extended", _catalogue(tmp_path, ["cube"]))
    with pytest.raises(ConfigError, match="unknown world 'galaxy'"):
        resolve_world("galaxy", None)


def test_a_mesh_that_is_no_mesh_is_refused_when_drawn(tmp_path):
    (tmp_path / "bad.obj").write_text("this is not an obj file\n")
    world = resolve_world("thesis", _catalogue(tmp_path, [{"name": "bad", "mesh": "bad.obj"}]))
    from activescene.scene.catalogue import load_mesh

    with pytest.raises(ConfigError, match="bad.obj: holds no triangles|not a mesh trimesh can read"):
        load_mesh(world.shape("bad"), 0.2)


def test_scene_config_bounds_follow_the_world():
    with pytest.raises(ConfigError, match="cannot be drawn from 35 classes"):
        tiny_scene_config(min_objects=36, max_objects=36, placement_radius=2.0, min_center_distance=0.0).validate()
    six = dataclasses.replace(tiny_scene_config(), clutter=dataclasses.replace(tiny_scene_config().clutter, shapes=6))
    six.validate()  # the clutter section is the cluttered split's alone
    lattice = dataclasses.replace(six.camera, rig="lattice", views=six.camera.lattice_views)
    with pytest.raises(ConfigError, match="6 shapes, but world 'thesis' has 5"):
        sample_scene(dataclasses.replace(six, camera=lattice), 0, "cluttered", "val", 0)
    sample_scene(dataclasses.replace(six, camera=lattice, world="extended"), 0, "cluttered", "val", 0)


def test_an_extended_model_learns_the_new_classes_and_a_thesis_model_refuses_them(tmp_path):
    """A model of the extended world has heads of 8 shapes and 56 + 3 pixel labels, trains on extended data
    (its loss falls) and names the new shapes in the query API; a thesis model is refused before a file of its
    run is written, naming model.world."""
    import activescene
    from activescene.data.generate import generate
    from activescene.data.read import read_scenes
    from activescene.models import build_model
    from activescene.train.loop import train
    from test_train import logged_losses

    config = tiny_dataset_config(resolution=32, views=6, scenes_per_shard=4)
    config = dataclasses.replace(config, scene=dataclasses.replace(config.scene, world="extended"))
    generate(tmp_path / "data", "clear", "train", 8, config, base_seed=2, progress=False)
    with pytest.raises(
        DatasetError, match="the model names cube, hollow_cube, diamond, cone, cylinder \\(model.world\\)"
    ):
        train(tiny_run_config(tmp_path / "data"), tmp_path / "refused", progress=False)
    assert not (tmp_path / "refused" / "checkpoint").exists()
    run = tiny_run_config(
        tmp_path / "data", updates=40, checkpoint_every=40, model={"world": "extended", "dense_weight": 0.5}
    )
    model = build_model(run.model)
    assert model.streams["position_to_class"].ns == 8
    train(run, tmp_path / "run", progress=False)
    losses = list(logged_losses(tmp_path / "run").values())
    assert sum(losses[-8:]) / 8 < 0.9 * sum(losses[:8]) / 8, losses
    saved = json.loads((tmp_path / "run" / "checkpoint" / "model.json").read_text())
    assert [s["name"] for s in saved["world"]["shapes"]][5:] == ["sphere", "torus", "pyramid"]
    scene = activescene.load_model(tmp_path / "run").observe()
    record = next(iter(read_scenes(tmp_path / "data" / "clear" / "train")))
    answer = scene.perceive_record(record, [0, 1, 2]).class_at((0.0, 1.2, 0.0), top_k=56)  # the room's centre
    assert {a.shape for a in answer} == set(EXTENDED.shape_names)
    assert scene.position_of("sphere", "red", listed_only=False) is not None
    with pytest.raises(ConfigError, match="shape 'blob': expected one of .*'pyramid'"):
        scene.position_of("blob", "red")


def test_model_world_takes_a_preset_a_catalogue_or_a_record(tmp_path):
    from activescene.config import from_dict, to_dict
    from activescene.models.config import ModelConfig

    assert from_dict(ModelConfig, {}).world == THESIS
    extended = from_dict(ModelConfig, {"world": "extended"})
    assert extended.num_shapes == 8 and from_dict(ModelConfig, to_dict(extended)).world == EXTENDED
    _box_obj(tmp_path / "slab.obj")
    cat = from_dict(ModelConfig, {"world": _catalogue(tmp_path, ["cone", {"name": "slab", "mesh": "slab.obj"}])})
    assert cat.world.shape_names == ("cone", "slab") and cat.world.shapes[1].mesh is None  # names, not files
    with pytest.raises(ConfigError, match="unknown world 'galaxy'"):
        from_dict(ModelConfig, {"world": "galaxy"})
    with pytest.raises(ConfigError, match="yaw stream answers for symmetries"):
        bent = _catalogue(tmp_path, [{"name": "slab", "mesh": "slab.obj", "symmetry_deg": 120}])
        from_dict(ModelConfig, {"world": bent, "streams": ["yaw"]})


def test_a_part_of_a_catalogue_keeps_its_world_and_moves_with_its_data(tmp_path):
    """The manifest records the world it was made of: a resumed generate after the catalogue changed is refused
    (the two shards would name classes differently), and verify checks every scene against that record, so the
    data pass where the catalogue has moved away and a scene of another world is named."""
    import shutil

    from activescene.cli import main

    folder = tmp_path / "cat"
    folder.mkdir()
    _box_obj(folder / "slab.obj")
    cat = folder / "c.json"
    cat.write_text(json.dumps({"name": "boxes", "shapes": ["cube", "sphere", {"name": "slab", "mesh": "slab.obj"}]}))
    args = ["generate", "--out", str(tmp_path / "d"), "--split", "clear", "--part", "val", "--scenes", "4"]
    args += ["--scenes-per-shard", "2", "--resolution", "32", "--views", "4", "--catalogue", str(cat), "--quiet"]
    assert main([*args, "--shards", "0"]) == 0
    part = tmp_path / "d" / "clear" / "val"
    assert json.loads((part / "manifest.json").read_text())["world"]["name"] == "boxes"
    cat.write_text(json.dumps({"name": "boxes", "shapes": ["sphere", "cube", {"name": "slab", "mesh": "slab.obj"}]}))
    assert main(args) == 2  # another world: refused, nothing mixed in
    assert not (part / "clear-val-000001.tar").exists()
    cat.write_text(json.dumps({"name": "boxes", "shapes": ["cube", "sphere", {"name": "slab", "mesh": "slab.obj"}]}))
    assert main(args) == 0 and main(["verify", str(part)]) == 0
    shutil.move(folder, tmp_path / "moved")  # the data stand alone: checked against the manifest's record
    assert main(["verify", str(part)]) == 0


def test_gate_and_tasks_refuse_another_world_and_demo_draws_the_model_s(tmp_path, capsys):
    from activescene.cli import main

    args = ["generate", "--out", str(tmp_path / "d"), "--split", "cluttered", "--part", "val", "--scenes", "1"]
    assert main([*args, "--resolution", "32", "--world", "extended", "--quiet"]) == 0
    capsys.readouterr()
    assert main(["gate", "--data", str(tmp_path / "d" / "cluttered" / "val"), "--task", "seek", "--episodes", "2"]) == 2
    assert "the seek task is defined on the thesis's world" in capsys.readouterr().err
    assert main(["generate", *args[1:], "--resolution", "32", "--world", "extended", "--catalogue", "x.yaml"]) == 2
    assert "--world and --catalogue both name the world" in capsys.readouterr().err


def test_a_flat_mesh_and_unknown_keys_are_refused(tmp_path):
    (tmp_path / "flat.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    world = resolve_world("thesis", _catalogue(tmp_path, [{"name": "flat", "mesh": "flat.obj"}]))
    from activescene.scene.catalogue import load_mesh

    with pytest.raises(ConfigError, match="span no volume"):
        load_mesh(world.shape("flat"), 0.2)
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['color'\]"):
        resolve_world("thesis", _catalogue(tmp_path, [{"name": "flat", "mesh": "flat.obj", "color": "red"}]))


def test_a_gltf_mesh_is_turned_from_y_up_to_the_world_s_z_up(tmp_path):
    from activescene.scene.catalogue import load_mesh

    trimesh.creation.box(extents=(1.0, 4.0, 2.0)).export(tmp_path / "tall.glb")  # tall along glTF's up, y
    trimesh.creation.box(extents=(1.0, 4.0, 2.0)).export(tmp_path / "tall.obj")  # tall along y, read as it is
    world = resolve_world("thesis", _catalogue(tmp_path, [{"name": n, "mesh": f"tall.{n}"} for n in ("glb", "obj")]))
    for name, tall_axis in (("glb", 2), ("obj", 1)):
        vertices, _ = load_mesh(world.shape(name), 0.2)
        extent = np.ptp(vertices, axis=0)
        assert int(extent.argmax()) == tall_axis and extent.max() == pytest.approx(0.2)
        assert vertices[:, 2].min() == pytest.approx(0.0)  # resting on the floor
