"""Fixtures: tiny configs (32 x 32, 4 views), one GL renderer per test session."""

from __future__ import annotations

import dataclasses

import pytest

from activescene.data.config import DatasetConfig
from activescene.render.base import RenderConfig, make_renderer
from activescene.scene.config import CameraConfig, SceneConfig


def tiny_scene_config(resolution: int = 32, views: int = 4, **scene) -> SceneConfig:
    return SceneConfig(camera=CameraConfig(width=resolution, height=resolution, views=views), **scene)


def tiny_dataset_config(resolution: int = 32, views: int = 4, scenes_per_shard: int = 2, **kw) -> DatasetConfig:
    base = DatasetConfig(scene=tiny_scene_config(resolution, views), scenes_per_shard=scenes_per_shard)
    return dataclasses.replace(base, **kw)


@pytest.fixture(scope="session")
def gl_renderer():
    renderer = make_renderer(RenderConfig(backend="opengl"))
    yield renderer
    renderer.close()


@pytest.fixture(scope="session")
def ray_renderer():
    return make_renderer(RenderConfig(backend="raycast"))
