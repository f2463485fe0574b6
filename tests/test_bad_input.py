"""A battery of bad input: every case is argv (with placeholders for prepared folders) and the one-line error
it must give. Each must exit 2 (``verify``: 1, it found problems) without a traceback, name what is wrong,
and leave nothing behind. A new verb joins by adding rows.

Placeholders: {tmp} a fresh folder per case, {data} a tiny dataset (clear/train, clear/val, occluded/test,
occluded/val at 32 px), {big} a 48 px clear/train part, {partial} an incomplete part, {run} a trained tiny
run, {file} an existing file, {yaml} / {json} config files written per case from ``files``.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import yaml

from activescene.cli import main
from activescene.data.generate import generate
from activescene.models.io import bundled_path
from activescene.train import train
from activescene.train.config import dump_run_config
from conftest import tiny_dataset_config, tiny_run_config

BUNDLED = bundled_path("cpu-small").parent

GEN = ["--split", "clear", "--part", "train", "--scenes", "2", "--resolution", "32", "--views", "4", "--quiet"]


@dataclass
class Case:
    argv: list[str]
    error: str
    """A substring of the error line (placeholders allowed)."""
    code: int = 2
    files: dict[str, str] = field(default_factory=dict)
    """Config files to write into {tmp}: name -> text."""


def gen(*extra: str, out: str = "{tmp}/out") -> list[str]:
    return ["generate", "--out", out, *GEN, *extra]


def train_args(*overrides: str, out: str = "{tmp}/run") -> list[str]:
    return ["train", "--config", "{yaml}", "--out", out, "--quiet", *overrides]


CASES: dict[str, Case] = {
    "sensor noise no level": Case(
        ["evaluate", "{run}", "--data", "{data}", "--sensor-noise", "kinect@"], "after @ a level or a range"
    ),
    "evaluate part of a part": Case(
        ["evaluate", "{run}", "--data", "{data}/occluded/test", "--part", "val"],
        "--part val: {data}/occluded/test is one part already",
    ),
    "gen out in proc": Case(gen(out="/proc/activescene-x"), "cannot make this folder"),
    "calibrate out in proc": Case(
        ["calibrate", "{run}", "--data", "{data}/occluded/val", "--out", "/proc/activescene-x"],
        "--out /proc/activescene-x: cannot make this folder",
    ),
    "few-shot out in proc": Case(
        ["few-shot", "contains-red", "--model", "{run}", "--data", "{data}", "--out", "/proc/activescene-x"],
        "--out /proc/activescene-x: cannot make this folder",
    ),
    "few-shot save in proc": Case(
        ["few-shot", "contains-red", "--model", "{run}", "--data", "{data}", "--save", "/proc/activescene-x"],
        "--save /proc/activescene-x: cannot make this folder",
    ),
    "calibrate empty model": Case(["calibrate", "", "--data", "{data}/occluded/val"], "model: an empty name"),
    "calibrate pose-sigma without odometry": Case(
        ["calibrate", "{run}", "--data", "{data}/occluded/val", "--rule", "pose-sigma"], "this model takes none"
    ),
    "calibrate exact motion on another rule": Case(
        ["calibrate", "{run}", "--data", "{data}/occluded/val", "--exact-motion"], "--exact-motion: only for"
    ),
    "convert a file as out": Case(
        ["convert", "{run}", "--view-depth", "8", "--out", "{file}"], "--out {file}: cannot make this folder"
    ),
    "convert a model with no map": Case(
        ["convert", "{run}", "--view-depth", "8", "--out", "{tmp}/c"], "model has no map to read pixels from"
    ),
    # counts with an upper bound
    "train updates 1e12": Case(train_args("train.updates=1000000000000"), "train.updates: at most 100000000"),
    "train depth scale 0": Case(train_args("model.depth_scale=0"), "model.depth_scale: must be positive"),
    "train enumerate cap 0": Case(train_args("model.enumerate_cap=0"), "model.enumerate_cap: must be at least 1"),
    "train streams twice": Case(train_args("model.streams=[enumerate,enumerate]"), "model.streams: each stream once"),
    "eval bootstrap 1e9": Case(
        ["evaluate", "{run}", "--data", "{data}", "--bootstrap", "1000000000"], "at most 100,000"
    ),
    "gen shadow map huge": Case(
        gen("--config", "{tmp}/c.yaml"),
        "render.shadow_map_size: must lie in 16..8192",
        files={"c.yaml": "render:\n  shadow_map_size: 65536\n"},
    ),
    "gen shininess 0": Case(
        gen("--config", "{tmp}/c.yaml"),
        "render.shininess: must be positive",
        files={"c.yaml": "render:\n  shininess: 0\n"},
    ),
    "active episodes 1e9": Case(
        ["evaluate-active", "{run}", "--data", "{data}/occluded/test", "--episodes", "1000000000"],
        "--episodes: expected 1 to 100000",
    ),
    # an empty path is never the current folder
    "gen out empty": Case(gen(out=""), "argument --out: expected a path, got an empty one"),
    "train out empty": Case(train_args(out=""), "argument --out: expected a path, got an empty one"),
    "show scene empty": Case(["show", "{data}", "--scene", ""], "argument --scene"),
    "evaluate data empty": Case(["evaluate", "{run}", "--data", ""], "argument --data: expected a path"),
    # generate: numbers
    "gen views 0": Case(gen("--views", "0"), "argument --views: must be at least 1, got 0"),
    "gen clutter past the classes": Case(
        gen("--max-per-class", "2", "--config", "{tmp}/c.yaml"),
        "colours x shapes x scene.max_per_class (24)",
        files={"c.yaml": "scene:\n  clutter:\n    objects: [20, 30]\n"},
    ),
    "gen four of a class": Case(gen("--max-per-class", "4"), "scene.max_per_class: need an integer 1..3, got 4"),
    "gen repeat probability": Case(
        gen("--max-per-class", "2", "--config", "{tmp}/c.yaml"),
        "scene.repeat_probability: must lie in [0, 1]",
        files={"c.yaml": "scene:\n  repeat_probability: 1.5\n"},
    ),
    "gen views 129": Case(gen("--views", "129"), "camera.views: need 1..128 views, got 129"),
    "gen views text": Case(gen("--views", "many"), "argument --views: expected a whole number, got 'many'"),
    "gen resolution 0": Case(gen("--resolution", "0"), "argument --resolution: must be at least 1"),
    "gen resolution 100000": Case(gen("--resolution", "100000"), "resolution must lie in 1..1024 pixels"),
    "gen scenes 0": Case(
        ["generate", "--out", "{tmp}/out", "--split", "clear", "--part", "train", "--scenes", "0"],
        "argument --scenes: must be at least 1",
    ),
    "gen scenes 1e12": Case(
        ["generate", "--out", "{tmp}/out", "--split", "clear", "--part", "train", "--scenes", "1000000000000"],
        "--scenes: need 1..10,000,000 scenes",
    ),
    "gen scenes 1e10": Case(
        ["generate", "--out", "{tmp}/out", "--split", "clear", "--part", "train", "--scenes", "10000000000"],
        "--scenes: need 1..10,000,000 scenes",
    ),
    "gen scenes float": Case(
        ["generate", "--out", "{tmp}/out", "--split", "clear", "--part", "train", "--scenes", "2.5"],
        "argument --scenes: expected a whole number",
    ),
    "gen workers 0": Case(gen("--workers", "0"), "argument --workers: must be at least 1"),
    "gen seed -1": Case(gen("--seed", "-1"), "argument --seed: must not be negative"),
    "gen scenes per shard 0": Case(gen("--scenes-per-shard", "0"), "argument --scenes-per-shard: must be at least 1"),
    "gen samples 0": Case(gen("--samples", "0"), "argument --samples: must be at least 1"),
    "gen split": Case(
        ["generate", "--out", "{tmp}/o", "--split", "foggy", "--part", "train", "--scenes", "1"],
        "argument --split: invalid choice: 'foggy'",
    ),
    "gen part": Case(
        ["generate", "--out", "{tmp}/o", "--split", "clear", "--part", "dev", "--scenes", "1"],
        "argument --part: invalid choice: 'dev'",
    ),
    "gen renderer": Case(gen("--renderer", "vulkan"), "argument --renderer: invalid choice: 'vulkan'"),
    "gen no out": Case(["generate", *GEN], "the following arguments are required: --out"),
    # generate: shards
    "gen shards outside": Case(gen("--shards", "7"), "--shards: [7] outside 0..0"),
    "gen shards backwards": Case(gen("--shards", "3-1"), "--shards: range '3-1' runs backwards"),
    "gen shards text": Case(gen("--shards", "a"), "--shards: cannot read 'a'"),
    "gen shards I/0": Case(gen("--shards", "1/0"), "--shards: '1/0' needs 0 <= I < N"),
    "gen shards 5/2": Case(gen("--shards", "5/2"), "--shards: '5/2' needs 0 <= I < N"),
    "gen shards x/y": Case(gen("--shards", "x/y"), "--shards: cannot read 'x/y'"),
    "gen shards empty": Case(gen("--shards", ","), "--shards: cannot read ''"),
    # generate: config files
    "gen config missing": Case(gen("--config", "{tmp}/none.yaml"), "none.yaml: no such config file"),
    "gen config dir": Case(gen("--config", "{tmp}"), "is a folder, not a config file"),
    "gen config bad yaml": Case(gen("--config", "{tmp}/c.yaml"), "c.yaml: not valid YAML", files={"c.yaml": "a: [1\n"}),
    "gen config bad json": Case(gen("--config", "{tmp}/c.json"), "c.json: not valid JSON", files={"c.json": "{,}"}),
    "gen config unknown": Case(
        gen("--config", "{tmp}/c.yaml"),
        "c.yaml: scene: unknown field(s) ['max_objcts']",
        files={"c.yaml": "scene:\n  max_objcts: 4\n"},
    ),
    "gen config type": Case(
        gen("--config", "{tmp}/c.yaml"), "scene.max_objects", files={"c.yaml": "scene:\n  max_objects: ten\n"}
    ),
    "gen config list": Case(
        gen("--config", "{tmp}/c.yaml"), "expected a mapping of fields, got list", files={"c.yaml": "- 1\n- 2\n"}
    ),
    "gen config too many objects": Case(
        gen("--config", "{tmp}/c.yaml"),
        "classes with at most 1 of each",
        files={"c.yaml": "scene:\n  max_objects: 40\n"},
    ),
    "gen config png level": Case(
        gen("--config", "{tmp}/c.yaml"), "png_level: must lie in 0..9", files={"c.yaml": "png_level: 12\n"}
    ),
    "gen config fov": Case(
        gen("--config", "{tmp}/c.yaml"),
        "camera.fov_deg: must lie in (0, 180)",
        files={"c.yaml": "scene:\n  camera:\n    fov_deg: 190\n"},
    ),
    "gen config not utf8": Case(gen("--config", "{tmp}/c.yaml"), "c.yaml: unreadable", files={"c.yaml": "\udcff"}),
    "gen config nan radius": Case(
        gen("--config", "{tmp}/c.yaml"),
        "scene.placement_radius: must be a finite number, got nan",
        files={"c.yaml": "scene: {placement_radius: .nan}\n"},
    ),
    "gen config nan diffuse": Case(
        gen("--config", "{tmp}/c.yaml"),
        "render.diffuse: must be a finite number, got nan",
        files={"c.yaml": "render: {diffuse: .nan}\n"},
    ),
    "gen config inf ambient": Case(
        gen("--config", "{tmp}/c.yaml"),
        "render.ambient: must be a finite number, got inf",
        files={"c.yaml": "render: {ambient: .inf}\n"},
    ),
    "gen config negative ambient": Case(
        gen("--config", "{tmp}/c.yaml"),
        "render.ambient: must not be negative, got -1.0",
        files={"c.yaml": "render: {ambient: -1.0}\n"},
    ),
    "gen config inf sun": Case(
        gen("--config", "{tmp}/c.yaml"),
        "scene.sun_elevation_deg: must be a finite number, got (30.0, inf)",
        files={"c.yaml": "scene: {sun_elevation_deg: [30.0, .inf]}\n"},
    ),
    "train resume config not utf8": Case(
        ["train", "--resume", "{tmp}/r"], "config.json: not valid JSON", files={"r/config.json": "\udcff"}
    ),
    "bundle over a shipped model": Case(["bundle", "{run}", "--name", "cpu-small"], "already holds a bundled model"),
    "bundle evaluation missing": Case(
        ["bundle", "{run}", "--name", "zz", "--evaluation", "{tmp}/none.md"], "--evaluation {tmp}/none.md: no such file"
    ),
    "eval out in checkpoint": Case(
        ["evaluate", "{run}", "--data", "{data}", "--out", "{run}/checkpoint/tables"], "the run's checkpoint"
    ),
    "eval out in data": Case(["evaluate", "{run}", "--data", "{data}", "--out", "{data}/tables"], "the data it reads"),
    "active out in data": Case(
        ["evaluate-active", "{run}", "--data", "{data}/occluded/val", "--out", "{data}/occluded/val/a"],
        "the data it reads",
    ),
    "show out in data": Case(["show", "{data}/clear/train", "--out", "{data}/clear/train/x.png"], "the data it reads"),
    "train out in data": Case(train_args(out="{data}/clear/train/myrun"), "the data it reads"),
    "train max_objects below the data's": Case(
        train_args("model.max_objects=1"), "hold up to 10 objects, more than the model's max_objects=1"
    ),
    "few-shot shape of another world": Case(
        ["few-shot", "contains-sphere", "--model", "{run}", "--data", "{data}"],
        "task 'contains-sphere': the model's world (thesis) has no shape 'sphere'",
    ),
    "few-shot out in data": Case(
        ["few-shot", "contains-red", "--model", "{run}", "--data", "{data}", "--out", "{data}/clear/train/fs"],
        "the data it reads",
    ),
    "few-shot save in a bundled model": Case(
        ["few-shot", "contains-red", "--model", "{run}", "--data", "{data}", "--save", "{bundled}/cpu-small/h"],
        "--save {bundled}/cpu-small/h: inside {bundled} (the package's bundled models)",
    ),
    "demo out in a bundled model": Case(
        ["demo", "--model", "{run}", "--out", "{bundled}/cpu-small"], "(the package's bundled models)"
    ),
    "demo out in a part": Case(["demo", "--model", "{run}", "--out", "{data}/occluded/test"], "(a data part)"),
    "gate out in its part": Case(
        ["gate", "--data", "{data}/occluded/test", "--task", "seek", "--out", "{data}/occluded/test/g"],
        "the data it reads",
    ),
    "convert out in a part": Case(
        ["convert", "{run}", "--view-depth", "8", "--out", "{data}/clear/train/conv"], "(a data part)"
    ),
    "search-plan into a bundled model": Case(
        [
            "search-plan",
            "cpu-small-active",
            "--data",
            "{data}/occluded/test",
            "--out",
            "{bundled}/cpu-small-active/plan.json",
        ],
        "(the package's bundled models)",
    ),
    "bundle evaluation stale": Case(
        ["bundle", "{run}", "--name", "zz", "--evaluation", "{tmp}/e.md"],
        "its tables are of step 999",
        files={"e.md": "| encoder | step |\n|---|---|\n| cnn | 999 |\n"},
    ),
    "bundle evaluation no table": Case(
        ["bundle", "{run}", "--name", "zz", "--evaluation", "{tmp}/e.md"],
        "holds no table",
        files={"e.md": "train:\n  updates: 2\n"},
    ),
    "bundle evaluation not text": Case(
        ["bundle", "{run}", "--name", "zz", "--evaluation", "{tmp}/e.md"], "not UTF-8 text", files={"e.md": "\udcff"}
    ),
    "active out is a file": Case(
        [
            "evaluate-active",
            "{run}",
            "--data",
            "{data}/occluded/val",
            "--episodes",
            "2",
            "--frames",
            "2",
            "--out",
            "{file}",
        ],
        "is a file",
    ),
    "active unknown reference": Case(
        [
            "evaluate-active",
            "{run}",
            "--data",
            "{data}/occluded/val",
            "--episodes",
            "2",
            "--frames",
            "2",
            "--policies",
            "random",
            "--reference",
            "nope",
        ],
        "--reference 'nope': not one of the policies evaluated",
    ),
    "plan out is a folder": Case(
        ["search-plan", "{run}", "--data", "{data}/occluded/val", "--episodes", "2", "--frames", "2", "--out", "{tmp}"],
        "is a folder; name the plan's .json file",
    ),
    "train into someone's folder": Case(
        train_args(out="{tmp}/mine"), "not empty and not a run folder", files={"mine/log.jsonl": "my notes"}
    ),
    # generate: output folders
    "gen out is a file": Case(gen(out="{file}"), "is a file"),
    "gen out under a file": Case(gen(out="{file}/sub"), "is a file"),
    "gen other arguments": Case(
        [
            "generate",
            "--out",
            "{data}",
            "--split",
            "clear",
            "--part",
            "train",
            "--scenes",
            "8",
            "--resolution",
            "32",
            "--views",
            "6",
            "--scenes-per-shard",
            "4",
            "--seed",
            "9",
            "--quiet",
        ],
        "different 'base_seed'",
    ),
    # generate-suite
    "suite all zero": Case(
        ["generate-suite", "--out", "{tmp}/s", "--train", "0", "--val", "0", "--test", "0"], "nothing to generate"
    ),
    "suite negative": Case(
        ["generate-suite", "--out", "{tmp}/s", "--train", "-1"], "argument --train: must not be negative"
    ),
    "suite out is a file": Case(
        [
            "generate-suite",
            "--out",
            "{file}",
            "--train",
            "1",
            "--val",
            "0",
            "--test",
            "0",
            "--resolution",
            "32",
            "--views",
            "4",
            "--quiet",
        ],
        "is a file",
    ),
    "suite views 0": Case(
        ["generate-suite", "--out", "{tmp}/s", "--views", "0"], "argument --views: must be at least 1"
    ),
    "suite late part too big": Case(
        [
            "generate-suite",
            "--out",
            "{tmp}/s",
            "--train",
            "1",
            "--val",
            "1",
            "--test",
            "20000000",
            "--resolution",
            "32",
            "--views",
            "4",
            "--quiet",
        ],
        "--test: need 1..10,000,000 scenes in one part, got 20,000,000",
    ),
    "suite late part made otherwise": Case(
        [
            "generate-suite",
            "--out",
            "{data}",
            "--train",
            "0",
            "--val",
            "0",
            "--test",
            "2",
            "--resolution",
            "32",
            "--views",
            "4",
            "--seed",
            "9",
            "--quiet",
        ],
        "occluded/test holds a dataset made with a different",
    ),
    # verify: problems are reported with exit code 1
    "verify missing": Case(["verify", "{tmp}/nothing"], "nothing: no such file or folder", code=1),
    "verify empty folder": Case(["verify", "{tmp}"], "no manifest.json here or below", code=1),
    # show
    "show missing": Case(["show", "{tmp}/nothing"], "nothing: no such file or folder"),
    "show unknown scene": Case(["show", "{data}", "--scene", "clear-train-999999"], "no scene with id"),
    "show out is a folder": Case(
        ["show", "{data}", "--out", "{tmp}/x.png", "--scene", "clear-train-000000"],
        "is a folder",
        files={"x.png/keep": ""},
    ),
    "show not a tar": Case(["show", "{file}"], "not a .tar shard"),
    "generate samples for opengl": Case(
        ["generate", "--out", "{tmp}/g", "--split", "clear", "--part", "val", "--scenes", "1", "--samples", "4"],
        "--samples: a Cycles setting",
    ),
    "show out in proc": Case(
        ["show", "{data}", "--out", "/proc/x.png", "--scene", "clear-train-000000"], "--out /proc/x.png: cannot"
    ),
    # train: configs and overrides
    "train config missing": Case(["train", "--config", "{tmp}/none.yaml", "--out", "{tmp}/run"], "no such config file"),
    "train config dir": Case(["train", "--config", "{tmp}", "--out", "{tmp}/run"], "is a folder, not a config file"),
    "train config bad yaml": Case(
        ["train", "--config", "{tmp}/c.yaml", "--out", "{tmp}/run"],
        "c.yaml: not valid YAML",
        files={"c.yaml": "model: {encoder: cnn\n"},
    ),
    "train config bad json": Case(
        ["train", "--config", "{tmp}/c.json", "--out", "{tmp}/run"],
        "c.json: not valid JSON",
        files={"c.json": '{"model": }'},
    ),
    "train config unknown section": Case(
        ["train", "--config", "{tmp}/c.yaml", "--out", "{tmp}/run"],
        "unknown field(s) ['optimiser']",
        files={"c.yaml": "optimiser: {}\n"},
    ),
    "train override not yaml": Case(
        train_args("train.updates=[1"), "override 'train.updates=[1': the value is not valid YAML"
    ),
    "train override no =": Case(train_args("train.updates"), "expected key=value"),
    "train override unknown": Case(train_args("model.colour=red"), "unknown field(s) ['colour']"),
    "train override section": Case(train_args("train.updates.x=1"), "updates is not a section"),
    "train updates 0": Case(train_args("train.updates=0"), "train.updates: must be at least 1, got 0"),
    "train old name steps": Case(train_args("train.steps=5"), "unknown field(s) ['steps'] (steps is now updates)"),
    "train old name map_size": Case(train_args("model.map_size=8"), "(map_size is now scene_map.size)"),
    "train nothing trainable": Case(
        train_args(
            "train.trainable=[streams.pixel_to_class.]",
            "train.active=true",
            "train.q_target=rollout",
            "model.q_values=true",
        ),
        "leaves nothing to train",
    ),
    "train batch 0": Case(train_args("train.batch_size=0"), "train.batch_size: must be at least 1, got 0"),
    "train stop-at 0": Case([*train_args(), "--stop-at", "0"], "argument --stop-at: must be at least 1, got 0"),
    "train clip 0": Case(train_args("train.clip_length=0"), "train.clip_length: must be at least 1"),
    "train clip huge": Case(train_args("train.clip_length=100000"), "take 6.1 GiB of input alone"),
    "train batch huge": Case(train_args("train.batch_size=1000000"), "GiB of input alone"),
    "train lr text": Case(train_args("train.lr=fast"), "train.lr"),
    "train optimizer": Case(train_args("train.optimizer=sgd"), "train.optimizer: expected adamw or rmsprop"),
    "train schedule": Case(train_args("train.schedule=step"), "train.schedule: expected cosine or constant"),
    "train trajectory": Case(train_args("train.trajectory=spiral"), "train.trajectory: expected walk or sweep"),
    "train device tpu": Case(train_args("train.device=tpu"), "train.device: expected auto, cpu or cuda"),
    "train device cuda": Case(train_args("train.device=cuda"), "train.device: cuda, but no CUDA device"),
    "train encoder": Case(train_args("model.encoder=transformer"), "model.encoder: unknown encoder 'transformer'"),
    "train streams": Case(train_args("model.streams=[telepathy]"), "model.streams: unknown stream(s) ['telepathy']"),
    "train resolution": Case(train_args("model.resolution=100"), "model.resolution: 100 must be a multiple"),
    "train norm": Case(train_args("model.norm=group"), "model.norm: expected batch, layer or none"),
    "train conv norm": Case(train_args("model.conv_norm=instance"), "model.conv_norm: expected group, batch or none"),
    "train matching": Case(train_args("model.matching=greedy"), "model.matching: expected hungarian or closest_first"),
    "train dense layer": Case(train_args("model.dense_layer=9"), "model.dense_layer: must lie in 1..conv_layers"),
    "train dense weight": Case(train_args("model.dense_weight=-1"), "must not be negative"),
    "train pose weight": Case(
        train_args("model.encoder=scene_map", "model.scene_map.pose_weight=0"), "pose head untrained"
    ),
    "train map size": Case(train_args("model.scene_map.size=0"), "model.scene_map.size: must be positive"),
    "train map extent": Case(train_args("model.scene_map.extent=0"), "model.scene_map.extent: must be positive"),
    "train channels": Case(train_args("model.channels=0"), "model.channels: must be positive"),
    "train episode": Case(train_args("train.episode_frames=1"), "train.episode_frames: need at least 2"),
    "train active without q": Case(train_args("train.active=true"), "train.active needs the Q stream"),
    "train no data": Case(train_args("train.train_data=[]"), "train.train_data: name at least one dataset folder"),
    "train data missing": Case(train_args("train.train_data=[{tmp}/none]"), "none: no such file or folder"),
    "train data mixed sizes": Case(
        train_args("train.train_data=[{data}/clear/train,{big}/clear/train]"),
        "images 48 x 48, the model expects 32 x 32 (model.resolution)",
    ),
    "train val on test": Case(
        train_args("train.val_data=[{data}/occluded/test]"), "is a test part; validate on the val"
    ),
    "train val on train": Case(
        train_args("train.val_data=[{data}/clear/train]"), "is a train part; validate on the val"
    ),
    "train out is a file": Case(train_args(out="{file}"), "is a file"),
    "train existing run": Case(train_args(out="{run}"), "already holds a run with another config; pass --resume"),
    "train init from missing": Case(train_args("train.init_from={tmp}/none"), "none: no such run or model folder"),
    "train resume missing": Case(["train", "--resume", "{tmp}/none"], "no config.json"),
    "train resume overrides": Case(["train", "--resume", "{run}", "train.updates=9"], "--resume continues a run"),
    "train resume no checkpoint": Case(
        ["train", "--resume", "{tmp}/r"], "nothing to resume", files={"r/config.json": "{}"}
    ),
    "train resume bad config": Case(
        ["train", "--resume", "{tmp}/r"], "config.json: not valid JSON", files={"r/config.json": "{"}
    ),
    # evaluate
    "eval run missing": Case(["evaluate", "{tmp}/none", "--data", "{data}"], "none: no such run or model folder"),
    "eval data missing": Case(["evaluate", "{run}", "--data", "{tmp}/none"], "none: no such folder"),
    "eval train part": Case(
        ["evaluate", "{run}", "--data", "{data}/clear/train"], "a train part; evaluate on held-out"
    ),
    "eval incomplete": Case(["evaluate", "{run}", "--data", "{partial}"], "incomplete (2 of 4 scenes)"),
    "eval no test here": Case(["evaluate", "{run}", "--data", "{tmp}"], "no test part here"),
    "eval bootstrap 0": Case(["evaluate", "{run}", "--data", "{data}", "--bootstrap", "0"], "argument --bootstrap"),
    "eval max scenes 0": Case(["evaluate", "{run}", "--data", "{data}", "--max-scenes", "0"], "argument --max-scenes"),
    "eval batch 0": Case(["evaluate", "{run}", "--data", "{data}", "--batch-size", "0"], "argument --batch-size"),
    "eval workers -1": Case(["evaluate", "{run}", "--data", "{data}", "--workers", "-1"], "argument --workers"),
    "eval device tpu": Case(
        ["evaluate", "{run}", "--data", "{data}", "--device", "tpu"], "expected cpu, cuda or cuda:N"
    ),
    "eval device cuda": Case(["evaluate", "{run}", "--data", "{data}", "--device", "cuda"], "no CUDA device"),
    "eval part": Case(["evaluate", "{run}", "--data", "{data}", "--part", "train"], "argument --part: invalid choice"),
    "eval no checkpoint": Case(
        ["evaluate", "{tmp}/r", "--data", "{data}"], "no checkpoint", files={"r/config.json": "{}"}
    ),
    # evaluate-active
    "active frames 0": Case(
        ["evaluate-active", "{run}", "--data", "{data}/occluded/test", "--frames", "0"], "--frames"
    ),
    "active episodes 0": Case(
        ["evaluate-active", "{run}", "--data", "{data}/occluded/test", "--episodes", "0"], "argument --episodes"
    ),
    "active root": Case(["evaluate-active", "{run}", "--data", "{data}", "--policies", "random"], "name one part"),
    "active train part": Case(["evaluate-active", "{run}", "--data", "{data}/clear/train"], "a train part"),
    "active greedy without q": Case(
        ["evaluate-active", "{run}", "--data", "{data}/occluded/test", "--policies", "greedy"],
        "no Q stream, so no greedy",
    ),
    "active plan without plan": Case(
        ["evaluate-active", "{run}", "--data", "{data}/occluded/test", "--policies", "open-loop"], "no plan.json"
    ),
    "active frames too many": Case(
        ["evaluate-active", "{run}", "--data", "{data}/occluded/test", "--frames", "1000"],
        "--frames: expected 1 to 100",
    ),
    "active bad plan": Case(
        ["evaluate-active", "{run}", "--data", "{data}/occluded/test", "--policies", "plan:+5,x"], "expected moves like"
    ),
    "active bad margin": Case(
        ["evaluate-active", "{run}", "--data", "{data}/occluded/test", "--policies", "greedy@x"], "greedy@MARGIN"
    ),
    "plan on test part": Case(["search-plan", "{run}", "--data", "{data}/occluded/test"], "is a test part"),
    "plan on root": Case(["search-plan", "{run}", "--data", "{data}"], "is a dataset root"),
    "active policy": Case(
        ["evaluate-active", "{run}", "--data", "{data}/occluded/test", "--policies", "lazy"], "unknown policy 'lazy'"
    ),
    "active static step": Case(
        ["evaluate-active", "{run}", "--data", "{data}/occluded/test", "--policies", "static+3"],
        "static step 3 is not one of the moves",
    ),
    "active device": Case(
        ["evaluate-active", "{run}", "--data", "{data}/occluded/test", "--device", "gpu"],
        "expected cpu, cuda or cuda:N",
    ),
    # bundle: names are plain identifiers, so no name reaches outside models/bundled/NAME
    "bundle empty name": Case(["bundle", "{run}", "--name", ""], "activescene bundle: error: bundle name ''"),
    "bundle name ..": Case(["bundle", "{run}", "--name", ".."], "bundle name '..': expected a plain identifier"),
    "bundle name .": Case(["bundle", "{run}", "--name", "."], "bundle name '.': expected a plain identifier"),
    "bundle name path": Case(["bundle", "{run}", "--name", "../../x"], "bundle name '../../x'"),
    "bundle name slash": Case(["bundle", "{run}", "--name", "a/b"], "bundle name 'a/b'"),
    "bundle no checkpoint": Case(["bundle", "{tmp}", "--name", "x"], "activescene bundle: error: {tmp}: no checkpoint"),
    # train: which parts it reads
    "train data test part": Case(
        train_args("train.train_data=[{data}/occluded/test]"), "train.train_data: {data}/occluded/test is a test part"
    ),
    "train data val part": Case(train_args("train.train_data=[{data}/clear/val]"), "is a val part; expected train"),
    "train data root": Case(train_args("train.train_data=[{data}]"), "train.train_data: {data} is a dataset root"),
    "train data unfinished": Case(
        train_args("train.train_data=[{partial_train}]"), "train.train_data: {partial_train} is incomplete (2 of 4"
    ),
    "train data not a part": Case(train_args("train.train_data=[{tmp}]"), "is not a dataset part"),
    "train val root": Case(train_args("train.val_data=[{data}]"), "train.val_data: {data} is a dataset root"),
    "train val unfinished": Case(train_args("train.val_data=[{partial}]"), "train.val_data: {partial} is incomplete"),
    # train: numbers
    "train lr -1": Case(
        train_args("train.lr=-1"), "override 'train.lr=-1': train.lr: must be a finite number, not negative, got -1.0"
    ),
    "train lr nan": Case(train_args("train.lr=.nan"), "train.lr: must be a finite number, not negative, got nan"),
    "train lr inf": Case(train_args("train.lr=.inf"), "train.lr: must be a finite number, not negative, got inf"),
    "train seed -1": Case(train_args("train.seed=-1"), "train.seed: must be a finite number, not negative, got -1"),
    "train workers -1": Case(train_args("train.num_workers=-1"), "train.num_workers: must be a finite number"),
    "train threads -1": Case(train_args("train.threads=-1"), "train.threads: must be a finite number"),
    "train weight decay": Case(train_args("train.weight_decay=-0.1"), "train.weight_decay: must be a finite number"),
    "train warmup": Case(train_args("train.warmup_updates=-5"), "train.warmup_updates: must be a finite number"),
    "train gamma": Case(train_args("train.gamma=1.5"), "train.gamma: must lie in 0..1, got 1.5"),
    # few-shot: which parts it reads
    "few-shot no scored part": Case(
        ["few-shot", "contains-red", "--model", "{run}", "--data", "{data}", "--split", "clear"],
        "few-shot scored scenes: {data}/clear/test: no such file or folder",
    ),
    "few-shot data is a part": Case(
        ["few-shot", "contains-red", "--model", "{run}", "--data", "{data}/occluded/test"],
        "few-shot train scenes: {data}/occluded/test/occluded/train: no such file or folder",
    ),
    # outputs checked before the work
    "eval out is a file": Case(["evaluate", "{run}", "--data", "{data}", "--out", "{file}"], "is a file"),
    "show out is a dir": Case(["show", "{data}", "--out", "{tmp}"], "is a folder; name a .png file"),
    # unreadable records
    "eval manifest not utf8": Case(
        ["evaluate", "{run}", "--data", "{tmp}/d"], "unreadable manifest", files={"d/manifest.json": "\udcff"}
    ),
    "eval manifest a folder": Case(
        ["evaluate", "{run}", "--data", "{tmp}/d"], "unreadable manifest", files={"d/manifest.json/keep": ""}
    ),
    "show rerun not rrd": Case(["show", "{data}", "--rerun", "{tmp}/x.png"], "--rerun {tmp}/x.png: name a .rrd file"),
    "demo rerun a folder": Case(["demo", "--out", "{tmp}/d", "--rerun", "{tmp}"], "is a folder; name a .rrd file"),
    "calibrate write a bundle": Case(
        ["calibrate", "cpu-small", "--data", "{data}/occluded/val", "--write"], "a model bundled with the package"
    ),
    "calibrate test part": Case(["calibrate", "{run}", "--data", "{data}/occluded/test"], "is a test part"),
    "calibrate part twice": Case(
        ["calibrate", "{run}", "--data", "{data}/occluded/val", "{data}/occluded/val"], "a part named twice"
    ),
    "few-shot empty module": Case(["few-shot", ":x", "--model", "{run}", "--data", "{data}"], "expected MODULE:NAME"),
    "few-shot relative module": Case(["few-shot", ".:x", "--model", "{run}", "--data", "{data}"], "MODULE:NAME"),
    "few-shot no module": Case(
        ["few-shot", "no_such_module_zz:x", "--model", "{run}", "--data", "{data}"], "cannot import 'no_such_module_zz'"
    ),
    "few-shot save not empty": Case(
        ["few-shot", "contains-red", "--model", "{run}", "--data", "{data}", "--save", "{tmp}/h"],
        "not empty",
        files={"h/notes.txt": "mine"},
    ),
    "plan out someone's file": Case(
        ["search-plan", "{run}", "--data", "{data}/occluded/val", "--out", "{tmp}/mine.json"],
        "exists and is not a plan",
        files={"mine.json": '{"my": "data"}'},
    ),
    "plan out not json": Case(
        ["search-plan", "{run}", "--data", "{data}/occluded/val", "--out", "{tmp}/p.txt"], "name a .json file"
    ),
    "unrecognized argument": Case(
        ["evaluate", "{run}", "--data", "{data}", "--bogus"], "activescene evaluate: error: unrecognized arguments"
    ),
    # demo
    "demo out is a file": Case(["demo", "--out", "{file}"], "is a file"),
    "demo seed -1": Case(["demo", "--out", "{tmp}/d", "--seed", "-1"], "argument --seed: must not be negative"),
    "demo model missing": Case(
        ["demo", "--out", "{tmp}/d", "--model", "{tmp}/none"], "none: no such run or model folder"
    ),
    # the model's camera against the data's
    "eval other fov": Case(
        ["evaluate", "{run}", "--data", "{wide}"],
        "the data do not fit the model's input: fov_deg 60, the model was built for 90 (model.fov_deg)",
    ),
    "active other fov": Case(
        ["evaluate-active", "{run}", "--data", "{wide}", "--policies", "static+1"],
        "fov_deg 60, the model was built for 90",
    ),
    "train other fov": Case(train_args("train.val_data=[{wide}]"), "fov_deg 60, the model was built for 90"),
    "eval free rig": Case(["evaluate", "{run}", "--data", "{free}"], "a free rig, the model was built for the ring"),
    "generate bad rig": Case(
        ["generate", "--out", "{tmp}/d", "--split", "clear", "--part", "val", "--scenes", "1", "--rig", "orbit"],
        "argument --rig: invalid choice: 'orbit'",
    ),
    # sensor noise
    "eval sensor unknown": Case(
        ["evaluate", "{run}", "--data", "{data}", "--sensor-noise", "loud"],
        "--sensor-noise 'loud': expected none, kinect",
    ),
    "eval sensor level": Case(
        ["evaluate", "{run}", "--data", "{data}", "--sensor-noise", "kinect@x"], "after @ a level or a range"
    ),
    "train sensor unknown": Case(train_args("train.sensor_noise=loud"), "train.sensor_noise 'loud'"),
    # no command
    "no command": Case([], "the following arguments are required: command"),
    "unknown command": Case(["fly"], "invalid choice: 'fly'"),
}


@pytest.fixture(scope="module")
def prepared(tmp_path_factory, tiny_data):
    root = tmp_path_factory.mktemp("battery")
    data = root / "data"
    shutil.copytree(tiny_data, data)
    config = tiny_dataset_config(resolution=32, views=6, scenes_per_shard=4)
    for split in ("clear", "occluded"):
        generate(data, split, "val", 4, config, base_seed=1, progress=False)
    generate(root / "big", "clear", "train", 2, tiny_dataset_config(resolution=48, views=6), progress=False)
    generate(
        root / "partial", "occluded", "test", 4, tiny_dataset_config(scenes_per_shard=2), shards="0", progress=False
    )
    generate(root / "ptrain", "clear", "train", 4, tiny_dataset_config(scenes_per_shard=2), shards="0", progress=False)
    wide = tiny_dataset_config(resolution=32, views=6, scenes_per_shard=4)
    wide = dataclasses.replace(
        wide, scene=dataclasses.replace(wide.scene, camera=dataclasses.replace(wide.scene.camera, fov_deg=60.0))
    )
    generate(root / "wide", "occluded", "val", 4, wide, base_seed=1, progress=False)
    assert (
        main(
            [
                "generate",
                "--out",
                str(root / "free"),
                "--split",
                "occluded",
                "--part",
                "val",
                "--scenes",
                "2",
                "--resolution",
                "32",
                "--views",
                "6",
                "--rig",
                "free",
                "--quiet",
            ]
        )
        == 0
    )
    run = root / "run"
    train(tiny_run_config(data, updates=2, train_data=[str(data / "clear" / "train")]), run, progress=False)
    (root / "afile.txt").write_text("not a folder\n")
    return {
        "data": data,
        "big": root / "big",
        "partial": root / "partial" / "occluded" / "test",
        "run": run,
        "partial_train": root / "ptrain" / "clear" / "train",
        "wide": root / "wide" / "occluded" / "val",
        "free": root / "free" / "occluded" / "val",
        "file": root / "afile.txt",
        "config": tiny_run_config(data),
    }


def _fill(text: str, places: dict[str, Path]) -> str:
    for key, value in places.items():
        text = text.replace("{" + key + "}", str(value))
    return text


def _tree(folder: Path) -> set[str]:
    """Every path below ``folder``, but the writers' lock files (kept on purpose in folders that existed: removing
    a lock file while another process waits on it would let two writers in)."""
    return {str(p.relative_to(folder)) for p in folder.rglob("*") if not p.name.startswith(".lock")}


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_is_one_clear_line(name, prepared, tmp_path, capsys):
    case = CASES[name]
    places = {k: v for k, v in prepared.items() if k != "config"} | {"tmp": tmp_path, "bundled": BUNDLED}
    places["yaml"] = tmp_path / "run.yaml"
    places["yaml"].write_text(yaml.safe_dump(dump_run_config(prepared["config"])))
    for rel, text in case.files.items():
        path = tmp_path / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        if text == "\udcff":
            path.write_bytes(b"\xff\xfe\x00bad")
        else:
            path.write_text(text)
    before = {key: _tree(Path(places[key])) for key in ("tmp", "data", "run")}
    before["bundled"] = _tree(BUNDLED)  # the models shipped in the package: no bad input may touch them
    argv = [_fill(a, places) for a in case.argv]
    try:
        code = main(argv)
    except BaseException as exc:  # noqa: BLE001 - any escape is the failure this test exists for
        pytest.fail(f"{name}: {type(exc).__name__} escaped main():\n{traceback.format_exc()}")
    captured = capsys.readouterr()
    err = captured.err
    assert code == case.code, f"{name}: exit code {code}, stderr: {err}"
    assert "Traceback" not in err
    expected = _fill(case.error, places)
    if case.code == 2:
        lines = [line for line in err.splitlines() if "error:" in line]
        assert len(lines) == 1 and expected in lines[0], f"{name}: {err!r}"
    else:
        assert expected in captured.out, f"{name}: {captured.out!r}"
    for key, files in before.items():
        assert _tree(BUNDLED if key == "bundled" else Path(places[key])) == files, f"{name}: files changed in {key}"


def test_the_battery_counts_its_cases():
    assert len(CASES) >= 115
    assert all(isinstance(c.argv, list) for c in CASES.values())
    json.dumps([c.argv for c in CASES.values()])


def test_disk_full_is_one_line_and_the_rerun_resumes(tmp_path, monkeypatch, capsys):
    """The disk fills up at the second shard: one error line that names the fault and the file, exit 2, the
    first shard kept; the same command, rerun with space again, finishes a dataset that verifies."""
    import errno

    from activescene.data import shards

    real, tars = shards.atomic_write_bytes, []

    def full_at_second_shard(path, data):
        if str(path).endswith(".tar"):
            tars.append(path)
            if len(tars) == 2:
                raise OSError(errno.ENOSPC, "No space left on device", str(path))
        real(path, data)

    argv = gen("--scenes", "4", "--scenes-per-shard", "2", out=str(tmp_path / "out"))  # two shards
    monkeypatch.setattr(shards, "atomic_write_bytes", full_at_second_shard)
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if "error:" in line]
    assert len(lines) == 1 and "activescene generate: error: disk full writing" in lines[0], err
    assert tars[1].name in lines[0] and "rerun the same command to resume" in lines[0]
    part = tmp_path / "out" / "clear" / "train"
    assert sorted(p.name for p in part.glob("*.tar")) == [tars[0].name]  # the finished shard is kept
    monkeypatch.setattr(shards, "atomic_write_bytes", real)
    assert main(argv) == 0
    assert main(["verify", str(part)]) == 0
    assert len(list(part.glob("*.tar"))) == 2


def test_disk_full_in_training_keeps_the_last_checkpoint_and_resumes(tiny_data, tmp_path, monkeypatch, capsys):
    import errno

    from activescene.train import checkpoint
    from activescene.train.checkpoint import find_checkpoint

    config = tmp_path / "run.yaml"
    config.write_text(yaml.safe_dump(dump_run_config(tiny_run_config(tiny_data))))  # checkpoints at 3 and 6
    real, calls = checkpoint.save_model, []

    def full_at_second_checkpoint(model, folder, **kw):
        calls.append(folder)
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, "No space left on device", str(folder / "model.safetensors"))
        return real(model, folder, **kw)

    monkeypatch.setattr(checkpoint, "save_model", full_at_second_checkpoint)
    run = tmp_path / "run"
    assert main(["train", "--config", str(config), "--out", str(run), "--quiet"]) == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if "error:" in line]
    assert len(lines) == 1 and lines[0].startswith("activescene train: error: disk full writing"), lines
    assert find_checkpoint(run)[1] == 3  # the step-3 checkpoint survived the failed write of step 6
    monkeypatch.setattr(checkpoint, "save_model", real)
    assert main(["train", "--resume", str(run), "--quiet"]) == 0
    assert find_checkpoint(run)[1] == 6


def test_torch_s_short_write_on_a_full_disk_is_called_disk_full(tmp_path, monkeypatch):
    """torch's zip writer reports a write cut short by a full disk as "unexpected pos" with no errno (the battery's
    3 MB file system): disk full where the file system is nearly full, and left as it was where it is not."""
    import errno
    import shutil
    from collections import namedtuple

    from activescene.errors import disk_error

    short = RuntimeError("[enforce fail at inline_container.cc:672] . unexpected pos 963904 vs 963796")
    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage(3 << 20, (3 << 20) - 4096, 4096))
    found = disk_error(short, tmp_path / "run" / "checkpoint.tmp" / "state.pt")
    assert isinstance(found, OSError) and found.errno == errno.ENOSPC and found.filename.endswith("state.pt")
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage(1 << 40, 1 << 30, 1 << 39))
    assert disk_error(short, tmp_path) is short  # room enough: not a full disk, so not called one


def test_disk_full_in_evaluate_leaves_no_half_written_table(tiny_data, tmp_path, monkeypatch, capsys):
    """The disk fills up as evaluate writes its tables: one error line naming the file, exit 2, and no empty or
    half-written metrics.json, tables.md or temporary file left in the run's eval folder or in --out."""
    import errno

    from activescene.data import shards
    from activescene.train.loop import train

    run, out = tmp_path / "run", tmp_path / "out"
    train(tiny_run_config(tiny_data, updates=1), run, progress=False)

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(shards.os, "fsync", full)
    argv = [
        "evaluate",
        str(run),
        "--data",
        str(tiny_data),
        "--max-scenes",
        "2",
        "--bootstrap",
        "10",
        "--quiet",
        "--out",
        str(out),
    ]
    assert main(argv) == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if "error:" in line]
    assert len(lines) == 1 and lines[0].startswith("activescene evaluate: error: disk full writing"), lines
    assert "metrics.json" in lines[0]
    assert [p.name for p in (run / "eval").iterdir()] == [] and not out.exists()
    monkeypatch.undo()
    assert main(argv) == 0
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "tables.md"]


