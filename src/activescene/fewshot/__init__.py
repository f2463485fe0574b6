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

import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from activescene.data.clips import ClipDataset, UpdateBatchSampler, collate, evaluation_dataset, evaluation_items
from activescene.data.read import check_part
from activescene.errors import ConfigError
from activescene.evaluate.metrics import summarize
from activescene.fewshot.heads import (
    HEADS,
    PROGRAM_THRESHOLDS,
    CellHead,
    ProgramHead,
    SlotHead,
    cell_features,
    features_of,
    make_head,
    slot_features,
)
from activescene.fewshot.store import (
    HEAD_FILES,
    FewShotHead,
    check_head_folder,
    fingerprint_of,
    load_head,
    model_fingerprint,
)
from activescene.fewshot.tasks import Task, labels_of, task_by_name, task_from_spec, with_colour
from activescene.models.model import SceneModel, build_model
from activescene.models.streams import NC
from activescene.progress import bar
from activescene.protocol import EVAL_FRAMES

__all__ = [
    "HEADS",
    "HEAD_FILES",
    "NC",
    "PROGRAM_THRESHOLDS",
    "CellHead",
    "FewShotHead",
    "ProgramHead",
    "SlotHead",
    "Task",
    "cell_features",
    "check_head_folder",
    "check_parts",
    "embed_scenes",
    "features_of",
    "few_shot",
    "from_scratch",
    "labels_of",
    "load_head",
    "make_head",
    "markdown_rows",
    "model_fingerprint",
    "slot_features",
    "task_by_name",
    "task_from_spec",
    "with_colour",
]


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


def _score(logits: torch.Tensor, labels: torch.Tensor, task: Task, resamples: int, seed: int) -> dict[str, Any]:
    hits = (logits.argmax(-1) == labels).float().numpy()
    result = summarize(hits, np.ones_like(hits), resamples, seed)
    counts = np.bincount(labels.numpy(), minlength=task.classes)
    result["positive_rate" if task.classes == 2 else "majority_rate"] = float(
        counts[1] / counts.sum() if task.classes == 2 else counts.max() / counts.sum()
    )
    return result


def check_parts(train: Path | str, test: Path | str) -> tuple[dict, dict]:
    """A head learns from a finished train part and is scored on a finished val part (choices) or test part (the
    final tables); anything else (a root, a test part to learn from, an unfinished part) is one clear error.
    Returns both parts' manifests."""
    learned = check_part(train, ("train",), "few-shot train scenes")
    return learned, check_part(test, ("test", "val"), "few-shot scored scenes")


