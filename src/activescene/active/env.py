"""Gymnasium environments: choose where to look next around a scene.

``activescene/ActiveView-v0`` moves over the V pre-rendered views of a
dataset scene; ``activescene/ActiveViewContinuous-v0`` turns the camera by any
azimuth and renders the view on the fly with the default renderer (the
thesis names non-discrete viewpoints as future work). In both:

- observation: the current RGB-D frame as the network sees it, (4, H, W)
  float32 in [0, 1] (RGB / 255, tanh-squashed depth); with
  ``include_embedding=True`` a dict that adds the model's scene embedding;
- reward: the decrease of the summed supervised stream losses of the given
  scene-understanding model, loss_{i-1} - loss_i (docs/active.md);
- an episode is ``frames`` frames (default 14): the frame of ``reset`` and
  one more per ``step``; the step that shows the last frame returns
  ``truncated=True``. ``terminated`` is always False.

``reset(seed=...)`` seeds ``self.np_random``, which draws the scene, the
start and the pixel queries, so identically seeded rollouts are identical.
``options={"scene": i, "start": v}`` pins the scene and start.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from activescene.active.rollout import view_batch
from activescene.data.clips import ACTIONS, SceneIndex, collate, make_clip
from activescene.data.codec import SceneRecord
from activescene.errors import ConfigError
from activescene.models.io import load_model_weights
from activescene.models.model import SceneModel


class _ActiveViewBase(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        data: str | Path,
        model: SceneModel | str | Path,
        frames: int = 14,
        include_embedding: bool = False,
        device: str = "cpu",
        render_mode: str | None = None,
    ) -> None:
        if frames < 1:
            raise ConfigError(f"frames must be at least 1, got {frames}")
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode {render_mode!r} is not supported; use None or 'rgb_array'")
        self.index = SceneIndex(data)
        self.model = model if isinstance(model, SceneModel) else load_model_weights(model, device)
        self.model.eval()
        self.device = torch.device(device)
        self.frames, self.include_embedding, self.render_mode = frames, include_embedding, render_mode
        first = self.index.read(0)
        self.num_views, self.height, self.width = first.rgb.shape[:3]
        res = self.model.config.resolution
        if (self.height, self.width) != (res, res):
            raise ConfigError(f"{data}: images are {self.height} x {self.width}, the model expects {res} x {res}")
        frame_space = spaces.Box(0.0, 1.0, (4, self.height, self.width), np.float32)
        if include_embedding:
            low, high = self.model.encoder.embedding_bounds
            emb = spaces.Box(low, high, (self.model.embedding_size,), np.float32)
            self.observation_space = spaces.Dict({"frame": frame_space, "embedding": emb})
        else:
            self.observation_space = frame_space
        self._record: SceneRecord | None = None
        self._state = None
        self._rgb: np.ndarray | None = None

    # -- subclasses give the clip (T = 1) of the current view ------------------------------------------------
    def _current(self) -> dict[str, torch.Tensor]:
        raise NotImplementedError

    def _start(self, options: dict[str, Any]) -> None:
        raise NotImplementedError

    def _move(self, action) -> None:
        raise NotImplementedError

    # -- the common loop ---------------------------------------------------------------------------------------
    @torch.no_grad()
    def _observe(self) -> tuple[Any, float, dict[str, Any]]:
        clip = self._current()
        emb, self._state = self.model.encoder.step(clip["frames"][:, 0], self._state)
        losses = self.model.stream_losses(emb[:, None], clip, per_step=True)
        per_stream = {k: float(v[0, 0]) for k, v in losses.items()}
        info: dict[str, Any] = {"scene": self._record.key, "frame": self._t + 1, "losses": per_stream}
        if "enumerate" in self.model.streams:
            stream = self.model.streams["enumerate"]
            info["success_rate"] = float(stream.success_rates(stream(self.model.read(emb[:, None]), clip), clip)[0])
        frame = clip["frames"][0, 0].cpu().numpy()
        obs = (
            {"frame": frame, "embedding": emb[0].cpu().numpy().astype(np.float32)} if self.include_embedding else frame
        )
        return obs, sum(per_stream.values()), info

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        scene = options.get("scene")
        scene = int(self.np_random.integers(len(self.index))) if scene is None else int(scene)
        if not 0 <= scene < len(self.index):
            raise ConfigError(f"options['scene'] = {scene} outside 0..{len(self.index) - 1}")
        self._record = self.index.read(scene)
        self._state = self.model.encoder.init_state(1, self.device)
        self._t = 0
        self._start(options)
        obs, self._loss, info = self._observe()
        info["loss"] = self._loss
        return obs, info

    def step(self, action):
        if self._record is None:
            raise RuntimeError("call reset() before step()")
        if self._t >= self.frames - 1:
            raise RuntimeError(f"the episode is over after {self.frames} frames; call reset()")
        if not self.action_space.contains(action if not isinstance(action, list) else np.asarray(action, np.float32)):
            raise ConfigError(f"action {action!r} is not in the action space {self.action_space}")
        self._move(action)
        self._t += 1
        obs, loss, info = self._observe()
        reward = self._loss - loss
        self._loss = loss
        info["loss"] = loss
        return obs, float(reward), False, self._t >= self.frames - 1, info

    def render(self):
        if self.render_mode == "rgb_array" and self._rgb is not None:
            return self._rgb
        return None


class ActiveViewEnv(_ActiveViewBase):
    """Discrete moves of -5, -2, -1, 0, +1, +2, +5 views along the ring of pre-rendered views."""

    def __init__(self, data, model, frames: int = 14, include_embedding: bool = False, device: str = "cpu",
                 render_mode: str | None = None) -> None:  # fmt: skip
        super().__init__(data, model, frames, include_embedding, device, render_mode)
        self.action_space = spaces.Discrete(len(ACTIONS))

    def _start(self, options):
        start = options.get("start")
        self.view = int(self.np_random.integers(self.num_views)) if start is None else int(start) % self.num_views
        mc = self.model.config
        views = np.arange(self.num_views)
        self._all = collate([make_clip(self._record, views, mc.max_objects, self.np_random, mc.depth_scale)])
        self._all = {k: v.to(self.device) for k, v in self._all.items()}

    def _move(self, action):
        self.view = (self.view + ACTIONS[int(action)]) % self.num_views

    def _current(self):
        self._rgb = self._record.rgb[self.view]
        return view_batch(self._all, torch.tensor([self.view], device=self.device))


class ActiveViewContinuousEnv(_ActiveViewBase):
    """Turn by any azimuth in [-max_turn_deg, +max_turn_deg]; each view is rendered on the fly.

    The camera keeps the scene's ring radius, height and tilt. The action is a
    (1,) float32 array in [-1, 1], the turn as a fraction of ``max_turn_deg``
    (positive turns counter-clockwise seen from above; the default 50 deg
    matches the largest discrete move of 5 views).
    """

    def __init__(self, data, model, frames: int = 14, include_embedding: bool = False, device: str = "cpu",
                 render_mode: str | None = None, max_turn_deg: float = 50.0) -> None:  # fmt: skip
        super().__init__(data, model, frames, include_embedding, device, render_mode)
        self.max_turn_deg = max_turn_deg
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self._renderer = None

    def _start(self, options):
        from activescene.scene.types import Scene

        self.scene = Scene.from_dict(self._record.meta)
        start = options.get("azimuth_deg")
        self.azimuth = float(self.np_random.uniform(0.0, 360.0)) if start is None else float(start) % 360.0

    def _move(self, action):
        turn = float(np.clip(np.asarray(action, np.float32).reshape(-1)[0], -1.0, 1.0)) * self.max_turn_deg
        self.azimuth = (self.azimuth + turn) % 360.0

    def _current(self):
        import dataclasses

        from activescene.render.annotate import view_annotations
        from activescene.render.base import RenderConfig, make_renderer

        if self._renderer is None:
            self._renderer = make_renderer(RenderConfig(**self._record.meta["generator"]["config"]["render"]))
        rig = dataclasses.replace(self.scene.camera, num_views=1, phi0_deg=self.azimuth)
        scene = dataclasses.replace(self.scene, camera=rig)
        out = self._renderer.render(scene)
        meta = {**self._record.meta, "views": view_annotations(scene, out)}
        record = SceneRecord(self._record.key, meta, out.rgb, out.depth, out.mask)
        mc = self.model.config
        self._rgb = out.rgb[0]
        clip = collate([make_clip(record, np.array([0]), mc.max_objects, self.np_random, mc.depth_scale)])
        return {k: v.to(self.device) for k, v in clip.items()}

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
