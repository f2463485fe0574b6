"""Gymnasium environments: choose where to look next around a scene.

``activescene/ActiveView-v0`` moves over the V pre-rendered views of a
dataset scene; ``activescene/ActiveViewContinuous-v0`` turns the camera by any
azimuth and renders the view on the fly with the default renderer (the
thesis names non-discrete viewpoints as future work); ``ActiveViewVectorEnv``
(``gym.make_vec("activescene/ActiveView-v0", num_envs=N,
vectorization_mode="vector_entry_point", ...)``) steps N episodes of the
first with one batched model call. In all of them:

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
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from activescene.data.clips import (
    ACTIONS,
    SceneIndex,
    collate,
    frames_to_input,
    make_clip,
    object_labels,
)
from activescene.data.codec import SceneRecord
from activescene.devices import resolve_device
from activescene.errors import ConfigError
from activescene.models.io import load
from activescene.models.model import SceneModel
from activescene.protocol import EPISODE_FRAMES

OBSERVATIONS = ("frame", "image", "embedding", "map")
REWARDS = ("loss", "success")


class FrameModel:
    """The scene model behind every environment: one batched call per step for any number of episodes.

    ``watch(clips, states)`` takes the T = 1 clip (arrays) of each episode's current view and each episode's encoder
    state, and returns the observations, the summed supervised loss and the enumerate success of each, and
    the new states.
    """

    def __init__(self, model: SceneModel | str | Path, device: str, observation: str, include_embedding: bool,
                 reward: str, odometry: bool = False) -> None:  # fmt: skip
        if observation not in OBSERVATIONS:
            raise ConfigError(f"observation {observation!r}: expected one of {', '.join(OBSERVATIONS)}")
        if reward not in REWARDS:
            raise ConfigError(f"reward {reward!r}: expected loss or success")
        self.device = resolve_device(device)  # refused before any weights are read
        self.model = model if isinstance(model, SceneModel) else load(model, self.device).model
        self.model.eval()
        if not odometry:  # the environments that tell the model the agent's motion say so
            from activescene.active.rollout import check_no_odometry

            check_no_odometry(self.model)
        kind = self.model.encoder.embedding_kind
        if observation == "map" and kind != "map":
            raise ConfigError(f"observation 'map' needs a scene_map model; this one's encoder is "
                              f"{self.model.config.encoder}")  # fmt: skip
        if "enumerate" not in self.model.streams and reward == "success":
            raise ConfigError("reward 'success' scores the enumerate stream, which this model has not")
        self.observation, self.include_embedding, self.reward = observation, include_embedding, reward
        self.lean = reward == "success"
        """Clips of the frame and the objects' classes alone (``view_clip(lean=True)``): all the success needs."""

    def observation_space(self, height: int, width: int) -> spaces.Space:
        c = self.model.config
        frame = spaces.Box(0.0, 1.0, (4, height, width), np.float32)
        if self.include_embedding:
            low, high = self.model.encoder.embedding_bounds
            emb = spaces.Box(low, high, (self.model.embedding_size,), np.float32)
            return spaces.Dict({"frame": frame, "embedding": emb})
        if self.observation == "image":
            return spaces.Box(0, 255, (4, height, width), np.uint8)
        if self.observation == "embedding":
            low, high = self.model.encoder.embedding_bounds
            return spaces.Box(low, high, (self.model.embedding_size,), np.float32)
        if self.observation == "map":
            bound, m = float(np.finfo(np.float32).max), c.scene_map
            return spaces.Box(-bound, bound, (m.levels * (m.cell_channels + 3), m.size, m.size), np.float32)
        return frame

    @torch.no_grad()
    def watch(self, clips: list[dict[str, torch.Tensor]], states: list[Any], place=None):
        """Returns (observations, loss (N,), success (N,), per-stream losses [N dicts], embeddings (N, E), states).
        ``place``: how an odometry model places the frames (``FrameTracker.placer``; one episode)."""
        from activescene.active.rollout import enumerate_success

        model, enc = self.model, self.model.encoder
        batch = {k: v.to(self.device) for k, v in collate(clips).items()}  # one stack per key for all episodes
        if place is None:
            emb, state = enc.step(batch["frames"][:, 0], enc.stack_states(states))
        else:
            emb, state = enc.step(batch["frames"][:, 0], enc.stack_states(states), place)
        N = len(clips)
        new_states = [enc.select_state(state, torch.tensor([i], device=self.device)) for i in range(N)]
        if self.reward == "loss":  # every stream's loss: the thesis's uncertainty (skipped for reward="success")
            losses = model.stream_losses(emb[:, None], batch, per_step=True)
            per_stream = [{k: float(v[i, 0]) for k, v in losses.items()} for i in range(N)]
            loss = torch.stack([v[:, 0] for v in losses.values()]).sum(0).cpu().numpy()
        else:
            per_stream, loss = [{} for _ in range(N)], np.full(N, np.nan)
        detections = None
        if "enumerate" in model.streams:
            if enc.embedding_kind == "map":
                success, detections = enumerate_success(model, emb, batch, detections=True)
            else:
                success = enumerate_success(model, emb, batch)
            success = success.cpu().numpy()
        else:
            success = np.full(N, np.nan)
        frames = batch["frames"][:, 0]
        if self.include_embedding:
            obs = [{"frame": frames[i].cpu().numpy(), "embedding": emb[i].cpu().numpy().astype(np.float32)}
                   for i in range(N)]  # fmt: skip
        elif self.observation == "image":
            images = (frames * 255).round().clamp(0, 255).to(torch.uint8).cpu().numpy()
            obs = list(images)
        elif self.observation == "embedding":
            obs = list(emb.cpu().numpy().astype(np.float32))
        elif self.observation == "map":
            obs = list(ego_map(model, emb, detections).cpu().numpy())
        else:
            obs = list(frames.cpu().numpy())
        return obs, loss, success, per_stream, new_states

    def reward_of(self, before: tuple[float, float], after: tuple[float, float]) -> float:
        """Reward from (loss, success) before and after a move."""
        return before[0] - after[0] if self.reward == "loss" else after[1] - before[1]


