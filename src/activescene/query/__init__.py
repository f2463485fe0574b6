"""Ask the scene: symbolic questions about a scene, answered from a trained model's embedding.

The thesis's section 3.7 in code: a program perceives frames one at a time and
then asks the network about the scene in symbols::

    import activescene

    model = activescene.load_model("cpu-small")        # a bundled model, or any run folder
    scene = model.observe()
    for rgb, depth in frames:                          # (H, W, 3) uint8 and (H, W) float32 metres
        scene.perceive(rgb, depth)
    for obj in scene.objects():                        # every object the model lists
        print(obj.colour, obj.shape, obj.position, obj.confidence)
    scene.class_at((0.1, 1.3, 0.0))                    # what stands at this ego-frame point
    scene.position_of("cone", "red")                   # where the red cone is
    scene.below(obj), scene.above(obj)                 # what it stands on, what stands on it

Every answer is in the ego frame of the latest view (x right, y forward, z up,
metres; docs/world.md) and is a plain frozen dataclass, so a program can filter
and sort them. Each comes from one of the model's streams (docs/models.md):
``objects`` from ``enumerate``, ``class_at`` from ``position_to_class``,
``pixel_class`` from ``pixel_to_class``, ``position_of`` from
``class_to_position``, ``above`` / ``below`` from ``stacking`` and
``neighbour_class``. Confidences are the model's own probabilities: colour
times shape for a class, has-more for a listed object, the probability of the
stacking answer for a neighbour. The answers' types and the listing rule live in ``query.answers``.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

from activescene.devices import resolve_device
from activescene.errors import ConfigError
from activescene.models.io import bundled_path, load
from activescene.query.answers import ClassAnswer, SceneObject, ego_to_room, listing
from activescene.query.scene import Model, Scene

__all__ = [
    "BUNDLED",
    "ClassAnswer",
    "Model",
    "Scene",
    "SceneObject",
    "ego_to_room",
    "listing",
    "load_model",
    "provenance",
]

BUNDLED = "cpu-small"
"""Names of the models shipped inside the package (``activescene/models/bundled/NAME``)."""


def load_model(name_or_run: str | Path, device: str | torch.device = "cpu") -> Model:
    """A bundled model by name (``"cpu-small"``) or any run or model folder, verified, in eval mode
    (``activescene.models.io.load``, the one loader, wrapped for questions).

    ``device``: ``"cpu"`` (default, also ``"cpu:0"``), ``"cuda"``, ``"cuda:N"``, ``"mps"``, ``"auto"`` (CUDA
    when present, else MPS, else the CPU) or a ``torch.device``. A malformed name or a device this machine
    lacks is refused with a one-line ``ConfigError`` naming it, before any weights are read; so are weights
    without their ``checksums.json``.
    """
    if not isinstance(name_or_run, str | Path):
        raise ConfigError(f"load_model: expected a bundled model's name or a folder, got {name_or_run!r:.60}")
    device = resolve_device(device)
    loaded = load(name_or_run, device)
    return Model(loaded.model, str(name_or_run), loaded.step, device)


def provenance(name: str = BUNDLED) -> dict:
    """What a bundled model is: the commit and command that trained it, and its evaluation."""
    return json.loads((bundled_path(name) / "provenance.json").read_text())
