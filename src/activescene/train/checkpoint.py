"""Checkpoints: weights in safetensors, the rest of the training state beside them.

``RUN/checkpoint/model.safetensors`` holds the plain model's weights (never a
DDP wrapper's) and ``model.json`` its ModelConfig; ``state.pt`` holds optimizer, schedule, step and RNG states
(plain tensors and numbers, loaded with ``weights_only=True``);
``RUN/config.json`` the full config. A checkpoint is written to a temporary
folder and renamed into place, so an interrupted save never leaves a broken one.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file

from activescene.config import from_dict
from activescene.errors import ConfigError
from activescene.models.io import load_model_weights, save_model
from activescene.models.model import SceneModel
from activescene.train.config import RunConfig, dump_run_config


def save_checkpoint(run: Path, model: SceneModel, optimizer, scheduler, step: int) -> Path:
    final = run / "checkpoint"
    tmp = run / "checkpoint.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    save_model(model, tmp)
    torch.save(
        {
            "step": step,
            "optimizer": optimizer.state_dict(),
            "scheduler": scheduler.state_dict(),
            # Data and clips come from generators seeded by (seed, step); torch's RNG is the only global one.
            "torch_rng": torch.get_rng_state(),
        },
        tmp / "state.pt",
    )
    old = run / "checkpoint.old"
    shutil.rmtree(old, ignore_errors=True)
    if final.exists():
        final.rename(old)
    tmp.rename(final)
    shutil.rmtree(old, ignore_errors=True)
    return final


def write_config(run: Path, config: RunConfig) -> None:
    run.mkdir(parents=True, exist_ok=True)
    (run / "config.json").write_text(json.dumps(dump_run_config(config), indent=1) + "\n")


def read_config(run: Path) -> RunConfig:
    path = Path(run) / "config.json"
    if not path.exists():
        raise ConfigError(f"{run}: no config.json; is this a training run folder?")
    return from_dict(RunConfig, json.loads(path.read_text()))


def load_model(run: Path | str, device: str | torch.device = "cpu") -> tuple[SceneModel, RunConfig, int]:
    """The trained model of a run folder (eval mode), its config and its step."""
    run = Path(run)
    config = read_config(run)
    model = load_model_weights(run, device)
    state = torch.load(run / "checkpoint" / "state.pt", weights_only=True)
    return model, config, int(state["step"])


def load_training_state(run: Path, model: SceneModel, optimizer, scheduler) -> int:
    """Restore everything a resumed run needs; returns the step to continue from."""
    ckpt = run / "checkpoint"
    if not (ckpt / "model.safetensors").exists():
        raise ConfigError(f"{run}: nothing to resume, {ckpt / 'model.safetensors'} is missing")
    model.load_state_dict(load_file(ckpt / "model.safetensors"))
    state: dict[str, Any] = torch.load(ckpt / "state.pt", weights_only=True)
    optimizer.load_state_dict(state["optimizer"])
    scheduler.load_state_dict(state["scheduler"])
    torch.set_rng_state(state["torch_rng"])
    return int(state["step"])
