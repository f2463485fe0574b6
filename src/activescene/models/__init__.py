"""Scene-understanding networks: encoders and query streams, registered by name."""

from activescene.models.config import ModelConfig, SceneMapConfig
from activescene.models.model import SceneModel, build_model, last_step
from activescene.models.registry import ENCODERS, STREAMS

__all__ = ["ENCODERS", "STREAMS", "ModelConfig", "SceneMapConfig", "SceneModel", "build_model", "last_step"]
