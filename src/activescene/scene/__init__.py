"""What a scene is (dataclasses, scene-v1 JSON) and how one is sampled."""

from activescene.scene.camera import CameraRig, intrinsics, project
from activescene.scene.config import CameraConfig, SceneConfig
from activescene.scene.sample import sample_scene, scene_id, scene_seed
from activescene.scene.types import SCHEMA, Obstacle, Scene, SceneObject, validate_scene_dict

__all__ = [
    "SCHEMA",
    "CameraConfig",
    "CameraRig",
    "Obstacle",
    "Scene",
    "SceneConfig",
    "SceneObject",
    "intrinsics",
    "project",
    "sample_scene",
    "scene_id",
    "scene_seed",
    "validate_scene_dict",
]
