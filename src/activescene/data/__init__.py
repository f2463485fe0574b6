"""Datasets on disk: WebDataset-style tar shards; generate, read, verify, show."""

from activescene.data.codec import SceneRecord
from activescene.data.config import DatasetConfig
from activescene.data.generate import generate
from activescene.data.manifest import part_dir
from activescene.data.read import list_shards, read_scene, read_scenes
from activescene.data.verify import verify

__all__ = ["DatasetConfig", "SceneRecord", "generate", "list_shards", "part_dir", "read_scene", "read_scenes", "verify"]
