"""The query API, the examples, few-shot streams, the demo and the bundled model, on tiny models."""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import activescene
from activescene.config import from_dict
from activescene.data.read import read_scenes
from activescene.errors import ActivesceneError, CheckpointError, ConfigError
from activescene.fewshot import SlotHead, Task, few_shot, from_scratch, slot_features, task_by_name
from activescene.models import ModelConfig, build_model
from activescene.models.io import bundled_path, save_model
from activescene.query import ClassAnswer, SceneObject
from conftest import TINY_MODEL

ROOT = Path(__file__).resolve().parents[1]
FLOOR = 0.85
"""The bundled model's position -> class on 20 fixed fresh scenes must stay above this (it measured 0.979 when
bundled, 141 of 144 objects)."""


@pytest.fixture(scope="module", params=["scene_map", "cnn_lstm"])
def tiny_model_dir(request, tmp_path_factory):
    torch.manual_seed(0)
    folder = tmp_path_factory.mktemp(f"model-{request.param}")
    save_model(build_model(from_dict(ModelConfig, {**TINY_MODEL, "encoder": request.param})), folder)
    return folder


@pytest.fixture(scope="module")
def record(tiny_data):
    return next(iter(read_scenes(tiny_data / "occluded" / "test")))


def test_every_question_answers_with_plain_dataclasses(tiny_model_dir, record):
    model = activescene.load_model(tiny_model_dir)
    scene = model.observe().perceive_record(record, [0, 2, 4])
    assert scene.frames == 3 and scene.embedding.shape == (model.network.embedding_size,)
    objects = scene.objects()
    assert isinstance(objects, list) and all(isinstance(o, SceneObject) for o in objects)
    answer = scene.class_at((0.1, 1.2, 0.0))
    assert isinstance(answer, ClassAnswer) and 0 < answer.confidence <= 1
    assert answer.class_index == 7 * ["cube", "hollow_cube", "diamond", "cone", "cylinder"].index(answer.shape) + [
        "red",
        "green",
        "blue",
        "yellow",
        "white",
        "grey",
        "purple",
    ].index(answer.colour)
    where = scene.position_of("cone", "red", listed_only=False)
    assert where.shape == "cone" and where.colour == "red" and len(where.position) == 3
    assert isinstance(scene.pixel_class(10.5, 20.0), ClassAnswer)
    for neighbour in (scene.above(("cube", "blue")), scene.below(where)):
        assert neighbour is None or isinstance(neighbour, SceneObject)
    assert scene.neighbour(where) is None or isinstance(scene.neighbour(where), ClassAnswer)


def test_answers_are_those_of_the_streams(tiny_model_dir, record):
    """``class_at`` is position_to_class on the same embedding, scored by hand."""
    model = activescene.load_model(tiny_model_dir)
    scene = model.observe().perceive_record(record, [1, 3])
    net = model.network
    with torch.no_grad():
        emb = torch.from_numpy(scene.embedding)[None, None]
        pred = net.streams["position_to_class"](net.read(emb), {"position": torch.tensor([[[[0.2, 1.0, 0.0]]]])})
    pc, ps = pred["color"][0, 0, 0].softmax(-1), pred["shape"][0, 0, 0].softmax(-1)
    answer = scene.class_at((0.2, 1.0, 0.0))
    assert answer.confidence == pytest.approx(float(pc.max() * ps.max()), rel=1e-5)


def test_bad_frames_and_questions_are_refused_clearly(tiny_model_dir, record):
    scene = activescene.load_model(tiny_model_dir).observe()
    with pytest.raises(ConfigError, match="perceived no frame yet"):
        scene.objects()
    with pytest.raises(ConfigError, match=r"rgb: expected \(32, 32, 3\) uint8, got \(64, 64, 3\) uint8"):
        scene.perceive(np.zeros((64, 64, 3), np.uint8), np.zeros((64, 64), np.float32))
    with pytest.raises(ConfigError, match=r"rgb: expected \(32, 32, 3\) uint8, got \(32, 32, 3\) float64"):
        scene.perceive(np.zeros((32, 32, 3)), np.zeros((32, 32), np.float32))
    with pytest.raises(ConfigError, match=r"depth: expected \(32, 32\) float32 metres, got \(32, 32\) float64"):
        scene.perceive(record.rgb[0], record.depth[0].astype(np.float64))
    with pytest.raises(ConfigError, match="finite and non-negative"):
        scene.perceive(record.rgb[0], np.full((32, 32), -1.0, np.float32))
    scene.perceive(record.rgb[0], record.depth[0])
    with pytest.raises(ConfigError, match="shape 'sphere'"):
        scene.position_of("sphere", "red")
    with pytest.raises(ConfigError, match="colour 'pink'"):
        scene.above(("cube", "pink"))
    with pytest.raises(ConfigError, match="outside the 32 x 32 view"):
        scene.pixel_class(40, 3)
    with pytest.raises(ConfigError, match="no such run or model folder, and no bundled model of that name"):
        activescene.load_model("no-such-model")
    with pytest.raises(ConfigError, match="it was renamed cpu-small"):  # a bundle shipped under another name
        activescene.load_model("cpu-small-looks")


def test_nothing_there_is_an_answer(tiny_model_dir, record):
    """Where no object can stand, ``class_at`` says None; ``position_of`` an unlisted class says None; top_k
    lists the most probable classes in order, the first being the plain answer."""
    from activescene.query.scene import OBJECT_REACH

    scene = activescene.load_model(tiny_model_dir).observe().perceive_record(record, [0, 2])
    radius = scene.model.config.scene_map.ring_radius
    assert scene.class_at((0.0, radius, 0.0)) is not None
    assert scene.class_at((OBJECT_REACH + 0.01, radius, 0.0)) is None  # beyond the placement disc
    assert scene.class_at((0.0, radius + 5.0, 0.0)) is None  # outside the room
    assert scene.class_at((0.0, radius, 1.0)) is None and scene.class_at((0.0, radius, -0.5)) is None  # heights
    assert scene.class_at((0.0, 0.0, 0.0), top_k=3) == []
    top = scene.class_at((0.1, radius, 0.0), top_k=5)
    assert len(top) == 5 and len({t.class_index for t in top}) == 5
    assert [t.confidence for t in top] == sorted((t.confidence for t in top), reverse=True)
    assert top[0] == scene.class_at((0.1, radius, 0.0))
    every = scene.pixel_class(3.0, 4.0, top_k=35)
    assert sum(t.confidence for t in every) == pytest.approx(1.0, abs=1e-5)  # p(colour) p(shape) over 35 classes
    with pytest.raises(ConfigError, match="top_k: expected a whole number >= 1"):
        scene.class_at((0.0, radius, 0.0), top_k=0)
    listed = {o.class_index for o in scene.objects()}
    for shape in ("cube", "cone"):
        for colour in ("red", "blue"):
            answer = scene.position_of(shape, colour)
            index = 7 * ["cube", "hollow_cube", "diamond", "cone", "cylinder"].index(shape) + [
                "red",
                "green",
                "blue",
                "yellow",
                "white",
                "grey",
                "purple",
            ].index(colour)
            assert (answer is None) == (index not in listed)
            assert scene.position_of(shape, colour, listed_only=False) is not None


