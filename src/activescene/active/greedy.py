"""``greedy``: a learned view scorer for ``seek`` and ``census`` on the pose lattice (docs/active.md, "Seek and
census").

At every frame the policy scores each of the seven lattice moves with one small network, shared by the moves,
and takes the best. What it reads is what a robot has: the query (seek), its own lattice pose, the occupancy
grid of its depth scans and the colours it has seen (``active.explore``, the baselines' inputs) and the frozen
scene model's own answers so far (the query API). Per move, ``move_features`` turns these into numbers about
the view the move leads to (``FEATURES[task]``): the move itself, whether that view was taken already, its
information gain and frontier, colour blobs in its cone (seen but never large, and all), how many moves from it
the nearest unresolved blob is in a close view, and what the model says there. For seek: whether it lists the
queried class and how surely, and where its map places that class even when it does not list it (distance,
angle off the view's heading, in its cone, within reach, with nothing known in between, moves to a close view
of it). For census: how many objects it lists, and how many of them (and of its unsure ones) lie in the cone.

**The teacher** knows the stored frames (the privileged oracle of the gate, ``evaluate.gate``). A view's quality for
an object is ``min(pixels, QUALITY_PIXELS) / QUALITY_PIXELS`` where the recognition rule recognises it, else 0; an
episode's value is the best quality each object had in any of its frames (seek: the target's; census: the mean over
the room's objects). The utility of a move is the best value the episode can still reach after it, over every
continuation of the moves left (seek: every view within them of the move's view, since any can be reached and stayed
at; census: every sequence). It is exact and costs no rendering. The network regresses it (MSE) on the states it
visits itself: **DAgger** (Ross et al., 2011), round 0 driven by the teacher (with ``EXPLORE`` random moves), every
later round by the network trained on everything gathered so far. Absent seek queries and states where every move
has the same utility teach nothing and are not kept.

``active.greedy_train.train_greedy`` runs the rounds on a train part, scores each round's network on a val part
by the scene model's own answers (seek success, census recall) and keeps the best (val chooses; test is never
read); it resumes from the last finished round. The network and its record go to
``FOLDER/greedy-TASK.safetensors`` and ``.json`` (the weights' SHA-256 in the record, checked on load;
``active.greedy_store``); ``bundle`` carries them.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

from activescene.active.explore import ColourBlobs, frontier_gain, information_gain, viewing_views
from activescene.active.lattice import (
    Agent,
    LatticeScene,
    _recognition_reach,
    paths,
    sequences,
)
from activescene.active.tasks import Recognition, SeekEpisode, answer_success, seek_answer
from activescene.data.targets import odometry
from activescene.models.io import GREEDY_STEM
from activescene.scene.lattice import LATTICE_MOVES
from activescene.scene.world import COLORS, SHAPES, class_index

POLICY_NAME = "greedy"
QUALITY_PIXELS = 40
"""A target view's quality saturates at this many pixels of the target (about 0.7 m away at 64 x 64)."""
EXPLORE = 0.2
"""Round 0: the share of the teacher's moves replaced by a random one (so the data hold the teacher's mistakes'
states too)."""
NEAREST_BLOBS = 6
"""Unresolved blobs whose close views are searched, nearest first."""
CONE = math.radians(35.0)
"""Half-angle of the cone a view is said to look into (the 64 x 64 camera's half field of view is about 30)."""
UNSURE = 0.6
"""census: a listed object whose confidence is below this counts as unsure."""
_COMMON = (
    *(f"move_{m}" for m in LATTICE_MOVES),
    "visited",
    "info_gain",
    "frontier",
    "blob_unresolved_in_cone",
    "blob_any_in_cone",
    "moves_to_blob",
)
FEATURES = {
    "seek": (
        *_COMMON,
        "guess_distance",
        "guess_angle",
        "guess_in_cone",
        "guess_in_reach",
        "guess_clear",
        "moves_to_guess",
        "listed_confidence",
        "listed",
        "frames_left",
        "known",
        *(f"shape_{s}" for s in SHAPES),
    ),
    "census": (*_COMMON, "listed_count", "listed_in_cone", "unsure_in_cone", "frames_left", "known"),
}
"""The numbers each move is scored by, per task (``move_features``)."""
CENSUS_COLOURS = tuple(c for c in COLORS if c != "white")
"""census: the colours whose blobs are kept (white is the occluders')."""


