"""The learned lattice policies' settings (``active.greedy``), apart so that the command line reads their
defaults without importing the policy's machinery."""

from __future__ import annotations

from dataclasses import dataclass

from activescene.errors import ConfigError

TASKS = ("seek", "census")
"""The lattice tasks a view scorer is learned for."""


@dataclass(frozen=True)
class GreedyConfig:
    """The scorer's size and training schedule (``train_greedy``)."""

    hidden: int = 64
    rounds: int = 4
    episodes: int = 3000
    """Episodes gathered in each round."""
    scenes: int = 2000
    """Train scenes read (episode i reads scene i mod scenes)."""
    val_episodes: int = 500
    epochs: int = 200
    lr: float = 3e-3
    frames: int = 4
    seed: int = 0
    task: str = "seek"

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise ConfigError(f"greedy task: expected seek or census, got {self.task!r}")
        for name in ("hidden", "rounds", "episodes", "scenes", "val_episodes", "epochs", "frames"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"greedy {name}: expected a whole number >= 1, got {value!r}")
        if self.frames < 2:
            raise ConfigError(f"greedy frames: a policy needs at least 2 frames (one move), got {self.frames}")
