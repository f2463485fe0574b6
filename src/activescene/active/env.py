"""Gymnasium environments: choose where to look next around a scene.

``activescene/ActiveView-v0`` moves over the V pre-rendered views of a
dataset scene; ``activescene/ActiveViewContinuous-v0`` turns the camera by any
azimuth and renders the view on the fly with the default renderer (the
thesis names non-discrete viewpoints as future work); ``ActiveViewVectorEnv``
(``env_vector.py``; ``gym.make_vec("activescene/ActiveView-v0", num_envs=N,
vectorization_mode="vector_entry_point", ...)``) steps N episodes of the
first with one batched model call; the model they share is ``frame_model.py``. In all of them:

- observation (``observation=``): ``frame``, the current RGB-D frame as the
  network sees it, (4, H, W) float32 in [0, 1] (RGB / 255, tanh-squashed
  depth); ``image``, the same as uint8 (4, H, W) (x 255), the usual image
  convention (Stable-Baselines3's ``CnnPolicy`` takes it as it is);
  ``embedding``, the model's scene embedding (E,); ``map`` (``scene_map``
  models), the map turned into the current view's ego frame, camera at the
  bottom looking up, (L * (D + 3), G, G) float32: per level the memory,
  whether any frame has seen the cell, and the enumerate stream's objectness
  and class entropy (``activescene.models.view_scorer.cell_features``).
  ``include_embedding=True`` makes it a dict of ``frame`` and ``embedding``;
- reward (``reward=``): ``loss``, the decrease of the summed supervised stream
  losses of the scene-understanding model, loss_{i-1} - loss_i (the thesis's,
  docs/active.md); or ``success``, the gain in the enumerate stream's success
  rate (what ``evaluate-active`` scores; the streams' losses are then not
  computed, and the infos hold no ``loss``);
- an episode is ``frames`` frames (default 14): the frame of ``reset`` and
  one more per ``step``; the step that shows the last frame returns
  ``truncated=True``. ``terminated`` is always False.

``reset(seed=...)`` seeds ``self.np_random``, which draws the scene, the
start and the pixel queries, so identically seeded rollouts are identical.
``options={"scene": i, "start": v}`` pins the scene and start (so
``activescene.active.episodes.active_episodes`` can be replayed).
"""

from __future__ import annotations

import math
import numbers
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from activescene.active.frame_model import (
    MAX_EPISODE_FRAMES,
    EpisodeState,
    FrameModel,
    checked_options,
    one_part,
    part_shape,
    start_view,
    view_clip,
    whole,
)
from activescene.data.clips import ACTIONS
from activescene.data.codec import SceneRecord
from activescene.data.index import SceneIndex
from activescene.errors import ConfigError
from activescene.models.model import SceneModel
from activescene.protocol import EPISODE_FRAMES
from activescene.render.appearance import add_pixel_noise


