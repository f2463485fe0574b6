"""Active-vision tasks on the pose lattice where the choice of view decides (docs/active.md, "Seek and census").

- ``seek``: an episode is given a query (shape, colour). In ``PRESENT_SHARE`` of the episodes the class is in
  the room; the absent queries are spread over the classes so that every class is present in the same share
  of its episodes, so the query alone says nothing about the answer. After each frame the answer is where the
  object is, or that it is not there. Success after frame k: the right presence answer and, if present, the
  position within ``SEEK_RADIUS``.
- ``census``: list every object within a small budget of frames; recall = objects listed right over objects
  present.

Until a scene model reads the cluttered split, what a view shows is judged by a **recognition rule** on the
stored ground truth (``Recognition``): an object is recognised in a view when it covers at least
``min_pixels`` pixels there and, for a ``hollow_cube``, the view looks along its open axis (seen across it, a
hollow cube is a cube). An observer that answers exactly what the rule has recognised is the *perfect reader*:
its answers are right whenever the target was recognised, and "not there" otherwise (so an absent query is
always answered right). Every number of the gate (``activescene.evaluate.gate``) is this reader's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from activescene.errors import ConfigError
from activescene.scene.types import refuse_repeated_classes
from activescene.scene.world import NUM_CLASSES, THESIS, class_index, world_of

PRESENT_SHARE = 0.8
"""Share of ``seek`` episodes whose query class is in the room."""
SEEK_RADIUS = 0.3
"""A ``seek`` answer is right when it is within this distance of the target (metres)."""
TASKS = ("census", "seek")
DEFAULT_FRAMES = {"seek": 4, "census": 3}
"""Each task's budget of frames (the gate's): seek after 4 frames, census after 3."""


@dataclass(frozen=True)
class Recognition:
    """When a view shows an object well enough to name it (the perfect reader's rule)."""

    min_pixels: int = 10
    """Fewest pixels of the object in the view (at 64 x 64 a 0.2 m object covers about 30 from 1 m, 10 from
    1.8 m; chosen with the gate's sweep, docs/active.md)."""
    hollow_axis_deg: float = 45.0
    """A hollow cube is recognised only from within this angle of its open axis (its own x axis). At 45 degrees
    its open end and its side show the same area; within it the opening is the face turned most to the camera.
    (30 was tried first: the seek gate's oracle then fails, docs/active.md.)"""

    def __post_init__(self) -> None:
        if isinstance(self.min_pixels, bool) or not isinstance(self.min_pixels, int) or self.min_pixels < 1:
            raise ConfigError(f"min_pixels: expected a whole number of pixels >= 1, got {self.min_pixels!r}")
        if not (isinstance(self.hollow_axis_deg, int | float) and 0.0 < self.hollow_axis_deg <= 90.0):
            raise ConfigError(f"hollow_axis_deg: expected degrees in (0, 90], got {self.hollow_axis_deg!r}")

    def table(self, meta: dict) -> np.ndarray:
        """(V, N) bool: whether view v recognises object n (``meta['objects']`` order) of one scene's JSON."""
        objects = meta["objects"]
        pixels = np.array([[o["pixels"] for o in view["objects"]] for view in meta["views"]], np.int64)
        seen = pixels >= self.min_pixels
        feet = np.array([np.asarray(view["cam_to_world"])[:2, 3] for view in meta["views"]])
        for n, obj in enumerate(objects):
            if obj["shape"] != "hollow_cube":
                continue
            along = np.asarray(obj["position"][:2]) - feet  # from each camera to the object
            angle = np.arctan2(along[:, 1], along[:, 0]) - obj["yaw"]
            off_axis = np.degrees(np.abs(np.arcsin(np.abs(np.sin(angle)))))  # 0 along the axis (either way)
            seen[:, n] &= off_axis <= self.hollow_axis_deg
        return seen


@dataclass(frozen=True)
class SeekEpisode:
    """One ``seek`` episode: the scene (its index in the part), the start view and the query."""

    scene: int
    start: int
    shape: str
    colour: str
    target: int | None
    """Index of the queried object in the scene's ``objects``; None: the class is not in the room."""

    @property
    def present(self) -> bool:
        return self.target is not None


def refuse_other_world(meta: dict, task: str) -> None:
    """The seek and census tasks are defined on the thesis's world (its 35 classes: the queries' balance, the
    listing's scoring); a scene of another world is refused, naming it."""
    world = world_of(meta)
    if world.shape_names != THESIS.shape_names:
        raise ConfigError(
            f"scene {meta.get('id')}: of world {world.name!r} ({', '.join(world.shape_names)}); the {task} task is "
            'defined on the thesis\'s world (docs/world.md, "Worlds")'
        )


def seek_episodes(metas: list[dict], episodes: int, seed: int = 0) -> list[SeekEpisode]:
    """``episodes`` seek episodes over the scenes ``metas`` (episode i reads scene i mod len(metas)).

    A random ``PRESENT_SHARE`` of the episodes ask for an object of their scene (uniform among its objects); the
    others for a class not in it, chosen so that each class's absent count follows its present count (each
    absent episode takes the class furthest below ``(1 - share) / share`` of its present count, among the classes
    its scene lacks; ties broken by the seed). The start view is uniform over the scene's views.
    """
    if episodes < 1 or not metas:
        raise ConfigError(f"seek_episodes: need at least one episode and one scene, got {episodes} and {len(metas)}")
    for meta in metas:
        refuse_repeated_classes(meta, "the seek task (its target is the one object of the asked class)")
        refuse_other_world(meta, "seek")
    rng = np.random.default_rng([seed, 7])
    order = rng.permutation(episodes)
    absent = set(order[: int(round(episodes * (1.0 - PRESENT_SHARE)))].tolist())
    scenes = [i % len(metas) for i in range(episodes)]
    starts = rng.integers(0, [len(metas[s]["views"]) for s in scenes])
    targets: list[int | None] = [None] * episodes
    present_count = np.zeros(NUM_CLASSES)
    for i in range(episodes):
        if i not in absent:
            objects = metas[scenes[i]]["objects"]
            targets[i] = int(rng.integers(len(objects)))
            present_count[objects[targets[i]]["class"]] += 1
    absent_count = np.zeros(NUM_CLASSES)
    ratio = (1.0 - PRESENT_SHARE) / PRESENT_SHARE
    classes: list[int] = [0] * episodes
    for i in range(episodes):
        objects = metas[scenes[i]]["objects"]
        if targets[i] is not None:
            classes[i] = objects[targets[i]]["class"]
            continue
        deficit = ratio * present_count - absent_count + rng.uniform(0.0, 1e-6, NUM_CLASSES)
        deficit[[o["class"] for o in objects]] = -np.inf
        classes[i] = int(np.argmax(deficit))
        absent_count[classes[i]] += 1
    from activescene.scene.world import class_name

    out = []
    for i in range(episodes):
        shape, colour = class_name(classes[i])
        out.append(SeekEpisode(scenes[i], int(starts[i]), shape, colour, targets[i]))
    return out


def census_starts(metas: list[dict], episodes: int, seed: int = 0) -> list[tuple[int, int]]:
    """(scene, start view) of ``episodes`` census episodes: scene i mod len(metas), start uniform."""
    for meta in metas:
        refuse_repeated_classes(meta, "the census task (it scores a listing by the room's set of classes)")
        refuse_other_world(meta, "census")
    rng = np.random.default_rng([seed, 11])
    scenes = [i % len(metas) for i in range(episodes)]
    return [(s, int(v)) for s, v in zip(scenes, rng.integers(0, [len(metas[s]["views"]) for s in scenes]), strict=True)]


def seek_success(recognised: np.ndarray, episode: SeekEpisode, views: list[int]) -> np.ndarray:
    """(len(views),) float: the perfect reader's success after each frame of ``views`` (the target recognised in
    some frame so far; an absent query is always answered right)."""
    if episode.target is None:
        return np.ones(len(views))
    return np.maximum.accumulate(recognised[views, episode.target]).astype(np.float64)


def census_recall(recognised: np.ndarray, views: list[int]) -> np.ndarray:
    """(len(views),) float: the share of the scene's objects recognised in some frame so far."""
    return np.logical_or.accumulate(recognised[views], axis=0).mean(axis=1)


def seek_answer(seen, shape: str, colour: str) -> tuple[float, float, float] | None:
    """A query-API scene's answer to a seek query: the object's position (x, y, z) in the ego frame of the latest
    view (``position_of``, as a robot would walk to it), or None (not there)."""
    found = seen.position_of(shape, colour)
    return None if found is None else tuple(float(v) for v in found.position)


def answer_success(answer: tuple[float, float, float] | None, meta: dict, target: int | None, view: int) -> float:
    """1.0 when a seek answer is right: "not there" (None) for an absent query; for a present one an ego position
    of view ``view`` that lies within ``SEEK_RADIUS`` of the target ``meta['objects'][target]`` on the floor plan
    (placed with the view's true pose: the answer is scored where it is relative to the robot, as class ->
    position is, not through the model's estimate of where the robot stands in the room)."""
    if target is None or answer is None:
        return float(target is None and answer is None)
    from activescene.query import ego_to_room

    room = ego_to_room(meta["views"][view]["base_to_world"], answer)[:2]
    truth = np.asarray(meta["objects"][target]["position"][:2])
    return float(np.linalg.norm(room - truth) <= SEEK_RADIUS)


def first_success(curve: np.ndarray) -> int | None:
    """The 1-based frame of the first success of a 0/1 curve; None if never."""
    hits = np.flatnonzero(curve > 0.5)
    return int(hits[0]) + 1 if len(hits) else None


def spl(
    episode: SeekEpisode,
    recognised: np.ndarray,
    distances: np.ndarray,
    views: list[int],
    moves: list[int],
    curve: np.ndarray | None = None,
) -> float:
    """Success weighted by path length: 0 when the episode fails; else l / max(p, l), with l the fewest moves from
    the start to a view that recognises the target and p the moves the agent made (``stay`` is free) up to its
    first success. An absent query right from frame 1 gives 1 (l = p = 0). ``curve``: the success after each
    frame (a model's answers); default the perfect reader's. A success the rule says no view allows counts
    with l = p."""
    curve = seek_success(recognised, episode, views) if curve is None else np.asarray(curve)
    first = first_success(curve)
    if first is None:
        return 0.0
    if episode.target is None:
        return 1.0
    goal = np.flatnonzero(recognised[:, episode.target])
    taken = sum(1 for m in moves[: first - 1] if m != 0)
    shortest = int(distances[episode.start, goal].min()) if len(goal) else taken
    return 1.0 if max(taken, shortest) == 0 else shortest / max(taken, shortest)


def query_class(episode: SeekEpisode) -> int:
    return class_index(episode.shape, episode.colour)


def check_budget(frames: int, limit: int = 8) -> None:
    """Exact oracles enumerate 7^(frames - 1) move sequences: refuse budgets past ``limit`` frames."""
    if not 1 <= frames <= limit:
        raise ConfigError(
            f"--frames: an exact oracle over 7^(frames - 1) move sequences needs 1..{limit} frames, got {frames}"
        )


def angle_diff(a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray:
    """Signed difference a - b of angles in radians, wrapped into [-pi, pi)."""
    return (np.asarray(a) - np.asarray(b) + math.pi) % (2.0 * math.pi) - math.pi
