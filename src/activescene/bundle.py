"""Bundled models: a trained run's weights shipped inside the package, loadable offline by name.

``activescene bundle RUN --name cpu-small`` copies the run's newest complete
checkpoint (``model.safetensors``, ``model.json``) into
``activescene/models/bundled/NAME/``, with ``checksums.json``, a
``provenance.json`` (the run, its step, the commit of the code, its merged
config), the run's evaluation tables (``evaluation.md``) and its searched
open-loop plan (``plan.json``, where it has one), so that
``activescene.load_model(NAME)`` and the demo use it. Refreshing the bundle
when a better run lands is that one command (and a commit).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

from activescene.errors import ConfigError
from activescene.models.io import (
    CONFIG,
    GREEDY_STEM,
    PLAN_FILE,
    WEIGHTS,
    find_checkpoint,
    load,
    write_checksums,
)

MAX_BYTES = 20 * 2**20
"""A bundle ships inside the package: at most 20 MiB of weights."""

NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,63}")
"""A bundled model's name: a plain identifier (letters, digits, ``-`` and ``_``), so it can never be empty,
``.``, ``..`` or a path out of ``models/bundled/``."""


def check_name(name: str) -> str:
    """``name`` if it is a plain identifier, else a one-line ``ConfigError``."""
    if not isinstance(name, str) or not NAME.fullmatch(name):
        raise ConfigError(
            f"bundle name {name!r}: expected a plain identifier (letters, digits, '-', '_'; "
            f"at most 64, starting with a letter or digit), like cpu-small"
        )
    return name


def _commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True, cwd=Path(__file__).parent
        )
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    dirty = subprocess.run(
        ["git", "status", "--porcelain", "--untracked-files=no"],
        capture_output=True,
        text=True,
        cwd=Path(__file__).parent,
    ).stdout.strip()
    return out.stdout.strip() + (" (with uncommitted changes)" if dirty else "")


def bundle(
    run: Path | str,
    name: str,
    evaluation: Path | str | None = None,
    command: str | None = None,
    root: Path | str | None = None,
    force: bool = False,
) -> Path:
    """Copy ``run``'s newest checkpoint into the package as the bundled model ``name``; returns its folder.

    ``command`` records how the run was trained (default: retraining from its merged config); ``root`` puts the
    bundle elsewhere than in the package (tests). A bundled model of that name is replaced only with
    ``force``: the shipped ones are what every user's ``load_model`` gets."""
    check_name(name)
    from activescene.models import io

    folder = (io.BUNDLED if root is None else Path(root)) / name  # never the old one aside: that is bundled_path's
    # fallback for readers, and writing there would take another lock and leave no model of the name
    _refuse_existing(folder, name, force)  # every refusal before the lock, so bad input writes nothing there
    checked = _checked_inputs(run, evaluation)
    with bundle_lock(folder):
        _refuse_existing(folder, name, force)  # again, under the lock: another writer may have made it meanwhile
        return _bundle(name, folder, command, *checked)


def _refuse_existing(folder: Path, name: str, force: bool) -> None:
    aside = folder.with_name(f".{folder.name}.old")  # a bundle killed between its renames: the old one is here
    if (folder.exists() or aside.exists()) and not force:
        raise ConfigError(
            f"bundle name {name!r}: {folder} already holds a bundled model; pass --force to replace "
            "it (it is what load_model gives every user), or choose another --name"
        )


def bundle_lock(folder: Path):
    """One ``bundle`` of a name at a time: an exclusive lock on ``.NAME.lock`` beside the bundle (the kernel drops
    it when the process dies); a second writer is refused, naming the holder."""
    from activescene.locks import file_lock, make_folder

    make_folder(folder.parent)
    busy = f"bundle {folder.name!r}: another bundle of this name is being written ({{holder}}); wait for it"
    return file_lock(folder.parent / f".{folder.name}.lock", busy)