def file_stem(task: str) -> str:
    """``greedy-seek`` / ``greedy-census``: the policy's two files beside a model."""
    return GREEDY_STEM.replace("seek", task)


class Scorer(nn.Module):
    """(..., 7, F) move features -> (..., 7) predicted utility, one MLP shared by the moves; ``seed`` draws its
    initial weights (so training is reproducible)."""

    def __init__(self, features: int, hidden: int = 64, seed: int = 0) -> None:
        super().__init__()
        torch.manual_seed(seed)
        self.net = nn.Sequential(
            nn.Linear(features, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, 1)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x).squeeze(-1)


# -- one episode as the policy sees it ------------------------------------------------------------------------------
class Watch:
    """One episode: the robot's grid and colour blobs (seek: the query's colour; census: every colour but the
    occluders' white), the scene model watching the views taken (told the motion with its odometry error, drawn
    as ``evaluate.lattice.perceive`` draws it), and its answers (seek: success after each frame; census: the
    recall of its listing)."""

    def __init__(
        self,
        model,
        scene: LatticeScene,
        rays,
        table,
        distances,
        episode,
        recognition: Recognition,
        frames: int,
        noise_seed,
    ) -> None:
        self.model, self.scene, self.rays, self.table, self.distances = model, scene, rays, table, distances
        self.episode, self.recognition, self.frames, self.noise_seed = episode, recognition, frames, noise_seed
        self.task = "seek" if isinstance(episode, SeekEpisode) else "census"
        start = episode.start if self.task == "seek" else episode[1]
        colours = (episode.colour,) if self.task == "seek" else CENSUS_COLOURS
        self.blobs = [ColourBlobs(rays, c) for c in colours]
        self.agent = Agent(rays, scene, table, distances, start)
        self.seen = model.observe()
        self.views: list[int] = []
        self.moves: list[int] = []
        self.success: list[float] = []
        self.reach = _recognition_reach(rays.f, recognition.min_pixels)
        self.watch(start)

    def watch(self, view: int, move: int | None = None) -> None:
        self.views.append(view)
        if move is not None:
            self.moves.append(move)
        self.agent.observe(view)
        for blobs in self.blobs:
            blobs.observe(view, self.scene.rgb[view], self.scene.depth[view])
        odo = self.model.config.scene_map.odometry
        motion = None
        if odo:  # the same draws as perceive() over the whole path (numpy draws rows in order)
            rng = np.random.default_rng(self.noise_seed)
            motion = odometry(self.scene.meta, np.asarray(self.views), rng, self.model.config.motion_noise())[-1]
        self.seen.perceive(self.scene.rgb[view], self.scene.depth[view], motion)
        if self.task == "seek":
            e = self.episode
            self.answer = seek_answer(self.seen, e.shape, e.colour)
            self.success.append(answer_success(self.answer, self.scene.meta, e.target, view))
        else:
            self.listed = self.seen.objects()
            truth = {o["class"] for o in self.scene.meta["objects"]}
            self.success.append(len({o.class_index for o in self.listed} & truth) / len(truth))

    def features(self) -> np.ndarray:
        """(7, len(FEATURES[task])) float32: what each move leads to, as the robot can tell."""
        return move_features(self)


def _in_cone(rays, views: np.ndarray, points: np.ndarray, reach: float) -> np.ndarray:
    """(len(views), len(points)) bool: the point lies within ``CONE`` of the view's heading and ``reach`` of it."""
    along = points[None, :, :] - rays.feet[views][:, None, :]
    dist = np.hypot(along[..., 0], along[..., 1])
    off = np.abs(
        (np.arctan2(along[..., 1], along[..., 0]) - rays.headings[views][:, None] + math.pi) % (2 * math.pi) - math.pi
    )
    return (off <= CONE) & (dist <= reach)