def ego_map(model: SceneModel, emb: torch.Tensor, detections: torch.Tensor) -> torch.Tensor:
    """The map of embeddings (N, E) as the current view sees it: (N, C, G, G) (``observation="map"``)."""
    import torch.nn.functional as F

    from activescene.models.view_geometry import view_grids
    from activescene.models.view_scorer import cell_features

    grids = view_grids(model.config, emb, torch.zeros(1, device=emb.device))[:, 0]
    return F.grid_sample(cell_features(model.config, emb, detections), grids, align_corners=False)


class _Episode:
    """One episode's scene, place, frame count and encoder state."""

    def __init__(self) -> None:
        self.record: SceneRecord | None = None
        self.scene = -1
        self.state: Any = None
        self.t = 0
        self.view = 0
        self.last = (0.0, 0.0)  # (loss, success) after the latest frame
        self.upcoming: _Upcoming | None = None  # the vector env's next episode, drawn and being read


class _Upcoming:
    """The scene and start of an episode's successor, drawn from its generator as its ``_begin`` would, and
    the scene's read running in the background; ``rng_state`` is the generator before the draws, so a reset
    that pins or reseeds the episode can take them back."""

    def __init__(self, scene: int, start: int, rng_state: dict, record: Future) -> None:
        self.scene, self.start, self.rng_state, self.record = scene, start, rng_state, record


def whole(what: str, value: Any, low: int | None = 0) -> int:
    """``value`` as an int, or a one-line ``ConfigError`` naming ``what``: a whole number (not a bool, not a float
    such as 2.5 or nan) of at least ``low`` (None: any)."""
    too_small = low is not None and isinstance(value, numbers.Integral) and value < low
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral) or too_small:
        bound = "" if low is None else f" >= {low}"
        raise ConfigError(f"{what}: expected a whole number{bound}, got {value!r}")
    return int(value)


def checked_options(options: Any, allowed: tuple[str, ...]) -> dict[str, Any]:
    """``reset``'s ``options`` as a dict whose keys are all ``allowed``; anything else is refused, so a misspelt
    option is never ignored."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise ConfigError(f"options: expected a dict of {', '.join(allowed)}, got {type(options).__name__}")
    unknown = sorted(str(k) for k in options if k not in allowed)
    if unknown:
        raise ConfigError(f"options {unknown}: not an option of this environment (it takes {', '.join(allowed)})")
    return dict(options)


def part_shape(index: SceneIndex, data: str | Path, core: FrameModel) -> tuple[int, int, int]:
    """Views, height and width of the scenes an environment draws from, refused (naming ``data``) if their
    images are not the model's size."""
    record = index.read(0)
    core.model.config.input_spec().check_part(data, lambda: record)
    num_views, height, width = record.rgb.shape[:3]
    return num_views, height, width


