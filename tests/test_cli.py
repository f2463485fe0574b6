"""Entry points, run as a user would: subprocesses with tiny budgets."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from activescene.cli import main
from activescene.config import from_dict
from activescene.errors import ConfigError
from activescene.train.config import RunConfig


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "activescene", *args], capture_output=True, text=True)


def tiny_generate(out: Path, split: str = "clear", part: str = "train", scenes: int = 2, *extra: str) -> list[str]:
    """Arguments of a tiny ``generate`` (32 x 32, 4 views, no progress bar)."""
    return [
        "generate",
        "--out",
        str(out),
        "--split",
        split,
        "--part",
        part,
        "--scenes",
        str(scenes),
        "--resolution",
        "32",
        "--views",
        "4",
        "--quiet",
        *extra,
    ]


def test_module_help_lists_the_commands():
    result = run("--help")
    assert result.returncode == 0
    for command in ("generate", "generate-suite", "verify", "show", "demo"):
        assert command in result.stdout


def test_console_script_is_installed():
    script = shutil.which("activescene", path=os.path.dirname(sys.executable))
    assert script, "the activescene console script should sit beside the interpreter"
    result = subprocess.run([script, "generate", "--help"], capture_output=True, text=True)
    assert result.returncode == 0 and "--workers" in result.stdout


@pytest.mark.slow
def test_generate_show_verify(tmp_path: Path):
    out = tmp_path / "data"
    result = run(*tiny_generate(out, "clear", "test", 2))
    assert result.returncode == 0, result.stderr
    assert "2 scenes on disk (complete)" in result.stdout and "MB/scene" in result.stdout
    sheet = tmp_path / "sheet.png"
    result = run("show", str(out), "--scene", "clear-test-000001", "--out", str(sheet))
    assert result.returncode == 0 and sheet.stat().st_size > 10_000
    result = run("verify", str(out))
    assert result.returncode == 0 and "2 scenes checked: OK" in result.stdout


def test_generate_suite_makes_all_six_parts(tmp_path: Path):
    out = tmp_path / "suite"
    code = main(
        [
            "generate-suite",
            "--out",
            str(out),
            "--train",
            "2",
            "--val",
            "1",
            "--test",
            "1",
            "--resolution",
            "32",
            "--views",
            "4",
            "--quiet",
        ]
    )
    assert code == 0
    for split in ("clear", "occluded"):
        for part, n in (("train", 2), ("val", 1), ("test", 1)):
            manifest = json.loads((out / split / part / "manifest.json").read_text())
            assert manifest["complete"] and manifest["scenes_written"] == n


def test_generate_appearance_randomised_records_each_scenes_look(tmp_path: Path, capsys):
    from activescene.data.read import read_scenes

    assert main(tiny_generate(tmp_path / "d", "occluded", "val", 2, "--appearance", "randomised")) == 0
    looks = [r.meta["appearance"] for r in read_scenes(tmp_path / "d" / "occluded" / "val")]
    assert len(looks) == 2 and looks[0] != looks[1] and looks[0]["exposure"] > 0
    out = tmp_path / "nothing"
    assert main(tiny_generate(out, "occluded", "val", 2, "--appearance", "randomised", "--renderer", "raycast")) == 2
    assert "render.appearance: only the opengl backend" in capsys.readouterr().err and not out.exists()


def test_bad_arguments_fail_before_any_work(tmp_path: Path, capsys):
    out = tmp_path / "nothing"
    assert main(tiny_generate(out, "clear", "train", 3, "--views", "0")) == 2
    assert "argument --views: must be at least 1, got 0" in capsys.readouterr().err
    assert main(tiny_generate(out, "clear", "train", 3, "--views", "129")) == 2
    assert "camera.views: need 1..128 views, got 129" in capsys.readouterr().err
    assert not out.exists()
    assert main(tiny_generate(out, "clear", "train", 3, "--shards", "7")) == 2
    assert "--shards: [7] outside 0..0" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("scene:\n  max_objcts: 4\n")
    assert main(tiny_generate(out, "clear", "train", 3, "--config", str(bad))) == 2
    assert "bad.yaml: scene: unknown field(s) ['max_objcts']" in capsys.readouterr().err
    assert not out.exists()
    assert main(["verify", str(tmp_path / "missing")]) == 1


def test_config_file_overrides_defaults(tmp_path: Path):
    config = tmp_path / "few.yaml"
    config.write_text("scene:\n  min_objects: 2\n  max_objects: 3\nscenes_per_shard: 1\n")
    out = tmp_path / "d"
    assert main(tiny_generate(out, "clear", "train", 3, "--config", str(config))) == 0
    from activescene.data import read_scenes

    records = list(read_scenes(out))
    assert len(list((out / "clear" / "train").glob("*.tar"))) == 3
    assert all(2 <= len(r.meta["objects"]) <= 3 for r in records)


def test_numbers_in_exponent_form_are_numbers(tmp_path: Path):
    """PyYAML reads 1e-5 as text (YAML 1.1 wants 1.0e-5); a float field takes it, in a file or an override."""
    from activescene.train.config import apply_override, load_run_config

    config = tmp_path / "run.yaml"
    config.write_text("train:\n  train_data: [x]\n  lr: 2e-4\n")
    assert load_run_config(config).train.lr == 2e-4
    data = {"train": {"train_data": ["x"]}}
    apply_override(data, "train.lr=1e-5")
    assert from_dict(RunConfig, data).train.lr == 1e-5
    apply_override(data, "train.updates=1e4")
    assert from_dict(RunConfig, data).train.updates == 10000
    apply_override(data, "train.updates=1.25e1")
    with pytest.raises(ConfigError, match="train.updates: expected an integer, got '1.25e1'"):
        from_dict(RunConfig, data)
    data["train"].pop("updates")
    for bad in ("1e", "e-5", "fast", "1e-5x", "\u0663"):  # the last: an Arabic-Indic digit three
        apply_override(data, f"train.lr={bad}")
        with pytest.raises(ConfigError, match=f"train.lr: expected a number, got '{bad}'"):
            from_dict(RunConfig, data)


def test_scene_not_found_is_a_clear_error(tmp_path: Path, capsys):
    out = tmp_path / "d"
    assert main(tiny_generate(out, "clear", "train", 1)) == 0
    assert main(["show", str(out), "--scene", "clear-train-000009"]) == 2
    assert "no scene with id 'clear-train-000009'" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize(
    "script", ["render.py --quick", "agreement.py --scenes 1 --resolution 32 --views 4", "train.py --quick"]
)
def test_benchmarks_run(tmp_path: Path, script: str):
    name, *args = script.split()
    bench = Path(__file__).parents[1] / "benchmarks" / name
    out = tmp_path / "result.json"
    result = subprocess.run([sys.executable, str(bench), *args, "--out", str(out)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert json.loads(out.read_text())["benchmark"] == name.removesuffix(".py")
    assert len(result.stdout.strip().splitlines()) == 1, "one summary line"


@pytest.mark.slow
def test_every_verb_runs_end_to_end(tmp_path: Path, capsys):
    """Every verb of the CLI on one tiny pipeline, in the order a user runs them (``bundle`` writes into the
    package, so it is tested through ``activescene.bundle.bundle(root=...)`` in tests/test_query.py)."""
    import yaml

    from activescene.train.config import dump_run_config
    from conftest import tiny_run_config

    data, run = tmp_path / "data", tmp_path / "run"
    assert (
        main(
            [
                "generate-suite",
                "--out",
                str(data),
                "--train",
                "4",
                "--val",
                "4",
                "--test",
                "4",
                "--resolution",
                "32",
                "--views",
                "6",
                "--scenes-per-shard",
                "2",
                "--quiet",
            ]
        )
        == 0
    )
    assert main(["verify", str(data)]) == 0
    assert main(["show", str(data / "occluded" / "val"), "--out", str(tmp_path / "scene.png")]) == 0
    config = tiny_run_config(
        data,
        updates=2,
        train_data=[str(data / "clear" / "train")],
        val_data=[str(data / "occluded" / "val")],
        val_every=2,
        val_scenes=4,
    )
    (tmp_path / "run.yaml").write_text(yaml.safe_dump(dump_run_config(config)))
    assert main(["train", "--config", str(tmp_path / "run.yaml"), "--print-config"]) == 0
    assert "train.updates: 2" in capsys.readouterr().out
    assert main(["train", "--config", str(tmp_path / "run.yaml"), "--print-config", "model.world=extended"]) == 0
    assert "model.world: extended (cube, hollow_cube, diamond, cone, cylinder, sphere, torus, pyramid; 56 classes)" in (
        capsys.readouterr().out
    )
    assert main(["train", "--config", str(tmp_path / "run.yaml"), "--out", str(run), "--quiet"]) == 0
    assert main(["evaluate", str(run), "--data", str(data), "--quiet", "--bootstrap", "50"]) == 0
    assert (run / "eval" / "tables.md").exists()
    assert main(["calibrate", str(run), "--data", str(data / "occluded" / "val"), "--quiet"]) == 0
    assert (
        main(
            [
                "search-plan",
                str(run),
                "--data",
                str(data / "occluded" / "val"),
                "--episodes",
                "4",
                "--frames",
                "3",
                "--beam",
                "2",
                "--quiet",
            ]
        )
        == 0
    )
    assert (run / "plan.json").exists()
    assert (
        main(
            [
                "evaluate-active",
                str(run),
                "--data",
                str(data / "occluded" / "test"),
                "--episodes",
                "4",
                "--frames",
                "3",
                "--policies",
                "random",
                "static+1",
                "open-loop",
                "--bootstrap",
                "20",
                "--out",
                str(tmp_path / "active"),
                "--quiet",
            ]
        )
        == 0
    )
    assert (tmp_path / "active" / "active.md").exists()
    assert (
        main(
            [
                "few-shot",
                "contains-red",
                "--model",
                str(run),
                "--data",
                str(data),
                "--train-scenes",
                "4",
                "--test-scenes",
                "4",
                "--head",
                "program",
                "--test-part",
                "val",
                "--save",
                str(tmp_path / "head"),
                "--quiet",
            ]
        )
        == 0
    )
    assert (tmp_path / "head" / "head.json").exists()
    assert main(["demo", "--model", str(run), "--out", str(tmp_path / "demo"), "--seed", "3"]) == 0
    assert (tmp_path / "demo" / "demo.png").exists()


def test_the_recording_is_opened_with_a_viewer_that_is_there(tmp_path, monkeypatch):
    """``show`` and ``demo`` say how to open a recording: ``rerun FILE`` when the viewer is on the PATH, the one
    beside this Python when the environment is not activated (``.venv/bin/rerun``), else how to install it."""
    import shutil
    import sys

    from activescene.viewer import open_command

    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    monkeypatch.setattr(sys, "executable", str(bin_dir / "python"))
    monkeypatch.setattr(shutil, "which", lambda name: None)
    assert open_command("x.rrd") == "rerun (pip install 'activescene[viz]') x.rrd"
    (bin_dir / "rerun").write_text("")
    assert open_command("x.rrd") == f"{bin_dir / 'rerun'} x.rrd"
    monkeypatch.setattr(shutil, "which", lambda name: "/usr/bin/rerun")
    assert open_command("x.rrd") == "rerun x.rrd"