def _moves_to_look(w: Watch, nxt: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(7,) fewest moves from each next view to a view looking closely at any of ``points`` (capped at 4)."""
    best = np.full(len(nxt), 4.0)
    for point in points:
        goals = viewing_views(w.rays, w.agent.grid, point, w.reach, CONE)
        if len(goals):
            best = np.minimum(best, w.distances[nxt][:, goals].min(axis=1))
    return np.minimum(best, 4.0)


def _blob_points(blobs: ColourBlobs) -> np.ndarray:
    """(M, 2) centres of every cell where the colour was seen."""
    from activescene.active.explore import BLOB_CELL
    from activescene.scene.world import ROOM_HALF_EXTENT

    i, j = np.divmod(np.flatnonzero(blobs.best > 0), blobs.side)
    return np.stack([(j + 0.5) * BLOB_CELL - ROOM_HALF_EXTENT, (i + 0.5) * BLOB_CELL - ROOM_HALF_EXTENT], -1)


def move_features(w: Watch) -> np.ndarray:
    rays, grid, view = w.rays, w.agent.grid, w.agent.view
    nxt = w.table[view]
    names = FEATURES[w.task]
    out = np.zeros((len(nxt), len(names)), np.float32)
    col = {name: i for i, name in enumerate(names)}
    out[np.arange(len(nxt)), np.arange(len(nxt))] = 1.0  # the move itself
    out[:, col["visited"]] = [float(v in w.views) for v in nxt]
    out[:, col["info_gain"]] = [information_gain(rays, grid, int(v)) / 100.0 for v in nxt]
    out[:, col["frontier"]] = [frontier_gain(rays, grid, int(v)) / 100.0 for v in nxt]
    unresolved = np.concatenate([b.unresolved(w.recognition.min_pixels) for b in w.blobs])
    every = np.concatenate([_blob_points(b) for b in w.blobs])
    if len(unresolved):
        out[:, col["blob_unresolved_in_cone"]] = _in_cone(rays, nxt, unresolved, w.reach).sum(1) / 5.0
        here = rays.feet[view]
        nearest = unresolved[np.argsort(np.hypot(*(unresolved - here).T))[:NEAREST_BLOBS]]
        out[:, col["moves_to_blob"]] = _moves_to_look(w, nxt, nearest) / 4.0
    else:
        out[:, col["moves_to_blob"]] = 1.0
    if len(every):
        out[:, col["blob_any_in_cone"]] = _in_cone(rays, nxt, every, w.reach).sum(1) / 5.0
    out[:, col["frames_left"]] = (w.frames - len(w.views) - 1) / max(1, w.frames - 1)
    out[:, col["known"]] = float((grid > 0).mean())
    from activescene.query import ego_to_room

    base = w.scene.meta["views"][view]["base_to_world"]  # the robot's own lattice pose, as the baselines know it
    if w.task == "census":
        out[:, col["listed_count"]] = len(w.listed) / 10.0
        if w.listed:
            points = np.array([ego_to_room(base, o.position)[:2] for o in w.listed])
            unsure = np.array([o.confidence < UNSURE for o in w.listed])
            cone = _in_cone(rays, nxt, points, w.reach)
            out[:, col["listed_in_cone"]] = cone.sum(1) / 5.0
            out[:, col["unsure_in_cone"]] = cone[:, unsure].sum(1) / 5.0
        return out
    e = w.episode
    guess = w.seen.position_of(e.shape, e.colour, listed_only=False)
    point = ego_to_room(base, guess.position)[:2]
    along = point[None, :] - rays.feet[nxt]
    dist = np.hypot(along[:, 0], along[:, 1])
    off = np.abs((np.arctan2(along[:, 1], along[:, 0]) - rays.headings[nxt] + math.pi) % (2 * math.pi) - math.pi)
    out[:, col["guess_distance"]] = dist / 3.0
    out[:, col["guess_angle"]] = off / math.pi
    out[:, col["guess_in_cone"]] = off <= CONE
    out[:, col["guess_in_reach"]] = (off <= CONE) & (dist <= w.reach)
    clear = set(viewing_views(rays, grid, point, 10.0, math.pi).tolist())
    out[:, col["guess_clear"]] = [float(int(v) in clear) for v in nxt]
    out[:, col["moves_to_guess"]] = _moves_to_look(w, nxt, point[None]) / 4.0
    listed = {o.class_index: o.confidence for o in w.seen.objects()}
    out[:, col["listed_confidence"]] = listed.get(class_index(e.shape, e.colour), 0.0)
    out[:, col["listed"]] = float(w.answer is not None)
    out[:, col[f"shape_{e.shape}"]] = 1.0
    return out


# -- the teacher ----------------------------------------------------------------------------------------------------
def view_quality(scene: LatticeScene) -> np.ndarray:
    """(V, N) how well each view shows each object: its pixels (capped at ``QUALITY_PIXELS``) /
    ``QUALITY_PIXELS`` where the recognition rule recognises it, else 0."""
    pixels = np.array([[o["pixels"] for o in view["objects"]] for view in scene.meta["views"]], np.float64)
    return np.where(scene.recognised, np.minimum(pixels, QUALITY_PIXELS) / QUALITY_PIXELS, 0.0)


def move_utility(
    quality: np.ndarray, distances: np.ndarray, nxt: np.ndarray, taken: list[int], moves_left: int
) -> np.ndarray:
    """(7,) seek's teacher: the best view quality (``quality`` (V,), the target's) the episode can still have
    after each move, over the views taken and every view within ``moves_left`` moves of the move's view."""
    reachable = distances[nxt] <= moves_left  # (7, V)
    ahead = np.where(reachable, quality[None, :], 0.0).max(axis=1)
    return np.maximum(ahead, quality[taken].max())


