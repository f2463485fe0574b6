"""Training: objective, loop (CPU, GPU, torchrun/DDP), checkpoints."""

from activescene.train.config import RunConfig, TrainConfig, load_run_config
from activescene.train.loop import TrainResult, train

__all__ = ["RunConfig", "TrainConfig", "TrainResult", "load_run_config", "train"]