@pytest.mark.parametrize("scenes", [1, 3])
def test_evaluate_a_handful_of_scenes(prepared, tmp_path, scenes, capsys):
    """A few scenes (some streams ask nothing of one scene): intervals are NaN where no resample has a
    question, and the tables are written, not an IndexError from the bootstrap."""
    argv = [
        "evaluate",
        str(prepared["run"]),
        "--data",
        str(prepared["data"]),
        "--max-scenes",
        str(scenes),
        "--bootstrap",
        "50",
        "--quiet",
        "--out",
        str(tmp_path / "eval"),
    ]
    assert main(argv) == 0, capsys.readouterr().err
    metrics = json.loads((tmp_path / "eval" / "metrics.json").read_text(encoding="utf-8"))
    assert {r["splits"]["occluded"]["enumerate"]["scenes"] for r in metrics["runs"]} == {scenes}


def _flip_byte(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    path.write_bytes(bytes(data))


@pytest.mark.parametrize(
    "damage, error",
    [
        ("manifest not utf8", "manifest.json: unreadable manifest"),
        ("manifest a folder", "manifest.json: a folder where the part's manifest should be"),
        ("shard a folder", "000001.tar: a folder where a shard's file should be"),
        ("sidecar not utf8", None),  # the shard is made again
        ("shard flipped", None),  # likewise: resuming checks each shard's SHA-256, not only its size
    ],
)
def test_rerunning_generate_over_damaged_files(tmp_path, damage, error, capsys):
    """The same generate command rerun over a part whose files were damaged: a folder in a file's place or an
    unreadable manifest is one error line (nothing removed); a damaged shard or sidecar is made again, so the
    part verifies."""
    argv = gen("--scenes", "4", "--scenes-per-shard", "2", out=str(tmp_path / "out"))
    assert main(argv) == 0
    part = tmp_path / "out" / "clear" / "train"
    shard = sorted(part.glob("*.tar"))[1]
    if damage == "manifest not utf8":
        (part / "manifest.json").write_bytes(b"\xff\xfe{")
    elif damage == "manifest a folder":
        (part / "manifest.json").unlink()
        (part / "manifest.json").mkdir()
    elif damage == "shard a folder":
        shard.unlink()
        shard.mkdir()
    elif damage == "sidecar not utf8":
        shard.with_suffix(".json").write_bytes(b"\xff\xfe")
    else:
        _flip_byte(shard)
    capsys.readouterr()
    code = main(argv)
    err = capsys.readouterr().err
    assert "Traceback" not in err
    if error:
        lines = [line for line in err.splitlines() if "error:" in line]
        assert code == 2 and len(lines) == 1 and error in lines[0], err
        return
    assert code == 0, err
    assert main(["verify", str(part)]) == 0


def test_show_and_demo_replace_a_link_at_their_output_and_leave_its_target(prepared, tmp_path, capsys):
    """A picture is written beside its name and renamed onto it: a symlink there is replaced, and the file it
    pointed to (outside, someone's) is not written through."""
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me\n")
    link = tmp_path / "scene.png"
    link.symlink_to(victim)
    assert main(["show", str(prepared["data"]), "--scene", "clear-train-000000", "--out", str(link)]) == 0
    assert victim.read_text() == "keep me\n" and not link.is_symlink() and link.read_bytes()[:4] == b"\x89PNG"
    import matplotlib.pyplot as plt

    from activescene.data.show import save_figure
    from activescene.errors import ConfigError

    with pytest.raises(ConfigError, match="cannot write there"):
        save_figure(plt.figure(), Path("/proc/x.png"))
    assert not list(tmp_path.glob(".scene.*")), "no temporary file left"


def test_trainings_curves_replace_a_link_and_leave_its_target(tmp_path):
    """train's curves.png goes through the same writer as show's picture (as do evaluate-active's and the
    lattice's): a link at RUN/curves.png is replaced, its target untouched."""
    from activescene.train.loop import _plot_curves

    run = tmp_path / "run"
    run.mkdir()
    lines = [{"step": s, "loss": 3.0 - s, "enumerate": 1.0} for s in range(3)] + [{"step": 2, "val/occluded/x": 0.5}]
    (run / "log.jsonl").write_text("".join(json.dumps(line) + "\n" for line in lines))
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me\n")
    (run / "curves.png").symlink_to(victim)
    _plot_curves(run)
    assert victim.read_text() == "keep me\n"
    assert not (run / "curves.png").is_symlink() and (run / "curves.png").read_bytes()[:4] == b"\x89PNG"


def test_resume_drops_a_damaged_line_of_the_training_log(prepared, tmp_path):
    """A kill while a log record was written leaves half a line: the resumed run drops it and goes on."""
    run = tmp_path / "run"
    shutil.copytree(prepared["run"], run)
    log = run / "log.jsonl"
    lines = log.read_text().splitlines()
    log.write_text("\n".join(lines) + "\n" + lines[-1][: len(lines[-1]) // 2] + "\nnot json\n")
    from activescene.train.run_folder import truncate_log

    truncate_log(run, 10**9)
    assert log.read_text().splitlines() == lines


def test_the_query_api_names_what_it_refuses(prepared):
    """Wrong kinds of argument are one ConfigError that names them, not a Python error."""
    import numpy as np

    import activescene
    from activescene.data.read import read_scenes
    from activescene.errors import ConfigError
    from activescene.models.io import load
    from activescene.query import Model

    net = load(prepared["run"], "cpu")
    scene = Model(net.model, "run").observe()
    record = next(iter(read_scenes(prepared["data"] / "clear" / "val")))
    for views in ([1.7], [True], ["0"]):
        with pytest.raises(ConfigError, match="expected a whole number"):
            scene.perceive_record(record, views)
    scene.perceive_record(record, [0, np.int64(1)])
    for u, v in (("a", 3), (None, 3), (np.array([1, 2]), 3), (True, False)):
        with pytest.raises(ConfigError, match="pixel .*expected two numbers"):
            scene.pixel_class(u, v)
    for obj in ("cube", None, ("cube",)):
        with pytest.raises(ConfigError, match="object: expected"):
            scene.below(obj)
    with pytest.raises(ConfigError, match="position: expected three finite numbers"):
        scene.class_at((True, True, False))
    with pytest.raises(ConfigError, match="load_model: expected"):
        activescene.load_model(None)


def test_a_head_is_asked_only_of_the_model_it_was_learned_on(prepared):
    """Two models of one architecture: a head of the first, asked of a scene of the second, is refused."""
    import torch

    from activescene.errors import ConfigError
    from activescene.fewshot.store import FewShotHead, model_fingerprint
    from activescene.fewshot.tasks import task_by_name
    from activescene.models.io import load

    first, second = load(prepared["run"], "cpu").model, load(prepared["run"], "cpu").model
    with torch.no_grad():
        next(second.parameters()).add_(1.0)
    net = torch.nn.Linear(first.embedding_size, 2)
    head = FewShotHead(task_by_name("contains-red"), "linear", net, {}, first.embedding_size, model_fingerprint(first))
    emb = torch.zeros(1, first.embedding_size)
    with pytest.raises(ConfigError, match="learned on another model"):
        head.predict(second, emb)


def _reseal(part: Path, edit) -> None:
    """Edit the first scene's JSON inside the part's first shard with ``edit(meta)``, and write the checksums
    (sidecar, manifest) to match, as a careful forger would: only the content checks can tell."""
    from activescene.data.shards import iter_shard, sha256_bytes, write_shard

    shard = sorted(part.glob("*.tar"))[0]
    samples = [(key, dict(files)) for key, files in iter_shard(shard)]
    meta = json.loads(samples[0][1]["json"])
    edit(meta)
    samples[0][1]["json"] = json.dumps(meta, separators=(",", ":")).encode()
    record = write_shard(shard, samples)
    sidecar_path = shard.with_suffix(".json")
    sidecar = json.loads(sidecar_path.read_text())
    sidecar.update(bytes=record["bytes"], sha256=record["sha256"], samples=record["samples"])
    sidecar_path.write_text(json.dumps(sidecar))
    manifest = json.loads((part / "manifest.json").read_text())
    entry = next(e for e in manifest["shards"] if e["file"] == shard.name)
    entry.update(bytes=record["bytes"], sha256=record["sha256"])
    manifest["bytes"] = sum(e["bytes"] for e in manifest["shards"])
    (part / "manifest.json").write_text(json.dumps(manifest))
    assert sha256_bytes(shard.read_bytes()) == record["sha256"]


@pytest.mark.parametrize(
    "look, edit, message",
    [
        ("plain", lambda m: m.update(appearance={"pixel_noise": 30.0}), "the manifest's look is plain"),
        ("randomised", lambda m: m.pop("appearance"), "has no appearance"),
        ("randomised", lambda m: m["appearance"].update(reflection=20.0), "appearance.reflection = 20.0"),
        ("randomised", lambda m: m["appearance"].update(gamma=50.0), "appearance.gamma = 50.0"),
    ],
    ids=["plain-gains-a-look", "look-removed", "reflection", "gamma"],
)
def test_verify_reports_a_look_edited_into_or_out_of_a_scene(tmp_path, look, edit, message):
    """A scene's appearance is a pure function of its seed and the manifest's render.appearance: one edited in
    a shard whose checksums were written to match (it would change every pixel the reader gives) is reported."""
    from activescene.data.verify import verify
    from activescene.render.appearance import RANDOMISED
    from activescene.render.base import RenderConfig

    config = tiny_dataset_config(resolution=32, views=2)
    if look == "randomised":
        config = dataclasses.replace(config, render=RenderConfig(appearance=RANDOMISED))
    generate(tmp_path, "occluded", "val", 2, config, progress=False)
    part = tmp_path / "occluded" / "val"
    assert verify(part).ok
    _reseal(part, edit)
    report = verify(part)
    assert not report.ok and any(message in p for p in report.problems), report.problems


def test_a_report_file_that_is_a_folder_is_refused_before_anything_is_written(prepared, tmp_path, capsys):
    """evaluate-active checks every file of its report before the episodes (and the writer again before the
    first file), and the gate's writer before its first: one line, exit 2, nothing half rewritten."""
    from activescene.errors import ConfigError
    from activescene.evaluate.gate import DEFAULT_FRAMES, write_gate

    out = tmp_path / "ea"
    (out / "active.png" / "keep").mkdir(parents=True)
    argv = [
        "evaluate-active",
        str(prepared["run"]),
        "--data",
        str(prepared["data"] / "occluded" / "val"),
        "--episodes",
        "2",
        "--frames",
        "2",
        "--policies",
        "random",
        "--out",
        str(out),
    ]
    assert main(argv) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "active.png: is a folder where a file is written" in lines[0], lines
    assert sorted(p.name for p in out.iterdir()) == ["active.png"], "nothing else written"
    (tmp_path / "g" / "gate-seek.png").mkdir(parents=True)
    with pytest.raises(ConfigError, match="gate-seek.png: is a folder"):
        write_gate({"task": "seek", "frames": DEFAULT_FRAMES["seek"]}, tmp_path / "g")
    assert sorted(p.name for p in (tmp_path / "g").iterdir()) == ["gate-seek.png"]


def test_the_query_api_and_the_environments_name_what_they_were_given(prepared):
    """Arguments of the wrong kind are one-line errors naming them, not Python's: perceive_record's record and
    views, a sequence of no frames, an environment's model, a dataset root for one part, seeds that are not
    numbers."""
    import gymnasium as gym

    import activescene.active  # noqa: F401  (registers the environments)
    from activescene.active.env_vector import ActiveViewVectorEnv
    from activescene.data.read import read_scenes
    from activescene.errors import ConfigError
    from activescene.query import load_model

    scene = load_model(str(prepared["run"])).observe()
    record = next(iter(read_scenes(prepared["data"] / "occluded" / "val")))
    with pytest.raises(ConfigError, match="record: expected a scene as read_scenes yields it"):
        scene.perceive_record("x", [0])
    with pytest.raises(ConfigError, match="views: expected a list of view indices"):
        scene.perceive_record(record, 3)
    with pytest.raises(ConfigError, match="a sequence of no frames"):
        scene.perceive(record.rgb[:0], record.depth[:0])
    part = str(prepared["data"] / "occluded" / "val")
    with pytest.raises(ConfigError, match="model: expected a bundled model's name"):
        gym.make("activescene/ActiveView-v0", data=part, model=None)
    with pytest.raises(ConfigError, match="not a part \\(no manifest.json\\)"):
        gym.make("activescene/ActiveView-v0", data=str(prepared["data"]), model=str(prepared["run"]))
    env = ActiveViewVectorEnv(part, str(prepared["run"]), num_envs=2)
    with pytest.raises(ConfigError, match="seed: expected a whole number"):
        env.reset(seed=["a", "b"])
    env.close()


def test_calibrate_write_waits_for_no_training_of_its_run(prepared, tmp_path):
    """A decision rule written into a run while a training holds it would be lost at its next checkpoint:
    set_decoding (calibrate --write) takes the run's lock, and a held one is a one-line refusal naming it."""
    from activescene.evaluate.calibrate import set_decoding
    from activescene.locks import FolderBusyError, folder_lock
    from activescene.models.io import read_model_config

    run = tmp_path / "run"
    shutil.copytree(prepared["run"], run)
    with folder_lock(run, "run folder"), pytest.raises(FolderBusyError, match="another writer holds this run"):
        set_decoding(run, {"list_threshold": 0.3})
    set_decoding(run, {"list_threshold": 0.3})
    assert read_model_config(run / "checkpoint").list_threshold == 0.3


def test_a_manifest_edited_to_fit_the_model_does_not_let_its_scenes_through(prepared, tmp_path, capsys):
    """The scenes' own cameras are checked against the model as well as the manifest's record of them: a
    manifest edited to say the model's field of view over scenes drawn with another is refused, not read."""
    config = tiny_dataset_config(resolution=32, views=6)
    camera = dataclasses.replace(config.scene.camera, fov_deg=60.0)
    config = dataclasses.replace(config, scene=dataclasses.replace(config.scene, camera=camera))
    generate(tmp_path / "wide", "occluded", "test", 2, config, progress=False)
    manifest_path = tmp_path / "wide" / "occluded" / "test" / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    argv = [
        "evaluate",
        str(prepared["run"]),
        "--data",
        str(tmp_path / "wide"),
        "--max-scenes",
        "2",
        "--out",
        str(tmp_path / "out"),
    ]
    assert main(argv) == 2 and "fov_deg 60" in capsys.readouterr().err
    manifest["config"]["scene"]["camera"]["fov_deg"] = 90.0
    manifest_path.write_text(json.dumps(manifest))
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "fov" in err[0] and "60" in err[0], err
    assert not (tmp_path / "out").exists()


def test_an_output_at_a_loop_of_links_is_one_line(prepared, tmp_path, capsys):
    """--out at a link to nothing or a loop of links names it, for evaluate as for show and train."""
    (tmp_path / "loop1").symlink_to(tmp_path / "loop2")
    (tmp_path / "loop2").symlink_to(tmp_path / "loop1")
    argv = [
        "evaluate",
        str(prepared["run"]),
        "--data",
        str(prepared["data"]),
        "--max-scenes",
        "2",
        "--bootstrap",
        "10",
        "--out",
        str(tmp_path / "loop1"),
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "a link to nothing (or a loop of links)" in err[0], err


def test_a_link_at_a_runs_tensorboard_folder_is_replaced(tmp_path):
    """RUN/tb as a link to someone's folder: the run's events go into a folder of its own, the target gains none."""
    from activescene.train.loop import _writer

    run, victim = tmp_path / "run", tmp_path / "victim"
    run.mkdir()
    victim.mkdir()
    (run / "tb").symlink_to(victim)
    writer = _writer(run, 0)
    writer.add_scalar("x", 1.0, 0)
    writer.close()
    assert not list(victim.iterdir()) and not (run / "tb").is_symlink() and list((run / "tb").iterdir())