def test_perceive_takes_a_sequence_and_refuses_millimetres(tiny_model_dir, record):
    model = activescene.load_model(tiny_model_dir)
    one_by_one = model.observe().perceive_record(record, [0, 1, 2])
    at_once = model.observe().perceive(record.rgb[:3], record.depth[:3])
    assert at_once.frames == 3 and np.array_equal(at_once.embedding, one_by_one.embedding)
    with pytest.raises(ConfigError, match="millimetres"):
        model.observe().perceive(record.rgb[0], record.depth[0] * 1000)
    with pytest.raises(ConfigError, match="a sequence of frames"):
        model.observe().perceive(record.rgb[:3], record.depth[:2])


def test_an_empty_room_gets_answers_too(tiny_model_dir):
    """A view of nothing (the sky only, no depth): every question still answers, with a list of objects."""
    scene = activescene.load_model(tiny_model_dir).observe()
    scene.perceive(np.zeros((32, 32, 3), np.uint8), np.zeros((32, 32), np.float32))
    assert isinstance(scene.objects(), list)
    assert isinstance(scene.class_at((0.0, 1.2, 0.0)), ClassAnswer)


@pytest.mark.slow
@pytest.mark.parametrize("script", ["red_below_blue_cone.py", "pick_objects.py"])
def test_the_examples_run(script, tiny_data, tmp_path):
    torch.manual_seed(0)
    save_model(build_model(from_dict(ModelConfig, {**TINY_MODEL, "encoder": "scene_map"})), tmp_path / "m")
    result = subprocess.run(
        [
            sys.executable,
            str(ROOT / "examples" / script),
            "--model",
            str(tmp_path / "m"),
            "--data",
            str(tiny_data / "occluded" / "test"),
            "--scene",
            "1",
        ],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stderr
    assert "scene occluded-test-000001" in result.stdout and "truth:" in result.stdout


def test_the_red_below_a_blue_cone_program_follows_the_thesis(monkeypatch):
    sys.path.insert(0, str(ROOT / "examples"))
    import red_below_blue_cone as program

    red = SceneObject("cube", "red", 0, (0.0, 1.0, 0.0), 0.9)
    red2 = SceneObject("cylinder", "red", 28, (0.3, 1.0, 0.0), 0.8)
    blue_cone = SceneObject("cone", "blue", 23, (0.0, 1.0, 0.2), 0.7)

    class Fake:
        def objects(self):
            return [red, red2, blue_cone]

        def above(self, obj):
            return {red: blue_cone, red2: SceneObject("cone", "green", 22, (0, 0, 0), 0.5)}.get(obj)

    assert program.red_objects_below_a_blue_cone(Fake()) == [red]


def test_few_shot_on_a_frozen_embedding_learns_a_trivial_task(tiny_data, tiny_model_dir):
    """A task whose label is the scene's first object's colour being red or not is learnable only from the
    scenes; a constant task (every label 1) is learned exactly."""
    model = activescene.load_model(tiny_model_dir).network
    always = Task("always", lambda meta: 1, 2)
    train, test = tiny_data / "clear" / "train", tiny_data / "occluded" / "test"
    result = few_shot(model, always, train, test, train_scenes=8, test_scenes=4, steps=60, resamples=50).result
    assert result["value"] == 1.0 and result["positive_rate"] == 1.0 and result["train_accuracy"] == 1.0
    assert not any(p.requires_grad for p in model.parameters()), "the embedding stays frozen"
    contains = task_by_name("contains-red")
    labels = [contains.label(r.meta) for r in read_scenes(test)]
    result = few_shot(model, contains, train, test, train_scenes=8, test_scenes=4, steps=20, resamples=50).result
    assert result["positive_rate"] == pytest.approx(np.mean(labels)) and result["low"] <= result["value"]
    scratch = from_scratch(
        activescene.load_model(tiny_model_dir).network,
        always,
        train,
        test,
        train_scenes=8,
        test_scenes=4,
        steps=5,
        batch=2,
        resamples=50,
    )
    assert scratch["method"] == "from scratch" and 0 <= scratch["value"] <= 1


def test_the_slot_head_reads_what_enumerate_lists(tiny_model_dir):
    """``slot_features`` holds the enumerate stream's own slots (has-more logit, probabilities, height); a
    slot head learns a count of listed objects exactly (its one-hot count is a lookup), where the task's
    label is computed by hand from the same features."""
    model = activescene.load_model(tiny_model_dir).network.eval()
    cap = model.config.enumerate_cap
    emb = model.embed(torch.rand(3, 2, 4, model.config.resolution, model.config.resolution))[:, -1]
    with torch.no_grad():
        features = slot_features(model, emb)
        slots = model.streams["enumerate"].slots(model.read(emb[:, None]))
    assert features.shape == (3, cap, 2 + 7 + 5 + 35)
    assert torch.equal(features[..., 0], slots["more"][:, 0])
    assert torch.allclose(features[..., 1:8].sum(-1), torch.ones(3, cap)) and torch.allclose(
        features[..., 13:48].sum(-1), torch.ones(3, cap), atol=1e-5
    )
    torch.manual_seed(0)
    x = torch.randn(64, cap, features.shape[-1]) * 3  # slots of made-up scenes
    y = (x[..., 0] > 0).sum(1)  # how many slots say "more"
    head = SlotHead(model, cap + 1)
    opt = torch.optim.Adam(head.parameters(), 0.05)
    for _ in range(300):
        loss = torch.nn.functional.cross_entropy(head(x), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert (head(x).argmax(-1) == y).all()


def test_the_from_scratch_baseline_trains_the_stream_its_head_reads(tiny_data, tiny_model_dir, monkeypatch):
    """With the slot head, the fresh model's enumerate stream learns beside its encoder; the cells head
    reads the map, and a head of no known kind is refused by name."""
    import activescene.fewshot as fewshot

    built = []
    monkeypatch.setattr(fewshot, "build_model", lambda config: built.append(build_model(config)) or built[-1])
    model = activescene.load_model(tiny_model_dir).network
    train, test = tiny_data / "clear" / "train", tiny_data / "occluded" / "test"
    always = Task("always", lambda meta: 1, 2)
    torch.manual_seed(0)
    before = build_model(model.config).streams["enumerate"].state_dict()  # the fresh model's seeded start
    from_scratch(model, always, train, test, train_scenes=4, test_scenes=2, steps=2, batch=2, resamples=10)
    after = built[-1].streams["enumerate"].state_dict()
    assert any(not torch.equal(before[k], after[k]) for k in before), "the enumerate stream was not trained"
    cells = few_shot(
        model, always, train, test, train_scenes=4, test_scenes=2, steps=5, resamples=10, head="cells"
    ).result
    assert cells["head"] == "cells" and 0 <= cells["value"] <= 1
    with pytest.raises(ConfigError, match="few-shot head 'mlp'"):
        few_shot(model, always, train, test, train_scenes=4, test_scenes=2, steps=5, head="mlp")


def test_tasks_label_scenes_by_hand():
    meta = {
        "objects": [{"color": "red", "shape": "cone", "below": None}, {"color": "blue", "shape": "cube", "below": 1}]
    }
    assert task_by_name("contains-red").label(meta) == 1 and task_by_name("contains-green").label(meta) == 0
    assert task_by_name("contains-cone").label(meta) == 1 and task_by_name("contains-diamond").label(meta) == 0
    assert task_by_name("count-objects").label(meta) == 2 and task_by_name("any-stacked").label(meta) == 1
    assert task_by_name("count-stacked").label(meta) == 1 and task_by_name("count-stacked").label({"objects": []}) == 0
    with pytest.raises(ConfigError, match="neither a colour"):
        task_by_name("contains-Pink!")
    assert task_by_name("contains-pink").shape == "pink"  # a shape's name: the model's world says (few_shot)
    with pytest.raises(ConfigError, match="expected contains-COLOUR"):
        task_by_name("is-pretty")


def test_the_demo_writes_a_picture_and_answers(tiny_model_dir, tmp_path):
    from activescene.demo import run_demo

    result = run_demo(activescene.load_model(tiny_model_dir), tmp_path / "demo", seed=3)
    assert result.picture == tmp_path / "demo.png" and result.picture.stat().st_size > 20_000
    text = "\n".join(result.answers)
    assert "What is there?" in text and "What is stacked?" in text and "What is at" in text


@pytest.mark.parametrize(
    "name",
    ["cpu-small", *(pytest.param(n, marks=pytest.mark.slow) for n in ("cpu-small-plain", "cpu-small-extended"))],
)
def test_the_bundled_model_loads_and_still_scores_above_its_floor(name):
    """A regression guard for the bundles of the scene model: on 20 fixed fresh scenes of its world position ->
    class stays above a floor well under what their evaluations report (README, docs/results.md)."""
    from activescene.demo import fresh_scene, trajectory_views
    from activescene.query import provenance

    if not (bundled_path(name) / "model.safetensors").exists():
        pytest.skip(f"no bundled {name}")
    model = activescene.load_model(name)
    assert provenance(name)["step"] == model.step > 0
    right = total = 0
    for seed in range(20):
        record = fresh_scene(model.config.resolution, seed=1000 + seed, world=model.config.world.name)
        views = trajectory_views(record)
        scene = model.observe().perceive_record(record, views)
        base = np.linalg.inv(np.asarray(record.meta["views"][views[-1]]["base_to_world"]))
        for obj in record.meta["objects"]:
            ego = (base @ np.array([*obj["position"], 1.0]))[:3]
            answer = scene.class_at(tuple(ego))
            right += (answer.shape, answer.colour) == (obj["shape"], obj["color"])
            total += 1
    assert right / total > FLOOR, f"position -> class {right / total:.2f} on 20 fresh scenes"


@pytest.mark.skipif(not (bundled_path("cpu-small") / "model.safetensors").exists(), reason="no bundled model")
def test_to_room_from_the_models_own_pose_matches_the_truth():
    """``Scene.pose`` and ``Scene.to_room`` use the model's pose estimate, never the truth: on fresh scenes they
    must land near the true azimuth and the true room positions (``ego_to_room`` with the true pose)."""
    from activescene.demo import fresh_scene, trajectory_views
    from activescene.query import ego_to_room

    model = activescene.load_model("cpu-small")
    errors = []
    for seed in range(5):
        record = fresh_scene(model.config.resolution, seed=2000 + seed)
        views = trajectory_views(record)
        scene = model.observe().perceive_record(record, views)
        truth = record.meta["views"][views[-1]]
        error = (scene.pose()["azimuth_deg"] - truth["azimuth_deg"] + 180) % 360 - 180
        errors.append(abs(error))
        assert abs(error) < 20, f"azimuth off by {error:.1f} degrees"
        base = np.asarray(truth["base_to_world"])
        for obj in record.meta["objects"]:
            ego = (np.linalg.inv(base) @ np.array([*obj["position"], 1.0]))[:3]
            assert np.allclose(ego_to_room(base, ego), obj["position"], atol=1e-9)
            # the room position turns with the estimate's azimuth error about the camera (a chord of that angle
            # at the object's distance), plus 0.1 m for the estimate's position
            chord = 2 * np.linalg.norm(ego[:2]) * np.sin(np.radians(abs(error)) / 2)
            off = np.linalg.norm(np.subtract(scene.to_room(ego), obj["position"]))
            assert 1e-6 < off < 0.1 + 1.2 * chord  # never exactly the truth: the estimate, not the true pose
    assert np.median(errors) < 8, f"azimuth errors {np.round(errors, 1)} degrees"


@pytest.mark.slow
def test_the_query_benchmark_runs(tmp_path):
    torch.manual_seed(0)
    save_model(build_model(from_dict(ModelConfig, {**TINY_MODEL, "encoder": "scene_map"})), tmp_path / "m")
    out = tmp_path / "query.json"
    result = subprocess.run(
        [
            sys.executable,
            str(ROOT / "benchmarks" / "query.py"),
            "--model",
            str(tmp_path / "m"),
            "--repeats",
            "1",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stderr
    assert len(result.stdout.strip().splitlines()) == 1 and out.exists()


def test_bundle_ships_a_run_with_its_provenance(tiny_data, tmp_path, monkeypatch):
    from activescene.bundle import bundle
    from activescene.models.io import load
    from activescene.train import train
    from conftest import tiny_run_config

    run = tmp_path / "run"
    train(tiny_run_config(tiny_data, updates=2), run, progress=False)
    (run / "eval").mkdir()
    (run / "eval" / "tables.md").write_text("| a table |\n")
    folder = bundle(run, "tiny", command="how it was made", root=tmp_path / "bundled")
    assert {p.name for p in folder.iterdir()} == {
        "model.safetensors",
        "model.json",
        "checksums.json",
        "provenance.json",
        "evaluation.md",
    }
    import json

    provenance = json.loads((folder / "provenance.json").read_text())
    assert provenance["step"] == 2 and provenance["command"] == "how it was made" and provenance["config"]
    assert load(folder).model.config == load(run).model.config
    with pytest.raises(ConfigError, match="no checkpoint to bundle"):
        bundle(tmp_path / "bundled", "again", root=tmp_path / "elsewhere")
    # --force replaces it whole (old aside, new in, old removed), one writer at a time; work folders are no models
    import fcntl

    from activescene.active.greedy import FEATURES, Scorer
    from activescene.active.greedy_store import save_scorer  # a learned policy beside the run travels
    from activescene.bundle import bundle_lock
    from activescene.locks import FolderBusyError
    from activescene.models import io

    save_scorer(Scorer(len(FEATURES["seek"]), 8), run, {"task": "seek"})
    weights = run / "greedy-seek.safetensors"
    good = weights.read_bytes()
    weights.write_bytes(good[:-1] + bytes([good[-1] ^ 1]))
    with pytest.raises(CheckpointError, match="greedy-seek.safetensors: missing, unreadable or not matching"):
        bundle(run, "tiny", root=tmp_path / "bundled", force=True)  # a corrupt policy is refused, not shipped
    weights.write_bytes(good)
    again = bundle(run, "tiny", command="made again", root=tmp_path / "bundled", force=True)
    assert json.loads((again / "provenance.json").read_text())["command"] == "made again"
    listed = json.loads((again / "checksums.json").read_text())["sha256"]
    assert {"greedy-seek.json", "greedy-seek.safetensors"} <= set(listed) and not (
        again / "greedy-census.json"
    ).exists()
    assert sorted(p.name for p in (tmp_path / "bundled").iterdir()) == [".tiny.lock", "tiny"]
    with open(tmp_path / "bundled" / ".tiny.lock", "a") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(FolderBusyError, match="another bundle of this name is being written"):
            bundle(run, "tiny", root=tmp_path / "bundled", force=True)
    with bundle_lock(tmp_path / "bundled" / "tiny"):
        pass  # free again
    shutil.copytree(again, tmp_path / "bundled" / ".tiny.new")  # a killed bundle's leftover
    monkeypatch.setattr(io, "BUNDLED", tmp_path / "bundled")
    assert io.bundled_names() == ["tiny"]
    # killed between its two renames: the old one, aside, is still the model of that name, and guarded
    again.rename(tmp_path / "bundled" / ".tiny.old")
    assert io.bundled_names() == ["tiny"] and io.bundled_path("tiny").name == ".tiny.old"
    assert load("tiny").model.config == load(run).model.config
    with pytest.raises(ConfigError, match="already holds a bundled model"):
        bundle(run, "tiny", root=tmp_path / "bundled")
    # the next --force after such a kill puts the model back under its name, takes the name's one lock and removes
    # the old one aside (it went into .tiny.old, under a lock of its own, which a second bundle did not see)
    assert bundle(run, "tiny", force=True) == tmp_path / "bundled" / "tiny"
    assert sorted(p.name for p in (tmp_path / "bundled").iterdir()) == [".tiny.lock", "tiny"]  # no work folder left


def test_a_task_may_spell_colour_either_way_and_a_broken_one_is_named(tiny_data):
    from activescene.errors import ConfigError
    from activescene.fewshot import labels_of

    train = tiny_data / "clear" / "train"
    red = task_by_name("contains-red")
    api = Task("red-api", lambda meta: any(o["colour"] == "red" for o in meta["objects"]), 2)
    assert labels_of(train, 4, api).tolist() == labels_of(train, 4, red).tolist()
    with pytest.raises(ConfigError, match=r"task typo: its label function failed on scene 0 .*KeyError: 'colr'"):
        labels_of(train, 2, Task("typo", lambda meta: meta["objects"][0]["colr"], 2))
    with pytest.raises(ConfigError, match="label 'red' of scene 0 outside 0..1"):
        labels_of(train, 2, Task("text", lambda meta: "red", 2))


def test_weights_without_checksums_are_refused(tiny_model_dir, tmp_path):
    import shutil

    from activescene.errors import CheckpointError

    folder = tmp_path / "m"
    shutil.copytree(tiny_model_dir, folder)
    (folder / "checksums.json").unlink()
    with pytest.raises(CheckpointError, match=r"no checksums.json, so its weights cannot be checked; refused"):
        activescene.load_model(folder)


def test_a_damaged_newest_checkpoint_is_named_when_passed_over(tiny_data, tmp_path, capsys):
    import shutil

    from activescene.train import train
    from conftest import tiny_run_config

    run = tmp_path / "run"
    train(tiny_run_config(tiny_data, updates=4, checkpoint_every=2), run, progress=False, stop_at=2)
    (run / "checkpoint").rename(run / "checkpoint.old")  # an interrupted swap: old = step 2
    train(tiny_run_config(tiny_data, updates=4, checkpoint_every=2), tmp_path / "other", progress=False)
    shutil.copytree(tmp_path / "other" / "checkpoint", run / "checkpoint")  # step 4, then damaged
    weights = run / "checkpoint" / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[:-8] + b"\0" * 8)
    capsys.readouterr()
    model = activescene.load_model(run)
    err = capsys.readouterr().err
    assert model.step == 2 and "passed over a damaged checkpoint" in err and str(weights) in err


def _slots(colours, shapes, p_more, on=None):
    """Hand-made slot features (B, K, 49): has-more logit, one-hot colour, shape and class, height."""
    from activescene.fewshot import NC
    from activescene.scene.world import THESIS

    NS = THESIS.num_shapes

    colours, shapes, p_more = (torch.as_tensor(a) for a in (colours, shapes, p_more))
    on = torch.zeros_like(p_more) if on is None else torch.as_tensor(on, dtype=torch.float32)
    colour = torch.nn.functional.one_hot(colours, NC).float()
    shape = torch.nn.functional.one_hot(shapes, NS).float()
    joint = (colour[..., :, None] * shape[..., None, :]).flatten(-2)
    logit = torch.logit(p_more.float())
    return torch.cat([logit[..., None], colour, shape, joint, on[..., None]], -1)


def test_the_program_head_picks_the_program_that_labels_the_scenes():
    """Labels made by a known program (the number of listed red objects, listing at 0.3) on random listings:
    the head picks that program from 20 scenes, names it, and labels fresh scenes the same way."""
    from types import SimpleNamespace

    from activescene.fewshot import ProgramHead
    from activescene.scene.world import THESIS

    g = torch.Generator().manual_seed(0)
    B, K = 60, 8
    colours, shapes = torch.randint(0, 7, (B, K), generator=g), torch.randint(0, 5, (B, K), generator=g)
    p = torch.tensor([0.9, 0.8, 0.6, 0.45, 0.35, 0.1, 0.05, 0.02]).expand(B, K)  # 5 listed at 0.3, 3 at 0.5
    x = _slots(colours, shapes, p)
    truth = ((colours == 0) & (torch.arange(K) < 5)).sum(1).clamp(max=10)
    head = ProgramHead(None, 11)
    assert head.fit(x[:20], truth[:20]) == 1.0
    assert head.describe() == "the number of listed red objects (listing threshold 0.3)"
    assert torch.equal(head(x[20:]).argmax(-1), truth[20:])
    red_cones = ((colours == 0) & (shapes == 3) & (torch.arange(K) < 5)).sum(1).clamp(max=1)
    # calibrated at 0.3
    class_head = ProgramHead(
        SimpleNamespace(config=SimpleNamespace(list_threshold=0.3, world=THESIS)), 2
    )  # calibrated at 0.3
    class_head.fit(x, red_cones)
    assert class_head.describe() == "the number of listed red cones (listing threshold 0.3)"
    assert ProgramHead(None, 2).fit(x, red_cones) < 1.0  # at the thesis's 0.5 the few red cones in slots 4 and 5
    # disagree on too few scenes for the labels to overrule the model's threshold (the next test)
    none_blue = ((colours == 2) & (torch.arange(K) < 3)).sum(1).eq(0).long()  # 0.5: the first three slots
    binary = ProgramHead(None, 2)
    binary.fit(x[:20], none_blue[:20])
    assert binary.describe() == "whether the listing has no blue objects (listing threshold 0.5)"


def test_the_program_head_keeps_the_models_threshold_unless_the_labels_clearly_prefer_another():
    """The listing threshold is the model's own (calibrated on val); a program at another one is taken only on a
    significant McNemar lead over the training scenes where the two disagree, never on a lead of a scene or two."""
    from types import SimpleNamespace

    from activescene.fewshot import ProgramHead
    from activescene.fewshot.heads import mcnemar_p
    from activescene.scene.world import THESIS

    assert mcnemar_p(0, 0) == 1.0 and abs(mcnemar_p(6, 0) - 2 * 0.5**6) < 1e-12 and mcnemar_p(3, 1) > 0.5
    g = torch.Generator().manual_seed(1)
    B, K = 60, 8
    colours, shapes = torch.randint(0, 7, (B, K), generator=g), torch.randint(0, 5, (B, K), generator=g)
    p = torch.tensor([0.9, 0.8, 0.6, 0.45, 0.35, 0.1, 0.05, 0.02]).expand(B, K)
    x = _slots(colours, shapes, p)
    at_03 = ((colours == 0) & (torch.arange(K) < 5)).sum(1)  # red objects listed at 0.3
    at_05 = ((colours == 0) & (torch.arange(K) < 3)).sum(1)
    differ = torch.nonzero(at_03 != at_05).flatten()
    few = torch.cat([torch.nonzero(at_03 == at_05).flatten()[:10], differ[:2]])  # 0.3 right on 2 more scenes
    kept = ProgramHead(None, 11)
    assert kept.fit(x[few], at_03[few]) < 1.0
    assert kept.describe() == "the number of listed red objects (listing threshold 0.5)"
    assert "not clearly better" in kept.choice_note and "2 training scenes right against 0" in kept.choice_note
    model = SimpleNamespace(config=SimpleNamespace(list_threshold=0.32, world=THESIS))  # calibrated: the nearest, 0.3
    own = ProgramHead(model, 11)
    assert own.fit(x[few], at_03[few]) == 1.0 and own.choice_note == "the model's listing threshold 0.3"
    many = torch.cat([few, differ[2:8]])
    clear = ProgramHead(None, 11)
    assert clear.fit(x[many], at_03[many]) == 1.0 and "clearly prefer" in clear.choice_note


def test_a_few_shot_head_is_asked_saved_and_loaded(tiny_data, tiny_model_dir, tmp_path):
    from activescene.fewshot import load_head
    from activescene.fewshot import markdown_rows as fewshot_rows

    model = activescene.load_model(tiny_model_dir)
    train, test = tiny_data / "clear" / "train", tiny_data / "occluded" / "test"
    head = activescene.few_shot(
        model, "count-objects", train, test, train_scenes=8, test_scenes=4, head="program", resamples=20
    )
    assert head.result["program"].startswith(("the number of listed", "whether the listing has no", "always "))
    assert head.result["program_choice"].startswith(("the model's listing threshold", "threshold "))
    assert "draws" not in head.result  # 8 of the 8 training scenes: one draw
    two = activescene.few_shot(
        model, "count-objects", train, test, train_scenes=4, test_scenes=4, head="program", resamples=20
    )
    draws = two.result["draws"]  # the default 5, as many as 8 scenes hold: two disjoint sets of 4
    assert draws["count"] == 2 == len(draws["accuracy"]) == len(draws["programs"])
    assert draws["accuracy"][0] == two.result["value"] and draws["min"] <= draws["median"] <= draws["max"]
    assert "to" in fewshot_rows([two.result]).splitlines()[2].split("|")[7]
    record = next(iter(read_scenes(test)))
    scene = model.observe().perceive_record(record, [0, 1, 2])
    answer = scene.ask(head)
    assert answer == int(head.predict(model.network, torch.from_numpy(scene.embedding)[None]))
    folder = head.save(tmp_path / "head")
    again = activescene.load_head(folder, model)
    assert again.task.name == "count-objects" and scene.ask(again) == answer
    slots = few_shot(model, "contains-red", train, test, train_scenes=8, test_scenes=4, steps=5, resamples=20)
    slots.save(tmp_path / "slots")
    assert scene.ask(activescene.load_head(tmp_path / "slots", model)) == scene.ask(slots)
    import safetensors.torch
    from safetensors import SafetensorError

    def full(*args, **kw):  # what safetensors raises on a full disk: no errno
        raise SafetensorError('Error while serializing: IoError(Os { code: 28, message: "No space left on device" })')

    real = safetensors.torch.save_file
    safetensors.torch.save_file = full
    try:  # a full disk: the disk-full OSError naming the file, and no folder of a head half-written
        with pytest.raises(OSError, match="No space left on device") as caught:
            slots.save(tmp_path / "full")
    finally:
        safetensors.torch.save_file = real
    assert caught.value.filename == str(tmp_path / "full" / "head.safetensors") and not (tmp_path / "full").exists()
    for bad in ("x", None, tmp_path / "slots"):  # a head's name or folder is not a head: one line, naming ask
        with pytest.raises(ConfigError, match="ask: expected a few-shot head"):
            scene.ask(bad)
    for bad in ("x", "abc", None, [1.0, 2.0], [True, False, True], [0.0, float("nan"), 0.0]):
        with pytest.raises(ConfigError, match="position: expected three finite numbers"):
            scene.to_room(bad)
    custom = Task("two-or-more", lambda meta: int(len(meta["objects"]) >= 2), 2)
    activescene.few_shot(model, custom, train, test, train_scenes=8, test_scenes=4, head="program").save(tmp_path / "c")
    with pytest.raises(ConfigError, match="not a built-in one; pass its Task"):
        load_head(tmp_path / "c", model)
    assert load_head(tmp_path / "c", model, task=custom).task is custom
    with pytest.raises(ConfigError, match="not a saved few-shot head"):
        load_head(tmp_path / "nothing", model)
    with pytest.raises(ConfigError, match="--save .*: not empty"):
        head.save(tmp_path / "head")  # another head is there: refused, not overwritten
    torch.manual_seed(1)
    other = build_model(model.network.config)
    with pytest.raises(ConfigError, match="a head learned on another model"):
        load_head(folder, other)
    # A flipped bit anywhere in the head's two files is refused, never answered with; so is a head without
    # checksums (it cannot be checked).
    from activescene.errors import CheckpointError

    for name in ("head.json", "head.safetensors"):
        data = (folder / name).read_bytes()
        for at in (0, len(data) // 2, len(data) - 1):
            damaged = tmp_path / f"flip-{name}-{at}"
            shutil.copytree(folder, damaged)
            (damaged / name).write_bytes(data[:at] + bytes([data[at] ^ 1]) + data[at + 1 :])
            with pytest.raises(CheckpointError, match=f"{name}: does not match its SHA-256"):
                load_head(damaged, model)
    (tmp_path / "unchecked").mkdir()
    for name in ("head.json", "head.safetensors"):
        shutil.copy(folder / name, tmp_path / "unchecked" / name)
    with pytest.raises(CheckpointError, match="no checksums.json, so the head cannot be checked"):
        load_head(tmp_path / "unchecked", model)


def test_few_shot_cli_takes_a_task_of_ones_own_and_keeps_the_head(
    tiny_data, tiny_model_dir, tmp_path, monkeypatch, capsys
):
    from activescene.cli import main

    (tmp_path / "mytasks.py").write_text("def many(meta):\n    return int(len(meta['objects']) >= 3)\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    data = tmp_path / "data"
    (data / "clear").mkdir(parents=True)
    (data / "clear" / "train").symlink_to(tiny_data / "clear" / "train")
    (data / "clear" / "test").symlink_to(tiny_data / "occluded" / "test")
    argv = [
        "few-shot",
        "mytasks:many",
        "--model",
        str(tiny_model_dir),
        "--data",
        str(data),
        "--split",
        "clear",
        "--train-scenes",
        "4",
        "--test-scenes",
        "2",
        "--head",
        "program",
        "--save",
        "head",
        "--quiet",
    ]
    assert main(argv) == 0, capsys.readouterr().err
    out = capsys.readouterr().out
    assert "| mytasks:many | frozen embedding | program: " in out and (tmp_path / "head" / "head.json").exists()
    assert main([*argv[:1], "mytasks:nothing", *argv[2:]]) == 2
    assert "mytasks has no Task or function 'nothing'" in capsys.readouterr().err


def test_the_rerun_recording_holds_the_scene_and_the_models_beliefs(tiny_data, tmp_path):
    """The recording, read back with the SDK: every frame's camera, images and room points, the truth once,
    and with a scene_map model its estimate, listing and map per frame; the room points of an object's pixels
    lie on that object."""
    pytest.importorskip("rerun")
    from activescene.data.codec import SceneRecord
    from activescene.viewer import depth_points, read_entities, record_scene

    record = next(iter(read_scenes(tiny_data / "occluded" / "test")))
    torch.manual_seed(0)
    save_model(build_model(from_dict(ModelConfig, {**TINY_MODEL, "encoder": "scene_map"})), tmp_path / "m")
    path = record_scene(record, tmp_path / "scene.rrd", [0, 1, 2], activescene.load_model(tmp_path / "m"))
    rows = read_entities(path)
    for entity in ("camera", "camera/image", "camera/image/rgb", "camera/image/depth", "points", "estimate", "listed"):
        assert rows[f"/room/{entity}"] == 3, entity
    assert rows["/map/objectness"] == 3 and rows["/room/truth"] == 1
    plain = read_entities(record_scene(record, tmp_path / "plain.rrd"))
    assert plain["/room/camera"] == record.rgb.shape[0] and "/room/listed" not in plain
    for view in range(record.rgb.shape[0]):
        for obj in record.meta["objects"]:
            on = record.mask[view] == obj["id"]
            if on.sum() < 5:
                continue
            only = SceneRecord(record.key, record.meta, record.rgb, np.where(on, record.depth, 0), record.mask)
            points, _ = depth_points(only, view)
            gap = np.linalg.norm(points[:, :2].mean(0) - np.asarray(obj["position"][:2]))
            assert gap < 0.15 and (points[:, 2] > -0.01).all() and (points[:, 2] < 0.45).all(), (view, obj["id"])
    with pytest.raises(ConfigError, match="name a .rrd file"):
        record_scene(record, tmp_path / "scene.png")


def test_calibrate_scores_every_threshold_and_writes_the_choice(tiny_data, tiny_model_dir, tmp_path):
    """One pass scores the listing at each threshold: the result at 0.5 is the evaluation's own enumerate
    success; the choice written into model.json keeps the folder verifiable and changes what is listed."""
    import shutil

    from activescene.data.generate import generate
    from activescene.evaluate.calibrate import listing_curve, set_list_threshold
    from activescene.evaluate.scoring import score_split
    from activescene.models.io import load
    from conftest import tiny_dataset_config

    model = load(tiny_model_dir).model
    generate(tmp_path / "d", "occluded", "val", 4, tiny_dataset_config(), progress=False)
    val = tmp_path / "d" / "occluded" / "val"
    curve = listing_curve(model, val, thresholds=(0.2, 0.5, 0.8))
    num, den = score_split(model, val)["enumerate"]
    assert curve["success"][1] == pytest.approx(float(num.sum() / den.sum()), abs=1e-6)
    assert curve["best"] in (0.2, 0.5, 0.8) and curve["scenes"] == len(num)
    with pytest.raises(ActivesceneError, match="is a test part; expected val"):
        listing_curve(model, tiny_data / "occluded" / "test")
    folder = tmp_path / "m"
    shutil.copytree(tiny_model_dir, folder)
    set_list_threshold(folder, 0.01)  # lists every slot
    calibrated = activescene.load_model(folder)  # checksums re-written: still loads verified
    assert calibrated.config.list_threshold == 0.01
    record = next(iter(read_scenes(val)))
    listed = calibrated.observe().perceive_record(record, [0, 1]).objects()
    assert len(listed) == calibrated.config.enumerate_cap


def test_the_pose_filter_is_chosen_on_val_and_kept_as_a_decision_rule(tmp_path):
    """pose_sigma_curve scores pure dead reckoning and a filter on the same clips (dead reckoning gives what the
    evaluation gives); set_decoding writes the choice and keeps the folder verifiable, and refuses a weight."""
    from activescene.config import from_dict
    from activescene.data.generate import generate
    from activescene.evaluate.calibrate import pose_sigma_curve, set_decoding
    from activescene.evaluate.scoring import score_split
    from activescene.models import ModelConfig, build_model
    from activescene.models.io import save_model
    from conftest import tiny_dataset_config, tiny_model

    torch.manual_seed(0)
    model = build_model(from_dict(ModelConfig, tiny_model(encoder="scene_map", odometry=True))).eval()
    generate(tmp_path / "d", "occluded", "val", 4, tiny_dataset_config(), progress=False)
    val = tmp_path / "d" / "occluded" / "val"
    curve = pose_sigma_curve(model, [val], [(), (5.0, 0.1)], max_scenes=4)
    assert curve["scenes"] == 4 and curve["scored"] == {str(val): 4}
    matching = build_model(from_dict(ModelConfig, tiny_model(encoder="scene_map", odometry=True, register=True)))
    with_none = pose_sigma_curve(matching.eval(), [val], [None, ()], max_scenes=2)  # no odometry: no matching
    assert len(with_none["rows"]) == 2 and with_none["scenes"] == 2 and matching.config.scene_map.register
    num, den = score_split(model, val)["position_to_class"]
    assert curve["rows"][0][str(val)]["position_to_class"] == pytest.approx(float(num.sum() / den.sum()), abs=1e-6)
    assert curve["best"] in ([], [5.0, 0.1]) and model.encoder.config.scene_map.pose_sigma == ()
    folder = tmp_path / "m"
    save_model(model, folder)
    set_decoding(folder, {"scene_map.pose_sigma": (5.0, 0.1)})
    assert activescene.load_model(folder).config.scene_map.pose_sigma == (5.0, 0.1)
    with pytest.raises(ActivesceneError, match="only decision rules"):
        set_decoding(folder, {"channels": 8})


def test_calibrate_chooses_every_rule_from_the_command_line_and_convert_keeps_the_answers(tmp_path, capsys):
    """``calibrate --rule pose-sigma | register``: the tables, the "off" / dead-reckoning rows equal to what the
    evaluation scores, the figures in --out, --write keeping the choice; ``convert --view-depth`` writes a run
    whose position -> class answers are the source's to the bit."""
    import json

    from activescene.cli import main
    from activescene.config import from_dict
    from activescene.data.generate import generate
    from activescene.evaluate.scoring import score_split
    from activescene.models import ModelConfig, build_model, registration
    from activescene.models.io import load, save_model
    from conftest import tiny_dataset_config, tiny_model

    torch.manual_seed(0)
    model = build_model(from_dict(ModelConfig, tiny_model(encoder="scene_map", odometry=True))).eval()
    save_model(model, tmp_path / "m")
    generate(tmp_path / "d", "occluded", "val", 3, tiny_dataset_config(), progress=False)
    val = tmp_path / "d" / "occluded" / "val"
    kept = registration.MIN_OVERLAP, registration.CAP
    assert (
        main(
            [
                "calibrate",
                str(tmp_path / "m"),
                "--data",
                str(val),
                "--rule",
                "register",
                "--max-scenes",
                "3",
                "--out",
                str(tmp_path / "reg"),
                "--quiet",
            ]
        )
        == 0
    )
    assert kept == (registration.MIN_OVERLAP, registration.CAP)  # the sweep's constants are restored
    lines = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| ")]
    assert len(lines) == 1 + 1 + 4 and lines[1].startswith("| off")  # the header, off and four candidates
    num, den = score_split(model, val, 0, 3)["position_to_class"]
    assert lines[1].split("|")[2].strip() == f"{float(num.sum() / den.sum()):.3f}"
    curve = json.loads((tmp_path / "reg" / "register.json").read_text())
    assert curve["register"] == (curve["best"] is not None) and (tmp_path / "reg" / "tables.md").exists()
    assert (
        main(
            [
                "calibrate",
                str(tmp_path / "m"),
                "--data",
                str(val),
                "--rule",
                "pose-sigma",
                "--max-scenes",
                "3",
                "--write",
                "--quiet",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "| dead reckoning" in out and "wrote model.scene_map.pose_sigma" in out
    chosen = load(tmp_path / "m").model.config.scene_map.pose_sigma
    assert chosen in ((), (2.0, 0.05), (5.0, 0.1), (10.0, 0.2), (20.0, 0.4))  # a candidate, never "no odometry"
    assert main(["calibrate", str(tmp_path / "m"), "--data", str(val), "--rule", "register", "--exact-motion"]) != 0
    assert "--exact-motion: only for --rule pose-sigma" in capsys.readouterr().err
    assert main(["calibrate", str(tmp_path / "m"), "--data", str(val), "--rule", "thresholds"]) != 0
    assert "--rule: expected one of list-threshold, pose-sigma, register" in capsys.readouterr().err
    assert main(["convert", str(tmp_path / "m"), "--view-depth", "8", "--out", str(tmp_path / "surface")]) == 0
    converted = load(tmp_path / "surface").model
    assert converted.config.scene_map.view_depth == 8
    source = load(tmp_path / "m").model
    a, b = score_split(source, val, 0, 3), score_split(converted, val, 0, 3)
    assert np.array_equal(a["position_to_class"][0], b["position_to_class"][0])
    assert main(["convert", str(tmp_path / "m"), "--view-depth", "8", "--out", str(tmp_path / "surface")]) != 0
    assert "already holds a checkpoint" in capsys.readouterr().err


@pytest.mark.skipif(not (bundled_path("cpu-small-free") / "model.safetensors").exists(), reason="no bundled model")
@pytest.mark.parametrize("rig", ["free", "path"])
def test_the_bundled_free_model_reads_fresh_scenes_off_the_ring(rig, gl_renderer):
    """cpu-small-free on 8 freshly rendered scenes of each rig, told the true motion: position -> class stays
    above a floor well under its evaluation (0.87 free, 0.91 drive, with odometry errors)."""
    import dataclasses

    from activescene.data.codec import SceneRecord
    from activescene.data.generate import render_scene
    from conftest import tiny_dataset_config

    model = activescene.load_model("cpu-small-free")
    config = tiny_dataset_config(resolution=64, views=36)
    config = dataclasses.replace(
        config, scene=dataclasses.replace(config.scene, camera=dataclasses.replace(config.scene.camera, rig=rig))
    )
    right = total = 0
    for index in range(8):
        _, meta, out = render_scene(config, 4242, "occluded", "test", index, gl_renderer)
        record = SceneRecord(f"s{index}", meta, out.rgb, out.depth, out.mask)
        views = list(range(0, 36, 2))
        scene = model.observe().perceive_record(record, views)
        base = np.linalg.inv(np.asarray(meta["views"][views[-1]]["base_to_world"]))
        for obj in meta["objects"]:
            answer = scene.class_at(tuple((base @ np.array([*obj["position"], 1.0]))[:3]))
            right += answer is not None and (answer.shape, answer.colour) == (obj["shape"], obj["color"])
            total += 1
    assert right / total > 0.75, f"position -> class {right / total:.2f} on 8 fresh {rig} scenes"


@pytest.fixture(scope="module")
def repeated_part(tmp_path_factory):
    """8 occluded scenes at 64 x 64 on the 36-view ring where a class may come up to three times."""
    from activescene.data.generate import generate
    from activescene.scene.config import SceneConfig
    from conftest import tiny_dataset_config

    root = tmp_path_factory.mktemp("repeated")
    config = tiny_dataset_config(resolution=64, views=36, scenes_per_shard=4)
    scene = SceneConfig(camera=config.scene.camera, max_per_class=3)
    generate(root, "occluded", "val", 8, dataclasses.replace(config, scene=scene), progress=False)
    return root / "occluded" / "val"


@pytest.mark.skipif(not (bundled_path("cpu-small") / "model.safetensors").exists(), reason="no bundled model")
def test_positions_of_lists_each_instance_of_a_repeated_class(repeated_part):
    """The enumerate stream is a detection map, so it can list a class twice though it was trained on scenes
    that hold every class once: ``positions_of`` gives each listed instance, every one near a true instance
    of its class when matched one to one (a class's instances are distinct places)."""
    from scipy.optimize import linear_sum_assignment

    from activescene.data.targets import ego_from_world
    from activescene.scene.types import repeated_classes
    from activescene.scene.world import class_name

    model, views = activescene.load_model("cpu-small"), list(range(0, 36, 2))
    cases = twice = 0
    errors: list[float] = []
    for record in read_scenes(repeated_part):
        scene = model.observe().perceive_record(record, views)
        base = np.asarray(record.meta["views"][views[-1]]["base_to_world"])
        for index, count in repeated_classes(record.meta).items():
            truth = ego_from_world(
                base, np.array([o["position"] for o in record.meta["objects"] if o["class"] == index])
            )
            assert len(truth) == count >= 2
            listed = scene.positions_of(*class_name(index))
            assert all(o.class_index == index for o in listed)
            if listed:
                cost = np.linalg.norm(np.array([o.position for o in listed])[:, None] - truth[None], axis=-1)
                rows, cols = linear_sum_assignment(cost)
                errors.extend(cost[rows, cols].tolist())
            cases, twice = cases + 1, twice + (len(listed) >= 2)
    assert cases >= 5 and twice >= 0.7 * cases, f"{twice} of {cases} repeated classes listed at least twice"
    # Over 30 such scenes: 38 of 43 repeated classes listed exactly as often as they occur, each instance matched
    # within 0.049 m at the median and 0.25 m in 99% of cases.
    assert np.median(errors) < 0.1 and np.mean(np.array(errors) < 0.25) >= 0.85, np.round(errors, 2)


def test_models_refuse_parts_with_repeated_classes_before_any_work(repeated_part, tiny_model_dir):
    """A part generated with max_per_class above the model's (``model.max_per_class``, 1 unless trained for
    more) is refused by every reader of data for a model (its input spec), naming the part and the field; a
    lone shard (no manifest) is refused at its first scene that holds a class twice; and the lattice tasks,
    which ask by class, refuse such scenes. A spec that takes 3 reads them."""
    from activescene.active.tasks import census_starts, seek_episodes
    from activescene.data.clips import ClipDataset
    from activescene.errors import DatasetError, SceneValidationError
    from activescene.scene.types import repeated_classes

    spec = dataclasses.replace(activescene.load_model(tiny_model_dir).config.input_spec(), resolution=None, radius=None)
    with pytest.raises(DatasetError, match=f"{repeated_part}: generated with scene.max_per_class 3"):
        ClipDataset(repeated_part, 4, 10, spec=spec)
    records = list(read_scenes(repeated_part))
    first = next(k for k, r in enumerate(records) if repeated_classes(r.meta))
    shard = sorted(repeated_part.glob("*.tar"))[first // 4]
    lone = ClipDataset(shard, 4, 10, spec=spec)
    with pytest.raises(SceneValidationError, match=f"scene {records[first].meta['id']}: [23] objects of one class"):
        [lone[(k, 0)] for k in range(len(lone))]
    taking = ClipDataset(repeated_part, 4, 10, spec=dataclasses.replace(spec, max_per_class=3))
    assert taking[(first, 0)]["valid"].sum() == len(records[first].meta["objects"])
    for task in (lambda metas: seek_episodes(metas, 4), lambda metas: census_starts(metas, 4)):
        with pytest.raises(SceneValidationError, match="does not read: it expects each class at most once"):
            task([records[first].meta])
