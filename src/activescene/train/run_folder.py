"""The run folder between two trainings: whose it is (a fresh ``train`` into a folder of someone's files is
refused, one of this very config resumes), what a killed run leaves (its log cut back to the checkpoint, the
leftovers of one killed before its first checkpoint cleared), and what a resumed run keeps from its checkpoint
(the decision rules ``calibrate --write`` put there)."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

from activescene.data.shards import atomic_write_bytes
from activescene.errors import ConfigError
from activescene.models.io import FOLDERS
from activescene.train.checkpoint import read_config
from activescene.train.config import RunConfig


def truncate_log(run: Path, step: int) -> None:
    """Keep the records of ``log.jsonl`` up to ``step``, so that a resumed run logs each step once. A line that is
    not a whole record (a kill while it was written, or damage) is dropped: the steps after the checkpoint are
    logged again anyway, and the checkpoint, not the log, is what a resumed run continues from."""
    path = run / "log.jsonl"
    if path.exists():
        kept = []
        for line in path.read_text(errors="replace").splitlines():
            try:
                record = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(record, dict) and isinstance(record.get("step"), int) and record["step"] <= step:
                kept.append(line)
        atomic_write_bytes(path, "".join(line + "\n" for line in kept).encode())


def refuse_foreign_folder(run: Path) -> None:
    """A folder that holds files but no run (no ``config.json``) is someone's: refused, nothing touched."""
    if not run.is_dir():
        return
    entries = [p for p in run.iterdir() if not p.name.startswith(".lock")]
    if entries and not (run / "config.json").is_file():
        raise ConfigError(
            f"{run}: not empty and not a run folder (no config.json; it holds {entries[0].name}); "
            "train into an empty or new --out, nothing here is touched"
        )


def same_run_again(run: Path, config: RunConfig, loud: bool) -> bool:
    """Whether a fresh ``train`` into ``run`` continues it: True when ``run`` holds a checkpoint of this very
    config (the same command, rerun after an interrupt, resumes as ``--resume`` would); another run's folder is
    refused, naming it, and nothing in it is touched (``train`` refused a folder of no run's files already)."""
    if not run.is_dir():
        return False
    if not any(p for p in run.iterdir() if not p.name.startswith(".lock")):
        return False
    same = read_config(run) == config  # a folder of files that are no run's was refused before the lock
    if any((run / name).exists() for name in FOLDERS):
        if not same:
            raise ConfigError(
                f"{run} already holds a run with another config; pass --resume to continue it or choose another --out"
            )
        if loud:
            print(f"{run} holds a checkpoint of this same config: resuming it (as --resume would)", file=sys.stderr)
        return True
    if not same:
        raise ConfigError(
            f"{run} holds the start of another run (its config.json differs, no checkpoint yet); "
            "choose another --out, or delete the folder to start this one there"
        )
    return False  # the same run killed before its first checkpoint: it starts again


def clear_leftovers(run: Path) -> None:
    for name in ("log.jsonl", "curves.png"):
        (run / name).unlink(missing_ok=True)
    shutil.rmtree(run / "tb", ignore_errors=True)


def kept_decoding(mc, checkpoint: Path, say: bool):
    """The run's model config with the decision rules its checkpoint holds (``activescene calibrate --write``
    writes them into the checkpoint's model.json, not into the run's config.json), so a resumed run keeps them
    in the checkpoints it writes next; each one kept is named."""
    from activescene.config import from_dict, set_dotted, to_dict
    from activescene.evaluate.calibrate import DECODING_FIELDS
    from activescene.models.config import ModelConfig
    from activescene.models.io import read_model_config

    saved, data = to_dict(read_model_config(checkpoint)), to_dict(mc)
    changed = []
    for key in sorted(DECODING_FIELDS):
        node_saved, node_now = saved, data
        for part in key.split("."):
            node_saved, node_now = node_saved.get(part, {}), node_now.get(part, {})
        if node_saved != node_now:
            set_dotted(data, key, node_saved)
            changed.append(f"model.{key} {node_saved} (config.json: {node_now})")
    if not changed:
        return mc
    if say:
        print(f"resume: keeping the checkpoint's calibrated {', '.join(changed)}", file=sys.stderr)
    return from_dict(ModelConfig, data)
