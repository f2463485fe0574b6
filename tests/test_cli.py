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


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "activescene", *args], capture_output=True, text=True)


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


def test_generate_show_verify(tmp_path: Path):
    out = tmp_path / "data"
    result = run(
        "generate",
        "--out",
        str(out),
        "--split",
        "clear",
        "--part",
        "test",
        "--scenes",
        "2",
        "--resolution",
        "32",
        "--views",
        "4",
        "--quiet",
    )
    assert result.returncode == 0, result.stderr
    assert "2 scenes on disk (complete)" in result.stdout and "MB/scene" in result.stdout
    sheet = tmp_path / "sheet.png"
    result = run("show", str(out), "--scene", "clear-test-000001", "--out", str(sheet))
    assert result.returncode == 0 and sheet.stat().st_size > 10_000
    result = run("verify", str(out))
    assert result.returncode == 0 and "2 scenes checked: OK" in result.stdout


def test_bad_arguments_fail_before_any_work(tmp_path: Path, capsys):
    out = tmp_path / "nothing"
    code = main(["generate", "--out", str(out), "--split", "clear", "--part", "train", "--scenes", "3", "--views", "0"])
    assert code == 2
    assert "camera.views: need at least 1 view" in capsys.readouterr().err
    assert not out.exists()
    code = main(
        ["generate", "--out", str(out), "--split", "clear", "--part", "train", "--scenes", "3", "--shards", "7"]
    )
    assert code == 2 and "--shards: [7] outside 0..0" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("scene:\n  max_objcts: 4\n")
    code = main(
        ["generate", "--out", str(out), "--split", "clear", "--part", "train", "--scenes", "3", "--config", str(bad)]
    )
    assert code == 2 and "bad.yaml: scene: unknown field(s) ['max_objcts']" in capsys.readouterr().err
    code = main(["verify", str(tmp_path / "missing")])
    assert code == 1


def test_scene_not_found_is_a_clear_error(tmp_path: Path, capsys):
    out = tmp_path / "d"
    assert (
        main(
            [
                "generate",
                "--out",
                str(out),
                "--split",
                "clear",
                "--part",
                "train",
                "--scenes",
                "1",
                "--resolution",
                "32",
                "--views",
                "4",
                "--quiet",
            ]
        )
        == 0
    )
    assert main(["show", str(out), "--scene", "clear-train-000009"]) == 2
    assert "no scene with id 'clear-train-000009'" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("script", ["render.py --quick", "agreement.py --scenes 1 --resolution 32 --views 4"])
def test_benchmarks_run(tmp_path: Path, script: str):
    name, *args = script.split()
    bench = Path(__file__).parents[1] / "benchmarks" / name
    out = tmp_path / "result.json"
    result = subprocess.run([sys.executable, str(bench), *args, "--out", str(out)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert json.loads(out.read_text())["benchmark"] == name.removesuffix(".py")
    assert len(result.stdout.strip().splitlines()) == 1, "one summary line"
