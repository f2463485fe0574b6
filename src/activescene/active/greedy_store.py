"""A ``greedy`` scorer's files: ``FOLDER/greedy-TASK.safetensors`` and its record ``.json`` (the weights'
SHA-256, the features it reads, the scene-model weights it was trained on), written whole and checked on load."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from activescene.active.greedy import FEATURES, Scorer, file_stem
from activescene.errors import CheckpointError, ConfigError


def save_scorer(scorer: Scorer, folder: Path | str, record: dict[str, Any]) -> Path:
    """``FOLDER/greedy-TASK.safetensors`` and its record ``.json`` (with the weights' SHA-256; ``record['task']``
    names the task), each written to a temporary name and renamed, weights first."""
    from safetensors.torch import save_file

    folder, stem = Path(folder), file_stem(record["task"])
    weights, meta = folder / f"{stem}.safetensors", folder / f"{stem}.json"
    tmp = weights.with_name(weights.name + ".tmp")
    save_file({k: v.contiguous() for k, v in scorer.state_dict().items()}, str(tmp))
    tmp.replace(weights)
    record = {
        **record,
        "features": list(FEATURES[record["task"]]),
        "hidden": scorer.net[0].out_features,
        "sha256": hashlib.sha256(weights.read_bytes()).hexdigest(),
    }
    tmp = meta.with_name(meta.name + ".tmp")
    tmp.write_text(json.dumps(record, indent=1) + "\n")
    tmp.replace(meta)
    return meta


def find_scorer(run: Path | str, task: str = "seek") -> Path | None:
    """The folder holding a model's ``task`` policy (the model's own folder, else the run folder), or None."""
    from activescene.models.io import model_folder

    for folder in (model_folder(run), Path(run)):
        if (folder / f"{file_stem(task)}.json").exists():
            return folder
    return None


def model_digest(source: Path | str) -> str | None:
    """SHA-256 of a model's weights file (a run, model folder or bundled name); None where there is none."""
    from activescene.models.io import WEIGHTS, model_folder

    try:
        weights = model_folder(source) / WEIGHTS
    except ConfigError:
        return None
    return hashlib.sha256(weights.read_bytes()).hexdigest() if weights.is_file() else None


def load_scorer(
    folder: Path | str, task: str = "seek", model_for: Path | str | None = None
) -> tuple[Scorer, dict[str, Any]]:
    """The ``task`` scorer saved in ``folder``, its weights checked against the record's SHA-256; with
    ``model_for``, refused when its record names other scene-model weights than that model's (a policy reads
    its own model's answers)."""
    from safetensors.torch import load_file

    folder, stem = Path(folder), file_stem(task)
    meta, weights = folder / f"{stem}.json", folder / f"{stem}.safetensors"
    try:
        record = json.loads(meta.read_text(encoding="utf-8"))
        digest, hidden, features = str(record["sha256"]), int(record["hidden"]), list(record["features"])
        recorded_task = record.get("task", task)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError, ValueError, AttributeError) as exc:
        raise CheckpointError(f"{meta}: unreadable {task} policy record ({exc})") from exc
    if recorded_task != task:
        raise CheckpointError(f"{meta}: the record says it is a {recorded_task!r} policy, not {task}")
    if features != list(FEATURES[task]):
        extra = sorted(set(map(str, features)) ^ set(FEATURES[task]))
        raise CheckpointError(
            f"{meta}: made for other features than this version's (differing: "
            f"{', '.join(extra) or 'their order'}); retrain it with train-greedy"
        )
    if not 1 <= hidden <= 4096:
        raise CheckpointError(f"{meta}: hidden {hidden} is no scorer width (1..4096)")
    try:
        ok = hashlib.sha256(weights.read_bytes()).hexdigest() == digest
    except OSError:
        ok = False
    if not ok:
        raise CheckpointError(f"{weights}: missing, unreadable or not matching its SHA-256 in {meta.name} (corrupt)")
    if model_for is not None and record.get("model_sha256") not in (None, model_digest(model_for)):
        raise CheckpointError(
            f"{meta}: trained on the answers of other scene-model weights than {model_for}'s; "
            f"retrain it for this model with activescene train-greedy"
        )
    scorer = Scorer(len(features), hidden)
    try:
        scorer.load_state_dict(load_file(str(weights)))
    except Exception as exc:  # safetensors' own error types, a shape mismatch: one line either way
        raise CheckpointError(
            f"{weights}: not the {hidden}-wide scorer its record describes ({str(exc).splitlines()[0][:120]})"
        ) from exc
    return scorer.eval(), record
