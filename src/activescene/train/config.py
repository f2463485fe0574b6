"""Configuration of a training run: the model, the data and the optimisation."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from activescene.config import from_dict, read_config_file, to_dict
from activescene.data.clips import TRAJECTORIES
from activescene.errors import ConfigError
from activescene.models.config import ModelConfig


@dataclass(frozen=True)
class TrainConfig:
    train_data: tuple[str, ...] = ("data/clear/train", "data/occluded/train")
    """Dataset folders to train on (scenes are drawn uniformly from all of them)."""
    val_data: tuple[str, ...] = ()
    """Held-out folders scored every ``val_every`` steps with the evaluation protocol."""
    val_scenes: int = 200
    """Scenes per validation folder (the first ones, fixed)."""
    val_every: int = 500
    clip_length: int = 9
    """Frames per training clip (the original's 9)."""
    steps_between_views: tuple[int, ...] = (-5, -2, -1, 0, 1, 2, 5)
    """Moves a training trajectory draws from, uniformly."""
    trajectory: str = "walk"
    """``walk``: each move keeps its sign, so clips wander back and forth (the thesis's). ``sweep``: one
    sign per clip, so each clip circles one way like the evaluation's +2 clip and shows the memory
    objects it saw before they went out of view (``activescene.data.clips.trajectory``, README)."""
    batch_size: int = 32
    """Clips per step, summed over all ranks."""
    steps: int = 10000
    """Optimizer updates."""
    optimizer: str = "adamw"
    """``adamw`` or ``rmsprop`` (the original: RMSprop, lr 1e-5)."""
    lr: float = 3e-4
    weight_decay: float = 0.01
    warmup_steps: int = 200
    schedule: str = "cosine"
    """Learning-rate schedule after warm-up: ``cosine`` (to 5% of lr) or ``constant``."""
    grad_clip: float = 1.0
    """Clip the gradient norm to this (0: off)."""
    amp: bool = True
    """bfloat16 autocast on a GPU (ignored on the CPU)."""
    seed: int = 0
    num_workers: int = 2
    """DataLoader worker processes per rank (0: load in the training process)."""
    log_every: int = 20
    checkpoint_every: int = 500
    device: str = "auto"
    """``auto`` (CUDA when present), ``cpu`` or ``cuda``."""
    threads: int = 0
    """torch CPU threads per process (0: torch's default)."""
    init_from: str = ""
    """Start from the weights of this run folder (missing heads, e.g. a new Q stream, start fresh)."""
    active: bool = False
    """Active vision (docs/active.md): episodes chosen epsilon-greedily by the Q stream (needs model.q_values),
    supervised losses on every frame, and the Q stream regressed on Monte-Carlo returns."""
    episode_frames: int = 14
    gamma: float = 0.99
    epsilon_start: float = 1.0
    epsilon_decay: float = 0.9999
    """Exploration is multiplied by this after every episode."""
    epsilon_floor: float = 0.01
    q_weight: float = 1.0
    """Weight of the Q loss in the total."""

    def validate(self) -> None:
        if self.optimizer not in ("adamw", "rmsprop"):
            raise ConfigError(f"train.optimizer: expected adamw or rmsprop, got {self.optimizer!r}")
        if self.schedule not in ("cosine", "constant"):
            raise ConfigError(f"train.schedule: expected cosine or constant, got {self.schedule!r}")
        if self.trajectory not in TRAJECTORIES:
            raise ConfigError(f"train.trajectory: expected {' or '.join(TRAJECTORIES)}, got {self.trajectory!r}")
        if self.device not in ("auto", "cpu", "cuda"):
            raise ConfigError(f"train.device: expected auto, cpu or cuda, got {self.device!r}")
        for name in ("batch_size", "steps", "clip_length", "log_every", "checkpoint_every", "val_every"):
            if getattr(self, name) < 1:
                raise ConfigError(f"train.{name}: must be at least 1, got {getattr(self, name)}")
        if not self.train_data:
            raise ConfigError("train.train_data: name at least one dataset folder")
        if self.episode_frames < 2:
            raise ConfigError(f"train.episode_frames: need at least 2, got {self.episode_frames}")


@dataclass(frozen=True)
class RunConfig:
    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def validate(self) -> None:
        self.model.validate()
        self.train.validate()
        if self.train.active and not self.model.q_values:
            raise ConfigError("train.active needs the Q stream: set model.q_values: true")


def apply_override(data: dict[str, Any], override: str) -> None:
    """Apply ``a.b=value`` (value parsed as YAML) to a nested dict in place."""
    if "=" not in override:
        raise ConfigError(f"override {override!r}: expected key=value, e.g. train.steps=100")
    key, raw = override.split("=", 1)
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError as exc:
        raise ConfigError(f"override {override!r}: the value is not valid YAML ({' '.join(str(exc).split())})") from exc
    *parents, leaf = key.strip().split(".")
    node = data
    for part in parents:
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ConfigError(f"override {override!r}: {part} is not a section")
    node[leaf] = value


def load_run_config(path: Path | str | None, overrides: list[str] = ()) -> RunConfig:
    """Defaults, then the YAML/JSON file, then ``key=value`` overrides."""
    data: dict[str, Any] = read_config_file(path) if path is not None else {}
    for override in overrides:
        apply_override(data, override)
    try:
        return from_dict(RunConfig, data)
    except ConfigError as exc:
        raise ConfigError(f"{path or 'config'}: {exc}") from exc


def dump_run_config(config: RunConfig) -> dict[str, Any]:
    return to_dict(config)
