"""Query streams: heads that answer questions about the scene from its embedding.

Every stream honours one contract, on an embedding ``emb`` (B, T, E) and a
batch of clip targets (``activescene.data.clips``):

- ``forward(emb, batch)`` -> dict of predictions for every step and object;
- ``loss(pred, batch, per_step=False)`` -> scalar, averaged over the valid queries
  of all steps, or (B, T) per clip and step (the rewards of active vision);
- ``score(pred, batch)`` -> (numerator, denominator) per scene at the last
  step, so a metric is ``sum(num) / sum(den)`` over scenes (and bootstrap
  intervals resample scenes).

Queries are one-hot colour (7) + one-hot shape (5) for class queries, the
ego-frame position (3) for position queries, and the normalised pixel
(u / W, v / H) for pixel queries. Every object of the scene is queried at
every step (padding masked out), which costs little next to the encoder and
removes the sampling noise of the original's few random queries.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from scipy.optimize import linear_sum_assignment
from torch import nn

from activescene.models.config import ModelConfig
from activescene.models.matching import match_closest_first, match_hungarian, success_rate
from activescene.models.registry import register_stream
from activescene.scene.world import COLORS

NC = len(COLORS)
"""Colours every class head names (the seven of every world); the shapes are the model's world's
(``ModelConfig.num_shapes``, a stream's ``ns``)."""


def class_query(batch: dict[str, torch.Tensor], steps: int, shapes: int) -> torch.Tensor:
    """(B, T, N, 7 + shapes) one-hot colour and shape of every object slot."""
    q = torch.cat([F.one_hot(batch["color"], NC), F.one_hot(batch["shape"], shapes)], -1).float()
    return q[:, None].expand(-1, steps, -1, -1)


def cross_entropy(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Unreduced cross-entropy of logits (..., C) against class indices (...)."""
    return F.cross_entropy(logits.flatten(0, -2), target.flatten(), reduction="none").view(target.shape)


def masked_mean(values: torch.Tensor, mask: torch.Tensor, per_step: bool = False) -> torch.Tensor:
    """Mean of ``values`` where ``mask``; with ``per_step``, over the last axis only, (B, T, N) -> (B, T)."""
    mask = mask.to(values.dtype)
    if per_step:
        return (values * mask).sum(-1) / mask.sum(-1).clamp_min(1.0)
    return (values * mask).sum() / mask.sum().clamp_min(1.0)


def fourier_features(x: torch.Tensor, frequencies: int, base: float) -> torch.Tensor:
    """[x, sin(2^k base x), cos(2^k base x)] for k < frequencies: lets an MLP resolve fine positions."""
    if frequencies == 0:
        return x
    scales = base * 2.0 ** torch.arange(frequencies, device=x.device, dtype=x.dtype)
    angles = (x[..., None] * scales).flatten(-2)
    return torch.cat([x, angles.sin(), angles.cos()], -1)


class QueryHead(nn.Module):
    """MLP on an embedding (B, T, E) and queries (B, T, N, q).

    The first layer combines the projected embedding e and query g as
    ``e + g + e * gate(query)`` (FiLM-style): a multiplicative term lets the
    query select what to read out of the embedding, which a sum alone learns
    slowly. Continuous queries pass through Fourier features first.
    """

    def __init__(self, embedding: int, query: int, hidden: int, out: int, frequencies: int = 0, base: float = 1.0):
        super().__init__()
        self.frequencies, self.base = frequencies, base
        size = query * (1 + 2 * frequencies)
        self.from_embedding = nn.Linear(embedding, hidden)
        self.from_query = nn.Linear(size, hidden, bias=False)
        self.gate = nn.Linear(size, hidden)
        self.rest = nn.Sequential(
            nn.LeakyReLU(0.1), nn.Linear(hidden, hidden), nn.LeakyReLU(0.1), nn.Linear(hidden, out)
        )

    def forward(self, emb: torch.Tensor, query: torch.Tensor) -> torch.Tensor:
        """emb (B, T, E), query (B, T, N, q) -> (B, T, N, out)."""
        q = fourier_features(query, self.frequencies, self.base)
        e = self.from_embedding(emb)[:, :, None]
        return self.rest(e + self.from_query(q) + e * self.gate(q))


class Stream(nn.Module):
    """A question the embedding answers. Every stream says how its metric is shown and read: ``label`` (the
    tables' name of its metric), ``higher_is_better`` (false for an error, ``class_to_position``'s metres) and
    ``extra_labels`` (the names of the further metrics its ``extra_scores`` give, if any; their direction is the
    stream's unless ``extra_higher_is_better`` says otherwise)."""

    name = "stream"
    label = "stream"
    higher_is_better = True
    extra_labels: dict[str, str] = {}

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        self.ns = config.num_shapes  # the shapes its class answers and queries name (the model's world)


def same_class(batch) -> torch.Tensor:
    """(B, N, N) True where objects i and j of a scene are both real and of one class (the diagonal for every
    real object): a class query asks about every object of its class (docs/world.md, "Duplicates")."""
    cls = batch["shape"] * NC + batch["color"]
    valid = batch["valid"]
    return (cls[:, :, None] == cls[:, None, :]) & valid[:, :, None] & valid[:, None, :]


def unique_class(batch) -> torch.Tensor:
    """(B, N) True for the real objects whose class is theirs alone in the scene: the ones stacking and
    neighbour class are asked about (for a repeated class the answer would be two objects')."""
    return batch["valid"] & (same_class(batch).sum(-1) == 1)


def nearest_of_class(position: torch.Tensor, batch) -> torch.Tensor:
    """(B, T, N) distance from each object's class query answer ``position`` (B, T, N, 3) to the nearest object
    of that class at each step: the object's own distance where its class is unique."""
    dist = (position[:, :, :, None] - batch["position"][:, :, None]).norm(dim=-1)  # (B, T, N, N)
    return dist.masked_fill(~same_class(batch)[:, None], float("inf")).amin(-1).nan_to_num(posinf=0.0)


def _class_accuracy(color_logits, shape_logits, color, shape, mask):
    hit = (color_logits.argmax(-1) == color) & (shape_logits.argmax(-1) == shape) & mask
    return hit.sum(-1).float(), mask.sum(-1).float()


@register_stream("class_to_position")
class ClassToPosition(Stream):
    """Class query -> ego xyz of the object's reference point; loss: Euclidean distance (to the nearest object of
    the class, where a scene holds it more than once)."""

    label = "class -> position L2 (m)"
    higher_is_better = False

    def __init__(self, config: ModelConfig) -> None:
        super().__init__(config)
        self.head = QueryHead(config.embedding, NC + self.ns, config.head_hidden, 3)

    def forward(self, emb, batch):
        return {"position": self.head(emb, class_query(batch, emb.shape[1], self.ns))}

    def loss(self, pred, batch, per_step=False):
        dist = nearest_of_class(pred["position"], batch)
        return masked_mean(dist, batch["valid"][:, None].expand_as(dist), per_step)

    def score(self, pred, batch):
        dist = nearest_of_class(pred["position"], batch)[:, -1]
        mask = batch["valid"]
        return (dist * mask).sum(-1), mask.sum(-1).float()


class _ToClass(Stream):
    query_size = 3
    query_base = 1.0  # radians per query unit at the lowest Fourier frequency

    def __init__(self, config: ModelConfig) -> None:
        super().__init__(config)
        self.head = QueryHead(
            config.embedding,
            self.query_size,
            config.head_hidden,
            NC + self.ns,
            config.query_frequencies,
            self.query_base,
        )

    def query(self, batch):
        raise NotImplementedError

    def mask(self, batch):
        raise NotImplementedError

    def forward(self, emb, batch):
        out = self.head(emb, self.query(batch))
        return {"color": out[..., :NC], "shape": out[..., NC:]}

    def loss(self, pred, batch, per_step=False):
        T = pred["color"].shape[1]
        ce = cross_entropy(pred["color"], batch["color"][:, None].expand(-1, T, -1))
        ce = ce + cross_entropy(pred["shape"], batch["shape"][:, None].expand(-1, T, -1))
        return masked_mean(ce, self.mask(batch), per_step)

    def score(self, pred, batch):
        return _class_accuracy(
            pred["color"][:, -1], pred["shape"][:, -1], batch["color"], batch["shape"], self.mask(batch)[:, -1]
        )


@register_stream("position_to_class")
class PositionToClass(_ToClass):
    """Ego xyz -> colour and shape of the object there; loss: CE + CE."""

    label = "position -> class"
    extra_labels = {
        "position_to_class/in_view": "position -> class, objects in the last view",
        "position_to_class/hidden": "position -> class, objects hidden at the last frame",
    }

    query_size = 3
    query_base = 1.0  # metres: the room spans a few radians at the lowest frequency

    def query(self, batch):
        return batch["position"]

    def mask(self, batch):
        return batch["valid"][:, None].expand(-1, batch["position"].shape[1], -1)

    def extra_scores(self, pred, batch) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """The same accuracy for the objects in view at the last frame and for those hidden from it (out of
        the view or behind the obstacle): the hidden ones can only be answered from memory."""
        seen = batch["pixel_valid"][:, -1]
        mask = self.mask(batch)[:, -1]
        color, shape = pred["color"][:, -1], pred["shape"][:, -1]
        return {
            f"{self.name}/in_view": _class_accuracy(color, shape, batch["color"], batch["shape"], mask & seen),
            f"{self.name}/hidden": _class_accuracy(color, shape, batch["color"], batch["shape"], mask & ~seen),
        }


@register_stream("pixel_to_class")
class PixelToClass(_ToClass):
    """A pixel (u, v) of the object in the current view -> its colour and shape; loss: CE + CE."""

    label = "pixel -> class"

    query_size = 2
    query_base = 3.14159  # (u, v) in [0, 1]: half a period across the image at the lowest frequency

    def query(self, batch):
        return batch["pixel"]

    def mask(self, batch):
        return batch["pixel_valid"] & batch["valid"][:, None]


@register_stream("stacking")
class Stacking(Stream):
    """Class query -> {alone, has an object below, has an object above}; loss: CE."""

    label = "stacking"

    def __init__(self, config: ModelConfig) -> None:
        super().__init__(config)
        self.head = QueryHead(config.embedding, NC + self.ns, config.head_hidden, 3)

    def forward(self, emb, batch):
        return {"stack": self.head(emb, class_query(batch, emb.shape[1], self.ns))}

    def loss(self, pred, batch, per_step=False):
        T = pred["stack"].shape[1]
        ce = cross_entropy(pred["stack"], batch["stack"][:, None].expand(-1, T, -1))
        return masked_mean(ce, unique_class(batch)[:, None].expand_as(ce), per_step)

    def score(self, pred, batch):
        asked = unique_class(batch)
        hit = (pred["stack"][:, -1].argmax(-1) == batch["stack"]) & asked
        return hit.sum(-1).float(), asked.sum(-1).float()


@register_stream("neighbour_class")
class NeighbourClass(Stream):
    """Class query -> colour (7 + none) and shape (5 + none) of the object directly above or below."""

    label = "neighbour class"

    def __init__(self, config: ModelConfig) -> None:
        super().__init__(config)
        self.head = QueryHead(config.embedding, NC + self.ns, config.head_hidden, NC + 1 + self.ns + 1)

    def forward(self, emb, batch):
        out = self.head(emb, class_query(batch, emb.shape[1], self.ns))
        return {"color": out[..., : NC + 1], "shape": out[..., NC + 1 :]}

    def loss(self, pred, batch, per_step=False):
        T = pred["color"].shape[1]
        ce = cross_entropy(pred["color"], batch["neighbour_color"][:, None].expand(-1, T, -1))
        ce = ce + cross_entropy(pred["shape"], batch["neighbour_shape"][:, None].expand(-1, T, -1))
        return masked_mean(ce, unique_class(batch)[:, None].expand_as(ce), per_step)

    def score(self, pred, batch):
        return _class_accuracy(
            pred["color"][:, -1],
            pred["shape"][:, -1],
            batch["neighbour_color"],
            batch["neighbour_shape"],
            unique_class(batch),
        )


@register_stream("enumerate")
class Enumerate(Stream):
    """Recurrent decoder: (has-more, colour, shape, ego xyz) per object until has-more < 0.5.

    Its input at each step is the embedding and its own previous output, so it
    knows what it has listed. Training pairs the first n outputs with the n
    true objects (Hungarian by default, or closest first) on position distance
    plus ``match_class_weight`` x (1 - p(colour) p(shape)); has-more is trained
    to 1 for those n steps and 0 at step n + 1.
    """

    label = "enumerate (success rate)"
    extra_labels = {"enumerate/instance_l2": "listed instances, L2 to their own (m)"}
    extra_higher_is_better = {"enumerate/instance_l2": False}  # a distance, where the stream's own is a share

    def __init__(self, config: ModelConfig) -> None:
        super().__init__(config)
        h = config.head_hidden
        self.start = nn.Linear(config.embedding, 2 * h)
        self.cell = nn.LSTMCell(config.embedding + NC + self.ns + 3, h)
        self.out = nn.Linear(h, 1 + NC + self.ns + 3)
        self.match = match_hungarian if config.matching == "hungarian" else match_closest_first

    def unroll(self, emb: torch.Tensor, steps: int) -> dict[str, torch.Tensor]:
        """emb (R, E) -> predictions (R, steps, ...)."""
        h, c = torch.tanh(self.start(emb)).chunk(2, -1)
        prev = emb.new_zeros(emb.shape[0], NC + self.ns + 3)
        outs = []
        for _ in range(steps):
            h, c = self.cell(torch.cat([emb, prev], -1), (h, c))
            o = self.out(h)
            outs.append(o)
            prev = torch.cat([o[:, 1 : 1 + NC].softmax(-1), o[:, 1 + NC : 1 + NC + self.ns].softmax(-1), o[:, -3:]], -1)
        o = torch.stack(outs, 1)
        return {
            "more": o[..., 0],
            "color": o[..., 1 : 1 + NC],
            "shape": o[..., 1 + NC : 1 + NC + self.ns],
            "position": o[..., -3:],
        }

    def forward(self, emb, batch):
        steps = int(batch["valid"].sum(-1).max()) + 1 if self.training else self.config.enumerate_cap
        return self.slots(emb, steps)

    def slots(self, emb: torch.Tensor, steps: int | None = None) -> dict[str, torch.Tensor]:
        """Every output slot (B, T, steps, ...), ``enumerate_cap`` of them unless told, in training as in
        evaluation (the few-shot heads read them)."""
        B, T, E = emb.shape
        pred = self.unroll(emb.reshape(B * T, E), steps or self.config.enumerate_cap)
        return {k: v.reshape(B, T, *v.shape[1:]) for k, v in pred.items()}

    def loss(self, pred, batch, per_step=False):
        B, T, K = pred["more"].shape
        n = batch["valid"].sum(-1)  # (B,)
        N = batch["valid"].shape[1]
        # Pairing on detached predictions, on the CPU (SciPy); the loss then flows through the pairs.
        with torch.no_grad():
            dist = (pred["position"][:, :, :N, None] - batch["position"][:, :, None]).norm(dim=-1)  # (B,T,K',N)
            pc = pred["color"][:, :, :N].softmax(-1)
            ps = pred["shape"][:, :, :N].softmax(-1)
            color_idx = batch["color"][:, None, None].expand(-1, T, pc.shape[2], -1)
            shape_idx = batch["shape"][:, None, None].expand(-1, T, ps.shape[2], -1)
            p = pc.gather(-1, color_idx) * ps.gather(-1, shape_idx)
            cost = (dist + self.config.match_class_weight * (1 - p)).float().cpu().numpy()
        perm = np.zeros((B, T, N), np.int64)
        for b in range(B):
            nb = int(n[b])
            for t in range(T):
                perm[b, t, :nb] = self.match(cost[b, t, :nb, :nb])
        perm = torch.from_numpy(perm).to(pred["more"].device)
        slot = torch.arange(N, device=perm.device)
        matched = (slot[None, None] < n[:, None, None]).expand(-1, T, -1)  # (B, T, N) predictions with a partner
        color = batch["color"][:, None].expand(-1, T, -1).gather(-1, perm)
        shape = batch["shape"][:, None].expand(-1, T, -1).gather(-1, perm)
        position = batch["position"].gather(2, perm[..., None].expand(-1, -1, -1, 3))
        k = min(K, N)
        ce = cross_entropy(pred["color"][:, :, :k], color[:, :, :k])
        ce = ce + cross_entropy(pred["shape"][:, :, :k], shape[:, :, :k])
        l2 = (pred["position"][:, :, :k] - position[:, :, :k]).norm(dim=-1)
        steps = torch.arange(K, device=n.device)
        more_target = (steps[None] < n[:, None]).float()[:, None].expand(-1, T, -1)
        more_mask = (steps[None, None] <= n[:, None, None]).expand(-1, T, -1)
        bce = F.binary_cross_entropy_with_logits(pred["more"], more_target, reduction="none")
        return masked_mean(ce + l2, matched[:, :, :k], per_step) + masked_mean(bce, more_mask, per_step)

    def listed(self, pred, step: int = -1, threshold: float | None = None) -> list[list[int]]:
        """Class ids listed at ``step`` of each clip, up to the first has-more below ``threshold`` (default
        ``model.list_threshold``, the thesis's 0.5)."""
        threshold = self.config.list_threshold if threshold is None else threshold
        more = pred["more"][:, step].sigmoid() >= threshold  # (B, K)
        count = torch.cumprod(more.int(), dim=-1).sum(-1)
        classes = pred["shape"][:, step].argmax(-1) * NC + pred["color"][:, step].argmax(-1)
        return [classes[b, : int(count[b])].tolist() for b in range(len(count))]

    def success_rates(self, pred, batch, step: int = -1, threshold: float | None = None) -> torch.Tensor:
        """(B,) docs/evaluation.md success rate of the objects listed at ``step`` (``threshold``: as ``listed``)."""
        truth = (batch["shape"] * NC + batch["color"]).tolist()
        valid = batch["valid"].tolist()
        rates = [
            success_rate(listed, [c for c, v in zip(truth[b], valid[b], strict=True) if v])
            for b, listed in enumerate(self.listed(pred, step, threshold))
        ]
        return torch.tensor(rates, dtype=torch.float32)

    def score(self, pred, batch):
        rates = self.success_rates(pred, batch)
        return rates, torch.ones_like(rates)

    def extra_scores(self, pred, batch) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """Where the listing puts each instance (class -> position set-matched over the listing, which a class
        held two or three times needs: docs/world.md, "Duplicates"): per class of the scene, its listed instances
        and its true ones are paired by Hungarian matching on distance (ego frame, the last step); the metric is
        the mean distance of the pairs, sum and count per scene. A listing that misses or repeats an object is
        the success rate's to count; with every class once it is each listed class's distance to its object."""
        listed = self.listed(pred)
        place = pred["position"][:, -1].detach().float().cpu().numpy()
        truth = (batch["shape"] * NC + batch["color"]).cpu().numpy()
        where = batch["position"][:, -1].float().cpu().numpy()
        valid = batch["valid"].cpu().numpy()
        total, pairs = np.zeros(len(listed)), np.zeros(len(listed))
        for b, classes in enumerate(listed):
            classes = np.asarray(classes, dtype=np.int64)
            for c in set(classes.tolist()) & set(truth[b][valid[b]].tolist()):
                mine = place[b, : len(classes)][classes == c]
                theirs = where[b][valid[b] & (truth[b] == c)]
                cost = np.linalg.norm(mine[:, None] - theirs[None], axis=-1)
                rows, cols = linear_sum_assignment(cost)
                total[b] += cost[rows, cols].sum()
                pairs[b] += len(rows)
        return {f"{self.name}/instance_l2": (torch.from_numpy(total).float(), torch.from_numpy(pairs).float())}


class QValues(nn.Module):
    """Active vision: the expected discounted gain in certainty of each of the 7 moves, from the embedding."""

    def __init__(self, config: ModelConfig, embedding: int, actions: int = 7) -> None:
        super().__init__()
        self.detach = config.q_detach_embedding
        h = config.head_hidden
        self.net = nn.Sequential(
            nn.Linear(embedding, h), nn.LeakyReLU(0.1), nn.Linear(h, h), nn.LeakyReLU(0.1), nn.Linear(h, actions)
        )

    def forward(self, emb: torch.Tensor) -> torch.Tensor:
        return self.net(emb.detach() if self.detach else emb)
