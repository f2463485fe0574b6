"""Training: the loss falls, resume is exact, DDP ranks agree, bad inputs fail clearly."""

from __future__ import annotations

import hashlib
import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import torch.multiprocessing as mp
import yaml

from activescene.errors import ConfigError
from activescene.evaluate import evaluate_run
from activescene.models.io import load
from activescene.train import train
from activescene.train.checkpoint import read_config
from conftest import tiny_run_config


def logged_losses(run: Path) -> dict[int, float]:
    lines = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]
    return {r["step"]: r["loss"] for r in lines if "loss" in r}


def test_a_tiny_training_run_learns(tiny_data, tmp_path):
    config = tiny_run_config(tiny_data, updates=60, checkpoint_every=60)
    result = train(config, tmp_path / "run", progress=False)
    losses = list(logged_losses(tmp_path / "run").values())
    assert len(losses) == 60 and all(map(torch.isfinite, torch.tensor(losses)))
    first, last = sum(losses[:8]) / 8, sum(losses[-8:]) / 8
    assert last < 0.9 * first, f"loss should fall: {first:.3f} -> {last:.3f}"
    assert result.step == 60
    for name in ("config.json", "curves.png", "checkpoint/model.safetensors", "checkpoint/state.pt"):
        assert (tmp_path / "run" / name).exists(), name
    assert list((tmp_path / "run" / "tb").glob("events.out.tfevents.*"))
    model, step, _ = load(tmp_path / "run")
    config_back = read_config(tmp_path / "run")
    assert step == 60 and config_back == config
    assert all(
        torch.equal(a, b) for a, b in zip(model.state_dict().values(), result.model.state_dict().values(), strict=True)
    )


def test_resume_continues_exactly(tiny_data, tmp_path):
    config = tiny_run_config(tiny_data, updates=6, checkpoint_every=100)
    train(config, tmp_path / "whole", progress=False)
    train(config, tmp_path / "sliced", progress=False, stop_at=3)
    assert sorted(logged_losses(tmp_path / "sliced")) == [1, 2, 3]
    train(read_config(tmp_path / "sliced"), tmp_path / "sliced", resume=True, progress=False)
    whole, sliced = logged_losses(tmp_path / "whole"), logged_losses(tmp_path / "sliced")
    assert sliced == whole, "every step's loss, before and after the resume, equals the uninterrupted run's"


def test_cli_stop_at_slices_the_preset_schedule(tiny_data, tmp_path):
    """``train --stop-at N`` ends after N updates of a longer schedule; ``--resume`` finishes it exactly."""
    from activescene.cli import main
    from activescene.train.config import dump_run_config

    config_file = tmp_path / "run.json"
    config_file.write_text(json.dumps(dump_run_config(tiny_run_config(tiny_data, updates=5, checkpoint_every=100))))
    train(tiny_run_config(tiny_data, updates=5, checkpoint_every=100), tmp_path / "whole", progress=False)
    argv = ["train", "--config", str(config_file), "--out", str(tmp_path / "cli"), "--quiet", "--stop-at", "2"]
    assert main(argv) == 0
    assert sorted(logged_losses(tmp_path / "cli")) == [1, 2]
    assert main(["train", "--resume", str(tmp_path / "cli"), "--quiet"]) == 0
    assert logged_losses(tmp_path / "cli") == logged_losses(tmp_path / "whole")


