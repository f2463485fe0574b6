"""Configuration of a training run: the model, the data and the optimisation."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import yaml

from activescene.config import check_finite, from_dict, read_config_file, set_dotted, to_dict
from activescene.data.clips import ACTIONS, TRAJECTORIES
from activescene.data.sensor import parse_sensor
from activescene.devices import parse_device
from activescene.errors import ConfigError
from activescene.models.config import ModelConfig
from activescene.protocol import EPISODE_FRAMES


@dataclass(frozen=True)
class TrainConfig:
    RENAMED: ClassVar[dict[str, str]] = {
        "steps": "updates",
        "warmup_steps": "warmup_updates",
        "steps_between_views": "moves",
    }
    """Names of earlier versions, named in the error that refuses them (nothing is read under them)."""

    train_data: tuple[str, ...] = ("data/clear/train", "data/occluded/train")
    """Dataset folders to train on (scenes are drawn uniformly from all of them)."""
    val_data: tuple[str, ...] = ()
    """Held-out folders scored every ``val_every`` updates with the evaluation protocol."""
    val_scenes: int = 200
    """Scenes per validation folder (the first ones, fixed)."""
    val_every: int = 500
    """Updates between two scorings of the val parts (and after the last update)."""
    clip_length: int = 9
    """Frames per training clip (the original's 9)."""
    moves: tuple[int, ...] = ACTIONS
    """Moves (in views along the ring, between one frame and the next) a training trajectory draws from,
    uniformly."""
    trajectory: str = "walk"
    """``walk``: each move keeps its sign, so clips wander back and forth (the thesis's). ``sweep``: one
    sign per clip, so each clip circles one way like the evaluation's +2 clip and shows the memory
    objects it saw before they went out of view (``activescene.data.clips.trajectory``, README). ``lattice``:
    for lattice-rig data (the cluttered split), a robot's random walk on the lattice's moves (``moves`` unused)."""
    sensor_noise: str = "none"
    """The training clips seen through a depth camera's errors, as augmentation: ``none``, ``kinect``,
    ``kinect@LEVEL`` or ``kinect@LOW-HIGH`` (each clip's level drawn from the range; ``activescene.data.sensor``,
    docs/world.md); the val clips stay clean."""
    batch_size: int = 32
    """Clips per update, summed over all ranks."""
    updates: int = 10000
    """Optimizer updates (one batch each): the run's length; ``val_every``, ``log_every``, ``checkpoint_every``
    and ``warmup_updates`` count them too."""
    optimizer: str = "adamw"
    """``adamw`` or ``rmsprop`` (the original: RMSprop, lr 1e-5)."""
    lr: float = 3e-4
    """Peak learning rate, reached after ``warmup_updates``."""
    weight_decay: float = 0.01
    """Decoupled weight decay of AdamW (L2 of RMSprop)."""
    warmup_updates: int = 200
    """Updates of linear learning-rate warm-up from 0."""
    schedule: str = "cosine"
    """Learning-rate schedule after warm-up: ``cosine`` (to 5% of lr) or ``constant``."""
    grad_clip: float = 1.0
    """Clip the gradient norm to this (0: off)."""
    amp: bool = True
    """bfloat16 autocast on a GPU (ignored on the CPU)."""
    seed: int = 0
    """Seeds the weights' initialisation, the clips of every step and the exploration: the same seed and config
    train the same model on a CPU."""
    num_workers: int = 2
    """DataLoader worker processes per rank (0: load in the training process)."""
    log_every: int = 20
    """Updates between two lines of ``log.jsonl`` and TensorBoard scalars."""
    checkpoint_every: int = 500
    """Updates between two checkpoints (the last one is always saved); ``--resume`` starts from the newest."""
    device: str = "auto"
    """``auto`` (CUDA when present, else MPS, else the CPU), ``cpu``, ``cuda``, ``cuda:N`` (one process) or ``mps``
    (one process); whether this machine has it is checked when training starts."""
    threads: int = 0
    """torch CPU threads per process (0: torch's default)."""
    init_from: str = ""
    """Start from the weights of this run folder (missing heads, e.g. a new Q stream, start fresh)."""
    trainable: tuple[str, ...] = ()
    """Train only the parameters whose names start with one of these (e.g. ``streams.pixel_to_class.``: one
    stream fine-tuned on a frozen scene model, usually with ``init_from``); empty: every parameter (the Q
    stream's alone with ``q_target: rollout``)."""
    active: bool = False
    """Active vision (docs/active.md): episodes chosen epsilon-greedily by the Q stream (needs model.q_values),
    supervised losses on every frame, and the Q stream regressed on Monte-Carlo returns."""
    episode_frames: int = EPISODE_FRAMES
    """``train.active``: frames of each training episode (the start frame and its moves)."""
    gamma: float = 0.99
    """``train.active``: discount of the returns (Monte-Carlo) or of the frames of a rollout."""
    epsilon_start: float = 1.0
    """``train.active``: probability of a random move at the first episode."""
    epsilon_decay: float = 0.9999
    """Exploration is multiplied by this after every episode."""
    epsilon_floor: float = 0.01
    """``train.active``: the exploration never decays below this."""
    q_weight: float = 1.0
    """Weight of the Q loss in the total."""
    q_target: str = "monte_carlo"
    """What the Q stream is regressed on (``train.active``): ``monte_carlo``, the thesis's discounted return
    of the moves taken, trained jointly with the supervised streams; or ``rollout``, the scene model frozen and
    every move tried on the pre-rendered views, then continued by ``continuation`` for ``horizon`` frames in
    all, each Q value regressed on its own move's return (``activescene.train.objective.RolloutObjective``)."""
    reward: str = "loss"
    """``q_target: rollout``: what a frame brings, ``loss`` (the drop of the summed supervised loss, the
    thesis's), ``success`` (the gain in the enumerate stream's success rate, what evaluate-active scores) or
    ``soft_success`` (the same averaged over listing thresholds around the model's: an object whose confidence
    rises counts in part before it is listed, so the targets are less noisy)."""
    horizon: int = 4
    """``q_target: rollout``: frames of each move's rollout (1: the move's frame alone)."""
    continuation: str = "follow"
    """``q_target: rollout``: what continues each move's rollout: ``follow``, the largest move (5 views) in the
    direction of the first (forward after 0), a sweep either way; or a fixed ``static+K``."""
    target_frames: int = 4
    """``q_target: rollout``: frames of each episode (drawn at random) at which every move is rolled out."""
    episodes_per_scene: int = 1
    """``q_target: rollout``: episodes (from different starts) per scene of a batch; the scene's views are
    observed once for all of them."""

    def validate(self) -> None:
        if self.optimizer not in ("adamw", "rmsprop"):
            raise ConfigError(f"train.optimizer: expected adamw or rmsprop, got {self.optimizer!r}")
        if self.schedule not in ("cosine", "constant"):
            raise ConfigError(f"train.schedule: expected cosine or constant, got {self.schedule!r}")
        if self.trajectory not in TRAJECTORIES:
            raise ConfigError(f"train.trajectory: expected {' or '.join(TRAJECTORIES)}, got {self.trajectory!r}")
        parse_sensor(self.sensor_noise, "train.sensor_noise")
        parse_device(self.device, "train.device")  # the spelling; the machine is checked by distributed.setup
        for name in ("batch_size", "updates", "clip_length", "log_every", "checkpoint_every", "val_every"):
            if getattr(self, name) < 1:
                raise ConfigError(f"train.{name}: must be at least 1, got {getattr(self, name)}")
        if self.updates > 10**8:
            raise ConfigError(f"train.updates: at most 100000000, got {self.updates} (a typo?)")
        for name in ("lr", "weight_decay", "grad_clip", "q_weight", "warmup_updates", "seed", "num_workers", "threads"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"train.{name}: must be a finite number, not negative, got {value}")
        for name in ("gamma", "epsilon_start", "epsilon_decay", "epsilon_floor"):
            value = getattr(self, name)
            if not 0 <= value <= 1:
                raise ConfigError(f"train.{name}: must lie in 0..1, got {value}")
        if not self.train_data:
            raise ConfigError("train.train_data: name at least one dataset folder")
        if self.q_target not in ("monte_carlo", "rollout"):
            raise ConfigError(f"train.q_target: expected monte_carlo or rollout, got {self.q_target!r}")
        if self.horizon < 1 or self.target_frames < 1:
            raise ConfigError(
                f"train.horizon and train.target_frames: must be at least 1, got {self.horizon} and "
                f"{self.target_frames}"
            )
        if self.reward not in ("loss", "success", "soft_success"):
            raise ConfigError(f"train.reward: expected loss, success or soft_success, got {self.reward!r}")
        if self.episodes_per_scene < 1:
            raise ConfigError(f"train.episodes_per_scene: must be at least 1, got {self.episodes_per_scene}")
        if self.episode_frames < 2:
            raise ConfigError(f"train.episode_frames: need at least 2, got {self.episode_frames}")


@dataclass(frozen=True)
class RunConfig:
    model: ModelConfig = field(default_factory=ModelConfig)
    """The network (``activescene.models.config.ModelConfig``)."""
    train: TrainConfig = field(default_factory=TrainConfig)
    """Data, optimisation and schedule (``TrainConfig``)."""

    def validate(self) -> None:
        check_finite(self.model, "model.")
        check_finite(self.train, "train.")
        self.model.validate()
        self.train.validate()
        if self.train.active and not self.model.q_values:
            raise ConfigError("train.active needs the Q stream: set model.q_values: true")


def apply_override(data: dict[str, Any], override: str) -> None:
    """Apply ``a.b=value`` (value parsed as YAML) to a nested dict in place."""
    if "=" not in override:
        raise ConfigError(f"override {override!r}: expected key=value, e.g. train.updates=100")
    key, raw = override.split("=", 1)
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError as exc:
        raise ConfigError(f"override {override!r}: the value is not valid YAML ({' '.join(str(exc).split())})") from exc
    set_dotted(data, key, value, f"override {override!r}")


def read_run_file(path: Path | str, chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """A run config file; one with ``extends: OTHER.yaml`` (a path relative to it) is merged over that file,
    section by section, so a preset can say only what it changes."""
    path = Path(path)
    data = read_config_file(path)
    base = data.pop("extends", None)
    if base is None:
        return data
    if not isinstance(base, str):
        raise ConfigError(f"{path}: extends: expected the path of another config file, got {base!r}")
    parent = (path.parent / base).resolve()
    if parent in chain or parent == path.resolve():
        raise ConfigError(f"{path}: extends {base}, which extends it back")
    return merge_sections(read_run_file(parent, (*chain, path.resolve())), data)


def merge_sections(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` on top of ``base``: mappings merged key by key, anything else replaced."""
    out = dict(base)
    for key, value in over.items():
        both = isinstance(value, dict) and isinstance(out.get(key), dict)
        out[key] = merge_sections(out[key], value) if both else value
    return out


def load_run_config(path: Path | str | None, overrides: list[str] = ()) -> RunConfig:
    """Defaults, then the YAML/JSON file (and the one it ``extends``), then ``key=value`` overrides."""
    data: dict[str, Any] = read_run_file(path) if path is not None else {}
    for override in overrides:
        apply_override(data, override)
    try:
        return from_dict(RunConfig, data)
    except ConfigError as exc:
        raise ConfigError(f"{_blame(exc, path, overrides)}: {exc}") from exc


def _blame(exc: ConfigError, path: Path | str | None, overrides: list[str]) -> str:
    """Who set the bad value: the last override whose key the error names (``train.lr`` or, for an unknown
    field, its section and name), else the config file."""
    message = str(exc)
    for override in reversed(list(overrides)):
        key = override.split("=", 1)[0].strip()
        section, _, leaf = key.rpartition(".")
        if key in message or (section and section in message and f"'{leaf}'" in message):
            return f"override {override!r}"
    return str(path) if path is not None else "config"


def dump_run_config(config: RunConfig) -> dict[str, Any]:
    return to_dict(config)
