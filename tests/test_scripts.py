"""The diagnostic scripts under scripts/ on the tiny dataset."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from activescene.config import from_dict
from activescene.data.clips import evaluation_dataset, evaluation_items
from activescene.data.index import SceneIndex
from activescene.data.read import read_scenes
from activescene.data.spec import InputSpec
from activescene.models.config import ModelConfig
from activescene.models.io import save_model
from activescene.models.model import build_model
from activescene.scene.world import COLORS, SHAPES
from conftest import TINY_MODEL

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


def load_script(name: str):
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def constant_model(folder: Path, color: int, shape: int) -> None:
    """A tiny model whose position_to_class head answers (color, shape) for every query."""
    model = build_model(from_dict(ModelConfig, TINY_MODEL))
    last = model.streams["position_to_class"].head.rest[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.zero_()
        last.bias[color] = 1.0
        last.bias[len(COLORS) + shape] = 1.0
    save_model(model, folder)


def test_class_breakdown_counts_by_hand(tiny_data, tmp_path):
    data = tiny_data / "occluded" / "test"
    red, cube = COLORS.index("red"), SHAPES.index("cube")
    constant_model(tmp_path / "model", red, cube)
    got, confusion, names = load_script("class_breakdown").breakdown(tmp_path / "model", data, 4, "position_to_class")

    # By hand: the last view of each evaluation clip, and which objects have a pixel in it.
    clips = evaluation_dataset(data, 10, InputSpec(resolution=32))
    index = SceneIndex(data)
    tally = {g: np.zeros(4) for g in ("visible", "hidden", "all")}
    for item in evaluation_items(4):
        record = index.read(item[0])
        last = clips[item]["views"][-1]
        for obj in record.meta["objects"]:
            seen = bool((record.mask[last] == obj["id"]).any())
            hits = [1, obj["color"] == "red", obj["shape"] == "cube", obj["color"] == "red" and obj["shape"] == "cube"]
            for group in ("visible" if seen else "hidden", "all"):
                tally[group] += hits
    assert 0 < tally["visible"][0] < tally["all"][0], "the tiny occluded scenes should hide some objects"
    assert tally["all"][1] > 0, "some object should be red, or the colour check is vacuous"
    for group, (n, color, shape, both) in tally.items():
        assert got[group]["share"] == pytest.approx(n / tally["all"][0])
        assert got[group]["color"] == pytest.approx(color / max(n, 1))
        assert got[group]["shape"] == pytest.approx(shape / max(n, 1))
        assert got[group]["class"] == pytest.approx(both / max(n, 1))
    # the constant answer: every object taken for a cube, each true shape's row counting its objects
    assert names == SHAPES and confusion[:, cube].sum() == tally["all"][0] == confusion.sum()


def test_paired_difference_of_two_constant_models_by_hand(tiny_data, tmp_path):
    """A model that always answers red cube against one that always answers blue cube: on position -> class
    each is right once per red (blue) cube in the scene, so the difference is the count of red cubes minus
    blue cubes over all objects, counted here from the scene JSONs."""
    data = tiny_data / "occluded" / "test"
    constant_model(tmp_path / "red", COLORS.index("red"), SHAPES.index("cube"))
    constant_model(tmp_path / "blue", COLORS.index("blue"), SHAPES.index("cube"))
    from activescene.cli import main
    from activescene.evaluate.combine import paired_rows

    rows = {r["stream"]: r for r in paired_rows(tmp_path / "red", tmp_path / "blue", data, 4, 100)}
    scenes = [r.meta["objects"] for r in read_scenes(data)]
    reds = sum((o["shape"], o["color"]) == ("cube", "red") for objects in scenes for o in objects)
    blues = sum((o["shape"], o["color"]) == ("cube", "blue") for objects in scenes for o in objects)
    total = sum(len(objects) for objects in scenes)
    d = rows["position_to_class"]
    assert d["value"] == pytest.approx((reds - blues) / total) and d["scenes"] == 4
    assert d["low"] <= d["value"] <= d["high"]
    argv = [
        "evaluate",
        str(tmp_path / "red"),
        str(tmp_path / "blue"),
        "--paired",
        "--data",
        str(data),
        "--max-scenes",
        "4",
        "--bootstrap",
        "100",
        "--out",
        str(tmp_path / "p"),
    ]
    assert main(argv) == 0
    assert "| position -> class | " in (tmp_path / "p" / "paired.md").read_text()
    record = json.loads((tmp_path / "p" / "paired.json").read_text())
    assert record["a"] == str(tmp_path / "red") and record["b"] == str(tmp_path / "blue")
    assert {r["stream"]: r["value"] for r in record["rows"]}["position_to_class"] == pytest.approx(d["value"])
    assert main(["evaluate", str(tmp_path / "red"), "--paired", "--data", str(data)]) == 2


def test_the_paired_table_names_the_better_run_by_each_metrics_direction():
    from activescene.evaluate.combine import paired_table

    def row(stream, low, high):
        return {"stream": stream, "value": (low + high) / 2, "low": low, "high": high, "scenes": 9}

    rows = [
        row("position_to_class", 0.01, 0.03),
        row("enumerate", -0.03, -0.01),
        row("stacking", -0.01, 0.02),
        row("class_to_position", -0.03, -0.01),
        row("class_to_position", 0.01, 0.02),
    ]
    better = [line.split(" | ")[2] for line in paired_table("a", "b", "d", rows).splitlines()[4:]]
    assert better == ["A", "B", "-", "A", "B"]  # a smaller position error is the better one


def test_stacking_and_rays_count_every_object_once(tiny_data, tmp_path):
    torch.manual_seed(0)
    save_model(build_model(from_dict(ModelConfig, {**TINY_MODEL, "encoder": "scene_map"})), tmp_path / "m")
    data = tiny_data / "occluded" / "test"
    confusion, rates = load_script("stacking_and_rays").diagnose(tmp_path / "m", data, 4)
    scenes = [r.meta for r in read_scenes(data)]
    assert confusion.sum() == sum(len(m["objects"]) for m in scenes)
    under = sum(o["above"] is not None for m in scenes for o in m["objects"])  # they have an object above
    assert confusion[2].sum() == under
    assert rates["pixel_to_class"]["objects"] == rates["position_to_class"]["objects"] > 0


def test_combine_evaluations_joins_runs_and_refuses_other_data(tmp_path):
    import json

    def evaluated(name: str, data: str, value: float) -> Path:
        score = {"value": value, "low": value - 0.01, "high": value + 0.01, "scenes": 10, "queries": 40.0}
        splits = {"occluded": {"position_to_class": score, "_data": data, "_part": "test"}}
        (tmp_path / name / "eval").mkdir(parents=True)
        (tmp_path / name / "eval" / "metrics.json").write_text(
            json.dumps({"runs": [{"run": name, "encoder": "cnn", "step": 7, "splits": splits}]})
        )
        return tmp_path / name

    a, b = evaluated("a", "d/occluded/test", 0.25), evaluated("b", "d/occluded/test", 0.5)
    other = evaluated("c", "elsewhere/occluded/test", 0.5)
    from activescene.cli import main
    from activescene.errors import ConfigError
    from activescene.evaluate.combine import combine_runs

    assert main(["evaluate", str(a), str(b), "--combine", "--out", str(tmp_path / "out")]) == 0
    runs = json.loads((tmp_path / "out" / "metrics.json").read_text())["runs"]
    assert [r["run"] for r in runs] == ["a", "b"]
    assert "0.250" in (tmp_path / "out" / "tables.md").read_text()
    with pytest.raises(ConfigError, match="scored on"):
        combine_runs([a, other], tmp_path / "out2")
    assert main(["evaluate", str(a), str(other), "--combine", "--out", str(tmp_path / "out3")]) == 2
    assert not (tmp_path / "out3").exists()


def test_tasks_from_answers_scores_every_task_on_every_scene(tiny_data, tmp_path):
    import activescene

    torch.manual_seed(0)
    save_model(build_model(from_dict(ModelConfig, {**TINY_MODEL, "encoder": "scene_map"})), tmp_path / "m")
    script = load_script("tasks_from_answers")
    results = script.score(activescene.load_model(tmp_path / "m"), tiny_data / "occluded" / "test", script.TASKS, 4)
    assert set(results) == set(script.TASKS)
    assert all(r["scenes"] == 4 and 0 <= r["low"] <= r["value"] <= r["high"] <= 1 for r in results.values())


def test_sensor_noise_table_scores_every_model_at_every_level(tiny_data, tmp_path, monkeypatch):
    import json
    import sys

    save_model(build_model(from_dict(ModelConfig, {**TINY_MODEL, "encoder": "scene_map"})), tmp_path / "m")
    script = load_script("sensor_noise_table")
    monkeypatch.setattr(
        sys,
        "argv",
        [
            "sensor_noise_table",
            "--models",
            str(tmp_path / "m"),
            "--data",
            str(tiny_data / "occluded" / "test"),
            "--levels",
            "0",
            "2",
            "--out",
            str(tmp_path / "out"),
        ],
    )
    script.main()
    rows = json.loads((tmp_path / "out" / "sensor.json").read_text())["rows"]
    assert [r["level"] for r in rows] == [0.0, 2.0]
    assert all(0 <= r["position_to_class"]["value"] <= 1 for r in rows)
    table = (tmp_path / "out" / "sensor.md").read_text()
    assert "| 2 |" in table and (tmp_path / "out" / "sensor.png").stat().st_size > 0


def test_probe_oracle_margin_puts_the_oracle_above_the_sweep(tiny_data, tmp_path, monkeypatch, capsys):
    import sys

    torch.manual_seed(0)
    save_model(build_model(from_dict(ModelConfig, {**TINY_MODEL, "encoder": "scene_map"})), tmp_path / "m")
    monkeypatch.setattr(
        sys,
        "argv",
        [
            "probe_oracle_margin",
            str(tmp_path / "m"),
            "--data",
            str(tiny_data / "occluded" / "test"),
            "--episodes",
            "4",
            "--frames",
            "3",
            "--batch-size",
            "2",
        ],
    )
    load_script("probe_oracle_margin").main()
    lines = {
        line[:33].strip(): [float(x) for x in line[33:].split()]
        for line in capsys.readouterr().out.splitlines()
        if line[:1].isalpha() and len(line) > 33 and not line.startswith(("success", "the oracle"))
    }
    assert len(lines["sweep"]) == 2  # frames 2 and 3
    assert all(o >= s for o, s in zip(lines["oracle"], lines["sweep"], strict=True)), "the best of 7 moves"


def test_the_pixel_readout_probe_counts_every_queried_pixel_once(tiny_data):
    """Every object with a pixel in the last view of its evaluation clip is one query; rates are shares."""
    from conftest import tiny_model

    torch.manual_seed(0)
    model = build_model(from_dict(ModelConfig, tiny_model(encoder="scene_map"))).eval()
    data = tiny_data / "occluded" / "test"
    result = load_script("probe_pixel_readout").probe(model, data, 4)
    dataset = evaluation_dataset(data, 10, InputSpec(resolution=32))
    expected = sum(int(dataset[item]["pixel_valid"][-1].sum()) for item in evaluation_items(4, 0))
    assert result["queries"] == expected > 0
    assert all(0.0 <= result[k] <= 1.0 for k in ("pixel_stream", "position_at_true_surface", "position_at_ray_stop"))


def test_switches_table_by_hand(tmp_path):
    def interval(value, low, high):
        return {"value": value, "low": low, "high": high, "scenes": 30}

    streams = ("position_to_class", "position_to_class/hidden", "enumerate", "pixel_to_class", "class_to_position")
    split = {s: interval(0.5, 0.4, 0.6) for s in streams} | {"_data": "val-part", "_part": "val"}
    (tmp_path / "preset").mkdir()
    (tmp_path / "preset" / "metrics.json").write_text(json.dumps({"runs": [{"splits": {"occluded": split}}]}))
    rows = [{"stream": s, **interval(-0.1, -0.2, -0.05)} for s in streams]
    rows[2] = {"stream": "enumerate", **interval(0.01, -0.02, 0.04)}
    (tmp_path / "rmsprop").mkdir()
    (tmp_path / "rmsprop" / "paired.json").write_text(json.dumps({"rows": rows}))
    lines = load_script("switches_table").table(tmp_path, ["preset", "rmsprop:preset"]).splitlines()
    assert lines[0].startswith("| run | position -> class |") and len(lines) == 4
    assert lines[2].startswith(
        "| **the preset (configs/cpu-small.yaml, scene_map)** (val-part, 30 scenes) | 0.500 [0.400, 0.600] |"
    )
    cells = [c.strip() for c in lines[3].split("|")[1:-1]]
    assert cells[0].startswith("`train.optimizer: rmsprop`") and cells[0].endswith(", minus `preset`")
    assert cells[1] == "-0.100 [-0.200, -0.050]*" and cells[3] == "+0.010 [-0.020, +0.040]"


def test_the_renderer_probe_table_has_a_row_per_variant_and_the_opengl_reference(tmp_path, capsys):
    rows = [
        {
            "stream": s,
            "on_data": 0.5 + i / 10,
            "on_against": 0.9,
            "value": i / 10 - 0.4,
            "low": -0.5,
            "high": 0.1,
            "scenes": 60,
        }
        for i, s in enumerate(("position_to_class", "enumerate", "pixel_to_class", "class_to_position"))
    ]
    for name in ("val-default", "val-hard-shadows"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "renderings.json").write_text(json.dumps([{"run": "m", "rows": rows}]))
    load_script("renderer_probe_table").main([str(tmp_path / "val-default"), str(tmp_path / "val-hard-shadows")])
    out = capsys.readouterr().out
    assert "| hard-shadows | 0.500 (-0.400 [-0.500, +0.100]) | 0.600 (-0.300" in out
    assert "| OpenGL, the same scenes | 0.900 | 0.900 | 0.900 | 0.900 |" in out and "60 val scenes" in out