class _ActiveViewBase(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self, data: str | Path, model: SceneModel | str | Path, frames: int = EPISODE_FRAMES,
        include_embedding: bool = False, device: str = "cpu", render_mode: str | None = None,
        observation: str = "frame", reward: str = "loss", cache_scenes: bool = False, odometry: bool = False,
    ) -> None:  # fmt: skip
        frames = whole("frames", frames, 1)
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode {render_mode!r} is not supported; use None or 'rgb_array'")
        self.index = SceneIndex(data, cache=cache_scenes)
        self.core = FrameModel(model, device, observation, include_embedding, reward, odometry)
        self.model, self.device = self.core.model, self.core.device
        self.frames, self.include_embedding, self.render_mode = frames, include_embedding, render_mode
        self.num_views, self.height, self.width = part_shape(self.index, data, self.core)
        self.observation_space = self.core.observation_space(self.height, self.width)
        self._episode = _Episode()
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


def view_clip(
    record: SceneRecord, view: int, model: SceneModel, rng: np.random.Generator, lean: bool = False
) -> dict[str, np.ndarray]:
    """The T = 1 clip (network input and every stream's targets) of one pre-rendered view, as arrays.

    ``lean``: the frame and the objects' classes alone, what the enumerate stream's success needs (``reward=
    "success"``); no pixel query is drawn from ``rng``."""
    mc = model.config
    views = np.array([view])
    if lean:
        clip = object_labels(record.meta, mc.max_objects)
        clip["frames"] = frames_to_input(record.rgb[views], record.depth[views], mc.depth_scale)
        return clip
    return make_clip(record, views, mc.max_objects, rng, mc.depth_scale)