class _ActiveViewBase(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        data: str | Path,
        model: SceneModel | str | Path,
        frames: int = EPISODE_FRAMES,
        include_embedding: bool = False,
        device: str = "cpu",
        render_mode: str | None = None,
        observation: str = "frame",
        reward: str = "loss",
        cache_scenes: bool = False,
        odometry: bool = False,
    ) -> None:
        frames = whole("frames", frames, 1, MAX_EPISODE_FRAMES)
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode {render_mode!r} is not supported; use None or 'rgb_array'")
        one_part(data)
        self.index = SceneIndex(data, cache=cache_scenes)
        self.core = FrameModel(model, device, observation, include_embedding, reward, odometry)
        self.model, self.device = self.core.model, self.core.device
        self.frames, self.include_embedding, self.render_mode = frames, include_embedding, render_mode
        self.num_views, self.height, self.width = part_shape(self.index, data, self.core)
        self.observation_space = self.core.observation_space(self.height, self.width)
        self._episode = EpisodeState()
        self._rgb: np.ndarray | None = None

    @property
    def _record(self) -> SceneRecord | None:
        return self._episode.record

    # -- subclasses give the clip (T = 1) of the current view ------------------------------------------------
    def _current(self) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def _start(self, options: dict[str, Any]) -> None:
        raise NotImplementedError

    def _move(self, action) -> None:
        raise NotImplementedError

    def _place(self, clip: dict[str, np.ndarray]):
        """How the model places the current frame (an odometry model's ``FrameTracker.placer``); None: by its own
        estimate."""
        return None

    # -- the common loop ---------------------------------------------------------------------------------------
    def _observe(self) -> tuple[Any, float, dict[str, Any]]:
        ep = self._episode
        clip = self._current()
        obs, loss, success, per_stream, states = self.core.watch([clip], [ep.state], self._place(clip))
        ep.state = states[0]
        ep.last = (float(loss[0]), float(success[0]))
        info: dict[str, Any] = {"scene": ep.record.key, "frame": ep.t + 1}
        if not math.isnan(ep.last[0]):
            info.update(losses=per_stream[0], loss=ep.last[0])
        if not math.isnan(ep.last[1]):
            info["success_rate"] = ep.last[1]
        return obs[0], info

    OPTIONS: tuple[str, ...] = ("scene",)
    """The keys ``reset(options=...)`` takes (each subclass adds its own)."""

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = checked_options(options, self.OPTIONS)
        scene = options.get("scene")
        scene = int(self.np_random.integers(len(self.index))) if scene is None else whole("options['scene']", scene)
        if not 0 <= scene < len(self.index):
            raise ConfigError(f"options['scene'] = {scene} outside 0..{len(self.index) - 1}")
        ep = self._episode
        ep.record = self.index.read(scene)
        ep.state = self.model.encoder.init_state(1, self.device)
        ep.t = 0
        self._start(options)
        return self._observe()

    def step(self, action):
        ep = self._episode
        if ep.record is None:
            raise RuntimeError("call reset() before step()")
        if ep.t >= self.frames - 1:
            raise RuntimeError(f"the episode is over after {self.frames} frames; call reset()")
        if isinstance(action, bool | np.bool_) or not self.action_space.contains(
            action if not isinstance(action, list) else np.asarray(action, np.float32)
        ):
            raise ConfigError(f"action {action!r} is not in the action space {self.action_space}")
        self._move(action)
        ep.t += 1
        before = ep.last
        obs, info = self._observe()
        return obs, float(self.core.reward_of(before, ep.last)), False, ep.t >= self.frames - 1, info

    def render(self):
        if self.render_mode == "rgb_array" and self._rgb is not None:
            return self._rgb
        return None


class ActiveViewEnv(_ActiveViewBase):
    """Discrete moves of -5, -2, -1, 0, +1, +2, +5 views along the ring of pre-rendered views.

    ``cache_scenes=True`` keeps every scene decoded in memory after its first read (``SceneIndex(cache=True)``;
    ``env.unwrapped.index.preload()`` reads them all up front)."""

    def __init__(
        self,
        data,
        model,
        frames: int = EPISODE_FRAMES,
        include_embedding: bool = False,
        device: str = "cpu",
        render_mode: str | None = None,
        observation: str = "frame",
        reward: str = "loss",
        cache_scenes: bool = False,
    ) -> None:
        super().__init__(data, model, frames, include_embedding, device, render_mode, observation, reward, cache_scenes)
        self.action_space = spaces.Discrete(len(ACTIONS))

    @property
    def view(self) -> int:
        return self._episode.view

    OPTIONS = ("scene", "start")

    def _start(self, options):
        start = options.get("start")
        views = self.num_views
        self._episode.view = int(self.np_random.integers(views)) if start is None else start_view(start, views)

    def _move(self, action):
        self._episode.view = (self._episode.view + ACTIONS[int(action)]) % self.num_views

    def _current(self):
        ep = self._episode
        self._rgb = ep.record.rgb[ep.view]
        return view_clip(ep.record, ep.view, self.model, self.np_random, self.core.lean)


