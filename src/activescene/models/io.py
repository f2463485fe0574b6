"""Model checkpoints without the training stage: ``model.json`` (the ModelConfig) beside ``model.safetensors``.

Anything that only needs a trained model (the active-vision environment, the
query API, evaluation) loads it from here; ``train.checkpoint`` writes both
files, and the training state, into ``RUN/checkpoint/``.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

from activescene.config import from_dict, to_dict
from activescene.errors import ConfigError
from activescene.models.config import ModelConfig
from activescene.models.model import SceneModel, build_model


def checkpoint_dir(path: Path | str) -> Path:
    """A run folder or its ``checkpoint/`` folder -> the checkpoint folder."""
    path = Path(path)
    return path if (path / "model.safetensors").exists() else path / "checkpoint"


def save_model(model: SceneModel, folder: Path | str) -> None:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    save_file({k: v.contiguous() for k, v in model.state_dict().items()}, folder / "model.safetensors")
    (folder / "model.json").write_text(json.dumps(to_dict(model.config), indent=1) + "\n")


def load_model_weights(path: Path | str, device: str | torch.device = "cpu") -> SceneModel:
    """The model saved in a run folder (or checkpoint folder), in eval mode."""
    folder = checkpoint_dir(path)
    weights, config_file = folder / "model.safetensors", folder / "model.json"
    if not weights.exists():
        raise ConfigError(f"{path}: no checkpoint ({weights} is missing); train first or pick another run")
    if not config_file.exists():
        raise ConfigError(f"{path}: {config_file} is missing; was this checkpoint written by activescene?")
    model = build_model(from_dict(ModelConfig, json.loads(config_file.read_text())))
    model.load_state_dict(load_file(weights, device=str(device)))
    return model.to(device).eval()
