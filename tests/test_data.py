"""Shards on disk: codec and tar round trips, determinism, verify, resume."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from activescene.data import generate, list_shards, read_scene, read_scenes, verify
from activescene.data.codec import DEPTH_SCALE, decode_sample, encode_sample
from activescene.data.generate import render_scene, scene_files
from activescene.data.manifest import part_dir
from activescene.data.shards import iter_shard, tar_bytes, write_shard
from activescene.data.show import contact_sheet
from activescene.errors import ConfigError, DatasetError
from conftest import tiny_dataset_config

CONFIG = tiny_dataset_config()


def make(root: Path, n: int = 5, split: str = "occluded", config=CONFIG, **kw) -> Path:
    generate(root, split, "train", n, config, base_seed=3, progress=False, **kw)
    return part_dir(root, split, "train")


def shard_bytes(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.glob("*.tar"))}


def test_codec_round_trip(gl_renderer):
    _, meta, out = render_scene(CONFIG, 0, "clear", "train", 0, gl_renderer)
    files = encode_sample(meta, out.rgb, out.depth, out.mask)
    record = decode_sample(meta["id"], files)
    assert np.array_equal(record.rgb, out.rgb) and np.array_equal(record.mask, out.mask)
    assert record.depth.dtype == np.float32 and record.depth.shape == out.depth.shape
    assert np.abs(record.depth - out.depth).max() <= DEPTH_SCALE / 2 + 1e-7
    assert np.array_equal(record.depth == 0, out.depth == 0)
    assert record.meta["views"] == json.loads(json.dumps(meta["views"]))


def test_tar_round_trip(tmp_path):
    samples = [("a-1", {"json": b"{}", "rgb.png": b"x" * 700}), ("b-2", {"json": b"[1]", "mask.png": b""})]
    record = write_shard(tmp_path / "s.tar", samples)
    assert list(iter_shard(tmp_path / "s.tar")) == samples
    assert record["bytes"] == (tmp_path / "s.tar").stat().st_size
    assert tar_bytes(samples) == (tmp_path / "s.tar").read_bytes()
    assert not list(tmp_path.glob(".*")), "no temporary file left behind"
    with pytest.raises(ValueError, match="may not contain"):
        tar_bytes([("a.b", {"json": b""})])


def test_generate_writes_shards_manifest_and_readable_records(tmp_path):
    folder = make(tmp_path, 5)
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["complete"] and manifest["scenes_written"] == 5 and manifest["num_shards"] == 3
    assert [s["count"] for s in manifest["shards"]] == [2, 2, 1]
    records = list(read_scenes(folder))
    assert [r.key for r in records] == [f"occluded-train-{i:06d}" for i in range(5)]
    r = records[0]
    assert r.rgb.shape == (4, 32, 32, 3) and r.depth.shape == (4, 32, 32) and r.mask.shape == (4, 32, 32)
    assert r.meta["schema"] == "activescene/scene-v1" and len(r.meta["views"]) == 4
    # The same records from the dataset root and from a single shard.
    assert [x.key for x in read_scenes(tmp_path)] == [x.key for x in records]
    assert [x.key for x in read_scenes(folder / "occluded-train-000001.tar")] == [records[2].key, records[3].key]
    assert read_scene(tmp_path, records[3].key).meta == records[3].meta
    assert verify(tmp_path).ok


def test_same_arguments_give_identical_bytes(tmp_path):
    a = shard_bytes(make(tmp_path / "a", 3))
    b = shard_bytes(make(tmp_path / "b", 3))
    assert a == b and len(a) == 2


def test_two_workers_give_the_same_bytes_as_one(tmp_path):
    one = shard_bytes(make(tmp_path / "one", 4))
    two = shard_bytes(make(tmp_path / "two", 4, workers=2))
    assert one == two


def test_one_scene_regenerated_alone_equals_its_copy_in_the_shard(tmp_path, gl_renderer):
    folder = make(tmp_path, 5)
    key, files = scene_files(CONFIG, 3, "occluded", "train", 3, gl_renderer)
    stored = dict(iter_shard(folder / "occluded-train-000001.tar"))
    assert stored[key] == files


def test_verify_catches_a_truncated_shard(tmp_path):
    folder = make(tmp_path, 4)
    shard = folder / "occluded-train-000001.tar"
    shard.write_bytes(shard.read_bytes()[:-3000])
    report = verify(tmp_path)
    assert not report.ok
    assert any("occluded-train-000001.tar" in p and "truncated" in p for p in report.problems)
    with pytest.raises(DatasetError, match="occluded-train-000001.tar"):
        list(read_scenes(folder))


def test_verify_names_the_scene_with_a_flipped_byte(tmp_path):
    folder = make(tmp_path, 4)
    shard = folder / "occluded-train-000000.tar"
    data = bytearray(shard.read_bytes())
    members = dict(iter_shard(shard))
    png = members["occluded-train-000001"]["depth.png"]
    at = bytes(data).index(png) + len(png) // 2
    data[at] ^= 0x01
    shard.write_bytes(bytes(data))
    report = verify(folder)
    assert not report.ok
    assert any("SHA-256" in p and "occluded-train-000000.tar" in p for p in report.problems)
    assert any("occluded-train-000001" in p and "depth.png" in p for p in report.problems)
    assert not any("scene occluded-train-000000" in p for p in report.problems)
    result = subprocess.run(
        [sys.executable, "-m", "activescene", "verify", str(folder)], capture_output=True, text=True
    )
    assert result.returncode == 1 and "occluded-train-000001" in result.stdout


def test_resume_after_a_partial_run_matches_a_clean_run(tmp_path):
    clean = shard_bytes(make(tmp_path / "clean", 6))
    folder = make(tmp_path / "resumed", 6, shards="1")
    manifest = json.loads((folder / "manifest.json").read_text())
    assert not manifest["complete"] and [s["file"] for s in manifest["shards"]] == ["occluded-train-000001.tar"]
    assert not verify(folder).ok  # incomplete is reported
    before = (folder / "occluded-train-000001.tar").stat().st_mtime_ns
    make(tmp_path / "resumed", 6)
    assert (folder / "occluded-train-000001.tar").stat().st_mtime_ns == before, "finished shards are not redone"
    assert shard_bytes(folder) == clean
    assert verify(folder).ok


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["kill-9", "ctrl-c"])
def test_resume_after_an_interrupted_process(tmp_path, sig):
    root = tmp_path / "interrupted"
    folder = part_dir(root, "clear", "train")
    args = [
        sys.executable,
        "-m",
        "activescene",
        "generate",
        "--out",
        str(root),
        "--split",
        "clear",
        "--part",
        "train",
        "--scenes",
        "40",
        "--resolution",
        "32",
        "--views",
        "4",
        "--scenes-per-shard",
        "2",
        "--seed",
        "3",
        "--renderer",
        "raycast",
        "--quiet",
    ]
    # 40 scenes: enough work after the second shard that the signal lands mid-run. Under load the run has still
    # been seen to end cleanly first (exit 0, every shard written); then the interruption is tried again afresh.
    # The child takes Ctrl-C's default handling whatever the test runner's: a shell starts a background job with
    # SIGINT ignored, the child inherits that and Python then installs no KeyboardInterrupt (every try ran on).
    for _attempt in range(3):
        proc = subprocess.Popen(
            args,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )
        deadline = time.time() + 60
        while not (folder / "clear-train-000001.json").exists() and time.time() < deadline and proc.poll() is None:
            time.sleep(0.02)
        os.killpg(proc.pid, sig)
        _, stderr = proc.communicate()
        if proc.returncode != 0 or len(list(folder.glob("*.tar"))) < 20:
            break  # interrupted (or a partial run that claims success, which the asserts below refuse)
        shutil.rmtree(root)  # every shard written: the signal came too late to interrupt anything; try again
    if sig == signal.SIGINT:
        shards = len(list(folder.glob("*.tar")))
        assert proc.returncode == 130 and "interrupted; rerun the same command to resume" in stderr, (
            f"exit {proc.returncode} with {shards} shards written; stderr: {stderr[-400:]!r}"
        )
    done = sorted(p.name for p in folder.glob("*.tar"))
    assert 2 <= len(done) < 20, f"expected a partial run, found {done}"
    # Whatever a reader finds now is whole.
    for shard in list_shards(folder):
        assert len(list(iter_shard(shard))) == 2
    assert subprocess.run(args, capture_output=True).returncode == 0
    reference = tmp_path / "reference"
    assert subprocess.run([*args[:5], str(reference), *args[6:]], capture_output=True).returncode == 0
    assert shard_bytes(folder) == shard_bytes(part_dir(reference, "clear", "train"))
    assert not list(folder.glob(".*tmp*"))
    assert verify(folder).ok


def test_rerun_with_other_arguments_is_refused(tmp_path):
    make(tmp_path, 3)
    with pytest.raises(DatasetError, match="different 'base_seed'"):
        generate(tmp_path, "occluded", "train", 3, CONFIG, base_seed=4, progress=False)
    with pytest.raises(DatasetError, match="different 'num_scenes'"):
        generate(tmp_path, "occluded", "train", 4, CONFIG, base_seed=3, progress=False)
    other = dataclasses.replace(CONFIG, png_level=CONFIG.png_level - 1)
    with pytest.raises(DatasetError, match="different 'config.png_level'"):
        generate(tmp_path, "occluded", "train", 3, other, base_seed=3, progress=False)


def test_a_dataset_made_before_a_config_field_existed_still_resumes(tmp_path):
    """A field added later (here render.samples) takes its default, which the old dataset was made with."""
    make(tmp_path, 3)
    manifest = part_dir(tmp_path, "occluded", "train") / "manifest.json"
    old = json.loads(manifest.read_text())
    del old["config"]["render"]["samples"]
    manifest.write_text(json.dumps(old))
    assert generate(tmp_path, "occluded", "train", 3, CONFIG, base_seed=3, progress=False)["complete"]


def test_missing_shard_is_reported_not_skipped(tmp_path):
    folder = make(tmp_path, 4)
    (folder / "occluded-train-000000.tar").unlink()
    with pytest.raises(DatasetError, match="occluded-train-000000.tar: listed in .* but missing"):
        list(read_scenes(folder))
    assert any("missing" in p for p in verify(folder).problems)


def test_contact_sheet_is_written(tmp_path):
    folder = make(tmp_path, 1)
    record = next(iter(read_scenes(folder)))
    out = contact_sheet(record, tmp_path / "sheet.png")
    from PIL import Image

    with Image.open(out) as image:
        assert image.width > 800 and image.height > 200


def test_a_worker_that_cannot_make_its_renderer_reports_why(monkeypatch, tmp_path):
    """The worker's loop sends the renderer's error back for every scene instead of dying silently."""
    import threading

    from activescene.data import render_worker
    from activescene.data.workers import receive_message, send_message

    def broken(config):
        raise ConfigError("no GL here")

    monkeypatch.setattr("activescene.render.base.make_renderer", broken)
    to_worker, from_parent = os.pipe()
    to_parent, from_worker = os.pipe()
    worker = threading.Thread(target=render_worker.serve, args=(to_worker, from_worker))
    worker.start()
    with os.fdopen(from_parent, "wb") as inbox, os.fdopen(to_parent, "rb") as outbox:
        send_message(inbox, (gen_job(tmp_path), 1))
        send_message(inbox, 0)
        status, error = receive_message(outbox)
        assert status == "error" and isinstance(error, ConfigError) and "no GL here" in str(error)
    worker.join(10)
    assert not worker.is_alive()


def gen_job(root):
    from activescene.data.manifest import Job

    return Job(root, "clear", "test", 2, 0, tiny_dataset_config())


def test_temporaries_of_dead_writers_are_found_and_live_ones_kept(tmp_path):
    from activescene.data.shards import dead_temporaries, temporary_path

    target = tmp_path / "manifest.json"
    mine = temporary_path(target)
    mine.write_text("in flight")
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    left = mine.with_name(mine.name.rsplit(".", 1)[0] + f".{dead.pid}")
    left.write_text("left by a kill -9")
    other_host = tmp_path / f".manifest.json.tmp.some-other-host.{dead.pid}"
    other_host.write_text("another machine's writer")
    assert dead_temporaries(target) == [left]


def test_a_dataset_with_the_old_shard_names_reads_and_verifies(tmp_path):
    """Datasets made before the split and part were in the shard names carry shard-KKKKKK.tar."""
    folder = make(tmp_path, 4)
    for shard in sorted(folder.glob("occluded-train-*.tar")):
        k = shard.stem.rsplit("-", 1)[1]
        sidecar = json.loads(shard.with_suffix(".json").read_text())
        sidecar["file"] = f"shard-{k}.tar"
        shard.rename(folder / f"shard-{k}.tar")
        shard.with_suffix(".json").unlink()
        (folder / f"shard-{k}.json").write_text(json.dumps(sidecar))
    manifest = json.loads((folder / "manifest.json").read_text())
    for entry in manifest["shards"]:
        entry["file"] = "shard-" + entry["file"].rsplit("-", 1)[1]
    (folder / "manifest.json").write_text(json.dumps(manifest))
    assert [r.key for r in read_scenes(folder)] == [f"occluded-train-{i:06d}" for i in range(4)]
    assert verify(folder).ok
    # generate knows only today's names: a rerun writes the part again under them and names the old files as
    # strangers (never removed; verify reports them until they are moved away)
    again = generate(tmp_path, "occluded", "train", 4, CONFIG, base_seed=3, progress=False)
    assert again["_generated"] == 4 and [s["file"] for s in again["shards"]] == [
        "occluded-train-000000.tar",
        "occluded-train-000001.tar",
    ]
    assert [Path(p).name for p in again["_strangers"]] == ["shard-000000.tar", "shard-000001.tar"]
