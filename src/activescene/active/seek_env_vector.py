"""``SeekVectorEnv``: ``num_envs`` episodes of ``activescene/Seek-v0`` (``active.seek_env``) stepped together, one
batched model call per step for all of them."""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from activescene.active.frame_model import (
    MAX_EPISODE_FRAMES,
    checked_options,
    episode_pins,
    episode_rngs,
    start_view,
    whole,
)
from activescene.active.seek_env import SeekEnv, check_streams, check_thesis_world, draw_query, query_array, view_pose
from activescene.active.tasks import answer_success
from activescene.data.index import SceneIndex
from activescene.data.targets import frames_to_input, odometry_error, planar_motion
from activescene.errors import ConfigError
from activescene.scene.lattice import LATTICE_MOVES, lattice_camera, move_table
from activescene.scene.world import COLORS, SHAPES, class_index


class _Successor:
    """An episode's next scene and start, drawn from its generator as its reset would draw them, and the scene's
    read running in the background; ``rng_state`` is the generator before the draws (a pinned or reseeded reset
    takes them back)."""

    def __init__(self, scene: int, start: int, rng_state: dict, record: Future) -> None:
        self.scene, self.start, self.rng_state, self.record = scene, start, rng_state, record


class SeekVectorEnv(VectorEnv):
    """``num_envs`` episodes of ``Seek-v0`` stepped together: one batched model call per step for all of them.

    ``gym.make_vec("activescene/Seek-v0", num_envs=N, vectorization_mode="vector_entry_point", data=...,
    model=...)``. Episode i replays a single ``Seek-v0`` seeded s + i after ``reset(seed=s)`` (the same scene,
    start, query, moves and odometry error; the answers agree to float rounding, as a batch of 16 frames runs
    through other kernels than one). Gymnasium's default autoreset (``AutoresetMode.NEXT_STEP``): the step after
    an episode's last frame begins its next episode, ignores its action and returns its first frame with
    reward 0. ``reset(options=...)`` takes ``scene``, ``start`` (one value or one per episode) and ``query`` (a
    (shape, colour) pair for all, or one per episode). ``infos`` hold per episode ``scene``, ``view``, ``frame``,
    ``success``, ``present`` and ``answer`` ((N, 3) ego xyz of the latest view, NaN where the answer is "not
    there").

    A scene is read and decoded on a background thread while the model runs: when an episode shows its last
    frame, its successor's scene and start (the next draws its reset makes) are drawn and the read begins, so
    it has a step to finish. ``cache_scenes=True`` keeps every scene decoded after its first read
    (``env.index.preload()`` reads them all up front). A model that matches scans (``scene_map.register``) is
    not batched here; use ``Seek-v0``.
    """

    metadata = {"render_modes": ["rgb_array"], "autoreset_mode": AutoresetMode.NEXT_STEP}
    OPTIONS = SeekEnv.OPTIONS
    single = SeekEnv
    """The single environment it batches (its observation space, its default episode length)."""

    def __init__(
        self,
        data: str | Path,
        model,
        num_envs: int = 16,
        frames: int | None = None,
        device: str = "cpu",
        render_mode: str | None = None,
        max_episode_steps: int | None = None,
        cache_scenes: bool = False,
    ) -> None:
        from activescene.active.lattice import check_one_part
        from activescene.query import Model, load_model

        # gym.make_vec passes the registered episode length (3 steps); ``frames``, where given, decides.
        frames = frames if frames is not None else (max_episode_steps + 1 if max_episode_steps else self.single.FRAMES)
        self.num_envs, self.frames = whole("num_envs", num_envs, 1), whole("frames", frames, 2, MAX_EPISODE_FRAMES)
        if not isinstance(model, Model | str | Path):
            raise ConfigError(f"model: expected a bundled model's name, a run folder or a loaded Model, got {model!r}")
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode {render_mode!r} is not supported; use None or 'rgb_array'")
        check_one_part(data, "data")
        self.render_mode = render_mode
        self.model = model if isinstance(model, Model) else load_model(model, device)
        config = self.model.config
        if config.scene_map.register:
            raise ConfigError(
                "this model matches each frame's depth against the earlier ones "
                "(model.scene_map.register), which the vector Seek-v0 does not batch; use Seek-v0"
            )
        check_streams(self.model, self.single.STREAMS, type(self).__name__)
        check_thesis_world(self.model, type(self).__name__)
        self.index = SceneIndex(data, cache=cache_scenes)
        first = self.index.read(0)
        self.table = move_table(lattice_camera(first.meta))
        config.input_spec().check_part(data, lambda: first)
        _, height, width = first.rgb.shape[:3]
        self.single_observation_space = self.single._space(height, width)
        self.single_action_space = spaces.Discrete(len(LATTICE_MOVES))
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        n = self.num_envs
        self._rngs = [np.random.default_rng() for _ in range(n)]
        self._records: list[Any] = [None] * n
        self._scenes = np.zeros(n, np.int64)
        self._views = np.zeros(n, np.int64)
        self._t = np.zeros(n, np.int64)
        self._queries: list[tuple[str, str]] = [("cube", "red")] * n
        self._targets: list[int | None] = [None] * n
        self._poses: list[tuple[float, float, float]] = [(0.0, 0.0, 0.0)] * n
        self._success = np.zeros(n)
        self._answers = np.full((n, 3), np.nan)
        self._done = np.zeros(n, bool)
        self._successors: list[_Successor | None] = [None] * n
        net = self.model.network
        self._state = net.encoder.init_state(n, self.model.device)
        self._placed: tuple[torch.Tensor, torch.Tensor] | None = None  # the last placed pose and variance, per episode
        self._reader = ThreadPoolExecutor(1, thread_name_prefix="activescene-read")

    # -- the episodes ---------------------------------------------------------------------------------------------
    def _begin(self, i: int, scene: int | None, start: int | None, query) -> None:
        rng, successor = self._rngs[i], self._successors[i]
        self._successors[i] = None
        if successor is not None and scene is None and start is None:  # drawn and read while the last one ran
            scene, start, record = successor.scene, successor.start, successor.record.result()
        else:
            if successor is not None:  # pinned instead: the draws are taken back, as if never made
                rng.bit_generator.state = successor.rng_state
            scene = int(rng.integers(len(self.index))) if scene is None else scene
            if not 0 <= scene < len(self.index):
                raise ConfigError(f"options['scene'] = {scene} outside 0..{len(self.index) - 1}")
            record = self._reader.submit(self.index.read, scene).result()
            start = int(rng.integers(len(self.table))) if start is None else start_view(start, len(self.table))
        self._records[i], self._scenes[i], self._views[i], self._t[i] = record, scene, start, 0
        self._draw_task(i, query, rng)
        self._poses[i] = view_pose(record.meta, start)

    def _draw_task(self, i: int, query, rng: np.random.Generator) -> None:
        self._queries[i], self._targets[i] = draw_query(self._records[i].meta["objects"], query, rng)

    def _draw_successor(self, i: int) -> None:
        rng = self._rngs[i]
        state = rng.bit_generator.state
        scene = int(rng.integers(len(self.index)))
        start = int(rng.integers(len(self.table)))
        self._successors[i] = _Successor(scene, start, state, self._reader.submit(self.index.read, scene))

    @torch.no_grad()
    def _watch(self, motions: np.ndarray, first: np.ndarray) -> np.ndarray:
        """Every episode's current view through the model at once (``first``: the episodes whose view is their
        first frame); sets the answers and successes and returns the frames (N, 4, H, W), the network's input."""
        model, net = self.model, self.model.network
        enc, device = net.encoder, model.device
        rgb = np.stack([r.rgb[v] for r, v in zip(self._records, self._views, strict=True)])
        depth = np.stack([r.depth[v] for r, v in zip(self._records, self._views, strict=True)])
        frames = frames_to_input(rgb, depth, model.config.depth_scale)
        fresh = torch.from_numpy(first).to(device)
        cells = self._state.view(self.num_envs, -1, self._state.shape[-1])
        state = torch.where(fresh[:, None, None], torch.zeros_like(cells), cells).flatten(0, 1)
        x = torch.from_numpy(frames).to(device)
        if model.config.scene_map.odometry:
            emb, self._state = enc.step(x, state, self._placer(torch.from_numpy(motions).float().to(device), fresh))
        else:
            emb, self._state = enc.step(x, state)
        self._score(net.read(emb[:, None]))
        return frames

    def _score(self, view) -> None:
        """The answers to the queries from the model's read-out ``view`` of the batch, and their successes."""
        from activescene.query import listing

        model, net, device = self.model, self.model.network, self.model.device
        classes, listed = listing(net.streams["enumerate"](view, {}), model.config.list_threshold)
        wanted = torch.tensor([class_index(*q) for q in self._queries], device=device)
        found = ((classes == wanted[:, None]) & listed).any(-1).cpu().numpy()
        shapes = torch.tensor([[SHAPES.index(s)] for s, _ in self._queries], device=device)
        colours = torch.tensor([[COLORS.index(c)] for _, c in self._queries], device=device)
        ask = {"shape": shapes, "color": colours, "valid": torch.ones(self.num_envs, 1, dtype=torch.bool)}
        positions = net.streams["class_to_position"](view, ask)["position"][:, -1, 0].double().cpu().numpy()
        for i in range(self.num_envs):
            answer = tuple(float(v) for v in positions[i]) if found[i] else None
            self._answers[i] = np.nan if answer is None else positions[i]
            self._success[i] = answer_success(answer, self._records[i].meta, self._targets[i], int(self._views[i]))

    def _placer(self, motion: torch.Tensor, fresh: torch.Tensor):
        """``SceneMapEncoder.step``'s ``place`` for the batch: each episode's first frame by its pose estimate,
        every later one by the last placed pose moved by the motion (``SceneMapEncoder.place``)."""
        enc = self.model.network.encoder

        def place(estimate: torch.Tensor) -> torch.Tensor:
            start_pose, start_var = enc.place(None, motion, estimate)
            if self._placed is None:
                pose, var = start_pose, start_var
            else:
                keep = fresh[:, None]
                previous = (torch.where(keep, estimate, self._placed[0]), torch.where(keep, start_var, self._placed[1]))
                moved_pose, moved_var = enc.place(previous, motion, estimate)
                pose, var = torch.where(keep, start_pose, moved_pose), torch.where(keep, start_var, moved_var)
            self._placed = (pose, var)
            return pose

        return place

    def _observations(self, frames: np.ndarray) -> dict[str, np.ndarray]:
        images = np.clip(np.round(frames * 255.0), 0, 255).astype(np.uint8)
        return {"image": images, "query": np.stack([query_array(q) for q in self._queries])}

    def _infos(self) -> dict[str, np.ndarray]:
        return {
            "scene": self._scenes.copy(),
            "view": self._views.copy(),
            "frame": self._t + 1,
            "success": self._success.copy(),
            "present": np.array([t is not None for t in self._targets]),
            "answer": self._answers.copy(),
        }

    # -- Gymnasium ------------------------------------------------------------------------------------------------
    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        n = self.num_envs
        if seed is not None:
            self._rngs = episode_rngs(seed, n)
            self._successors = [None] * n  # new generators: what the old ones drew ahead is dropped
        options = checked_options(options, self.OPTIONS)
        pins = episode_pins(options, n)
        query = options.get("query")
        one = query is None or (len(query) == 2 and all(isinstance(q, str) for q in query))
        if not one and (not isinstance(query, list | tuple) or len(query) != n):
            raise ConfigError(f"options['query']: a (shape, colour) pair, or one per episode ({n}), got {query!r}")
        queries = [query] * n if one else list(query)
        for i in range(n):
            self._begin(i, pins["scene"][i], pins["start"][i], queries[i])
        self._placed = None
        frames = self._watch(np.zeros((n, 3)), np.ones(n, bool))
        self._done[:] = False
        return self._observations(frames), self._infos()

    def step(self, actions):
        n = self.num_envs
        actions = np.asarray(actions)
        if actions.shape != (n,) or actions.dtype.kind not in "iu":
            raise ConfigError(
                f"step: expected {n} whole-number actions, one per episode (shape ({n},)), got shape "
                f"{actions.shape} of {actions.dtype}"
            )
        if ((actions < 0) | (actions >= len(LATTICE_MOVES))).any():
            raise ConfigError(f"actions {actions.tolist()}: each must lie in 0..{len(LATTICE_MOVES) - 1}")
        if self._records[0] is None:
            raise RuntimeError("call reset() before step()")
        motions, first = np.zeros((n, 3)), self._done.copy()
        noise = self.model.config.motion_noise()
        for i in range(n):
            if first[i]:  # NEXT_STEP autoreset: this step begins a new episode; its action is ignored
                self._begin(i, None, None, None)
                continue
            self._views[i] = self.table[self._views[i], int(actions[i])]
            before, self._poses[i] = self._poses[i], view_pose(self._records[i].meta, int(self._views[i]))
            motions[i] = odometry_error(planar_motion(before, self._poses[i]), self._rngs[i], noise)
            self._t[i] += 1
        truncated = ~first & (self._t >= self.frames - 1)
        for i in np.flatnonzero(truncated):  # their successors' draws come next: read those scenes meanwhile
            self._draw_successor(int(i))
        old = self._success.copy()
        frames = self._watch(motions, first)
        rewards = np.where(first, 0.0, self._success - old).astype(np.float32)
        self._done = truncated
        return self._observations(frames), rewards, np.zeros(n, bool), truncated, self._infos()

    def render(self):
        if self.render_mode == "rgb_array" and self._records[0] is not None:
            return tuple(r.rgb[v] for r, v in zip(self._records, self._views, strict=True))
        return None

    def close_extras(self, **kwargs: Any) -> None:
        self._reader.shutdown(wait=True, cancel_futures=True)
        self.index.close()
