"""A learned few-shot head (``FewShotHead``) and its folder: ``save`` writes ``head.json``, ``head.safetensors``
and, last, ``checksums.json``; ``load_head`` checks them and the model the head was learned on."""

from __future__ import annotations

import json
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from torch import nn

from activescene.errors import CheckpointError, ConfigError, disk_error
from activescene.fewshot.heads import ProgramHead, features_of, make_head
from activescene.fewshot.tasks import Task, task_by_name
from activescene.models.model import SceneModel


@dataclass
class FewShotHead:
    """A new question learned by ``few_shot``: ask it of a scene (``Scene.ask``), keep it (``save``, then
    ``load_head``). ``result`` holds its accuracy on the scored scenes with the 95% interval."""

    task: Task
    kind: str
    net: nn.Module
    result: dict[str, Any]
    embedding_size: int
    """Of the model whose embedding it reads; a head is asked only of that model's scenes."""
    model_id: str = ""
    """``model_fingerprint`` of that model: ``load_head`` refuses a head learned on another one."""

    def predict(self, model: SceneModel, emb: torch.Tensor) -> torch.Tensor:
        """(B,) labels for embeddings (B, E) of ``model``."""
        if model.embedding_size != self.embedding_size:
            raise ConfigError(
                f"few-shot head {self.task.name}: it reads embeddings of {self.embedding_size} "
                f"numbers, this model's have {model.embedding_size}; ask it of the model it was "
                "learned on"
            )
        if self.model_id and fingerprint_of(model) != self.model_id:
            raise ConfigError(
                f"few-shot head {self.task.name}: learned on another model (weights {self.model_id}, "
                f"this one's {fingerprint_of(model)}); ask it of its own model"
            )
        with torch.no_grad():
            return self.net.eval()(features_of(model, emb, self.kind)).argmax(-1)

    def save(self, folder: Path | str) -> Path:
        """``head.json`` (task name and classes, kind, result; the program for a program head),
        ``head.safetensors`` (its weights) and, last, ``checksums.json`` (their SHA-256, checked by ``load_head``)
        in ``folder``. The label function itself is not saved: a built-in task is found again by name, and
        ``load_head`` asks for the function of a task of one's own."""
        from safetensors.torch import save_file

        check_head_folder(folder)
        from activescene.data.shards import atomic_write_text
        from activescene.locks import make_folder

        made = not Path(folder).exists()
        folder = make_folder(folder)
        record = {
            "format": "activescene-head-v1",
            "task": self.task.name,
            "classes": self.task.classes,
            "kind": self.kind,
            "embedding_size": self.embedding_size,
            "model": self.model_id,
            "result": self.result,
        }
        if isinstance(self.net, ProgramHead):
            record["program"] = self.net.describe()
        from activescene.models.io import CHECKSUMS, write_checksums

        try:
            save_file({k: v.contiguous() for k, v in self.net.state_dict().items()}, folder / HEAD_WEIGHTS)
            atomic_write_text(folder / HEAD_RECORD, json.dumps(record, indent=1) + "\n")
            write_checksums(folder, HEAD_FILES)  # last: a head whose checksums are there was written whole
        except Exception as exc:  # a full disk (torch and safetensors name no errno): nothing half-written is left
            for name in (*HEAD_FILES, CHECKSUMS):
                (folder / name).unlink(missing_ok=True)
            if made:
                folder.rmdir()
            raise disk_error(exc, folder / HEAD_WEIGHTS) from exc
        return folder


HEAD_RECORD, HEAD_WEIGHTS = "head.json", "head.safetensors"
HEAD_FILES = (HEAD_RECORD, HEAD_WEIGHTS)
"""A saved head's files; ``checksums.json`` beside them holds their SHA-256, written last and checked on load."""


def model_fingerprint(model: SceneModel) -> str:
    """16 hex digits of the SHA-256 of a model's weights: which model a head was learned on."""
    import hashlib

    digest = hashlib.sha256()
    for name, tensor in sorted(model.state_dict().items()):
        digest.update(name.encode())
        digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()[:16]


_FINGERPRINTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def fingerprint_of(model: SceneModel, fresh: bool = False) -> str:
    """``model_fingerprint``, kept per model object so that asking a head does not hash the weights again (a
    frozen scene model's weights do not change while its heads are asked); ``fresh`` hashes them anew, as
    learning or loading a head does."""
    if fresh or model not in _FINGERPRINTS:
        _FINGERPRINTS[model] = model_fingerprint(model)
    return _FINGERPRINTS[model]


def check_head_folder(folder: Path | str) -> None:
    """A head is saved into a new or empty folder: one that holds anything (another head, someone's files)
    is refused, so nothing is overwritten."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"--save {folder}: is a file; name a folder for the head")
    if folder.is_dir() and any(p for p in folder.iterdir() if not p.name.startswith(".lock")):
        raise ConfigError(f"--save {folder}: not empty; save the head into a new or empty folder")


def load_head(folder: Path | str, model: SceneModel | Any, task: Task | None = None) -> FewShotHead:
    """A head saved by ``FewShotHead.save``, rebuilt for ``model`` (a ``SceneModel`` or what ``load_model``
    returns); ``task`` gives the label function of a task of one's own (built-in tasks are found by name)."""
    from safetensors.torch import load_file

    from activescene.models.io import CHECKSUMS, verify_files

    folder = Path(folder)
    model = getattr(model, "network", model)
    if not folder.is_dir() or not (folder / HEAD_RECORD).exists():
        raise ConfigError(f"{folder}: not a saved few-shot head (no {HEAD_RECORD})")
    if not (folder / CHECKSUMS).exists():
        raise CheckpointError(
            f"{folder}: no {CHECKSUMS}, so the head cannot be checked; refused (a head that "
            "FewShotHead.save or few-shot --save writes has one: save it again)"
        )
    verify_files(folder, HEAD_FILES)  # a flipped bit is refused here, never answered with
    try:
        record = json.loads((folder / HEAD_RECORD).read_text(encoding="utf-8"))
        state = load_file(folder / HEAD_WEIGHTS)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, SafetensorError) as exc:
        raise ConfigError(f"{folder}: not a saved few-shot head ({exc})") from exc
    if not isinstance(record, dict) or record.get("format") != "activescene-head-v1":
        raise ConfigError(f"{folder / 'head.json'}: not an activescene few-shot head")
    if task is None:
        try:
            task = task_by_name(record["task"])
        except ConfigError as exc:
            raise ConfigError(
                f"{folder}: head of the task {record['task']!r}, not a built-in one; pass its Task "
                "(load_head(folder, model, task=...))"
            ) from exc
    mine = fingerprint_of(model, fresh=True)
    if record.get("model") and record["model"] != mine:
        raise ConfigError(
            f"{folder}: a head learned on another model (weights {record['model']}, this one's "
            f"{mine}); load it with the model it was learned on"
        )
    net = make_head(model, int(record["classes"]), record["kind"])
    try:
        net.load_state_dict(state)
    except RuntimeError as exc:
        raise ConfigError(f"{folder}: its weights do not fit a {record['kind']} head of this model ({exc})") from exc
    return FewShotHead(task, record["kind"], net.eval(), record.get("result", {}), int(record["embedding_size"]), mine)
