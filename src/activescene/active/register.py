"""Gymnasium registration of the environments (idempotent)."""

from __future__ import annotations

import gymnasium as gym

from activescene.protocol import EPISODE_FRAMES

IDS = {
    "activescene/ActiveView-v0": "activescene.active.env:ActiveViewEnv",
    "activescene/ActiveViewContinuous-v0": "activescene.active.env:ActiveViewContinuousEnv",
}


VECTOR_IDS = {
    "activescene/ActiveView-v0": "activescene.active.env_vector:ActiveViewVectorEnv",
    "activescene/Seek-v0": "activescene.active.seek_env_vector:SeekVectorEnv",
    "activescene/Census-v0": "activescene.active.census_env:CensusVectorEnv",
}
"""``gym.make_vec(ID, num_envs=N, vectorization_mode="vector_entry_point", ...)``: N episodes, one batched model
call per step."""

SEEK_STEPS = 3
"""Steps of a ``Seek-v0`` episode (``seek_env.SEEK_FRAMES`` - 1)."""

CENSUS_STEPS = 2
"""Steps of a ``Census-v0`` episode (``census_env.CENSUS_FRAMES`` - 1: census@3)."""

EPISODE_STEPS = EPISODE_FRAMES - 1
"""Steps of a default episode (14 frames: the reset frame and 13 moves); ``gym.make`` wraps the environment in a
``TimeLimit`` of this many steps. With ``frames=F`` pass ``max_episode_steps=F - 1`` too."""


def register_environments() -> None:
    """Register the environments (also the ``gymnasium.envs`` entry point of the package, which Gymnasium
    before 1.0 loads on import; from 1.0 on ``import activescene.active`` registers them, or
    ``gym.make("activescene.active:activescene/ActiveView-v0")`` imports it first)."""
    for env_id, entry in IDS.items():
        if env_id not in gym.registry:
            vector = VECTOR_IDS.get(env_id)
            gym.register(id=env_id, entry_point=entry, max_episode_steps=EPISODE_STEPS, vector_entry_point=vector)
    # On a lattice part: find a queried object (4 frames, 3 moves); list a cluttered room (3 frames, 2 moves).
    for env_id, entry, steps in [
        ("activescene/Seek-v0", "seek_env:SeekEnv", SEEK_STEPS),
        ("activescene/Census-v0", "census_env:CensusEnv", CENSUS_STEPS),
    ]:
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point=f"activescene.active.{entry}",
                max_episode_steps=steps,
                vector_entry_point=VECTOR_IDS[env_id],
            )
