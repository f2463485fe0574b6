"""Exceptions shared by every stage.

Each error names the file, field or value at fault so that a user can fix the
input without reading a traceback.
"""


class ActivesceneError(Exception):
    """Base class of every error this package raises on bad input."""


class ConfigError(ActivesceneError, ValueError):
    """A configuration value is missing, unknown or impossible."""


class SceneValidationError(ActivesceneError, ValueError):
    """A scene description does not follow the ``activescene/scene-v1`` schema."""


class DatasetError(ActivesceneError):
    """A dataset folder or shard is missing, corrupt or inconsistent."""


class CheckpointError(ActivesceneError):
    """A checkpoint or model folder is missing a file, or a file does not match its checksum."""
