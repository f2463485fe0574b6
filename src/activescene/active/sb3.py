"""Stable-Baselines3 on the batched environment (``pip install 'activescene[rl]'``).

Stable-Baselines3 steps its own ``VecEnv`` API, not Gymnasium's vector API,
and wraps single environments in a ``DummyVecEnv`` that calls the model once
per environment and step. ``ActiveViewVecEnv`` hands it the
``ActiveViewVectorEnv`` instead, so every step of all N episodes is one
batched model call. (Stable-Baselines3 ships no adapter from a Gymnasium
vector environment; this one is small because all episodes of the batch have
the same length and start together, so they also end together.)

    from stable_baselines3 import PPO
    from activescene.active.sb3 import ActiveViewVecEnv

    env = ActiveViewVecEnv("data/cpu-small/occluded/train", "cpu-small-active", num_envs=16, observation="map",
                           reward="success")
    agent = PPO("MlpPolicy", env, n_steps=64).learn(3000)
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from activescene.active.env_vector import ActiveViewVectorEnv


class ActiveViewVecEnv(VecEnv):
    """``ActiveViewVectorEnv`` behind Stable-Baselines3's ``VecEnv``: the same arguments. When the episodes end
    (all at once), the next ones start in the same step, as Stable-Baselines3 expects; each episode's last
    observation is in its info (``terminal_observation``), with ``TimeLimit.truncated`` True."""

    def __init__(self, *args, seed: int = 0, **kwargs) -> None:
        self.env = ActiveViewVectorEnv(*args, **kwargs)
        super().__init__(self.env.num_envs, self.env.single_observation_space, self.env.single_action_space)
        self._seed: int | None = seed
        self._actions: np.ndarray | None = None

    def reset(self):
        obs, _ = self.env.reset(seed=self._seed)
        self._seed = None  # seeded once; later episodes go on drawing from the same generators
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions).reshape(-1)

    def step_wait(self):
        obs, rewards, terminated, truncated, info = self.env.step(self._actions)
        done = terminated | truncated
        infos: list[dict[str, Any]] = [
            {"success_rate": float(info["success_rate"][i]), "scene": int(info["scene"][i])}
            for i in range(self.num_envs)
        ]
        if done.any():
            for i in np.flatnonzero(done):
                infos[i]["terminal_observation"] = obs[i]
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            obs, _ = self.env.reset()
        return obs, rewards.astype(np.float32), done, infos

    def close(self) -> None:
        self.env.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.env, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
        return [getattr(self.env, method_name)(*args, **kwargs)] * len(self._indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def _indices(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)