def _checked_inputs(run, evaluation) -> tuple[Path, Path, Path, int]:
    """(run, evaluation, checkpoint folder, step), each checked: nothing is written until they are."""
    if evaluation is not None:
        evaluation = Path(evaluation)
        if not evaluation.is_file():
            raise ConfigError(f"--evaluation {evaluation}: no such file (the tables.md of an evaluate run)")
        try:
            evaluation.read_text(encoding="utf-8")
        except UnicodeDecodeError as exc:
            raise ConfigError(f"--evaluation {evaluation}: not UTF-8 text ({exc}); name a tables.md") from exc
    run = Path(run)
    found = find_checkpoint(run)
    if found is None:
        raise ConfigError(f"{run}: no checkpoint to bundle (bundle takes a training run folder, RUN/checkpoint/)")
    source, step = found
    shipped = evaluation or run / "eval" / "tables.md"
    if shipped.is_file():
        _check_evaluation(shipped, step, "--evaluation" if evaluation is not None else "")
    load(source)  # verified and loadable before anything is copied
    if (source / WEIGHTS).stat().st_size > MAX_BYTES:
        raise ConfigError(
            f"{source / WEIGHTS}: {(source / WEIGHTS).stat().st_size / 2**20:.1f} MiB, over the "
            f"{MAX_BYTES / 2**20:.0f} MiB a bundled model may take"
        )
    from activescene.active.greedy import file_stem
    from activescene.active.greedy_config import TASKS
    from activescene.active.greedy_store import load_scorer

    for task in TASKS:  # a learned lattice policy beside the run: its weights and its scene model's checked
        if (run / f"{file_stem(task)}.json").exists():
            load_scorer(run, task, model_for=run)
    return run, evaluation or run / "eval" / "tables.md", source, step


def table_steps(text: str) -> set[str]:
    """The values of every ``step`` column in the Markdown tables of ``text`` (evaluate's tables.md)."""
    steps: set[str] = set()
    for block in text.split("\n\n"):
        rows = [line for line in block.splitlines() if line.startswith("|")]
        head = [c.strip() for c in rows[0].strip("|").split("|")] if rows else []
        if "step" in head and len(rows) > 2:
            k = head.index("step")
            steps.update([c.strip() for c in row.strip("|").split("|")][k] for row in rows[2:])
    return steps


def _check_evaluation(path: Path, step: int, flag: str) -> None:
    """The tables shipped beside a model are its own: some table, and every step they name the checkpoint's."""
    text = path.read_text(encoding="utf-8", errors="replace")
    name = f"{flag} {path}".strip()
    if not any(line.startswith("|") for line in text.splitlines()):
        raise ConfigError(f"{name}: holds no table; name the tables.md of an evaluate run")
    stale = sorted(table_steps(text) - {str(step)})
    if stale:
        raise ConfigError(
            f"{name}: its tables are of step {', '.join(stale)}, the checkpoint bundled is step {step}; "
            "evaluate the run again"
        )


def _bundle(name: str, folder: Path, command, run: Path, evaluation: Path, source: Path, step: int) -> Path:
    tmp = folder.with_name(f".{folder.name}.new")  # hidden, and no bundle name: never listed as a model
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for file in (WEIGHTS, CONFIG):
        shutil.copyfile(source / file, tmp / file)  # package files: the default mode, not the checkpoint's
    config = json.loads((run / "config.json").read_text()) if (run / "config.json").exists() else {}
    command = command or f"activescene train --config {run}/config.json --out {run}"
    provenance = {
        "name": name,
        "run": str(run),
        "step": step,
        "commit": _commit(),
        "command": command,
        "config": config,
    }
    (tmp / "provenance.json").write_text(json.dumps(provenance, indent=1) + "\n")
    files = (WEIGHTS, CONFIG, "provenance.json")
    if evaluation.exists():
        shutil.copyfile(evaluation, tmp / "evaluation.md")
        files += ("evaluation.md",)
    if (run / PLAN_FILE).exists():  # the open-loop baseline searched for this model (activescene search-plan)
        shutil.copyfile(run / PLAN_FILE, tmp / PLAN_FILE)
        files += (PLAN_FILE,)
    stems = (GREEDY_STEM, GREEDY_STEM.replace("seek", "census"))  # learned lattice policies (train-greedy), checked
    for extra in (f"{stem}{suffix}" for stem in stems for suffix in (".safetensors", ".json")):
        if (run / extra).exists():
            shutil.copyfile(run / extra, tmp / extra)
            files += (extra,)
    write_checksums(tmp, files, step)
    aside = folder.with_name(f".{folder.name}.old")  # the old bundle aside, the new one in, then the old removed
    if folder.exists():  # (a kill between the two renames leaves the old one whole, aside, and the new one whole)
        shutil.rmtree(aside, ignore_errors=True)
        folder.rename(aside)
    tmp.rename(folder)
    shutil.rmtree(aside, ignore_errors=True)
    return folder
