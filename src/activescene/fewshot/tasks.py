"""Few-shot tasks: a question as a function from the scene JSON to a label (``Task``), the built-in ones by name,
a task of one's own as ``module:name``, and the labels of a part's scenes."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from activescene.data.clips import ClipDataset
from activescene.errors import ConfigError
from activescene.scene.catalogue import NAME
from activescene.scene.world import BUILTIN_SHAPES, COLORS


@dataclass(frozen=True)
class Task:
    name: str
    label: Callable[[dict], int]
    """Scene JSON -> label in 0..classes - 1. Each object has its colour under both ``color`` (the scene JSON's
    key, docs/data.md) and ``colour`` (the query API's spelling), so a task may use either."""
    classes: int
    shape: str | None = None
    """The shape a ``contains-SHAPE`` task asks about: checked against the model's world when it learns (a
    thesis-world model asked about a sphere would label every scene 0 and score perfectly)."""


def with_colour(meta: dict) -> dict:
    """The scene JSON with each object's ``color`` also under ``colour``, the spelling of the query API."""
    objects = [
        {**o, "colour": o["color"]} if isinstance(o, dict) and "color" in o else o for o in meta.get("objects", [])
    ]
    return {**meta, "objects": objects}


def task_by_name(name: str) -> Task:
    """``contains-red`` .. ``contains-purple``, ``contains-cube`` .. ``contains-cylinder``, ``count-objects``,
    ``any-stacked``, ``count-stacked`` (how many objects stand on another)."""
    if name.startswith("contains-"):
        what = name.removeprefix("contains-")
        if what in COLORS:
            return Task(name, lambda meta: int(any(o["color"] == what for o in meta["objects"])), 2)
        if NAME.fullmatch(what):  # a shape: of the model's world, checked when the head learns (few_shot)
            return Task(name, lambda meta: int(any(o["shape"] == what for o in meta["objects"])), 2, shape=what)
        raise ConfigError(
            f"task {name!r}: {what!r} is neither a colour {list(COLORS)} nor a shape's name (e.g. one of "
            f"{list(BUILTIN_SHAPES)}, or a catalogue's)"
        )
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