def test_existing_run_needs_resume_and_missing_checkpoint_is_clear(tiny_data, tmp_path, capsys):
    """The same command into its own run resumes it (after an interrupt, "rerun the same command" is true);
    another config into it, or a run into a folder of someone's files, is refused and touches nothing."""
    config = tiny_run_config(tiny_data, updates=2, checkpoint_every=1)
    train(config, tmp_path / "run", progress=False, stop_at=1)
    capsys.readouterr()
    assert train(config, tmp_path / "run", progress=False).step == 2  # the same config: resumed from step 1
    assert "resuming it (as --resume would)" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="already holds a run with another config; pass --resume"):
        train(tiny_run_config(tiny_data, updates=3), tmp_path / "run", progress=False)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "log.jsonl").write_text("my notes\n")
    with pytest.raises(ConfigError, match="not empty and not a run folder"):
        train(config, mine, progress=False)
    assert (mine / "log.jsonl").read_text() == "my notes\n" and [p.name for p in mine.iterdir()] == ["log.jsonl"]
    with pytest.raises(ConfigError, match="nothing to resume"):
        (tmp_path / "empty").mkdir()
        train(config, tmp_path / "empty", resume=True, progress=False)
    with pytest.raises(ConfigError, match="no config.json"):
        read_config(tmp_path / "empty")
    with pytest.raises(ConfigError, match="empty: no checkpoint"):
        load(tmp_path / "empty")
    with pytest.raises(ConfigError, match="train.trajectory: expected walk or sweep or lattice, got 'spiral'"):
        train(tiny_run_config(tiny_data, updates=2, trajectory="spiral"), tmp_path / "spiral", progress=False)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ddp_worker(rank: int, world: int, port: int, root: str, out: str) -> None:
    os.environ.update(
        MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank), WORLD_SIZE=str(world), LOCAL_RANK=str(rank)
    )
    torch.set_num_threads(1)
    config = tiny_run_config(Path(root), updates=4, checkpoint_every=2)
    result = train(config, Path(out) / "run", progress=False)
    digest = hashlib.sha256(b"".join(p.detach().numpy().tobytes() for p in result.model.parameters())).hexdigest()
    (Path(out) / f"rank{rank}.sha").write_text(digest)


@pytest.mark.slow
def test_two_process_ddp_on_cpu(tiny_data, tmp_path):
    mp.spawn(_ddp_worker, args=(2, _free_port(), str(tiny_data), str(tmp_path)), nprocs=2, join=True)
    assert (tmp_path / "rank0.sha").read_text() == (tmp_path / "rank1.sha").read_text(), "ranks must agree"
    assert sorted(logged_losses(tmp_path / "run")) == [1, 2, 3, 4], "only rank 0 writes the log"
    model, step, _ = load(tmp_path / "run")
    assert step == 4