class ActiveViewContinuousEnv(_ActiveViewBase):
    """Move the camera anywhere; each view is rendered on the fly.

    ``rig="ring"`` (the default): turn along the scene's ring by any azimuth in [-max_turn_deg, +max_turn_deg],
    keeping its radius, height and tilt. The action is a (1,) float32 array in [-1, 1], the turn as a fraction
    of ``max_turn_deg`` (positive turns counter-clockwise seen from above; the default 50 deg matches the
    largest discrete move of 5 views).

    ``rig="free"``: drive in the plane as a robot does, for a model that estimates its full pose
    (``model.scene_map.pose_model: free``). The action is a (3,) float32 array in [-1, 1]: a step to the camera's right
    and forward, as fractions of ``max_step_m``, and a turn of the heading (counter-clockwise), as a fraction
    of ``max_turn_deg``. The foot point is then kept between the free rig's distances from the room's centre
    (``camera.free_radius``: clear of the objects and inside the walls), moved radially onto the nearest
    bound; height and tilt stay the scene's. An episode starts on the ring at a random azimuth facing the
    centre, or at ``options["pose"] = (x, y, heading_deg)`` (within those bounds, or refused). ``info["pose"]``
    is the true pose (x, y,
    heading_deg), for plotting, never an observation.

    A model that places its frames by the agent's own motion (``model.scene_map.odometry``, as
    ``cpu-small-free``) is told the motion of each move as a robot's odometry reports it: the true motion from
    the last pose to the new one (``data.targets.planar_motion``, after the move is kept inside the bounds), each
    component with the Gaussian error the model's clips were made with (``ModelConfig.motion_noise``: 5% of its
    size), drawn from the environment's generator. ``info["motion"]`` is that reported motion (dx right, dy
    forward in metres, dheading in radians; zeros in the first frame). On either rig.
    """

    def __init__(
        self,
        data,
        model,
        frames: int = EPISODE_FRAMES,
        include_embedding: bool = False,
        device: str = "cpu",
        render_mode: str | None = None,
        max_turn_deg: float = 50.0,
        observation: str = "frame",
        reward: str = "loss",
        rig: str = "ring",
        max_step_m: float = 0.25,
    ) -> None:
        if rig not in ("ring", "free"):
            raise ConfigError(f"rig {rig!r}: expected ring (turn along the ring) or free (drive in the plane)")
        if not max_turn_deg > 0 or not max_step_m > 0:
            raise ConfigError(f"max_turn_deg and max_step_m must be positive, got {max_turn_deg}, {max_step_m}")
        super().__init__(
            data, model, frames, include_embedding, device, render_mode, observation, reward, odometry=True
        )
        if rig == "free" and self.model.config.input_spec().rig == "ring":
            raise ConfigError(
                "rig 'free' takes the camera off the ring, but this model's pose head places it on "
                "the ring (model.scene_map.pose_model: ring); use a model that estimates its full pose "
                "(model.scene_map.pose_model: free, e.g. cpu-small-free)"
            )
        self.rig, self.max_turn_deg, self.max_step_m = rig, max_turn_deg, max_step_m
        self.action_space = spaces.Box(-1.0, 1.0, (1 if rig == "ring" else 3,), np.float32)
        self._renderer = None
        self.odometry = self.model.config.scene_map.odometry
        self._tracker = None
        self._motion = np.zeros(3)

    OPTIONS = ("scene", "azimuth_deg", "pose")

    def _start(self, options):
        from activescene.scene.config import CameraConfig
        from activescene.scene.types import Scene

        self.scene = Scene.from_dict(self._record.meta)
        start = options.get("azimuth_deg")
        if start is not None and (
            isinstance(start, bool) or not isinstance(start, numbers.Real) or not math.isfinite(start)
        ):
            raise ConfigError(f"options['azimuth_deg']: expected a finite number of degrees, got {start!r}")
        self.azimuth = float(self.np_random.uniform(0.0, 360.0)) if start is None else float(start) % 360.0
        if self.rig != "free" and options.get("pose") is not None:
            raise ConfigError(
                "options['pose']: the ring rig keeps its ring; start it with options['azimuth_deg'] "
                "(a pose is for rig='free')"
            )
        if self.rig == "free":
            camera = self._record.meta.get("generator", {}).get("config", {}).get("scene", {}).get("camera", {})
            self.reach = tuple(camera.get("free_radius", CameraConfig.free_radius))
            pose = options.get("pose")
            if pose is None:
                phi = math.radians(self.azimuth)
                r = self.scene.camera.radius
                pose = (r * math.cos(phi), r * math.sin(phi), (self.azimuth + 180.0) % 360.0)
            try:
                values = np.asarray(pose, np.float64)
                ok = values.shape == (3,) and np.isfinite(values).all() and np.asarray(pose).dtype.kind in "iuf"
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise ConfigError(f"options['pose']: expected three numbers (x, y metres, heading_deg), got {pose!r}")
            low, high = self.reach
            if not low - 1e-6 <= math.hypot(float(pose[0]), float(pose[1])) <= high + 1e-6:
                raise ConfigError(
                    f"options['pose'] {tuple(float(v) for v in pose)}: the camera stands {low:g} to "
                    f"{high:g} m from the room's centre (the free rig's camera.free_radius)"
                )
            self.pose = self._keep_inside(float(pose[0]), float(pose[1]), float(pose[2]) % 360.0)
        if self.odometry:
            from activescene.models.scene_map import FrameTracker

            self._tracker = FrameTracker(self.model.encoder, self.device)
        self._motion = np.zeros(3)

    def _planar(self) -> tuple[float, float, float]:
        """The camera's foot point (x, y) and heading (radians) now, on either rig."""
        if self.rig == "free":
            x, y, heading = self.pose
            return x, y, math.radians(heading)
        phi, r = math.radians(self.azimuth), self.scene.camera.radius
        return r * math.cos(phi), r * math.sin(phi), phi + math.pi  # the ring faces the centre

    def _keep_inside(self, x: float, y: float, heading: float) -> tuple[float, float, float]:
        r = math.hypot(x, y)
        low, high = self.reach
        if r < 1e-9:
            x, y, r = low, 0.0, low
        scale = min(max(r, low), high) / r
        return x * scale, y * scale, heading

    def _move(self, action):
        before = self._planar()
        self._drive(action)
        if self.odometry:
            from activescene.data.targets import odometry_error, planar_motion

            self._motion = odometry_error(
                planar_motion(before, self._planar()), self.np_random, self.model.config.motion_noise()
            )

    def _drive(self, action):
        a = np.clip(np.asarray(action, np.float32).reshape(-1), -1.0, 1.0).astype(np.float64)
        if self.rig == "ring":
            self.azimuth = (self.azimuth + float(a[0]) * self.max_turn_deg) % 360.0
            return
        x, y, heading = self.pose
        h = math.radians(heading)
        right, forward = a[0] * self.max_step_m, a[1] * self.max_step_m
        x, y = x + right * math.sin(h) + forward * math.cos(h), y - right * math.cos(h) + forward * math.sin(h)
        self.pose = self._keep_inside(x, y, (heading + float(a[2]) * self.max_turn_deg) % 360.0)

    def _place(self, clip):
        if self._tracker is None:
            return None
        motion = torch.as_tensor(self._motion, dtype=torch.float32)[None]
        return self._tracker.placer(motion, torch.from_numpy(clip["frames"][:1]))

    def _observe(self):
        obs, info = super()._observe()
        if self.rig == "free":
            info["pose"] = self.pose
        if self.odometry:
            info["motion"] = tuple(float(v) for v in self._motion)
        return obs, info

    def _current(self):
        import dataclasses

        from activescene.config import from_dict
        from activescene.render.annotate import view_annotations
        from activescene.render.base import RenderConfig, make_renderer

        if self._renderer is None:  # the part's own renderer and settings (a randomised look: the scene's own)
            render = from_dict(RenderConfig, self._record.meta["generator"]["config"]["render"], "render")
            self._renderer = make_renderer(render)
        camera = self.scene.camera
        if self.rig == "ring":
            rig = dataclasses.replace(camera, num_views=1, phi0_deg=self.azimuth)
        else:
            x, y, heading = self.pose
            rig = dataclasses.replace(
                camera, num_views=1, rig="free", poses=((x, y, camera.mount_height, heading, camera.tilt_deg),)
            )
        scene = dataclasses.replace(self.scene, camera=rig)
        out = self._renderer.render(scene)
        meta = {**self._record.meta, "views": view_annotations(scene, out)}
        # A randomised look's pixel noise, as a reader adds it to stored views; each frame draws its own.
        rgb = add_pixel_noise(out.rgb, out.depth, meta, self._record.key, frame=self._episode.t)
        record = SceneRecord(self._record.key, meta, rgb, out.depth, out.mask)
        self._rgb = rgb[0]
        return view_clip(record, 0, self.model, self.np_random, self.core.lean)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
