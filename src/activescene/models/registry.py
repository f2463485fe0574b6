"""Name -> constructor registries; tests iterate over them, so a registered model is tested at once.

Streams are registered per embedding kind: ``vector`` (one flat embedding, the thesis's encoders) and
``map`` (``scene_map``'s top-down map), so each encoder gets the read-out its embedding is built for.
"""

from __future__ import annotations

from collections.abc import Callable

ENCODERS: dict[str, Callable] = {}
STREAMS: dict[str, dict[str, Callable]] = {}
"""stream name -> {embedding kind -> stream class}."""
OPTIONAL_STREAMS: set[str] = set()
"""Streams a model has only when its config names them (``model.streams``): questions beyond the thesis's, so
that a config that names none still trains the thesis's set, as it always did."""


def register_encoder(name: str) -> Callable:
    """Class decorator: ``@register_encoder("cnn")`` makes the encoder buildable by that name."""

    def wrap(cls):
        ENCODERS[name] = cls
        cls.name = name
        return cls

    return wrap


def register_stream(name: str, kind: str = "vector", optional: bool = False) -> Callable:
    """Class decorator: ``@register_stream("stacking")`` makes the stream buildable by that name for encoders
    whose embedding is of ``kind``; an ``optional`` one is built only where ``model.streams`` names it."""

    def wrap(cls):
        STREAMS.setdefault(name, {})[kind] = cls
        if optional:
            OPTIONAL_STREAMS.add(name)
        cls.name = name
        return cls

    return wrap


def default_streams() -> tuple[str, ...]:
    """The streams of a model whose config names none: every registered one but the optional ones."""
    return tuple(name for name in STREAMS if name not in OPTIONAL_STREAMS)


def embedding_kind(encoder: str) -> str:
    return getattr(ENCODERS[encoder], "embedding_kind", "vector")


def build_stream(name: str, config) -> Callable:
    """The stream ``name`` for ``config.encoder``'s kind of embedding."""
    kind = embedding_kind(config.encoder)
    kinds = STREAMS[name]
    if kind not in kinds:
        from activescene.errors import ConfigError

        raise ConfigError(f"model.streams: {name} has no read-out for {config.encoder}'s {kind} embedding")
    return kinds[kind](config)
