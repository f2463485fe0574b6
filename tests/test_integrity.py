"""Nothing silently wrong: flipped bytes, corrupt checkpoints, killed swaps, concurrent writers, resumed logs."""

from __future__ import annotations

import dataclasses
import json
import multiprocessing as mp
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from activescene.cli import main
from activescene.data.generate import generate
from activescene.data.index import SceneIndex
from activescene.data.manifest import part_dir
from activescene.data.read import read_scenes
from activescene.data.verify import verify
from activescene.errors import CheckpointError, ConfigError, DatasetError
from activescene.locks import FolderBusyError, folder_lock
from activescene.models.io import find_checkpoint, load
from activescene.train import train
from activescene.train.checkpoint import save_checkpoint
from conftest import tiny_dataset_config, tiny_run_config


@pytest.fixture(scope="module")
def shard_folder(tmp_path_factory):
    root = tmp_path_factory.mktemp("flips")
    generate(root, "clear", "test", 2, tiny_dataset_config(scenes_per_shard=2), base_seed=5, progress=False)
    return part_dir(root, "clear", "test")


def flip_and_check(folder, tmp_path, positions) -> list[str]:
    """Flip one byte at each position of the folder's one shard (in a copy); every flip must be refused by
    ``verify``, by ``read_scenes`` and by the training index. Returns the undetected cases."""
    missed = []
    for k, at in enumerate(positions):
        copy = tmp_path / f"copy{k}"
        shutil.copytree(folder, copy)
        shard = next(copy.glob("*.tar"))
        data = bytearray(shard.read_bytes())
        data[at] ^= 1 << (k % 8)
        shard.write_bytes(bytes(data))
        if verify(copy).ok:
            missed.append(f"verify missed byte {at}")
        for name, read in (
            ("read_scenes", lambda c=copy: list(read_scenes(c))),
            ("index", lambda c=copy: [SceneIndex(c).read(i) for i in range(2)]),
        ):
            try:
                read()
                missed.append(f"{name} missed byte {at}")
            except DatasetError as exc:
                assert str(shard) in str(exc)
        shutil.rmtree(copy)
    return missed


def test_every_flipped_byte_is_refused(shard_folder, tmp_path):
    size = next(shard_folder.glob("*.tar")).stat().st_size
    positions = np.random.default_rng(0).integers(size, size=24)
    assert flip_and_check(shard_folder, tmp_path, positions) == []


@pytest.mark.slow
def test_every_one_of_400_flipped_bytes_is_refused(shard_folder, tmp_path):
    size = next(shard_folder.glob("*.tar")).stat().st_size
    positions = np.random.default_rng(1).integers(size, size=400)
    assert flip_and_check(shard_folder, tmp_path, positions) == []