@pytest.mark.slow
def test_train_and_evaluate_from_the_command_line(tiny_data, tmp_path):
    config = tmp_path / "tiny.yaml"
    base = tiny_run_config(tiny_data)
    from activescene.train.config import dump_run_config

    config.write_text(yaml.safe_dump(dump_run_config(base)))
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "activescene"]
    result = subprocess.run(
        [*cmd, "train", "--config", str(config), "--out", str(run), "--quiet", "train.updates=3", "model.encoder=cnn"],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stderr
    assert read_config(run).model.encoder == "cnn" and read_config(run).train.updates == 3
    result = subprocess.run(
        [*cmd, "evaluate", str(run), "--data", str(tiny_data), "--bootstrap", "50", "--out", str(tmp_path / "report")],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stderr
    tables = (tmp_path / "report" / "tables.md").read_text()
    assert "Table 3.2 - occluded scenes (4 test scenes)" in tables and "/ 0.54" in tables  # the thesis's cnn value
    metrics = json.loads((run / "eval" / "metrics.json").read_text())
    occluded = metrics["runs"][0]["splits"]["occluded"]
    for stream in ("position_to_class", "enumerate", "class_to_position", "stacking"):
        m = occluded[stream]
        assert m["low"] <= m["value"] <= m["high"] and m["scenes"] == 4
    bad = subprocess.run(
        [*cmd, "evaluate", str(tmp_path / "nope"), "--data", str(tiny_data)], capture_output=True, text=True
    )
    assert bad.returncode == 2 and "nope: no such run or model folder" in bad.stderr


def test_evaluation_is_deterministic(tiny_data, tmp_path):
    train(tiny_run_config(tiny_data, updates=2), tmp_path / "run", progress=False)
    a = evaluate_run(tmp_path / "run", tiny_data, resamples=20)
    b = evaluate_run(tmp_path / "run", tiny_data, resamples=20)
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)  # NaN (a metric nobody asks) == NaN


def test_tables_tell_two_runs_of_one_encoder_apart():
    from activescene.evaluate.report import markdown_tables

    metric = {"value": 0.5, "low": 0.4, "high": 0.6, "scenes": 10}
    splits = {
        "occluded": {
            s: metric
            for s in (
                "position_to_class",
                "neighbour_class",
                "class_to_position",
                "enumerate",
                "pixel_to_class",
                "stacking",
            )
        }
    }
    runs = [
        {"run": f"runs/{name}", "encoder": enc, "step": 5, "splits": splits}
        for name, enc in [("a", "cnn"), ("b", "cnn_lstm"), ("b-noskip", "cnn_lstm")]
    ]
    rows = [line for line in markdown_tables(runs).splitlines() if line.startswith("| c")]
    labels = {line.split(" | ")[0] for line in rows}
    assert labels == {"| cnn", "| cnn_lstm (b)", "| cnn_lstm (b-noskip)"}
    assert all("0.500 [0.400, 0.600] / " in line for line in rows)  # the thesis's value beside ours


def test_a_preset_extends_another_section_by_section(tmp_path):
    from activescene.train.config import load_run_config

    (tmp_path / "base.yaml").write_text("model: {encoder: cnn, channels: 16}\ntrain: {updates: 7, lr: 0.01}\n")
    (tmp_path / "child.yaml").write_text("extends: base.yaml\nmodel: {channels: 8}\ntrain: {lr: 0.5}\n")
    config = load_run_config(tmp_path / "child.yaml", ["train.updates=9"])
    assert (config.model.encoder, config.model.channels, config.train.updates, config.train.lr) == ("cnn", 8, 9, 0.5)
    (tmp_path / "base.yaml").write_text("extends: child.yaml\n")
    with pytest.raises(ValueError, match="extends it back"):
        load_run_config(tmp_path / "child.yaml")


def test_trainable_fine_tunes_one_stream_and_nothing_else(tiny_data, tmp_path):
    """train.trainable: from a trained run, only the named stream's weights move (its ray sampled at another
    count of points, which changes no tensor's shape); every other tensor stays bit for bit."""
    base = train(
        tiny_run_config(tiny_data, updates=1, model={"encoder": "scene_map"}), tmp_path / "base", progress=False
    ).model
    config = tiny_run_config(
        tiny_data,
        updates=3,
        model={"encoder": "scene_map", "ray_samples": 40},
        init_from=str(tmp_path / "base"),
        trainable=["streams.pixel_to_class."],
    )
    tuned = train(config, tmp_path / "tuned", progress=False).model
    assert tuned.streams["pixel_to_class"].depths.numel() == 40
    before, after = base.state_dict(), tuned.state_dict()
    moved = sorted(k for k in before if not torch.equal(before[k], after[k]))
    assert moved and all(k.startswith("streams.pixel_to_class.") for k in moved), moved
    with pytest.raises(ConfigError, match=r"train.trainable: \['streams.pixle.'\] name no parameter"):
        train(
            tiny_run_config(tiny_data, updates=1, model={"encoder": "scene_map"}, trainable=["streams.pixle."]),
            tmp_path / "typo",
            progress=False,
        )


def test_a_ring_model_fine_tunes_into_one_that_estimates_its_full_pose(tiny_data, tmp_path, capsys):
    """init_from a ring-pose run into pose_model: free: every tensor of the same shape is carried over, the pose
    head (a new map reader, 3 -> 7 outputs) starts fresh and is named; the val parts are told apart in the log."""
    ring = train(
        tiny_run_config(tiny_data, updates=1, model={"encoder": "scene_map"}), tmp_path / "ring", progress=False
    ).model
    config = tiny_run_config(
        tiny_data,
        updates=1,
        lr=0.0,
        model={"encoder": "scene_map", "pose_model": "free"},
        init_from=str(tmp_path / "ring"),
    )
    free = train(config, tmp_path / "free", progress=False).model
    assert "7 tensors start fresh (encoder.pose_map.0.weight" in capsys.readouterr().err
    carried = {k: v for k, v in ring.state_dict().items() if not k.startswith("encoder.pose.")}
    fresh = free.state_dict()
    assert free.encoder.pose[2].out_features == 7 and ring.encoder.pose[2].out_features == 3
    assert len(carried) == len(ring.state_dict()) - 4  # the ring head's two linear layers
    assert all(torch.equal(v, fresh[k]) for k, v in carried.items() if "running" not in k and "num_batches" not in k)
    from activescene.train.loop import val_labels

    assert val_labels(("a/cpu-small/occluded/val", "a/free/occluded/val")) == ["cpu-small/occluded", "free/occluded"]
    assert val_labels(("a/clear/val", "a/occluded/val")) == ["clear", "occluded"]


def test_a_model_for_repeated_classes_trains_on_them_and_others_refuse_them(tmp_path):
    """On scenes where a class comes up to three times, a model with model.max_per_class 3 trains (the loss
    falls, every stream's figure is finite) and one left at 1 is refused before a file of its run is written."""
    import dataclasses
    import math
    from collections import Counter

    from activescene.data.generate import generate
    from activescene.data.read import read_scenes
    from activescene.errors import DatasetError
    from conftest import tiny_dataset_config

    config = tiny_dataset_config(resolution=32, views=6, scenes_per_shard=4)
    config = dataclasses.replace(config, scene=dataclasses.replace(config.scene, max_per_class=3))
    generate(tmp_path / "data", "clear", "train", 8, config, base_seed=1, progress=False)
    generate(tmp_path / "data", "clear", "val", 4, config, base_seed=1, progress=False)
    with pytest.raises(DatasetError, match="generated with scene.max_per_class 3 .* at most once"):
        train(tiny_run_config(tmp_path / "data"), tmp_path / "refused", progress=False)
    assert not (tmp_path / "refused" / "checkpoint").exists()
    run = tiny_run_config(tmp_path / "data", updates=40, checkpoint_every=40, model={"max_per_class": 3})
    train(run, tmp_path / "run", progress=False)
    losses = list(logged_losses(tmp_path / "run").values())
    assert sum(losses[-8:]) / 8 < 0.9 * sum(losses[:8]) / 8, losses
    scores = evaluate_run(tmp_path / "run", tmp_path / "data", part="val", resamples=10)["splits"]["clear"]
    assert all(math.isfinite(m["value"]) for k, m in scores.items() if not k.startswith("_"))
    metas = [r.meta for r in read_scenes(tmp_path / "data" / "clear" / "val")]
    unique = sum(n == 1 for m in metas for n in Counter(o["class"] for o in m["objects"]).values())
    assert scores["position_to_class"]["queries"] == sum(len(m["objects"]) for m in metas)
    assert scores["stacking"]["queries"] == scores["neighbour_class"]["queries"] == unique  # repeated: not asked
    assert unique < scores["position_to_class"]["queries"]


def test_the_optional_yaw_stream_learns_and_is_scored(tiny_data, tmp_path):
    """A config that names no stream trains the thesis's set, without yaw; one that names yaw trains it (its loss
    falls), scores it (mean error modulo symmetry and the share within 10 degrees, in the evaluation's
    metrics) and answers it (``SceneObject.yaw``, None for a cone or a cylinder)."""
    import math

    import activescene
    from activescene.data.read import read_scenes
    from activescene.models import build_model
    from activescene.models.registry import OPTIONAL_STREAMS

    assert "yaw" in OPTIONAL_STREAMS
    assert "yaw" not in build_model(tiny_run_config(tiny_data).model).config.streams
    streams = ("position_to_class", "enumerate", "yaw")
    config = tiny_run_config(tiny_data, updates=60, checkpoint_every=60, model={"streams": streams})
    train(config, tmp_path / "run", progress=False)
    lines = [json.loads(line) for line in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    yaw = [r["yaw"] for r in lines if "yaw" in r and "lr" in r]  # the training steps' lines
    assert len(yaw) == 60 and sum(yaw[-8:]) / 8 < 0.9 * sum(yaw[:8]) / 8, yaw
    scores = evaluate_run(tmp_path / "run", tiny_data, resamples=10)["splits"]["occluded"]
    assert 0 <= scores["yaw"]["value"] <= 90 and 0 <= scores["yaw/within_10_deg"]["value"] <= 1
    median, within = scores["yaw/median_deg"]["value"], scores["yaw/within_10_deg"]["value"]
    assert 0 <= median <= 90  # at least half within 10 degrees exactly when the median is at most 10:
    assert abs(within - 0.5) < 0.05 or (median <= 10.25) == (within >= 0.5)  # (to the histogram's quarter degree)
    scene = activescene.load_model(tmp_path / "run").observe()
    record = next(iter(read_scenes(tiny_data / "occluded" / "test")))
    listed = scene.perceive_record(record, [0, 1, 2]).objects()
    assert {o.shape for o in listed} & {"cube", "hollow_cube", "diamond"}, listed
    for obj in listed:
        half = {"cube": 45, "hollow_cube": 90, "diamond": 30}.get(obj.shape)
        assert (obj.yaw is None) == (half is None) and (half is None or abs(math.degrees(obj.yaw)) <= half + 1e-3)
