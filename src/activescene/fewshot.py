"""Few-shot streams: new questions learned from a few labelled scenes on the frozen scene embedding.

The thesis's claim (its few-shot experiment): once trained, the embedding makes
a new question cheap to learn. ``few_shot`` trains only a small new head on
the embeddings of ``train_scenes`` scenes (the encoder, and for a map its
reader, frozen) and scores it on ``test_scenes`` unseen scenes; beside it,
``from_scratch`` trains the same model (a fresh encoder of the same config)
and the same head on the same scenes, every weight trained, which measures
what the embedding saves.

A task is a function from the scene JSON to an integer label
(``Task(name, label, classes)``); the built-in ones are ``contains-COLOUR``
(e.g. ``contains-red``, the thesis's), ``contains-SHAPE``, ``count-objects``,
``any-stacked`` and ``count-stacked`` (``task_by_name``). Each scene is seen along the
evaluation's clip (18 frames along +2 from a seeded start) and labelled at its
last frame.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from safetensors import SafetensorError
from torch import nn

from activescene.data.clips import ClipDataset, StepBatchSampler, collate, evaluation_dataset, evaluation_items
from activescene.data.read import check_part
from activescene.errors import CheckpointError, ConfigError, disk_error
from activescene.evaluate.metrics import summarize
from activescene.models.model import SceneModel, build_model
from activescene.models.streams import NC, NS
from activescene.progress import bar
from activescene.protocol import EVAL_FRAMES
from activescene.scene.world import COLORS, OBJECT_SIZE, SHAPES


@dataclass(frozen=True)
class Task:
    name: str
    label: Callable[[dict], int]
    """Scene JSON -> label in 0..classes - 1. Each object has its colour under both ``color`` (the scene JSON's
    key, docs/data.md) and ``colour`` (the query API's spelling), so a task may use either."""
    classes: int


def with_colour(meta: dict) -> dict:
    """The scene JSON with each object's ``color`` also under ``colour``, the spelling of the query API."""
    objects = [{**o, "colour": o["color"]} if isinstance(o, dict) and "color" in o else o
               for o in meta.get("objects", [])]  # fmt: skip
    return {**meta, "objects": objects}


def task_by_name(name: str) -> Task:
    """``contains-red`` .. ``contains-purple``, ``contains-cube`` .. ``contains-cylinder``, ``count-objects``,
    ``any-stacked``, ``count-stacked`` (how many objects stand on another)."""
    if name.startswith("contains-"):
        what = name.removeprefix("contains-")
        if what in COLORS:
            return Task(name, lambda meta: int(any(o["color"] == what for o in meta["objects"])), 2)
        if what in SHAPES:
            return Task(name, lambda meta: int(any(o["shape"] == what for o in meta["objects"])), 2)
        raise ConfigError(f"task {name!r}: {what!r} is neither a colour {list(COLORS)} nor a shape {list(SHAPES)}")
    if name == "count-objects":
        return Task(name, lambda meta: len(meta["objects"]), 11)  # 0..10 objects: the head picks the count
    if name == "any-stacked":
        return Task(name, lambda meta: int(any(o["below"] is not None for o in meta["objects"])), 2)
    if name == "count-stacked":  # in the cpu-small scenes nearly every scene has a stack; how many is the question
        return Task(name, lambda meta: sum(o["below"] is not None for o in meta["objects"]), 11)
    raise ConfigError(
        f"task {name!r}: expected contains-COLOUR, contains-SHAPE, count-objects, any-stacked, count-stacked, or "
        "MODULE:NAME for a task of your own"
    )


def task_from_spec(spec: str, classes: int = 2) -> Task:
    """A built-in task's name, or ``module:name`` for a task of one's own: ``name`` a ``Task``, or a function
    from the scene JSON to a label in ``0..classes - 1`` (the module is imported from the working folder or
    ``sys.path``, e.g. ``mytasks.py`` beside you: ``mytasks:two_reds``)."""
    if ":" not in spec:
        return task_by_name(spec)
    import importlib
    import sys

    module_name, _, attr = spec.partition(":")
    if not module_name or module_name.startswith(".") or not attr:
        raise ConfigError(f"task {spec!r}: expected MODULE:NAME, e.g. mytasks:two_reds (an absolute module name)")
    if "" not in sys.path and "." not in sys.path:
        sys.path.insert(0, "")  # the working folder, as ``python -m`` has it
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:  # noqa: BLE001 - the user's module: any error while importing it is theirs to see
        raise ConfigError(f"task {spec!r}: cannot import {module_name!r} ({type(exc).__name__}: {exc})") from exc
    found = getattr(module, attr, None)
    if isinstance(found, Task):
        return found
    if callable(found):
        if classes < 2:
            raise ConfigError(f"--classes: a task has at least 2 labels, got {classes}")
        return Task(spec, found, classes)
    raise ConfigError(f"task {spec!r}: {module_name} has no Task or function {attr!r}")


def slot_features(model: SceneModel, emb: torch.Tensor) -> torch.Tensor:
    """What the ``enumerate`` stream lists of embeddings (B, E), one row per slot (B, K, 2 + NC + NS + NC * NS):
    the slot's has-more logit, its colour, shape and class (colour x shape) probabilities, and its height above
    the floor in object heights (one on another stands at one). Pose-free, like the questions."""
    stream = model.streams["enumerate"]
    slots = stream.slots(model.read(emb[:, None]))
    more = slots["more"][:, 0, :, None]  # (B, K, 1)
    colour, shape = slots["color"][:, 0].softmax(-1), slots["shape"][:, 0].softmax(-1)
    joint = (colour[..., :, None] * shape[..., None, :]).flatten(-2)
    height = slots["position"][:, 0, :, 2:] / OBJECT_SIZE
    return torch.cat([more, colour, shape, joint, height], -1)


def cell_features(model: SceneModel, emb: torch.Tensor) -> torch.Tensor:
    """The embeddings (B, E), or for a map the decoded map (B, L * C, G, G), every level's features as channels."""
    if model.reader is None:
        return emb
    return model.reader(emb[:, None]).features[:, 0].flatten(1, 2)


class SlotHead(nn.Module):
    """The new stream on what ``enumerate`` lists (``slot_features``): one linear layer over the slots pooled.
    Each slot's colour, shape and class probabilities and whether it stands on another, weighted by its
    has-more probability, are summed (how many?) and maxed (is there one?) over the slots, beside how many
    objects are listed (has-more above one half, as ``Scene.objects``) and how many of those stand on another,
    each one-hot (a count is a category to a linear layer). "Is anything red" is then seven weights."""

    def __init__(self, model: SceneModel, classes: int) -> None:
        super().__init__()
        self.cap = model.config.enumerate_cap
        per_slot = NC + NS + NC * NS + 1
        self.out = nn.Linear(2 * per_slot + 2 * (self.cap + 1), classes)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        more = features[..., 0].sigmoid()  # (B, K)
        on_another = features[..., -1] > 0.5
        per_slot = torch.cat([features[..., 1:-1], on_another[..., None].to(features.dtype)], -1) * more[..., None]
        listed = more > 0.5
        counts = [F.one_hot(c.sum(1), self.cap + 1).to(features.dtype) for c in (listed, listed & on_another)]
        return self.out(torch.cat([per_slot.sum(1), per_slot.amax(1), *counts], -1))


class CellHead(nn.Module):
    """The new stream on ``cell_features``: a small MLP on a vector embedding, or on a map a 1 x 1 convolution
    over the decoded cells, a max over them (does any cell hold it?) and a mean (how many?), then a linear
    layer."""

    def __init__(self, model: SceneModel, classes: int, hidden: int = 64) -> None:
        super().__init__()
        self.on_map = model.reader is not None
        if self.on_map:
            channels = model.reader.net[-1].out_channels
            self.cells = nn.Sequential(nn.Conv2d(channels, hidden, 1), nn.LeakyReLU(0.1))
            self.out = nn.Linear(2 * hidden, classes)
        else:
            self.mlp = nn.Sequential(nn.Linear(model.embedding_size, hidden), nn.LeakyReLU(0.1),
                                     nn.Linear(hidden, classes))  # fmt: skip

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        if not self.on_map:
            return self.mlp(features)
        cells = self.cells(features).flatten(2)
        return self.out(torch.cat([cells.amax(-1), cells.mean(-1)], -1))


PROGRAM_THRESHOLDS = (0.5, 0.3, 0.4, 0.2, 0.6)
"""Has-more thresholds a program may list at: the thesis's 0.5 first (ties go to the earlier one)."""


def _programs(classes: int, colours: int = NC, shapes: int = NS) -> list[tuple[float, str, int, str]]:
    """The program library, simplest first: (threshold, what it counts, which one, output). First the constant
    answers (``const``: always label ``which``), then ``what``: ``all`` listed objects, those ``on`` another, of
    one ``colour``, ``shape`` or ``class``; ``output``: ``count`` (the number, capped at the last label) or
    ``none`` (1 when there is none)."""
    constants = [(0.5, "const", c, "const") for c in range(classes)]
    whats = [("all", 0), ("on", 0)] + [("colour", i) for i in range(colours)] + [("shape", j) for j in range(shapes)]
    whats += [("class", k) for k in range(colours * shapes)]
    return constants + [(t, what, which, out) for t in PROGRAM_THRESHOLDS for what, which in whats
                        for out in ("count", "none")]  # fmt: skip


class ProgramHead(nn.Module):
    """The few-label head: a one-line program over what ``enumerate`` lists (``slot_features``), picked from a
    library (``_programs``: how many listed objects, how many on another, of a colour, a shape or a class, or
    whether there is none, at a listing threshold) as the one that labels the training scenes best, the simplest
    on a tie. Nothing is fitted by gradient, so 20 labels choose among 500 or so programs instead of training
    a hundred weights; ``describe`` says which one was picked ("the number of listed red objects")."""

    def __init__(self, model: SceneModel, classes: int) -> None:
        super().__init__()
        self.classes = classes
        self.library = _programs(classes)
        self.register_buffer("choice", torch.tensor(0))

    def run(self, features: torch.Tensor, program: tuple[float, str, int, str]) -> torch.Tensor:
        """(B,) labels of one program on slot features (B, K, F)."""
        t, what, which, out = program
        if what == "const":
            return torch.full(features.shape[:-2], which, dtype=torch.long, device=features.device)
        listed = features[..., 0].sigmoid() >= t
        listed = torch.cumprod(listed.int(), -1).bool()  # a listing stops at the first slot below the threshold
        colour, shape = features[..., 1 : 1 + NC].argmax(-1), features[..., 1 + NC : 1 + NC + NS].argmax(-1)
        keep = {"all": listed, "on": listed & (features[..., -1] > 0.5), "colour": listed & (colour == which),
                "shape": listed & (shape == which),
                "class": listed & (shape * NC + colour == which)}[what]  # fmt: skip
        count = keep.sum(-1)
        return (count == 0).long() if out == "none" else count.clamp(max=self.classes - 1)

    def fit(self, features: torch.Tensor, labels: torch.Tensor) -> float:
        """Pick the program with the most training scenes right (the first such); returns its accuracy."""
        scores = torch.stack([(self.run(features, p) == labels).float().mean() for p in self.library])
        self.choice.fill_(int(scores.argmax()))  # argmax: the first maximum, the simplest program
        return float(scores.max())

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        labels = self.run(features, self.library[int(self.choice)])
        return F.one_hot(labels, self.classes).to(features.dtype)  # logits whose argmax is the program's label

    def describe(self) -> str:
        t, what, which, out = self.library[int(self.choice)]
        if what == "const":
            return f"always {which} (no program over the listing labels the training scenes better)"
        if what == "colour":
            noun = f"{COLORS[which]} objects"
        elif what == "shape":
            noun = f"{SHAPES[which]}s"
        elif what == "class":  # class index = shape * 7 + colour
            noun = f"{COLORS[which % NC]} {SHAPES[which // NC]}s"
        else:
            noun = {"all": "objects", "on": "objects on another"}[what]
        said = f"the number of listed {noun}" if out == "count" else f"whether the listing has no {noun}"
        return f"{said} (listing threshold {t})"


HEADS = {"slots": (slot_features, SlotHead), "cells": (cell_features, CellHead),
         "program": (slot_features, ProgramHead)}  # fmt: skip
"""Each kind of few-shot head: what it reads of embeddings, and the head."""


def _kind(head: str) -> tuple[Callable[[SceneModel, torch.Tensor], torch.Tensor], type[nn.Module]]:
    if head not in HEADS:
        raise ConfigError(f"few-shot head {head!r}: expected one of {list(HEADS)}")
    return HEADS[head]


def features_of(model: SceneModel, emb: torch.Tensor, head: str = "slots") -> torch.Tensor:
    """What a head of kind ``head`` (``HEADS``) reads of embeddings (B, E)."""
    return _kind(head)[0](model, emb)


def make_head(model: SceneModel, classes: int, head: str = "slots") -> nn.Module:
    return _kind(head)[1](model, classes)


@torch.no_grad()
def embed_scenes(
    model: SceneModel,
    folder: Path | str,
    count: int,
    seed: int = 0,
    batch: int = 25,
    head: str = "slots",
    progress: bool = False,
) -> torch.Tensor:
    """A ``head``'s inputs for the first ``count`` scenes of ``folder``, each at the last frame of its clip."""
    mc = model.config
    dataset = evaluation_dataset(folder, mc.max_objects, mc.input_spec())
    if count > len(dataset):
        raise ConfigError(f"{folder}: {count} scenes asked for, it holds {len(dataset)}")
    items = evaluation_items(count, seed)
    out = []
    model.eval()
    with bar(count, f"embed {Path(folder).parent.name}/{Path(folder).name}", progress, "scene") as shown:
        for i in range(0, count, batch):
            clips = collate([dataset[it] for it in items[i : i + batch]])
            out.append(features_of(model, model.embed_batch(clips)[:, -1], head))
            shown.update(len(clips["frames"]))
    return torch.cat(out)


def labels_of(folder: Path | str, count: int, task: Task) -> torch.Tensor:
    index = ClipDataset(folder, 1).index
    labels = []
    for i in range(count):
        try:
            label = task.label(with_colour(index.read(i).meta))
        except (KeyError, IndexError, TypeError, ValueError) as exc:  # a task of one's own that reads the JSON wrong
            raise ConfigError(
                f"task {task.name}: its label function failed on scene {i} of {folder} "
                f"({type(exc).__name__}: {exc}); the scene JSON is described in docs/data.md"
            ) from exc
        if isinstance(label, bool | np.bool_):
            label = int(label)
        if not isinstance(label, int | np.integer) or not 0 <= label < task.classes:
            raise ConfigError(f"task {task.name}: label {label!r} of scene {i} outside 0..{task.classes - 1}")
        labels.append(label)
    return torch.tensor(labels)


def _score(logits: torch.Tensor, labels: torch.Tensor, task: Task, resamples: int, seed: int) -> dict[str, Any]:
    hits = (logits.argmax(-1) == labels).float().numpy()
    result = summarize(hits, np.ones_like(hits), resamples, seed)
    counts = np.bincount(labels.numpy(), minlength=task.classes)
    result["positive_rate" if task.classes == 2 else "majority_rate"] = float(
        counts[1] / counts.sum() if task.classes == 2 else counts.max() / counts.sum()
    )
    return result


def check_parts(train: Path | str, test: Path | str) -> None:
    """A head learns from a finished train part and is scored on a finished val part (choices) or test part (the
    final tables); anything else (a root, a test part to learn from, an unfinished part) is one clear error."""
    check_part(train, ("train",), "few-shot train scenes")
    check_part(test, ("test", "val"), "few-shot scored scenes")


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
            raise ConfigError(f"few-shot head {self.task.name}: it reads embeddings of {self.embedding_size} "
                              f"numbers, this model's have {model.embedding_size}; ask it of the model it was "
                              "learned on")  # fmt: skip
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
        record = {"format": "activescene-head-v1", "task": self.task.name, "classes": self.task.classes,
                  "kind": self.kind, "embedding_size": self.embedding_size, "model": self.model_id,
                  "result": self.result}  # fmt: skip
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
        raise CheckpointError(f"{folder}: no {CHECKSUMS}, so the head cannot be checked; refused (a head that "
                              "FewShotHead.save or few-shot --save writes has one: save it again)")  # fmt: skip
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
            raise ConfigError(f"{folder}: head of the task {record['task']!r}, not a built-in one; pass its Task "
                              "(load_head(folder, model, task=...))") from exc  # fmt: skip
    mine = model_fingerprint(model)
    if record.get("model") and record["model"] != mine:
        raise ConfigError(f"{folder}: a head learned on another model (weights {record['model']}, this one's "
                          f"{mine}); load it with the model it was learned on")  # fmt: skip
    net = make_head(model, int(record["classes"]), record["kind"])
    try:
        net.load_state_dict(state)
    except RuntimeError as exc:
        raise ConfigError(f"{folder}: its weights do not fit a {record['kind']} head of this model ({exc})") from exc
    return FewShotHead(task, record["kind"], net.eval(), record.get("result", {}), int(record["embedding_size"]), mine)


def few_shot(
    model: SceneModel, task: Task | str, train: Path | str, test: Path | str, train_scenes: int = 200,
    test_scenes: int = 100, steps: int = 3000, batch: int = 32, lr: float = 1e-3, seed: int = 0,
    resamples: int = 1000, head: str = "slots", progress: bool = False,
) -> FewShotHead:  # fmt: skip
    """Train a new head on the frozen embedding, scored on the test scenes with a 95% interval (the head's
    ``result``). ``task``: a ``Task`` or a built-in task's name; ``head``: ``slots``, ``cells`` (trained by
    gradient for ``steps`` updates) or ``program`` (picked, for few labels); ``progress``: bars with an ETA."""
    model = getattr(model, "network", model)  # what activescene.load_model returns, or the SceneModel
    task = task_by_name(task) if isinstance(task, str) else task
    check_parts(train, test)
    torch.manual_seed(seed)
    start = time.perf_counter()
    for p in model.parameters():
        p.requires_grad_(False)
    x_train = embed_scenes(model, train, train_scenes, seed, head=head, progress=progress)
    x_test = embed_scenes(model, test, test_scenes, seed, head=head, progress=progress)
    y_train, y_test = labels_of(train, train_scenes, task), labels_of(test, test_scenes, task)
    net = make_head(model, task.classes, head)
    if isinstance(net, ProgramHead):
        net.fit(x_train, y_train)
        steps = 0
    else:
        opt = torch.optim.AdamW(net.parameters(), lr)
        rng = np.random.default_rng(seed)
        with bar(steps, f"head {task.name}", progress, "step") as shown:
            for _ in range(steps):
                pick = torch.from_numpy(rng.integers(train_scenes, size=batch))
                loss = F.cross_entropy(net(x_train[pick]), y_train[pick])
                opt.zero_grad()
                loss.backward()
                opt.step()
                shown.update()
    net.eval()
    with torch.no_grad():
        result = _score(net(x_test), y_test, task, resamples, seed)
        result["train_accuracy"] = float((net(x_train).argmax(-1) == y_train).float().mean())
    result.update(task=task.name, method="frozen embedding", head=head, steps=steps, train_scenes=train_scenes,
                  minutes=(time.perf_counter() - start) / 60)  # fmt: skip
    if isinstance(net, ProgramHead):
        result["program"] = net.describe()
    if len(torch.unique(y_train)) == 1:
        result["warning"] = (f"every one of the {train_scenes} training labels is {int(y_train[0])}: the head can "
                             "only learn that constant; label more scenes, or scenes of both kinds")  # fmt: skip
    return FewShotHead(task, head, net, result, model.embedding_size, model_fingerprint(model))


def from_scratch(
    model: SceneModel, task: Task, train: Path | str, test: Path | str, train_scenes: int = 200,
    test_scenes: int = 100, steps: int = 1000, batch: int = 8, lr: float = 1e-3, seed: int = 0,
    resamples: int = 1000, head: str = "slots", progress: bool = False,
) -> dict[str, Any]:  # fmt: skip
    """The baseline: a fresh model of ``model``'s config and the same head, every weight trained on the same
    scenes, from raw frames (sweeps of 18 frames over the training scenes; the label at the last frame)."""
    check_parts(train, test)
    torch.manual_seed(seed)
    start = time.perf_counter()
    mc = model.config
    fresh = build_model(mc)
    net = make_head(fresh, task.classes, head)
    opt = torch.optim.AdamW([*fresh.parameters(), *net.parameters()], lr)  # the streams the head reads, too
    clips = ClipDataset(train, EVAL_FRAMES, mc.max_objects, spec=mc.input_spec(), trajectory="sweep")
    labels = labels_of(train, train_scenes, task)
    sampler = StepBatchSampler(train_scenes, batch, steps, seed)
    fresh.train()
    with bar(steps, f"from scratch {task.name}", progress, "step") as shown:
        for step in range(steps):
            items = sampler.batch(step)
            batch_clips = collate([clips[it] for it in items])
            target = labels[[scene for scene, _ in items]]
            loss = F.cross_entropy(net(features_of(fresh, fresh.embed_batch(batch_clips)[:, -1], head)), target)
            opt.zero_grad()
            loss.backward()
            opt.step()
            shown.update()
    fresh.eval()
    net.eval()
    with torch.no_grad():
        logits = net(embed_scenes(fresh, test, test_scenes, seed, head=head, progress=progress))
    result = _score(logits, labels_of(test, test_scenes, task), task, resamples, seed)
    result.update(task=task.name, method="from scratch", head=head, steps=steps, train_scenes=train_scenes,
                  minutes=(time.perf_counter() - start) / 60)  # fmt: skip
    return result


def markdown_rows(results: list[dict[str, Any]]) -> str:
    lines = ["| task | method | head | train scenes | updates | accuracy [95%] | positive / majority rate | minutes |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in results:
        rate = r.get("positive_rate", r.get("majority_rate"))
        head = f"{r['head']}: {r['program']}" if r.get("program") else r["head"]
        lines.append(f"| {r['task']} | {r['method']} | {head} | {r['train_scenes']} | {r['steps']} | "
                     f"{r['value']:.3f} [{r['low']:.3f}, {r['high']:.3f}] | {rate:.2f} | "
                     f"{r['minutes']:.1f} |")  # fmt: skip
    return "\n".join(lines)
