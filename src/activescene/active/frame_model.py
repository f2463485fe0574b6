"""The scene model as the active environments see it (``env.py``, ``env_vector.py``): ``FrameModel`` takes one
frame at a time and gives the observation, the stream losses and the listing's success; ``view_clip`` is the
clip of one pre-rendered view; and the checks every environment runs on its arguments and options."""

from __future__ import annotations

import numbers
from concurrent.futures import Future
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces

from activescene.data.clips import collate, make_clip
from activescene.data.codec import SceneRecord
from activescene.data.index import SceneIndex
from activescene.data.targets import frames_to_input, object_labels
from activescene.devices import resolve_device
from activescene.errors import ConfigError
from activescene.models.io import load
from activescene.models.model import SceneModel

OBSERVATIONS = ("frame", "image", "embedding", "map")


REWARDS = ("loss", "success")


class FrameModel:
    """The scene model behind every environment: one batched call per step for any number of episodes.

    ``watch(clips, states)`` takes the T = 1 clip (arrays) of each episode's current view and each episode's encoder
    state, and returns the observations, the summed supervised loss and the enumerate success of each, and
    the new states.
    """

    def __init__(
        self,
        model: SceneModel | str | Path,
        device: str,
        observation: str,
        include_embedding: bool,
        reward: str,
        odometry: bool = False,
    ) -> None:
        if observation not in OBSERVATIONS:
            raise ConfigError(f"observation {observation!r}: expected one of {', '.join(OBSERVATIONS)}")
        if reward not in REWARDS:
            raise ConfigError(f"reward {reward!r}: expected loss or success")
        self.device = resolve_device(device)  # refused before any weights are read
        if not isinstance(model, SceneModel | str | Path) or not str(model).strip():
            raise ConfigError(
                f"model: expected a bundled model's name, a run folder or a SceneModel, got {model!r:.60}"
            )
        self.model = model if isinstance(model, SceneModel) else load(model, self.device).model
        self.model.eval()
        if not odometry:  # the environments that tell the model the agent's motion say so
            from activescene.active.rollout import check_no_odometry

            check_no_odometry(self.model)
        kind = self.model.encoder.embedding_kind
        if observation == "map" and kind != "map":
            raise ConfigError(
                f"observation 'map' needs a scene_map model; this one's encoder is {self.model.config.encoder}"
            )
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
            obs = [
                {"frame": frames[i].cpu().numpy(), "embedding": emb[i].cpu().numpy().astype(np.float32)}
                for i in range(N)
            ]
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


class EpisodeState:
    """One episode's scene, place, frame count and encoder state."""

    def __init__(self) -> None:
        self.record: SceneRecord | None = None
        self.scene = -1
        self.state: Any = None
        self.t = 0
        self.view = 0
        self.last = (0.0, 0.0)  # (loss, success) after the latest frame
        self.upcoming: Upcoming | None = None  # the vector env's next episode, drawn and being read


class Upcoming:
    """The scene and start of an episode's successor, drawn from its generator as its ``_begin`` would, and
    the scene's read running in the background; ``rng_state`` is the generator before the draws, so a reset
    that pins or reseeds the episode can take them back."""

    def __init__(self, scene: int, start: int, rng_state: dict, record: Future) -> None:
        self.scene, self.start, self.rng_state, self.record = scene, start, rng_state, record


MAX_EPISODE_FRAMES = 10_000
"""Most frames of an environment's episode: a bound against a count typed wrong (1e9), far past any task's."""


def whole(what: str, value: Any, low: int | None = 0, high: int | None = None) -> int:
    """``value`` as an int, or a one-line ``ConfigError`` naming ``what``: a whole number (not a bool, not a float
    such as 2.5 or nan) of at least ``low`` (None: any) and at most ``high`` (None: any)."""
    too_small = low is not None and isinstance(value, numbers.Integral) and value < low
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral) or too_small:
        bound = "" if low is None else f" >= {low}"
        raise ConfigError(f"{what}: expected a whole number{bound}, got {value!r}")
    if high is not None and value > high:
        raise ConfigError(f"{what}: at most {high:,}, got {value!r}")
    return int(value)


def start_view(value: Any, views: int) -> int:
    """``options['start']`` as a view index in 0..views - 1, or a one-line ``ConfigError`` (a view past the last
    is refused, as a scene past the last is, never taken modulo: on a lattice that has no meaning)."""
    view = whole("options['start']", value)
    if view >= views:
        raise ConfigError(f"options['start'] = {view} outside 0..{views - 1} (the part's views)")
    return view


def episode_rngs(seed: Any, n: int) -> list[np.random.Generator]:
    """A batched ``reset``'s ``seed``: one whole number s (episode i seeded with s + i, as a single environment's
    reset with seed s + i) or one per episode, as generators; anything else a one-line ``ConfigError``."""
    seeds = list(seed) if isinstance(seed, list | tuple) else [whole("seed", seed) + i for i in range(n)]
    if len(seeds) != n:
        raise ConfigError(f"reset(seed=...): {len(seeds)} seeds for {n} episodes")
    return [np.random.default_rng(whole("seed", s)) for s in seeds]


def episode_pins(options: dict[str, Any], n: int) -> dict[str, list[int | None]]:
    """A batched ``reset``'s ``scene`` and ``start`` options, each one value or one per episode, as ``n`` whole
    numbers or None (not pinned) per key; anything else is a one-line ``ConfigError`` naming the option."""
    pins = {}
    for key in ("scene", "start"):
        value = options.get(key)
        try:
            values = [None] * n if value is None else list(np.broadcast_to(np.asarray(value, dtype=object), n))
        except ValueError:
            raise ConfigError(f"options['{key}']: one value, or one per episode ({n}), got {value!r}") from None
        pins[key] = [v if v is None else whole(f"options['{key}']", v) for v in values]
    return pins


def one_part(data: Any, flag: str = "data", example: str = "data/cpu-small/occluded/val") -> None:
    """The environments, the gate and the lattice evaluation read one part (a folder with ``manifest.json``),
    never a root of several, which would mix rigs, splits, and train, val and test scenes; ``flag`` names the
    argument in the refusal and ``example`` is a part to name instead."""
    if not isinstance(data, str | Path) or not str(data).strip():
        raise ConfigError(f"{flag}: expected the path of one part, got {data!r:.60}")
    part = Path(data)
    if not part.exists():
        raise ConfigError(f"{flag} {part}: no such folder")
    if not (part / "manifest.json").exists():
        raise ConfigError(f"{flag} {part}: not a part (no manifest.json); name one part, e.g. {example}")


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
