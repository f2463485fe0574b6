"""Gymnasium registration of the environments (idempotent)."""

from __future__ import annotations

import gymnasium as gym

from activescene.protocol import EPISODE_FRAMES

IDS = {
    "activescene/ActiveView-v0": "activescene.active.env:ActiveViewEnv",
    "activescene/ActiveViewContinuous-v0": "activescene.active.env:ActiveViewContinuousEnv",
}


VECTOR_IDS = {"activescene/ActiveView-v0": "activescene.active.env:ActiveViewVectorEnv"}
"""``gym.make_vec(ID, num_envs=N, vectorization_mode="vector_entry_point", ...)``: N episodes, one batched model
call per step."""

SEEK_STEPS = 3
"""Steps of a ``Seek-v0`` episode (``seek_env.SEEK_FRAMES`` - 1)."""

EPISODE_STEPS = EPISODE_FRAMES - 1
"""Steps of a default episode (14 frames: the reset frame and 13 moves); ``gym.make`` wraps the environment in a
``TimeLimit`` of this many steps. With ``frames=F`` pass ``max_episode_steps=F - 1`` too."""


def register_environments() -> None:
    """Register both environments (also the ``gymnasium.envs`` entry point of the package, which Gymnasium
    before 1.0 loads on import; from 1.0 on ``import activescene.active`` registers them, or
    ``gym.make("activescene.active:activescene/ActiveView-v0")`` imports it first)."""
    for env_id, entry in IDS.items():
        if env_id not in gym.registry:
            vector = VECTOR_IDS.get(env_id)
            gym.register(id=env_id, entry_point=entry, max_episode_steps=EPISODE_STEPS, vector_entry_point=vector)
    if "activescene/Seek-v0" not in gym.registry:  # find a queried object on a lattice part: 4 frames, 3 moves
        gym.register(id="activescene/Seek-v0", entry_point="activescene.active.seek_env:SeekEnv",
                     max_episode_steps=SEEK_STEPS)  # fmt: skip
