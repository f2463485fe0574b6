"""``activescene/Seek-v0``: find a queried object on a lattice part, a move at a time (docs/active.md); its
vector version, one batched model call per step for all its episodes, is ``active.seek_env_vector.SeekVectorEnv``;
``activescene/Census-v0``, list every object in a few looks, builds on both (``active.census_env``).

Each episode draws a scene of the part, a start view and a query (shape, colour): with probability
``PRESENT_SHARE`` one of the scene's objects, else a class the scene lacks (uniform among them, so over the
scenes every class is as likely to be present when asked for). The agent moves on the lattice
(``scene.lattice.LATTICE_MOVES``, a ``Discrete(7)`` action); the scene model watches each view it reaches, told
the agent's motion with its own odometry error, and answers the query after every frame (the query API's
``position_of``, in the ego frame of the latest view). The reward is the change of the answer's
success (right presence and, if present, within ``SEEK_RADIUS``), so an episode's rewards sum to its final
success minus its first frame's. Frames replay the stored views: nothing is rendered.

Observation: ``{"image": (4, H, W) uint8`` (RGB and the encoded depth, the network's input times 255, as
``ActiveView-v0``'s ``observation="image"``), ``"query": (2,)`` (shape index, colour index)``}``. ``info``: the
view, the model's ``answer`` (x, y, z in the latest view's ego frame, or None: not there), ``success``, and
``present`` (whether the query is in the room, for analysis; never an observation). ``reset(options=...)`` takes
``scene``, ``start`` and ``query`` (``(shape, colour)`` names) to pin them. With ``gym.make(..., frames=F)`` pass
``max_episode_steps=F - 1`` too (the registered limit is 3 steps).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from activescene.active.frame_model import MAX_EPISODE_FRAMES, checked_options, start_view, whole
from activescene.active.register import SEEK_STEPS
from activescene.active.tasks import PRESENT_SHARE, answer_success, seek_answer
from activescene.data.index import SceneIndex
from activescene.data.targets import frames_to_input, odometry_error, planar_motion
from activescene.errors import ConfigError
from activescene.scene.lattice import LATTICE_MOVES, lattice_camera, move_table
from activescene.scene.world import COLORS, NUM_CLASSES, SHAPES, THESIS, class_index, class_name

SEEK_FRAMES = SEEK_STEPS + 1
"""Frames of a ``Seek-v0`` episode by default: the start and 3 moves (the gate's budget)."""


def draw_query(objects: list[dict], given, rng: np.random.Generator) -> tuple[tuple[str, str], int | None]:
    """An episode's query (shape, colour) and the index of its object among the scene's ``objects`` (None: not
    in the room): ``given`` names, or drawn (present with probability ``PRESENT_SHARE``, else a class the scene
    lacks, uniform among them)."""
    if given is not None:
        try:
            shape, colour = given
            index = class_index(shape, colour)
        except (TypeError, ValueError, KeyError):
            raise ConfigError(f"options['query']: expected (shape, colour) names, got {given!r}") from None
        target = next((n for n, o in enumerate(objects) if o["class"] == index), None)
        return (shape, colour), target
    if rng.random() < PRESENT_SHARE:
        target = int(rng.integers(len(objects)))
        return (objects[target]["shape"], objects[target]["color"]), target
    absent = sorted(set(range(NUM_CLASSES)) - {o["class"] for o in objects})
    return class_name(int(absent[int(rng.integers(len(absent)))])), None


def check_streams(model, streams: tuple[str, ...], env: str) -> None:
    """Refuse, in one line, a model that lacks a stream the environment answers with."""
    missing = [name for name in streams if name not in model.network.streams]
    if missing:
        raise ConfigError(
            f"{env} answers with the {' and '.join(streams)} streams; this model lacks "
            f"{', '.join(missing)} (it has {sorted(model.network.streams)})"
        )


def check_thesis_world(model, env: str) -> None:
    """Refuse a model of another world than the thesis's: the seek and census tasks (their queries, the class
    draws of ``active.tasks``) are defined on its 35 classes."""
    world = model.config.world
    if world.shape_names != THESIS.shape_names:
        raise ConfigError(
            f"{env}: the seek and census tasks are defined on the thesis's world; this model names the shapes of "
            f"world {world.name!r} ({', '.join(world.shape_names)})"
        )


def view_pose(meta: dict, view: int) -> tuple[float, float, float]:
    """View ``view``'s camera as (x, y) metres in the room and the heading in radians."""
    x, y, _, heading, _ = meta["camera"]["poses"][view]
    return float(x), float(y), float(np.radians(heading))


def query_array(query: tuple[str, str]) -> np.ndarray:
    """The observation's ``query``: (shape index, colour index)."""
    return np.array([SHAPES.index(query[0]), COLORS.index(query[1])])


class SeekEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}
    OPTIONS = ("scene", "start", "query")
    FRAMES = SEEK_FRAMES
    STREAMS = ("enumerate", "class_to_position")
    """The streams the answers need."""

    def __init__(
        self,
        data: str | Path,
        model,
        frames: int | None = None,
        device: str = "cpu",
        render_mode: str | None = None,
        cache_scenes: bool = False,
    ) -> None:
        from activescene.active.lattice import check_one_part
        from activescene.query import Model, load_model

        frames = self.FRAMES if frames is None else frames
        self.frames = whole("frames", frames, 2, MAX_EPISODE_FRAMES)  # the start and at least one move
        if not isinstance(model, Model | str | Path):
            raise ConfigError(f"model: expected a bundled model's name, a run folder or a loaded Model, got {model!r}")
        check_one_part(data, "data")  # one part: a root of several would mix rigs, or train and val
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode {render_mode!r} is not supported; use None or 'rgb_array'")
        self.render_mode = render_mode
        self.model = model if isinstance(model, Model) else load_model(model, device)
        check_streams(self.model, self.STREAMS, type(self).__name__)
        check_thesis_world(self.model, type(self).__name__)
        self.index = SceneIndex(data, cache=cache_scenes)
        first = self.index.read(0)
        self.table = move_table(lattice_camera(first.meta))  # a lattice part, or a ConfigError naming the scene
        self.model.config.input_spec().check_part(data, lambda: first)
        _, height, width = first.rgb.shape[:3]
        self.observation_space = self._space(height, width)
        self.action_space = spaces.Discrete(len(LATTICE_MOVES))
        self._record = None

    @staticmethod
    def _space(height: int, width: int) -> spaces.Dict:
        return spaces.Dict(
            {
                "image": spaces.Box(0, 255, (4, height, width), np.uint8),
                "query": spaces.MultiDiscrete([len(SHAPES), len(COLORS)]),
            }
        )

    # -- the episode ----------------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = checked_options(options, self.OPTIONS)
        rng = self.np_random
        scene = options.get("scene")
        scene = int(rng.integers(len(self.index))) if scene is None else whole("options['scene']", scene)
        if not 0 <= scene < len(self.index):
            raise ConfigError(f"options['scene'] = {scene} outside 0..{len(self.index) - 1}")
        self._record = self.index.read(scene)
        views = len(self.table)
        start = options.get("start")
        self.view = int(rng.integers(views)) if start is None else start_view(start, views)
        self._draw_task(options, rng)
        self.t, self.seen = 0, self.model.observe()
        self.pose = self._pose(self.view)
        self.success = self._watch(np.zeros(3))
        return self._observation(), self._info()

    def step(self, action):
        if self._record is None:
            raise RuntimeError("call reset() before step()")
        if self.t >= self.frames - 1:
            raise RuntimeError(f"the episode is over after {self.frames} frames; call reset()")
        if isinstance(action, bool | np.bool_) or not self.action_space.contains(action):
            raise ConfigError(f"action {action!r} is not in the action space {self.action_space}")
        self.view = int(self.table[self.view, int(action)])
        before, self.pose = self.pose, self._pose(self.view)
        motion = odometry_error(planar_motion(before, self.pose), self.np_random, self.model.config.motion_noise())
        self.t += 1
        old = self.success
        self.success = self._watch(motion)
        return self._observation(), self.success - old, False, self.t >= self.frames - 1, self._info()

    def close(self):
        self.index.close()

    def render(self):
        return self._record.rgb[self.view] if self.render_mode == "rgb_array" and self._record is not None else None

    # -- parts ----------------------------------------------------------------------------------------------------
    def _pose(self, view: int) -> tuple[float, float, float]:
        return view_pose(self._record.meta, view)

    def _draw_task(self, options: dict[str, Any], rng: np.random.Generator) -> None:
        self.query, self.target = draw_query(self._record.meta["objects"], options.get("query"), rng)

    def _watch(self, motion: np.ndarray) -> float:
        """Perceive the current view; returns the score the reward is the change of."""
        odo = self.model.config.scene_map.odometry
        self.seen.perceive(self._record.rgb[self.view], self._record.depth[self.view], motion if odo else None)
        self.answer = seek_answer(self.seen, *self.query)
        return answer_success(self.answer, self._record.meta, self.target, self.view)

    def _image(self) -> np.ndarray:
        r = self._record
        frame = frames_to_input(r.rgb[self.view][None], r.depth[self.view][None], self.model.config.depth_scale)[0]
        return np.clip(np.round(frame * 255.0), 0, 255).astype(np.uint8)

    def _observation(self) -> dict[str, np.ndarray]:
        return {"image": self._image(), "query": query_array(self.query)}

    def _info(self) -> dict[str, Any]:
        return {
            "view": self.view,
            "frame": self.t + 1,
            "answer": self.answer,
            "success": self.success,
            "present": self.target is not None,
        }