def census_utility(
    quality: np.ndarray, table: np.ndarray, nxt: np.ndarray, taken: list[int], moves_left: int
) -> np.ndarray:
    """(7,) census's teacher: the best mean over the objects of their best quality (``quality`` (V, N)) the
    episode can still reach after each move, over every sequence of the ``moves_left`` moves after it."""
    so_far = quality[taken].max(axis=0)  # (N,)
    seqs = sequences(moves_left + 1)
    out = np.empty(len(nxt))
    for m, view in enumerate(nxt):
        ahead = quality[paths(table, int(view), seqs)].max(axis=1)  # (S, N) best quality along each continuation
        out[m] = np.maximum(ahead, so_far[None, :]).mean(axis=1).max()
    return out


# -- acting ---------------------------------------------------------------------------------------------------------
def choose_move(scorer: Scorer, features: np.ndarray) -> int:
    with torch.no_grad():
        return int(scorer(torch.from_numpy(features)).argmax())


def run_episode(
    model,
    scorer: Scorer | None,
    scene,
    rays,
    table,
    distances,
    episode,
    frames: int,
    recognition: Recognition,
    noise_seed,
    rng: np.random.Generator | None = None,
    collect: bool = False,
) -> tuple[Watch, list[tuple[np.ndarray, np.ndarray]]]:
    """One episode (a ``SeekEpisode``, or census's (scene, start)), moves by ``scorer`` (None: the teacher, with
    ``EXPLORE`` random moves drawn from ``rng``). With ``collect``, the (features, teacher utilities) of every
    state that teaches something."""
    w = Watch(model, scene, rays, table, distances, episode, recognition, frames, noise_seed)
    quality = view_quality(scene)
    if w.task == "seek":
        quality = quality[:, episode.target] if episode.target is not None else None
    data = []
    for _ in range(frames - 1):
        feats = w.features()
        utility = None
        left = frames - len(w.views) - 1
        if quality is not None:
            nxt = table[w.agent.view]
            utility = (
                move_utility(quality, distances, nxt, w.views, left)
                if w.task == "seek"
                else census_utility(quality, table, nxt, w.views, left)
            )
            if collect and np.ptp(utility) > 1e-9:
                data.append((feats, utility.astype(np.float32)))
        if scorer is not None:
            move = choose_move(scorer, feats)
        elif utility is None or rng.random() < EXPLORE:
            move = int(rng.integers(len(LATTICE_MOVES)))
        else:
            best = np.flatnonzero(utility >= utility.max() - 1e-9)
            move = int(rng.choice(best))
        w.watch(int(table[w.agent.view, move]), move)
    return w, data
