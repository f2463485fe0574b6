"""Few-shot heads: what each kind reads of the frozen embedding (``HEADS``) and the heads themselves: ``slots``
(a linear layer on what ``enumerate`` lists), ``cells`` (on the decoded map) and ``program`` (a one-line program
over the listing, picked rather than fitted, for few labels)."""

from __future__ import annotations

from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import nn

from activescene.errors import ConfigError
from activescene.models.model import SceneModel
from activescene.models.streams import NC
from activescene.scene.world import COLORS, OBJECT_SIZE, THESIS


def slot_features(model: SceneModel, emb: torch.Tensor) -> torch.Tensor:
    """What the ``enumerate`` stream lists of embeddings (B, E), one row per slot (B, K, 2 + NC + S + NC * S, S the
    model's shapes):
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
        shapes = model.config.num_shapes
        per_slot = NC + shapes + NC * shapes + 1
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
            self.mlp = nn.Sequential(
                nn.Linear(model.embedding_size, hidden), nn.LeakyReLU(0.1), nn.Linear(hidden, classes)
            )

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        if not self.on_map:
            return self.mlp(features)
        cells = self.cells(features).flatten(2)
        return self.out(torch.cat([cells.amax(-1), cells.mean(-1)], -1))


PROGRAM_THRESHOLDS = (0.5, 0.3, 0.4, 0.2, 0.6)
"""Has-more thresholds a program may list at: the thesis's 0.5 first (ties go to the earlier one)."""

MCNEMAR_ALPHA = 0.05
"""How sure the labels must be before a program head lists at another threshold than the model's."""


def mcnemar_p(better: int, worse: int) -> float:
    """The exact (binomial) two-sided McNemar p-value of ``better`` against ``worse`` discordant scenes."""
    from scipy.stats import binomtest

    n = better + worse
    return 1.0 if n == 0 else float(binomtest(better, n, 0.5).pvalue)


def _programs(classes: int, colours: int = NC, shapes: int = THESIS.num_shapes) -> list[tuple[float, str, int, str]]:
    """The program library, simplest first: (threshold, what it counts, which one, output). First the constant
    answers (``const``: always label ``which``), then ``what``: ``all`` listed objects, those ``on`` another, of
    one ``colour``, ``shape`` or ``class``; ``output``: ``count`` (the number, capped at the last label) or
    ``none`` (1 when there is none)."""
    constants = [(0.5, "const", c, "const") for c in range(classes)]
    whats = [("all", 0), ("on", 0)] + [("colour", i) for i in range(colours)] + [("shape", j) for j in range(shapes)]
    whats += [("class", k) for k in range(colours * shapes)]
    return constants + [
        (t, what, which, out) for t in PROGRAM_THRESHOLDS for what, which in whats for out in ("count", "none")
    ]


class ProgramHead(nn.Module):
    """The few-label head: a one-line program over what ``enumerate`` lists (``slot_features``), picked from a
    library (``_programs``: how many listed objects, how many on another, of a colour, a shape or a class, or
    whether there is none, at a listing threshold) as the one that labels the training scenes best, the simplest
    on a tie. Nothing is fitted by gradient, so 20 labels choose among 500 or so programs instead of training
    a hundred weights; ``describe`` says which one was picked ("the number of listed red objects").

    The listing threshold is the model's own (``model.list_threshold``, chosen on val by ``activescene
    calibrate``; the nearest of ``PROGRAM_THRESHOLDS``) unless the labels clearly prefer another: the best
    program at another threshold is taken only when it is right on more training scenes where the two disagree
    and an exact McNemar test calls the difference significant (``MCNEMAR_ALPHA``). With 20 labels a tie or a
    lead of one or two scenes is chance, and a threshold picked on it is a coin toss (``choice_note`` says which
    way the rule went)."""

    def __init__(self, model: SceneModel | None, classes: int) -> None:
        super().__init__()
        self.classes = classes
        self.shape_names = (THESIS if model is None else model.config.world).shape_names
        self.library = _programs(classes, shapes=len(self.shape_names))
        own = 0.5 if model is None else float(model.config.list_threshold)  # None: the thesis's 0.5
        self.model_threshold = min(PROGRAM_THRESHOLDS, key=lambda t: (abs(t - own), PROGRAM_THRESHOLDS.index(t)))
        self.choice_note = ""
        self.register_buffer("choice", torch.tensor(0))

    def run(self, features: torch.Tensor, program: tuple[float, str, int, str]) -> torch.Tensor:
        """(B,) labels of one program on slot features (B, K, F)."""
        t, what, which, out = program
        if what == "const":
            return torch.full(features.shape[:-2], which, dtype=torch.long, device=features.device)
        listed = features[..., 0].sigmoid() >= t
        listed = torch.cumprod(listed.int(), -1).bool()  # a listing stops at the first slot below the threshold
        ns = len(self.shape_names)
        colour, shape = features[..., 1 : 1 + NC].argmax(-1), features[..., 1 + NC : 1 + NC + ns].argmax(-1)
        keep = {
            "all": listed,
            "on": listed & (features[..., -1] > 0.5),
            "colour": listed & (colour == which),
            "shape": listed & (shape == which),
            "class": listed & (shape * NC + colour == which),
        }[what]
        count = keep.sum(-1)
        return (count == 0).long() if out == "none" else count.clamp(max=self.classes - 1)

    def fit(self, features: torch.Tensor, labels: torch.Tensor) -> float:
        """Pick the program (the class docstring's rule); returns its accuracy on the training scenes."""
        hits = torch.stack([self.run(features, p) == labels for p in self.library])  # (programs, scenes)
        scores = hits.float().mean(1)
        own = torch.tensor([p[0] == self.model_threshold or p[1] == "const" for p in self.library])
        mine = int(torch.where(own, scores, torch.full_like(scores, -1.0)).argmax())  # the first maximum: simplest
        best = int(scores.argmax())
        choice, note = mine, f"the model's listing threshold {self.model_threshold}"
        if scores[best] > scores[mine]:
            better, worse = int((hits[best] & ~hits[mine]).sum()), int((hits[mine] & ~hits[best]).sum())
            p = mcnemar_p(better, worse)
            other = self.library[best][0]
            if p < MCNEMAR_ALPHA:
                choice = best
                note = f"threshold {other}, which the labels clearly prefer to the model's {self.model_threshold}"
            else:
                note += f"; {other} was not clearly better"
            note += f" ({better} training scenes right against {worse} where they differ, McNemar p={p:.3f})"
        self.choice_note = note
        self.choice.fill_(choice)
        return float(scores[choice])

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
            noun = f"{self.shape_names[which]}s"
        elif what == "class":  # class index = shape * 7 + colour
            noun = f"{COLORS[which % NC]} {self.shape_names[which // NC]}s"
        else:
            noun = {"all": "objects", "on": "objects on another"}[what]
        said = f"the number of listed {noun}" if out == "count" else f"whether the listing has no {noun}"
        return f"{said} (listing threshold {t})"


HEADS = {
    "slots": (slot_features, SlotHead),
    "cells": (cell_features, CellHead),
    "program": (slot_features, ProgramHead),
}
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
