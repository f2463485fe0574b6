"""The query API's answers: plain frozen dataclasses (``ClassAnswer``, ``SceneObject``), the enumerate stream's
listing at a threshold (``listing``, which the batched environments read too) and the ego-to-room transform of a
view's true pose."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from activescene.scene.world import COLORS, World


def ego_to_room(base_to_world: np.ndarray, position) -> np.ndarray:
    """A point (x, y, z) in a view's ego frame to the room frame, with that view's true ``base_to_world``
    (4 x 4, the scene JSON's ``views[i].base_to_world``); ``Scene.to_room`` does it from the model's own pose
    estimate instead."""
    base = np.asarray(base_to_world, dtype=np.float64)
    return base[:3, :3] @ np.asarray(position, dtype=np.float64) + base[:3, 3]


@dataclass(frozen=True)
class ClassAnswer:
    """A class the model names: ``shape`` and ``colour`` as the dataset spells them, ``class_index``
    (shape_index * 7 + colour_index) and ``confidence`` (p(colour) * p(shape))."""

    shape: str
    colour: str
    class_index: int
    confidence: float


@dataclass(frozen=True)
class SceneObject:
    """An object of the scene: its class, its ``position`` (x, y, z) in metres in the ego frame of the latest view
    (the centre of its bottom face), the model's ``confidence`` in it, and ``yaw``: which way it faces in the ego
    frame (radians, the angle of its own x axis from the ego x axis), modulo its shape's symmetry, so within
    half a period of 0 (``world.YAW_SYMMETRY_DEG``); None for a cone or a cylinder, or from a model without the
    yaw stream."""

    shape: str
    colour: str
    class_index: int
    position: tuple[float, float, float]
    confidence: float
    yaw: float | None = None

    @property
    def name(self) -> str:
        return f"{self.colour} {self.shape.replace('_', ' ')}"


def top_classes(color_logits: torch.Tensor, shape_logits: torch.Tensor, k: int, world: World) -> list[ClassAnswer]:
    """The ``k`` most probable classes of ``world`` (the model's) by p(colour) * p(shape), most probable first."""
    pc, ps = color_logits[: len(COLORS)].softmax(-1), shape_logits[: world.num_shapes].softmax(-1)
    joint = (ps[:, None] * pc[None, :]).flatten()  # index shape * 7 + colour, the class index
    top = joint.topk(min(k, joint.numel()))
    out = []
    for p, i in zip(top.values.tolist(), top.indices.tolist(), strict=True):
        shape, colour = world.class_name(i)
        out.append(ClassAnswer(shape, colour, i, float(p)))
    return out


def listing(pred: dict[str, torch.Tensor], threshold: float) -> tuple[torch.Tensor, torch.Tensor]:
    """The enumerate stream's listing after the latest frame of each clip in a batch: ``pred`` its output for
    (N, T) embeddings -> the class index of each slot (N, K), by p(colour) * p(shape), and (N, K) True for
    the slots listed: the slots in order until the first whose has-more falls below ``threshold`` (the model's
    ``list_threshold``). ``Scene.objects`` and the batched environments read the listing through this."""
    pc = pred["color"][:, -1].softmax(-1)  # the enumerate stream names exactly the model's colours and shapes
    ps = pred["shape"][:, -1].softmax(-1)
    classes = (ps[..., :, None] * pc[..., None, :]).flatten(-2).argmax(-1)  # index shape * 7 + colour
    listed = torch.cumprod((pred["more"][:, -1].sigmoid() >= threshold).to(torch.int64), -1).bool()
    return classes, listed
