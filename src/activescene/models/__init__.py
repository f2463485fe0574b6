"""Scene-understanding networks: encoders and query streams, registered by name."""

from activescene.models.config import ALL_STREAMS, ModelConfig
from activescene.models.model import SceneModel, build_model, last_step
from activescene.models.registry import ENCODERS, STREAMS

__all__ = ["ALL_STREAMS", "ENCODERS", "STREAMS", "ModelConfig", "SceneModel", "build_model", "last_step"]
