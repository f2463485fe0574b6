"""Name -> constructor registries; tests iterate over them, so a registered model is tested at once."""

from __future__ import annotations

from collections.abc import Callable

ENCODERS: dict[str, Callable] = {}
STREAMS: dict[str, Callable] = {}


def _register(table: dict[str, Callable], name: str) -> Callable:
    def wrap(cls):
        table[name] = cls
        cls.name = name
        return cls

    return wrap


def register_encoder(name: str) -> Callable:
    """Class decorator: ``@register_encoder("cnn")`` makes the encoder buildable by that name."""
    return _register(ENCODERS, name)


def register_stream(name: str) -> Callable:
    """Class decorator: ``@register_stream("stacking")`` makes the stream buildable by that name."""
    return _register(STREAMS, name)