def test_a_damaged_member_is_named_by_scene(shard_folder, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(shard_folder, copy)
    shard = next(copy.glob("*.tar"))
    data = bytearray(shard.read_bytes())
    members = [m for m in read_scenes(shard_folder)]
    assert len(members) == 2
    at = bytes(data).rindex(b"IDAT")  # inside the last PNG: the second scene's mask
    data[at + 40] ^= 0xFF
    shard.write_bytes(bytes(data))
    with pytest.raises(DatasetError, match="clear-test-000001"):
        list(read_scenes(copy))
    index = SceneIndex(shard_folder)
    shard_in_index = index.entries[0].shard
    assert shard_in_index.exists()


def test_the_index_refuses_a_shard_damaged_after_it_was_built(shard_folder, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(shard_folder, copy)
    index = SceneIndex(copy)
    entry = index.entries[1]
    offset, size = entry.members["rgb.png"]
    shard = entry.shard
    data = bytearray(shard.read_bytes())
    data[offset + size // 2] ^= 0x10
    shard.write_bytes(bytes(data))
    index.read(0)  # the first scene is intact
    with pytest.raises(DatasetError, match=r"clear-test-000001: clear-test-000001.rgb.png differs from its SHA-256"):
        index.read(1)


def test_verify_names_every_bad_file_and_goes_on(shard_folder, tmp_path):
    root = tmp_path / "root"
    shutil.copytree(shard_folder.parent.parent, root)
    folder = root / "clear" / "test"
    sidecar = next(folder.glob("*-000000.json"))
    sidecar.write_text("{ not json")
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["config"]["scene"]["camera"]["width"] = 64
    (folder / "manifest.json").write_text(json.dumps(manifest))
    report = verify(root)
    text = "\n".join(report.problems)
    assert f"{sidecar}: unreadable sidecar" in text
    assert "the manifest says 64 x 32" in text
    sidecar.unlink()
    assert any("sidecar" in p and "missing" in p for p in verify(root).problems)
    manifest["shards"] = "all of them"
    (folder / "manifest.json").write_text(json.dumps(manifest))
    assert any("no 'shards' list" in p for p in verify(root).problems)
    manifest["shards"] = [{"first_index": 0}]
    (folder / "manifest.json").write_text(json.dumps(manifest))
    assert any("shards[0] lacks or mistypes" in p for p in verify(root).problems)


def test_generate_remakes_a_truncated_shard_whose_sidecar_exists(tmp_path):
    config = tiny_dataset_config(scenes_per_shard=2)
    generate(tmp_path, "clear", "train", 4, config, base_seed=2, progress=False)
    folder = part_dir(tmp_path, "clear", "train")
    shard = sorted(folder.glob("*.tar"))[1]
    good = shard.read_bytes()
    shard.write_bytes(good[:-2000])
    manifest = generate(tmp_path, "clear", "train", 4, config, base_seed=2, progress=False)
    assert manifest["complete"] and manifest["_generated"] == 2
    assert shard.read_bytes() == good and verify(folder).ok


# ------------------------------------------------------------------------------------------ writers


def _hold(folder, ready, release):
    with folder_lock(folder, "dataset part"):
        ready.set()
        release.wait(30)


@pytest.mark.slow
def test_a_second_writer_is_refused_with_the_holder_named(tmp_path):
    ctx = mp.get_context("spawn")
    ready, release = ctx.Event(), ctx.Event()
    holder = ctx.Process(target=_hold, args=(tmp_path / "part", ready, release))
    holder.start()
    try:
        assert ready.wait(30)
        message = rf"another writer holds this dataset part: process {holder.pid} on"
        with pytest.raises(FolderBusyError, match=message), folder_lock(tmp_path / "part", "dataset part"):
            pass
        with pytest.raises(FolderBusyError), folder_lock(tmp_path / "part", "dataset part", shared=True):
            pass
    finally:
        release.set()
        holder.join(30)
    with folder_lock(tmp_path / "part", "dataset part"):  # free again once the holder is gone
        pass


def test_a_lock_file_that_is_a_symlink_is_refused_and_its_target_kept(tmp_path):
    """A ``.lock`` (or ``.lock.manifest``) planted as a link to someone's file must not be written through: the
    writer is refused with the path named, and the file it points to is unchanged (generate takes both locks)."""
    from activescene.cli import main

    precious = tmp_path / "precious.txt"
    precious.write_text("keep me\n")
    for name in (".lock", ".lock.manifest"):
        part = tmp_path / name / "clear" / "val"
        part.mkdir(parents=True)
        (part / name).symlink_to(precious)
        with pytest.raises(ConfigError, match=f"{name}: is a symbolic link"), folder_lock(part, "dataset part"):
            if name == ".lock.manifest":
                from activescene.locks import manifest_lock

                with manifest_lock(part):
                    pass
        assert (
            main(
                [
                    "generate",
                    "--out",
                    str(tmp_path / name),
                    "--split",
                    "clear",
                    "--part",
                    "val",
                    "--scenes",
                    "1",
                    "--resolution",
                    "16",
                    "--views",
                    "2",
                    "--quiet",
                ]
            )
            == 2
        )
        assert precious.read_text() == "keep me\n"


@pytest.mark.slow  # two generate processes racing for one part: about 10 s
def test_two_generate_commands_into_one_part_one_is_refused(tmp_path):
    """The defect of the report: a second generate with other arguments started beside the first."""
    base = [
        sys.executable,
        "-m",
        "activescene",
        "generate",
        "--out",
        str(tmp_path),
        "--split",
        "occluded",
        "--part",
        "train",
        "--scenes",
        "96",
        "--scenes-per-shard",
        "2",
        "--views",
        "4",
        "--quiet",
        "--renderer",
        "raycast",
    ]
    # 96 scenes: several seconds of work, so the second command starts (a Python start-up, 2 to 3 s) while the
    # first runs
    first = subprocess.Popen([*base, "--resolution", "32"], stderr=subprocess.PIPE, text=True)
    lock = tmp_path / "occluded" / "train" / ".lock"
    deadline = time.time() + 60
    while not (lock.exists() and lock.read_text()) and time.time() < deadline:
        time.sleep(0.02)
    second = subprocess.run([*base, "--resolution", "48"], capture_output=True, text=True)
    assert first.wait(120) == 0
    assert second.returncode == 2 and f"process {first.pid}" in second.stderr, second.stderr
    report = verify(tmp_path)
    assert report.ok, report.problems
    assert {r.rgb.shape[1] for r in read_scenes(tmp_path)} == {32}


def test_two_training_runs_into_one_folder_one_is_refused(tiny_data, tmp_path):
    run = tmp_path / "run"
    with folder_lock(run, "run folder"), pytest.raises(FolderBusyError, match="another writer holds this run folder"):
        train(tiny_run_config(tiny_data, updates=1), run, progress=False)


# ------------------------------------------------------------------------------------------ checkpoints


@pytest.fixture()
def trained(tiny_data, tmp_path):
    run = tmp_path / "run"
    train(tiny_run_config(tiny_data, updates=3, checkpoint_every=3), run, progress=False)
    return run


@pytest.mark.parametrize(
    "damage",
    ["flip weights", "flip header", "truncate", "empty", "no state", "no config", "flip state", "unsafe state"],
)
def test_every_corrupt_checkpoint_is_refused(trained, damage, capsys):
    ckpt = trained / "checkpoint"
    weights = ckpt / "model.safetensors"
    data = bytearray(weights.read_bytes())
    if damage == "flip weights":
        data[-100] ^= 0x40
        weights.write_bytes(bytes(data))
    elif damage == "flip header":
        data[20] ^= 0x01
        weights.write_bytes(bytes(data))
    elif damage == "truncate":
        weights.write_bytes(bytes(data[: len(data) // 2]))
    elif damage == "empty":
        weights.write_bytes(b"")
    elif damage == "no state":
        (ckpt / "state.pt").unlink()
    elif damage == "no config":
        (ckpt / "model.json").unlink()
    elif damage == "flip state":
        state = bytearray((ckpt / "state.pt").read_bytes())
        state[len(state) // 2] ^= 0x01
        (ckpt / "state.pt").write_bytes(bytes(state))
    else:  # a pickle that would run code: refused even with a matching checksum
        import pickle

        class Evil:
            def __reduce__(self):
                return (print, ("pwned",))

        torch.save({"x": 1}, ckpt / "state.pt")
        (ckpt / "state.pt").write_bytes(pickle.dumps(Evil()))
        from activescene.models.io import write_checksums

        write_checksums(ckpt, ("model.safetensors", "model.json", "state.pt"), step=3)
    if damage != "unsafe state":  # loading a model reads no training state
        with pytest.raises(CheckpointError, match=str(ckpt)):
            load(trained)
    capsys.readouterr()
    assert main(["train", "--resume", str(trained), "--quiet"]) == 2
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err and len([x for x in captured.err.splitlines() if "error:" in x]) == 1
    assert str(ckpt) in captured.err and "pwned" not in captured.out


def _kill_during_swap(run, stage, model, optimizer, scheduler):
    """Leave the folders as a kill at ``stage`` of ``save_checkpoint`` would."""
    final, tmp, old = run / "checkpoint", run / "checkpoint.tmp", run / "checkpoint.old"
    save_checkpoint(run, model, optimizer, scheduler, 6)  # the newer checkpoint, complete
    newer = run / "newer"
    final.rename(newer)
    save_checkpoint(run, model, optimizer, scheduler, 3)  # the older one in place
    if stage == "tmp written":
        newer.rename(tmp)
    elif stage == "old moved aside":  # final -> old done, tmp -> final not yet
        final.rename(old)
        newer.rename(tmp)
    elif stage == "tmp half written":
        newer.rename(tmp)
        (tmp / "checksums.json").unlink()
    return {"tmp written": 6, "old moved aside": 6, "tmp half written": 3}[stage]


@pytest.mark.parametrize("stage", ["tmp written", "old moved aside", "tmp half written"])
def test_a_kill_at_any_point_of_the_swap_leaves_the_newest_complete_checkpoint(trained, stage):
    from activescene.models.io import load
    from activescene.train.loop import make_optimizer, make_scheduler

    model = load(trained).model
    config = tiny_run_config(trained, updates=6)
    optimizer = make_optimizer(model, config.train)
    scheduler = make_scheduler(optimizer, config.train)
    shutil.rmtree(trained / "checkpoint")
    expected = _kill_during_swap(trained, stage, model, optimizer, scheduler)
    assert find_checkpoint(trained)[1] == expected


def test_a_killed_swap_resumes(tiny_data, tmp_path):
    run = tmp_path / "run"
    config = tiny_run_config(tiny_data, updates=4, checkpoint_every=2)
    train(config, run, progress=False, stop_at=2)
    (run / "checkpoint").rename(run / "checkpoint.old")  # killed between the two renames of the swap
    result = train(config, run, resume=True, progress=False)
    assert result.step == 4 and (run / "checkpoint").exists() and not (run / "checkpoint.old").exists()


def test_a_resumed_log_holds_each_step_once(tiny_data, tmp_path):
    run = tmp_path / "run"
    config = tiny_run_config(tiny_data, updates=6, checkpoint_every=2, log_every=1)
    train(config, run, progress=False, stop_at=3)  # checkpoints at 2 and at 3, the end of the slice
    with open(run / "log.jsonl", "a") as f:  # a kill after steps 4 and 5 were logged, before their checkpoint
        for step in (4, 5):
            f.write(json.dumps({"step": step, "loss": 1.0}) + "\n")
    train(config, run, resume=True, progress=False)
    steps = [json.loads(line)["step"] for line in (run / "log.jsonl").read_text().splitlines()]
    assert steps == [1, 2, 3, 4, 5, 6]


def test_a_fresh_run_into_a_folder_killed_before_its_first_checkpoint_starts_a_new_log(tiny_data, tmp_path):
    from activescene.train.checkpoint import write_config

    run = tmp_path / "run"
    run.mkdir()
    config = tiny_run_config(tiny_data, updates=2, log_every=1)
    write_config(run, config)  # what a run writes before its first step
    (run / "log.jsonl").write_text(json.dumps({"step": 1, "loss": 9.0}) + "\n")
    train(config, run, progress=False)
    losses = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in losses if "loss" in r] == [1, 2] and losses[0]["loss"] != 9.0


@pytest.mark.slow
def test_a_killed_process_group_of_workers_leaks_nothing_and_resumes(tmp_path):
    """kill -9 of the whole group (as a scheduler cancels a job) while two workers render: no named
    semaphores are left in /dev/shm, no temporaries survive the rerun, and the rerun's shards are whole."""
    shm = Path("/dev/shm")
    before = set(shm.glob("sem.*")) if shm.is_dir() else set()
    args = [
        sys.executable,
        "-m",
        "activescene",
        "generate",
        "--out",
        str(tmp_path),
        "--split",
        "clear",
        "--part",
        "train",
        "--scenes",
        "24",
        "--scenes-per-shard",
        "2",
        "--resolution",
        "48",
        "--workers",
        "2",
        "--quiet",
    ]
    proc = subprocess.Popen(args, start_new_session=True, stderr=subprocess.DEVNULL)
    folder = tmp_path / "clear" / "train"
    deadline = time.time() + 60
    while not list(folder.glob("*-000001.json")) and time.time() < deadline:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    time.sleep(0.5)
    after = set(shm.glob("sem.*")) if shm.is_dir() else set()
    assert after <= before, f"leaked {sorted(after - before)}"
    assert subprocess.run(args, capture_output=True).returncode == 0
    assert verify(tmp_path).ok and not list(folder.glob(".*tmp*"))


# ------------------------------------------------------------------------------------------ fan-out and manifests


def _gen_args(out, *extra):
    return [
        sys.executable,
        "-m",
        "activescene",
        "generate",
        "--out",
        str(out),
        "--split",
        "clear",
        "--part",
        "test",
        "--scenes",
        "8",
        "--scenes-per-shard",
        "2",
        "--views",
        "4",
        "--resolution",
        "32",
        "--quiet",
        "--renderer",
        "raycast",
        *extra,
    ]


def test_fan_out_jobs_started_together_with_other_seeds_one_is_refused(tmp_path):
    """Issue 27, fault 3: ``--shards 0/2`` and ``1/2`` started at once with other seeds both exited 0."""
    args = [_gen_args(tmp_path, "--shards", f"{i}/2", "--seed", str(i + 1)) for i in range(2)]
    jobs = [subprocess.Popen(a, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True) for a in args]
    codes = [job.wait(120) for job in jobs]
    errors = [job.stderr.read() for job in jobs]
    assert sorted(codes) == [0, 2], errors
    loser = codes.index(2)
    lines = [line for line in errors[loser].splitlines() if "error:" in line]
    assert len(lines) == 1 and "different 'base_seed'" in lines[0] and "Traceback" not in errors[loser]
    folder = tmp_path / "clear" / "test"
    assert not [p for k in (loser, loser + 2) for p in folder.glob(f"clear-test-00000{k}.*")], "the refused job wrote"
    problems = verify(tmp_path).problems
    assert len(problems) == 1 and "incomplete, 2 of 4 shards" in problems[0], problems
    seeds = {json.loads((folder / "manifest.json").read_text())["base_seed"]}
    seeds |= {r.meta["generator"]["base_seed"] for r in read_scenes(tmp_path)}
    assert seeds == {2 - loser}


def test_fan_out_jobs_with_one_seed_share_the_part(tmp_path):
    jobs = [
        subprocess.Popen(
            _gen_args(tmp_path, "--shards", f"{i}/2", "--seed", "3"),
            stderr=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            text=True,
        )
        for i in range(2)
    ]
    assert [job.wait(120) for job in jobs] == [0, 0], [job.stderr.read() for job in jobs]
    assert verify(tmp_path).ok
    assert json.loads((tmp_path / "clear" / "test" / "manifest.json").read_text())["complete"]


def _mixed_part(tmp_path, base_seed=2, config=None, keep_identity=True):
    """A part whose shard 1 another job made (``base_seed``, ``config``), listed in the manifest of shard 0's
    job: the folder two fan-out jobs with other arguments left before they were refused."""
    config = config or tiny_dataset_config(scenes_per_shard=2)
    generate(
        tmp_path / "a",
        "clear",
        "test",
        4,
        tiny_dataset_config(scenes_per_shard=2),
        base_seed=1,
        shards="0",
        progress=False,
    )
    generate(tmp_path / "b", "clear", "test", 4, config, base_seed=base_seed, shards="1", progress=False)
    mine, other = part_dir(tmp_path / "a", "clear", "test"), part_dir(tmp_path / "b", "clear", "test")
    for path in other.glob("clear-test-000001.*"):
        shutil.copy(path, mine)
    if not keep_identity:  # a sidecar written before sidecars recorded their job
        sidecar = json.loads((mine / "clear-test-000001.json").read_text())
        del sidecar["identity"]
        (mine / "clear-test-000001.json").write_text(json.dumps(sidecar))
    manifest = json.loads((mine / "manifest.json").read_text())
    manifest["shards"] += json.loads((other / "manifest.json").read_text())["shards"]
    manifest.update(complete=True, scenes_written=4)
    (mine / "manifest.json").write_text(json.dumps(manifest))
    return mine


@pytest.mark.parametrize("keep_identity", [True, False], ids=["sidecar-identity", "old-sidecar"])
def test_verify_finds_the_scenes_of_another_seed(tmp_path, keep_identity):
    folder = _mixed_part(tmp_path, base_seed=2, keep_identity=keep_identity)
    problems = verify(folder).problems
    for scene in ("clear-test-000002", "clear-test-000003"):
        assert any(f"scene {scene}: seed" in p and "base_seed 1" in p for p in problems), problems
    assert not any("clear-test-000000" in p or "clear-test-000001 " in p for p in problems), problems
    assert any("clear-test-000001.json: made with base_seed = 2" in p for p in problems) == keep_identity
    if keep_identity:  # the reader, and a rerun of the first job, check what the sidecar says made the shard
        with pytest.raises(DatasetError, match="clear-test-000001.tar: made with base_seed 2"):
            list(read_scenes(folder))
        with pytest.raises(
            DatasetError,
            match="clear-test-000001.json: written by a generate job with a different 'base_seed' [(]2 instead of 1[)]",
        ):
            generate(
                folder.parent.parent,
                "clear",
                "test",
                4,
                tiny_dataset_config(scenes_per_shard=2),
                base_seed=1,
                progress=False,
            )


def test_verify_finds_the_scenes_of_another_config(tmp_path):
    other = tiny_dataset_config(scenes_per_shard=2)
    other = dataclasses.replace(other, scene=dataclasses.replace(other.scene, max_objects=5))
    folder = _mixed_part(tmp_path, base_seed=1, config=other, keep_identity=False)
    problems = verify(folder).problems
    assert any(
        "scene clear-test-000002: made with config.scene.max_objects = 5, the manifest says 10" in p for p in problems
    ), problems
    assert not any("seed" in p for p in problems), problems


@pytest.mark.parametrize(
    "edit",
    [
        "remove entry",
        "remove entry, uncounted",
        "num_scenes",
        "num_shards",
        "no sha256",
        "count",
        "scenes_per_shard",
        "outside",
        "absolute",
    ],
)
def test_a_manifest_that_disagrees_with_its_counts_is_refused(shard_folder, tmp_path, edit, capsys):
    copy = tmp_path / "part"
    shutil.copytree(shard_folder.parent.parent, copy)
    folder = copy / "clear" / "test"
    manifest = json.loads((folder / "manifest.json").read_text())
    if edit.startswith("remove entry"):
        manifest["shards"] = []
        if edit.endswith("uncounted"):
            manifest["scenes_written"] = 0
        message = "marked complete, but lists 0 of the 1 shards (0 of 2 scenes)"
    elif edit == "num_scenes":
        manifest["num_scenes"] = 4
        message = "num_shards 1, but 4 scenes at 2 per shard make 2"
    elif edit == "num_shards":
        manifest["num_shards"] = 3
        message = "num_shards 3, but 2 scenes at 2 per shard make 1"
    elif edit == "no sha256":
        del manifest["shards"][0]["sha256"]
        message = "shards[0] lacks or mistypes ['sha256']"
    elif edit == "count":
        manifest["shards"][0]["count"] = 1
        message = "clear-test-000000.tar holds 1 scenes, shard 0 of 2 scenes at 2 per shard holds 2"
    elif edit in ("outside", "absolute"):  # the shard moved to where the entry points: only its name is wrong
        shard = folder / "clear-test-000000.tar"
        target = copy / "x.tar" if edit == "outside" else tmp_path / "abs" / "x.tar"
        target.parent.mkdir(exist_ok=True)
        shutil.move(shard, target)
        shutil.move(shard.with_suffix(".json"), target.with_suffix(".json"))
        manifest["shards"][0]["file"] = "../../x.tar" if edit == "outside" else str(target)
        message = f"shards[0] names {manifest['shards'][0]['file']!r}; a shard is a plain .tar name inside"
    else:
        manifest["scenes_per_shard"] = 1
        message = "scenes_per_shard 1, its config says 2"
    (folder / "manifest.json").write_text(json.dumps(manifest))
    for read in (lambda: list(read_scenes(copy)), lambda: SceneIndex(folder)):
        with pytest.raises(DatasetError, match=re.escape(f"{folder / 'manifest.json'}: {message}")):
            read()
    report = verify(copy)
    assert any(message in p for p in report.problems), report.problems
    if edit.startswith("remove entry"):
        assert any("clear-test-000000.tar: shard not listed in" in p for p in report.problems)
    capsys.readouterr()
    assert main(["verify", str(copy)]) == 1
    assert main(["show", str(copy)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "manifest.json" in err and "Traceback" not in err


def test_an_unfinished_part_reads_what_it_lists(tmp_path):
    """A part ``generate`` has not finished lists fewer shards, and says so: it is read (training may take it;
    evaluation refuses it), and verify reports it incomplete."""
    generate(
        tmp_path, "clear", "test", 4, tiny_dataset_config(scenes_per_shard=2), base_seed=1, shards="1", progress=False
    )
    assert [r.key for r in read_scenes(tmp_path)] == ["clear-test-000002", "clear-test-000003"]
    assert [p for p in verify(tmp_path).problems if "incomplete, 1 of 2 shards" not in p] == []


# ------------------------------------------------------------------------------------------ unverified checkpoints


def test_a_checkpoint_without_checksums_is_refused(trained, capsys):
    (trained / "checkpoint" / "checksums.json").unlink()
    capsys.readouterr()
    assert main(["train", "--resume", str(trained), "--quiet"]) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and str(trained / "checkpoint") in lines[0] and "no checksums.json" in lines[0], err
    with pytest.raises(CheckpointError, match="no checksums.json"):
        load(trained)
    with pytest.raises(CheckpointError, match="no checksums.json"):
        load(trained / "checkpoint")  # the folder itself, as a model folder


def test_a_corrupt_newest_checkpoint_is_named_and_kept(trained, capsys):
    from activescene.models.io import load
    from activescene.train.checkpoint import read_config
    from activescene.train.loop import make_optimizer, make_scheduler

    model = load(trained).model
    config = read_config(trained)
    optimizer = make_optimizer(model, config.train)
    scheduler = make_scheduler(optimizer, config.train)
    shutil.rmtree(trained / "checkpoint")
    _kill_during_swap(trained, "tmp written", model, optimizer, scheduler)  # tmp: step 6, checkpoint: step 3
    weights = trained / "checkpoint.tmp" / "model.safetensors"
    damaged = bytearray(weights.read_bytes())
    damaged[-100] ^= 0x40
    weights.write_bytes(bytes(damaged))
    capsys.readouterr()
    result = train(config, trained, resume=True, progress=False)
    err = capsys.readouterr().err
    kept = trained / "checkpoint.tmp.corrupt"
    assert (
        f"warning: {trained / 'checkpoint.tmp'} is corrupt (step 6: model.safetensors: does not match its SHA-256"
        in err
    ), err
    assert f"resuming from {trained / 'checkpoint'} (step 3) instead" in err and str(kept) in err
    assert (kept / "model.safetensors").read_bytes() == bytes(damaged), "the corrupt checkpoint is kept as it was"
    assert result.step == 3 and not (trained / "checkpoint.tmp").exists()


@pytest.mark.parametrize("damage", ["swapped", "duplicated", "orphan", "first index"])
def test_a_generate_rerun_mends_or_names_what_verify_reports(tmp_path, damage, capsys):
    """Two shards swapped (each with its own sidecar) or one copied over the other are made again by a rerun, so
    verify then passes; a shard that is no shard of the part is never removed, and the rerun says so and exits 1."""
    from activescene.cli import main

    argv = [
        "generate",
        "--out",
        str(tmp_path),
        "--split",
        "clear",
        "--part",
        "test",
        "--scenes",
        "4",
        "--scenes-per-shard",
        "2",
        "--resolution",
        "16",
        "--views",
        "2",
        "--quiet",
    ]
    assert main(argv) == 0
    folder = tmp_path / "clear" / "test"
    a, b = folder / "clear-test-000000.tar", folder / "clear-test-000001.tar"
    if damage == "swapped":
        for suffix in (".tar", ".json"):
            x, y = a.with_suffix(suffix), b.with_suffix(suffix)
            x.rename(tmp_path / "t"), y.rename(x), (tmp_path / "t").rename(y)
    elif damage == "duplicated":
        shutil.copyfile(a, b), shutil.copyfile(a.with_suffix(".json"), b.with_suffix(".json"))
    elif damage == "first index":
        record = json.loads(a.with_suffix(".json").read_text())
        a.with_suffix(".json").write_text(json.dumps({**record, "first_index": 2}))
    else:
        shutil.copyfile(a, folder / "stray.tar")
    assert not verify(tmp_path).ok or damage == "first index"  # (the manifest keeps the right index: verify passes)
    capsys.readouterr()
    assert main(argv) == (1 if damage == "orphan" else 0)
    if damage == "orphan":
        assert "stray.tar: a shard that is no shard of this part" in capsys.readouterr().err
        assert (folder / "stray.tar").exists()
        (folder / "stray.tar").unlink()
    assert verify(tmp_path).ok, verify(tmp_path).problems


def test_a_full_disk_while_checkpointing_is_one_error_and_the_last_checkpoint_stays(
    tiny_data, tmp_path, monkeypatch, capsys
):
    """torch reports a full disk as a RuntimeError: it becomes ENOSPC naming the checkpoint folder (the command's
    one "disk full" line), the half-written folder is removed, the last whole checkpoint is kept, and the same
    run resumes from it once there is room."""
    import errno

    from activescene.train import checkpoint

    run = tmp_path / "run"
    train(tiny_run_config(tiny_data, updates=1, checkpoint_every=1), run, progress=False)
    real = torch.save

    def full(*args, **kwargs):
        raise RuntimeError(
            "[enforce fail at inline_container.cc:626] . PytorchStreamWriter failed writing file "
            "data/0: file write failed"
        )

    monkeypatch.setattr(checkpoint.torch, "save", full)
    with pytest.raises(OSError) as caught:
        train(tiny_run_config(tiny_data, updates=2, checkpoint_every=1), run, resume=True, progress=False)
    assert caught.value.errno == errno.ENOSPC and "checkpoint.tmp" in caught.value.filename
    assert find_checkpoint(run)[1] == 1 and not (run / "checkpoint.tmp").exists()
    monkeypatch.setattr(checkpoint.torch, "save", real)
    train(tiny_run_config(tiny_data, updates=2, checkpoint_every=1), run, resume=True, progress=False)
    assert find_checkpoint(run)[1] == 2


def test_symlinked_checkpoint_scratch_folders_are_never_written_through(tiny_data, tmp_path):
    """``checkpoint.tmp`` and ``checkpoint.old`` planted as links (to a folder, to a file, dangling) before a
    resumed run: the run resumes and saves, each link is removed as a link, and what it pointed to is kept
    as it was; a link there is never taken for a checkpoint either."""
    from activescene.models.io import find_checkpoint
    from activescene.train.loop import train
    from conftest import tiny_run_config

    run = tmp_path / "run"
    config = tiny_run_config(tiny_data, updates=6, checkpoint_every=1)
    train(config, run, progress=False, stop_at=2)
    folder = tmp_path / "someone-elses"
    folder.mkdir()
    (folder / "notes.txt").write_text("keep me\n")
    precious = tmp_path / "precious.txt"
    precious.write_text("keep me too\n")
    for tmp_target, old_target in ((folder, precious), (tmp_path / "nowhere", folder)):
        (run / "checkpoint.tmp").symlink_to(tmp_target)
        (run / "checkpoint.old").symlink_to(old_target)
        assert find_checkpoint(run)[0] == run / "checkpoint"
        updates = 3 if tmp_target == folder else 4
        train(config, run, progress=False, resume=True, stop_at=updates)
        assert find_checkpoint(run)[1] == updates
        assert not (run / "checkpoint.tmp").is_symlink() and not (run / "checkpoint.old").is_symlink()
        assert sorted(p.name for p in folder.iterdir()) == ["notes.txt"]
        assert (folder / "notes.txt").read_text() == "keep me\n" and precious.read_text() == "keep me too\n"
    shutil.copytree(run / "checkpoint", tmp_path / "elsewhere")
    (run / "checkpoint.old").symlink_to(tmp_path / "elsewhere")  # a whole checkpoint, but not of this run's making
    assert find_checkpoint(run)[0] == run / "checkpoint"


def test_evaluate_never_writes_through_a_link(tiny_data, tmp_path, capsys):
    """A run whose ``eval`` folder is a link planted to someone's folder is refused before any work, the folder
    kept as it was; under ``--out``, a ``tables.md`` that is a link to someone's file is replaced by the tables,
    the file it pointed to unchanged (every result file is written whole, then renamed)."""
    from activescene.train.loop import train
    from conftest import tiny_run_config

    run = tmp_path / "run"
    train(tiny_run_config(tiny_data, updates=1), run, progress=False)
    theirs = tmp_path / "theirs"
    theirs.mkdir()
    (theirs / "tables.md").write_text("their tables\n")
    (run / "eval").symlink_to(theirs)
    argv = ["evaluate", str(run), "--data", str(tiny_data), "--max-scenes", "2", "--bootstrap", "10", "--quiet"]
    assert main(argv) == 2
    assert f"{run / 'eval'}: is a symbolic link" in capsys.readouterr().err
    assert sorted(p.name for p in theirs.iterdir()) == ["tables.md"] and (theirs / "tables.md").read_text() == (
        "their tables\n"
    )
    (run / "eval").unlink()
    out = tmp_path / "out"
    out.mkdir()
    precious = tmp_path / "precious.md"
    precious.write_text("keep me\n")
    (out / "tables.md").symlink_to(precious)
    assert main([*argv, "--out", str(out)]) == 0
    assert precious.read_text() == "keep me\n"
    assert not (out / "tables.md").is_symlink() and "position" in (out / "tables.md").read_text()
    assert (run / "eval" / "tables.md").exists()


def test_a_model_json_with_absurd_widths_is_refused_before_any_allocation(tmp_path, capsys):
    """A model folder whose model.json asks for widths no model has (its checksums rewritten to match, so only
    the config can tell) is refused in one line naming the field, not sent to the allocator (1.4 TB)."""
    import hashlib

    from activescene.models.io import bundled_path

    folder = tmp_path / "wide"
    shutil.copytree(bundled_path("cpu-small"), folder)
    config = json.loads((folder / "model.json").read_text())
    config["channels"] = 200_000
    (folder / "model.json").write_text(json.dumps(config))
    sums = json.loads((folder / "checksums.json").read_text())
    sums["sha256"]["model.json"] = hashlib.sha256((folder / "model.json").read_bytes()).hexdigest()
    (folder / "checksums.json").write_text(json.dumps(sums))
    assert main(["calibrate", str(folder), "--data", str(folder)]) == 2
    err = capsys.readouterr().err
    assert "model.channels: 200000 is past the most this model takes" in err and "Traceback" not in err
    # every width within its limit, their product gigabytes: the model is counted on the meta device against the
    # weights' header first
    config.update(channels=8192, scene_map={**config["scene_map"], "stem_channels": 8192, "feature_channels": 8192})
    (folder / "model.json").write_text(json.dumps(config))
    sums["sha256"]["model.json"] = hashlib.sha256((folder / "model.json").read_bytes()).hexdigest()
    (folder / "checksums.json").write_text(json.dumps(sums))
    assert main(["calibrate", str(folder), "--data", str(folder)]) == 2
    err = capsys.readouterr().err
    assert "the two do not belong together (refused before building it)" in err and "Traceback" not in err, err
    # within the budget but not the file's numbers: the built model is refused before its weights load
    shipped = json.loads((bundled_path("cpu-small") / "model.json").read_text())
    for more, refusal in (
        (8, "the two do not belong together (refused before its weights load)"),
        (1, "builds no model"),
    ):
        config.update(channels=shipped["channels"] + more, scene_map=shipped["scene_map"])  # +1: no group norm fits
        (folder / "model.json").write_text(json.dumps(config))
        sums["sha256"]["model.json"] = hashlib.sha256((folder / "model.json").read_bytes()).hexdigest()
        (folder / "checksums.json").write_text(json.dumps(sums))
        assert main(["calibrate", str(folder), "--data", str(folder)]) == 2
        err = capsys.readouterr().err
        assert refusal in err and "Traceback" not in err, err


@pytest.mark.parametrize("kill_at", [1, 2, 3])
def test_calibrate_write_killed_at_any_write_leaves_a_model_that_loads(tmp_path, monkeypatch, kill_at):
    """``calibrate --write`` (``set_decoding``) killed before its first, second or third write: the folder loads
    verified with the old rule or the new one (never refused), and the same write rerun completes it."""
    from activescene.config import from_dict
    from activescene.data import shards
    from activescene.evaluate.calibrate import set_list_threshold
    from activescene.models import ModelConfig, build_model
    from activescene.models.io import save_model
    from activescene.query import load_model
    from conftest import tiny_model

    folder = tmp_path / "m"
    save_model(build_model(from_dict(ModelConfig, tiny_model())), folder)
    before = load_model(folder).config.list_threshold
    real, writes = shards.atomic_write_bytes, []

    def killed(path, data):
        writes.append(path)
        if len(writes) == kill_at:
            raise KeyboardInterrupt
        real(path, data)

    monkeypatch.setattr(shards, "atomic_write_bytes", killed)
    monkeypatch.setattr("activescene.models.io.atomic_write_bytes", killed)
    with pytest.raises(KeyboardInterrupt):
        set_list_threshold(folder, 0.07)
    monkeypatch.undo()
    assert load_model(folder).config.list_threshold in (before, 0.07)
    set_list_threshold(folder, 0.07)
    assert load_model(folder).config.list_threshold == 0.07
    assert "replacing" not in json.loads((folder / "checksums.json").read_text())


def test_a_reader_during_a_checkpoint_swap_gets_the_last_whole_checkpoint(tiny_data, tmp_path, monkeypatch):
    """A run read while its training saves beside it: the swap moves the folders under the read (here, the first
    read finds its files gone as the newer checkpoint is renamed in), and the reader loads the newest whole
    checkpoint instead of reporting a corrupt or missing one; damage that no swap explains is still refused."""
    from activescene.models import io
    from activescene.train.loop import train
    from conftest import tiny_run_config

    run = tmp_path / "run"
    config = tiny_run_config(tiny_data, updates=4, checkpoint_every=1)
    train(config, run, progress=False, stop_at=1)
    newer = tmp_path / "newer"
    train(config, newer, progress=False, stop_at=2)
    real, calls = io.verify_files, []

    def swapped_under_the_read(folder, *args, **kw):
        calls.append(folder)
        if len(calls) == 1:  # the swap of a training run: step 1 aside, step 2 in, step 1 gone
            (run / "checkpoint").rename(run / "checkpoint.old")
            shutil.copytree(newer / "checkpoint", run / "checkpoint")
            shutil.rmtree(run / "checkpoint.old")
            raise CheckpointError(f"{folder / 'model.safetensors'}: missing from the checkpoint")
        return real(folder, *args, **kw)

    monkeypatch.setattr(io, "verify_files", swapped_under_the_read)
    assert io.load(run).step == 2
    monkeypatch.setattr(io, "verify_files", real)
    (run / "checkpoint" / "model.safetensors").write_bytes(b"damaged")
    with pytest.raises(CheckpointError, match="does not match its SHA-256"):
        io.load(run)


def test_a_resumed_run_keeps_the_decision_rules_calibrate_wrote(tiny_data, tmp_path, capsys):
    """calibrate --write puts a listing threshold into the checkpoint's model.json, not the run's config.json: the
    resumed training keeps it in the checkpoints it writes next (it went back to 0.5 before), and says so."""
    from activescene.evaluate.calibrate import set_decoding
    from activescene.models.io import load
    from activescene.train import train
    from conftest import tiny_run_config

    run = tmp_path / "run"
    config = tiny_run_config(tiny_data, updates=6, checkpoint_every=3)
    train(config, run, progress=False, stop_at=3)
    set_decoding(run, {"list_threshold": 0.3}, step=3)
    train(config, run, resume=True, progress=False)
    loaded = load(run)
    assert loaded.step == 6 and loaded.model.config.list_threshold == 0.3
    assert "keeping the checkpoint's calibrated model.list_threshold 0.3 (config.json: 0.5)" in capsys.readouterr().err
