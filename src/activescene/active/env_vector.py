"""``ActiveViewVectorEnv``: N episodes of ``activescene/ActiveView-v0`` (``env.py``) stepped together with one
batched model call per step, each scene read on a background thread while the model runs."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from activescene.active.frame_model import (
    MAX_EPISODE_FRAMES,
    EpisodeState,
    FrameModel,
    Upcoming,
    checked_options,
    episode_pins,
    episode_rngs,
    one_part,
    part_shape,
    start_view,
    view_clip,
    whole,
)
from activescene.data.clips import ACTIONS
from activescene.data.index import SceneIndex
from activescene.errors import ConfigError
from activescene.models.model import SceneModel
from activescene.protocol import EPISODE_FRAMES


class ActiveViewVectorEnv(VectorEnv):
    """``num_envs`` episodes of ``ActiveView-v0`` stepped together: one batched model call per step.

    Gymnasium's vector API with its default autoreset (``AutoresetMode.NEXT_STEP``): after an episode's last
    frame (``truncated``), the next ``step`` resets that episode, ignores its action and returns its first
    frame with reward 0. ``reset(seed=s)`` seeds episode i with s + i, so episode i replays a single
    ``ActiveView-v0`` reset with seed s + i; ``options={"scene": [...], "start": [...]}`` pins them (one
    value per episode). ``infos`` hold, per episode, ``scene`` (the scene index), ``view``, ``frame``,
    ``loss`` and ``success_rate``.

    A scene is read and decoded (PNG) on a background thread while the model runs: the next episode's scene
    and start are drawn from the episode's generator as soon as they are the next draws its reset would make
    (so nothing changes): in the step that shows an episode's last frame, once that step's draws are made, or
    with ``reward="success"``, whose clips draw nothing, when the episode begins, so the read has the whole
    episode to finish. All reads go through that one thread. On two cores that decoding takes about a quarter
    of the throughput; ``cache_scenes=True`` keeps every scene decoded in memory after its first read
    (``env.index.preload()``, or ``env.unwrapped.index.preload()`` after ``gym.make_vec``, reads them all up
    front; about 1.2 MB a 64-px scene).
    """

    metadata = {"render_modes": ["rgb_array"], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        data: str | Path,
        model: SceneModel | str | Path,
        num_envs: int = 16,
        frames: int | None = None,
        device: str = "cpu",
        observation: str = "frame",
        reward: str = "loss",
        include_embedding: bool = False,
        render_mode: str | None = None,
        max_episode_steps: int | None = None,
        cache_scenes: bool = False,
    ) -> None:
        # gym.make_vec passes the registered episode length (13 steps); ``frames``, where given, decides.
        frames = frames if frames is not None else (max_episode_steps + 1 if max_episode_steps else EPISODE_FRAMES)
        num_envs, frames = whole("num_envs", num_envs, 1), whole("frames", frames, 1, MAX_EPISODE_FRAMES)
        one_part(data)
        self.index = SceneIndex(data, cache=cache_scenes)
        self.core = FrameModel(model, device, observation, include_embedding, reward)
        self.model, self.device = self.core.model, self.core.device
        self.num_envs, self.frames, self.render_mode = num_envs, frames, render_mode
        self.num_views, height, width = part_shape(self.index, data, self.core)
        self.single_observation_space = self.core.observation_space(height, width)
        self.single_action_space = spaces.Discrete(len(ACTIONS))
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)
        self._episodes = [EpisodeState() for _ in range(num_envs)]
        self._rngs = [np.random.default_rng() for _ in range(num_envs)]
        self._done = np.zeros(num_envs, bool)
        self._reader = ThreadPoolExecutor(1, thread_name_prefix="activescene-read")  # every scene read

    def _begin(self, i: int, scene: int | None, start: int | None) -> None:
        ep, rng = self._episodes[i], self._rngs[i]
        upcoming, ep.upcoming = ep.upcoming, None
        if upcoming is not None and scene is None and start is None:  # drawn and read while the last one ran
            scene, start, record = upcoming.scene, upcoming.start, upcoming.record.result()
        else:
            if upcoming is not None:  # pinned instead: the draws are taken back, as if never made
                rng.bit_generator.state = upcoming.rng_state
            scene = int(rng.integers(len(self.index))) if scene is None else int(scene)
            if not 0 <= scene < len(self.index):
                raise ConfigError(f"options['scene'] = {scene} outside 0..{len(self.index) - 1}")
            record = self._reader.submit(self.index.read, scene).result()
            start = int(rng.integers(self.num_views)) if start is None else start_view(start, self.num_views)
        ep.record = record
        ep.scene = scene
        ep.state = self.model.encoder.init_state(1, self.device)
        ep.t = 0
        ep.view = start
        if self.core.lean:  # lean clips draw nothing, so the successor's draws come next already: read it now
            self._draw_upcoming(i)

    def _draw_upcoming(self, i: int) -> None:
        """Draw episode i's successor as ``_begin`` will (scene, then start) and start reading its scene."""
        rng = self._rngs[i]
        state = rng.bit_generator.state
        scene = int(rng.integers(len(self.index)))
        start = int(rng.integers(self.num_views))
        self._episodes[i].upcoming = Upcoming(scene, start, state, self._reader.submit(self.index.read, scene))

    def _watch(self, which: list[int], ending: list[int] = ()) -> tuple[list[Any], list[tuple[float, float]]]:
        """Watch the current view of the episodes ``which``; ``ending`` (those showing their last frame) draw
        their successors once this step's clips are made, and the reads run while the model does."""
        eps = [self._episodes[i] for i in which]
        lean = self.core.lean
        clips = [
            view_clip(ep.record, ep.view, self.model, self._rngs[i], lean) for i, ep in zip(which, eps, strict=True)
        ]
        for i in ending:
            self._draw_upcoming(i)
        obs, loss, success, _, states = self.core.watch(clips, [ep.state for ep in eps])
        results = []
        for ep, state, lo, su in zip(eps, states, loss, success, strict=True):
            ep.state = state
            results.append((float(lo), float(su)))
        return obs, results

    def _batch(self, obs: list[Any]):
        return gym.vector.utils.concatenate(
            self.single_observation_space,
            obs,
            gym.vector.utils.create_empty_array(self.single_observation_space, self.num_envs),
        )

    def _infos(self) -> dict[str, np.ndarray]:
        eps = self._episodes
        infos = {
            "scene": np.array([ep.scene for ep in eps]),
            "view": np.array([ep.view for ep in eps]),
            "frame": np.array([ep.t + 1 for ep in eps]),
            "success_rate": np.array([ep.last[1] for ep in eps]),
        }
        if self.core.reward == "loss":
            infos["loss"] = np.array([ep.last[0] for ep in eps])
        return infos

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            self._rngs = episode_rngs(seed, self.num_envs)
            for ep in self._episodes:  # new generators: what the old ones drew ahead is dropped
                ep.upcoming = None
        pins = episode_pins(checked_options(options, ("scene", "start")), self.num_envs)
        for i in range(self.num_envs):
            self._begin(i, pins["scene"][i], pins["start"][i])
        obs, results = self._watch(list(range(self.num_envs)))
        for ep, r in zip(self._episodes, results, strict=True):
            ep.last = r
        self._done[:] = False
        return self._batch(obs), self._infos()

    def step(self, actions):
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs,) or actions.dtype.kind not in "iu":
            raise ConfigError(
                f"step: expected {self.num_envs} whole-number actions, one per episode (shape "
                f"({self.num_envs},)), got shape {actions.shape} of {actions.dtype}"
            )
        if ((actions < 0) | (actions >= len(ACTIONS))).any():
            raise ConfigError(f"actions {actions.tolist()}: each must lie in 0..{len(ACTIONS) - 1}")
        if self._episodes[0].record is None:
            raise RuntimeError("call reset() before step()")
        before = [ep.last for ep in self._episodes]
        for i, ep in enumerate(self._episodes):
            if self._done[i]:  # NEXT_STEP autoreset: this step starts a new episode, its action is ignored
                self._begin(i, None, None)
            else:
                ep.view = (ep.view + ACTIONS[int(actions[i])]) % self.num_views
                ep.t += 1
        ending = (
            []
            if self.core.lean
            else [i for i, ep in enumerate(self._episodes) if not self._done[i] and ep.t >= self.frames - 1]
        )
        obs, results = self._watch(list(range(self.num_envs)), ending)
        rewards = np.zeros(self.num_envs, np.float32)
        for i, (ep, r) in enumerate(zip(self._episodes, results, strict=True)):
            ep.last = r
            if not self._done[i]:
                rewards[i] = self.core.reward_of(before[i], r)
        truncated = np.array([not self._done[i] and ep.t >= self.frames - 1 for i, ep in enumerate(self._episodes)])
        self._done = truncated.copy()
        return self._batch(obs), rewards, np.zeros(self.num_envs, bool), truncated, self._infos()

    def render(self):
        if self.render_mode == "rgb_array" and self._episodes[0].record is not None:
            return tuple(ep.record.rgb[ep.view] for ep in self._episodes)
        return None

    def close_extras(self, **kwargs: Any) -> None:
        self._reader.shutdown(wait=True, cancel_futures=True)