def few_shot(
    model: SceneModel,
    task: Task | str,
    train: Path | str,
    test: Path | str,
    train_scenes: int = 200,
    test_scenes: int = 100,
    steps: int = 3000,
    batch: int = 32,
    lr: float = 1e-3,
    seed: int = 0,
    resamples: int = 1000,
    head: str = "slots",
    progress: bool = False,
    draws: int | None = None,
) -> FewShotHead:
    """Train a new head on the frozen embedding, scored on the test scenes with a 95% interval (the head's
    ``result``). ``task``: a ``Task`` or a built-in task's name; ``head``: ``slots``, ``cells`` (trained by
    gradient for ``steps`` updates) or ``program`` (picked, for few labels); ``progress``: bars with an ETA.

    ``draws``: how many disjoint sets of ``train_scenes`` labelled scenes to learn from (the train part's first
    ``draws * train_scenes`` scenes; default 5 for ``program``, 1 for the others, fewer if the part holds
    fewer). The head returned is the first set's; ``result["draws"]`` gives every set's test accuracy and
    what it picked, so a figure from few labels comes with the spread a user would get from other labels."""
    model = getattr(model, "network", model)  # what activescene.load_model returns, or the SceneModel
    task = task_by_name(task) if isinstance(task, str) else task
    world = model.config.world
    if task.shape is not None and task.shape not in world.shape_names:
        raise ConfigError(
            f"task {task.name!r}: the model's world ({world.name}) has no shape {task.shape!r}; it names "
            f"{', '.join(world.shape_names)}"
        )
    made, _ = check_parts(train, test)
    if draws is None:
        draws = 5 if head == "program" else 1
    if draws < 1:
        raise ConfigError(f"few-shot draws: at least 1, got {draws}")
    held = int(made["num_scenes"])  # a finished part: the manifest's count, no shard read for it
    if held < train_scenes:
        raise ConfigError(f"{train}: {train_scenes} scenes asked for, it holds {held}")
    asked, draws = draws, min(draws, held // train_scenes)
    torch.manual_seed(seed)
    start = time.perf_counter()
    for p in model.parameters():
        p.requires_grad_(False)
    x_all = embed_scenes(model, train, train_scenes * draws, seed, head=head, progress=progress)
    y_all = labels_of(train, train_scenes * draws, task)
    x_test = embed_scenes(model, test, test_scenes, seed, head=head, progress=progress)
    y_test = labels_of(test, test_scenes, task)
    heads = []
    for d in range(draws):
        x_train, y_train = (
            x_all[d * train_scenes : (d + 1) * train_scenes],
            y_all[d * train_scenes : (d + 1) * train_scenes],
        )
        net = _learn(
            make_head(model, task.classes, head),
            x_train,
            y_train,
            steps,
            batch,
            lr,
            seed,
            f"head {task.name}" + (f" ({d + 1}/{draws})" if draws > 1 else ""),
            progress,
        )
        with torch.no_grad():
            heads.append((net, float((net(x_test).argmax(-1) == y_test).float().mean())))
    net = heads[0][0]
    x_train, y_train = x_all[:train_scenes], y_all[:train_scenes]
    with torch.no_grad():
        result = _score(net(x_test), y_test, task, resamples, seed)
        result["train_accuracy"] = float((net(x_train).argmax(-1) == y_train).float().mean())
    if isinstance(net, ProgramHead):
        steps = 0
    result.update(
        task=task.name,
        method="frozen embedding",
        head=head,
        steps=steps,
        train_scenes=train_scenes,
        minutes=(time.perf_counter() - start) / 60,
    )
    if isinstance(net, ProgramHead):
        result["program"] = net.describe()
        result["program_choice"] = net.choice_note
    if draws > 1:
        accuracy = [a for _, a in heads]
        result["draws"] = {
            "count": draws,
            "accuracy": accuracy,
            "min": min(accuracy),
            "max": max(accuracy),
            "median": float(np.median(accuracy)),
        }
        if isinstance(net, ProgramHead):
            result["draws"]["programs"] = [h.describe() for h, _ in heads]
    if draws < asked:
        result["draws_note"] = (
            f"{asked} label draws asked for; {train} holds {held} scenes, {draws} disjoint "
            f"set{'s' if draws > 1 else ''} of {train_scenes}"
        )
    if len(torch.unique(y_train)) == 1:
        result["warning"] = (
            f"every one of the {train_scenes} training labels is {int(y_train[0])}: the head can "
            "only learn that constant; label more scenes, or scenes of both kinds"
        )
    return FewShotHead(task, head, net, result, model.embedding_size, fingerprint_of(model, fresh=True))


def _learn(
    net: torch.nn.Module,
    x: torch.Tensor,
    y: torch.Tensor,
    steps: int,
    batch: int,
    lr: float,
    seed: int,
    what: str,
    progress: bool,
) -> torch.nn.Module:
    """A head learned from features ``x`` and labels ``y``: a program picked, or ``steps`` AdamW updates."""
    if isinstance(net, ProgramHead):
        net.fit(x, y)
        return net.eval()
    torch.manual_seed(seed)
    opt = torch.optim.AdamW(net.parameters(), lr)
    rng = np.random.default_rng(seed)
    with bar(steps, what, progress, "step") as shown:
        for _ in range(steps):
            pick = torch.from_numpy(rng.integers(len(y), size=batch))
            loss = F.cross_entropy(net(x[pick]), y[pick])
            opt.zero_grad()
            loss.backward()
            opt.step()
            shown.update()
    return net.eval()


def from_scratch(
    model: SceneModel,
    task: Task,
    train: Path | str,
    test: Path | str,
    train_scenes: int = 200,
    test_scenes: int = 100,
    steps: int = 1000,
    batch: int = 8,
    lr: float = 1e-3,
    seed: int = 0,
    resamples: int = 1000,
    head: str = "slots",
    progress: bool = False,
) -> dict[str, Any]:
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
    sampler = UpdateBatchSampler(train_scenes, batch, steps, seed)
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
    result.update(
        task=task.name,
        method="from scratch",
        head=head,
        steps=steps,
        train_scenes=train_scenes,
        minutes=(time.perf_counter() - start) / 60,
    )
    return result


def markdown_rows(results: list[dict[str, Any]]) -> str:
    """A results table, one row per result; ``over label draws``: the test accuracy's range over the disjoint
    sets of labelled scenes (``few_shot``'s ``draws``), ``-`` for one."""
    lines = [
        "| task | method | head | train scenes | updates | accuracy [95%] | over label draws | "
        "positive / majority rate | minutes |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        rate = r.get("positive_rate", r.get("majority_rate"))
        head = f"{r['head']}: {r['program']}" if r.get("program") else r["head"]
        d = r.get("draws")
        spread = f"{d['min']:.3f} to {d['max']:.3f} ({d['count']})" if d else "-"
        lines.append(
            f"| {r['task']} | {r['method']} | {head} | {r['train_scenes']} | {r['steps']} | "
            f"{r['value']:.3f} [{r['low']:.3f}, {r['high']:.3f}] | {spread} | {rate:.2f} | "
            f"{r['minutes']:.1f} |"
        )
    return "\n".join(lines)
