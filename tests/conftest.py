"""Fixtures: tiny configs (32 x 32, 4 views), one GL renderer per test session."""

from __future__ import annotations

import colorsys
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


EXPECTED_HUE = {"red": 0.0, "yellow": 1 / 6, "green": 1 / 3, "blue": 2 / 3, "purple": 5 / 6}


def check_object_hues(scene, out, tolerance: float = 0.05, max_grey_saturation: float = 0.1) -> set[str]:
    """Assert each object's mean colour (where it covers >= 20 pixels) has its colour's hue; the colours seen."""
    seen = set()
    for obj in scene.objects:
        pixels = out.rgb[out.mask == obj.id]
        if len(pixels) < 20:
            continue
        r, g, b = pixels.mean(0) / 255
        hue, _, sat = colorsys.rgb_to_hls(r, g, b)
        if obj.color in EXPECTED_HUE:
            distance = min(abs(hue - EXPECTED_HUE[obj.color]), 1 - abs(hue - EXPECTED_HUE[obj.color]))
            assert distance < tolerance, f"{scene.id}: {obj.color} {obj.shape}: hue {hue:.3f}"
        else:
            assert sat < max_grey_saturation, f"{scene.id}: {obj.color} {obj.shape} is not grey: saturation {sat:.2f}"
        seen.add(obj.color)
    return seen


@pytest.fixture(scope="session")
def gl_renderer():
    renderer = make_renderer(RenderConfig(backend="opengl"))
    yield renderer
    renderer.close()


@pytest.fixture(scope="session")
def ray_renderer():
    return make_renderer(RenderConfig(backend="raycast"))


TINY_MODEL = {
    "resolution": 32,
    "channels": 8,
    "conv_layers": 3,
    "convlstm_conv_layers": 2,
    "recurrent_size": 32,
    "embedding": 32,
    "fc_layers": 2,
    "head_hidden": 16,
    "scene_map": {
        "size": 8,
        "cell_channels": 4,
        "stem_channels": 8,
        "feature_channels": 8,
        "evidence_channels": 8,
        "reader_channels": 8,
        "blocks": 1,
    },
}


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory):
    """A tiny dataset root: clear/train (8 scenes) and occluded/test (4 scenes), 32 x 32, 6 views."""
    from activescene.data.generate import generate

    root = tmp_path_factory.mktemp("tiny-data")
    config = tiny_dataset_config(resolution=32, views=6, scenes_per_shard=4)
    generate(root, "clear", "train", 8, config, base_seed=1, progress=False)
    generate(root, "occluded", "test", 4, config, base_seed=1, progress=False)
    return root


def tiny_run_config(root, **train):
    """A RunConfig for the tiny dataset: a tiny model, a few steps, no loader workers."""
    from activescene.config import from_dict
    from activescene.train.config import RunConfig

    defaults = {
        "train_data": [str(root / "clear" / "train")],
        "batch_size": 4,
        "clip_length": 4,
        "updates": 6,
        "log_every": 1,
        "checkpoint_every": 3,
        "num_workers": 0,
        "warmup_updates": 1,
        "lr": 3e-3,
    }
    return from_dict(RunConfig, {"model": tiny_model(**train.pop("model", {})), "train": {**defaults, **train}})


def tiny_model(**kw) -> dict:
    """The tiny model config (a dict) with ``kw`` over it; ``model.scene_map`` fields go by their own names."""
    import dataclasses

    from activescene.models.config import SceneMapConfig

    nested = {f.name for f in dataclasses.fields(SceneMapConfig)}
    scene_map = {**TINY_MODEL["scene_map"], **{k: v for k, v in kw.items() if k in nested}}
    return {**TINY_MODEL, **{k: v for k, v in kw.items() if k not in nested}, "scene_map": scene_map}
