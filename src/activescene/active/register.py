"""Gymnasium registration of the environments (idempotent)."""

from __future__ import annotations

import gymnasium as gym

IDS = {
    "activescene/ActiveView-v0": "activescene.active.env:ActiveViewEnv",
    "activescene/ActiveViewContinuous-v0": "activescene.active.env:ActiveViewContinuousEnv",
}


def register_environments() -> None:
    for env_id, entry in IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry)