class ActiveViewEnv(_ActiveViewBase):
    """Discrete moves of -5, -2, -1, 0, +1, +2, +5 views along the ring of pre-rendered views.

    ``cache_scenes=True`` keeps every scene decoded in memory after its first read (``SceneIndex(cache=True)``;
    ``env.unwrapped.index.preload()`` reads them all up front)."""

    def __init__(self, data, model, frames: int = EPISODE_FRAMES, include_embedding: bool = False, device: str = "cpu",
                 render_mode: str | None = None, observation: str = "frame", reward: str = "loss",
                 cache_scenes: bool = False) -> None:  # fmt: skip
        super().__init__(data, model, frames, include_embedding, device, render_mode, observation, reward,
                         cache_scenes)  # fmt: skip
        self.action_space = spaces.Discrete(len(ACTIONS))

    @property
    def view(self) -> int:
        return self._episode.view

    OPTIONS = ("scene", "start")

    def _start(self, options):
        start = options.get("start")
        views = self.num_views
        self._episode.view = (int(self.np_random.integers(views)) if start is None
                              else whole("options['start']", start, None) % views)  # fmt: skip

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
    centre, or at ``options["pose"] = (x, y, heading_deg)``. ``info["pose"]`` is the true pose (x, y,
    heading_deg), for plotting, never an observation.

    A model that places its frames by the agent's own motion (``model.scene_map.odometry``, as
    ``cpu-small-free``) is told the motion of each move as a robot's odometry reports it: the true motion from
    the last pose to the new one (``data.clips.planar_motion``, after the move is kept inside the bounds), each
    component with the Gaussian error the model's clips were made with (``ModelConfig.motion_noise``: 5% of its
    size), drawn from the environment's generator. ``info["motion"]`` is that reported motion (dx right, dy
    forward in metres, dheading in radians; zeros in the first frame). On either rig.
    """

    def __init__(self, data, model, frames: int = EPISODE_FRAMES, include_embedding: bool = False, device: str = "cpu",
                 render_mode: str | None = None, max_turn_deg: float = 50.0, observation: str = "frame",
                 reward: str = "loss", rig: str = "ring", max_step_m: float = 0.25) -> None:  # fmt: skip
        if rig not in ("ring", "free"):
            raise ConfigError(f"rig {rig!r}: expected ring (turn along the ring) or free (drive in the plane)")
        if not max_turn_deg > 0 or not max_step_m > 0:
            raise ConfigError(f"max_turn_deg and max_step_m must be positive, got {max_turn_deg}, {max_step_m}")
        super().__init__(data, model, frames, include_embedding, device, render_mode, observation, reward,
                         odometry=True)  # fmt: skip
        if rig == "free" and self.model.config.input_spec().rig == "ring":
            raise ConfigError("rig 'free' takes the camera off the ring, but this model's pose head places it on "
                              "the ring (model.scene_map.pose_model: ring); use a model that estimates its full pose "
                              "(model.scene_map.pose_model: free, e.g. cpu-small-free)")  # fmt: skip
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
        if start is not None and (isinstance(start, bool) or not isinstance(start, numbers.Real)
                                  or not math.isfinite(start)):  # fmt: skip
            raise ConfigError(f"options['azimuth_deg']: expected a finite number of degrees, got {start!r}")
        self.azimuth = float(self.np_random.uniform(0.0, 360.0)) if start is None else float(start) % 360.0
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
            from activescene.data.clips import odometry_error, planar_motion

            self._motion = odometry_error(planar_motion(before, self._planar()), self.np_random,
                                          self.model.config.motion_noise())  # fmt: skip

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
            rig = dataclasses.replace(camera, num_views=1, rig="free",
                                      poses=((x, y, camera.mount_height, heading, camera.tilt_deg),))  # fmt: skip
        scene = dataclasses.replace(self.scene, camera=rig)
        out = self._renderer.render(scene)
        meta = {**self._record.meta, "views": view_annotations(scene, out)}
        record = SceneRecord(self._record.key, meta, out.rgb, out.depth, out.mask)
        self._rgb = out.rgb[0]
        return view_clip(record, 0, self.model, self.np_random, self.core.lean)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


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
        self, data: str | Path, model: SceneModel | str | Path, num_envs: int = 16, frames: int | None = None,
        device: str = "cpu", observation: str = "frame", reward: str = "loss", include_embedding: bool = False,
        render_mode: str | None = None, max_episode_steps: int | None = None, cache_scenes: bool = False,
    ) -> None:  # fmt: skip
        # gym.make_vec passes the registered episode length (13 steps); ``frames``, where given, decides.
        frames = frames if frames is not None else (max_episode_steps + 1 if max_episode_steps else EPISODE_FRAMES)
        num_envs, frames = whole("num_envs", num_envs, 1), whole("frames", frames, 1)
        self.index = SceneIndex(data, cache=cache_scenes)
        self.core = FrameModel(model, device, observation, include_embedding, reward)
        self.model, self.device = self.core.model, self.core.device
        self.num_envs, self.frames, self.render_mode = num_envs, frames, render_mode
        self.num_views, height, width = part_shape(self.index, data, self.core)
        self.single_observation_space = self.core.observation_space(height, width)
        self.single_action_space = spaces.Discrete(len(ACTIONS))
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)
        self._episodes = [_Episode() for _ in range(num_envs)]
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
            start = int(rng.integers(self.num_views)) if start is None else int(start) % self.num_views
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
        self._episodes[i].upcoming = _Upcoming(scene, start, state, self._reader.submit(self.index.read, scene))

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
        return gym.vector.utils.concatenate(self.single_observation_space, obs,
                                            gym.vector.utils.create_empty_array(self.single_observation_space,
                                                                                self.num_envs))  # fmt: skip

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
            seeds = list(seed) if isinstance(seed, list | tuple) else [seed + i for i in range(self.num_envs)]
            if len(seeds) != self.num_envs:
                raise ConfigError(f"reset(seed=...): {len(seeds)} seeds for {self.num_envs} episodes")
            self._rngs = [np.random.default_rng(s) for s in seeds]
            for ep in self._episodes:  # new generators: what the old ones drew ahead is dropped
                ep.upcoming = None
        options = checked_options(options, ("scene", "start"))
        pins = {}
        for key in ("scene", "start"):
            value, n = options.get(key), self.num_envs
            try:
                values = [None] * n if value is None else list(np.broadcast_to(np.asarray(value, dtype=object), n))
            except ValueError:
                raise ConfigError(f"options['{key}']: one value, or one per episode ({n}), got {value!r}") from None
            pins[key] = [v if v is None else whole(f"options['{key}']", v, 0 if key == "scene" else None)
                         for v in values]  # fmt: skip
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
            raise ConfigError(f"step: expected {self.num_envs} whole-number actions, one per episode (shape "
                              f"({self.num_envs},)), got shape {actions.shape} of {actions.dtype}")  # fmt: skip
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
        ending = [] if self.core.lean else [
            i for i, ep in enumerate(self._episodes) if not self._done[i] and ep.t >= self.frames - 1]  # fmt: skip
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
