"""``activescene/Census-v0`` (``CensusEnv``): list every object of a cluttered room in a few looks, on a lattice
part, and its vector version (``CensusVectorEnv``): ``Seek-v0`` (``active.seek_env``) without a query, scored by
the listing's recall."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from activescene.active.register import CENSUS_STEPS
from activescene.active.seek_env import SeekEnv
from activescene.active.seek_env_vector import SeekVectorEnv

CENSUS_FRAMES = CENSUS_STEPS + 1
"""Frames of a ``Census-v0`` episode by default: the start and 2 moves (census@3, the gate's budget)."""


def census_score(listed: set[int], objects: list[dict]) -> tuple[float, float]:
    """(recall, precision) of a listing of class indices against the scene's objects (precision 1 for an empty
    listing), as ``evaluate-active --task census`` scores it."""
    truth = {o["class"] for o in objects}
    right = len(listed & truth)
    return right / len(truth), right / len(listed) if listed else 1.0


class CensusEnv(SeekEnv):
    """``activescene/Census-v0``: list every object of a cluttered room in a few looks, on a lattice part.

    As ``Seek-v0`` without a query: the model lists the room after every frame (the query API's ``objects``,
    the enumerate stream at the model's ``list_threshold``), and the reward is the change of the listing's recall
    (objects listed right over objects present), so an episode's rewards sum to its last recall minus its
    first. Observation: ``{"image": (4, H, W) uint8}``. ``info``: the view, the frame, ``recall``,
    ``precision`` and ``listed`` (the class indices listed). ``reset(options=...)`` takes ``scene`` and
    ``start``. Default 3 frames (the registered limit is 2 steps; with ``frames=F`` pass ``max_episode_steps=F -
    1`` too)."""

    OPTIONS = ("scene", "start")
    FRAMES = CENSUS_FRAMES
    STREAMS = ("enumerate",)

    @staticmethod
    def _space(height: int, width: int) -> spaces.Dict:
        return spaces.Dict({"image": spaces.Box(0, 255, (4, height, width), np.uint8)})

    def _draw_task(self, options: dict[str, Any], rng: np.random.Generator) -> None:
        self.query, self.target = None, None

    def _watch(self, motion: np.ndarray) -> float:
        odo = self.model.config.scene_map.odometry
        self.seen.perceive(self._record.rgb[self.view], self._record.depth[self.view], motion if odo else None)
        self.listed = sorted({o.class_index for o in self.seen.objects()})
        self.recall, self.precision = census_score(set(self.listed), self._record.meta["objects"])
        return self.recall

    def _observation(self) -> dict[str, np.ndarray]:
        return {"image": self._image()}

    def _info(self) -> dict[str, Any]:
        return {
            "view": self.view,
            "frame": self.t + 1,
            "recall": self.recall,
            "precision": self.precision,
            "listed": self.listed,
        }


class CensusVectorEnv(SeekVectorEnv):
    """``num_envs`` episodes of ``Census-v0`` stepped together (``gym.make_vec("activescene/Census-v0", ...)``),
    as ``SeekVectorEnv`` batches ``Seek-v0``: episode i after ``reset(seed=s)`` replays a single ``Census-v0``
    seeded s + i. ``infos`` hold per episode ``scene``, ``view``, ``frame``, ``recall``, ``precision`` and
    ``listed`` (how many classes the model lists)."""

    OPTIONS = CensusEnv.OPTIONS
    single = CensusEnv

    def _draw_task(self, i: int, query, rng: np.random.Generator) -> None:
        self._queries[i], self._targets[i] = None, None

    def _score(self, view) -> None:
        from activescene.query import listing

        net = self.model.network
        classes, listed = listing(net.streams["enumerate"](view, {}), self.model.config.list_threshold)
        self._listed = []
        self._precision = np.zeros(self.num_envs)
        for i in range(self.num_envs):
            names = set(classes[i][listed[i]].tolist())
            self._listed.append(len(names))
            self._success[i], self._precision[i] = census_score(names, self._records[i].meta["objects"])

    def _observations(self, frames: np.ndarray) -> dict[str, np.ndarray]:
        return {"image": np.clip(np.round(frames * 255.0), 0, 255).astype(np.uint8)}

    def _infos(self) -> dict[str, np.ndarray]:
        return {
            "scene": self._scenes.copy(),
            "view": self._views.copy(),
            "frame": self._t + 1,
            "recall": self._success.copy(),
            "precision": self._precision.copy(),
            "listed": np.array(self._listed),
        }
