"""Training: objective, loop (CPU, GPU, torchrun/DDP), checkpoints."""

from activescene.train.checkpoint import load_model
from activescene.train.config import RunConfig, TrainConfig, load_run_config
from activescene.train.loop import TrainResult, train

__all__ = ["RunConfig", "TrainConfig", "load_model", "TrainResult", "load_run_config", "train"]
