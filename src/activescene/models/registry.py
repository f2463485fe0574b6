"""Name -> constructor registries; tests iterate over them, so a registered model is tested at once."""

from __future__ import annotations

from collections.abc import Callable

ENCODERS: dict[str, Callable] = {}
STREAMS: dict[str, Callable] = {}


def register_encoder(name: str) -> Callable:
    def wrap(cls):
        ENCODERS[name] = cls
        cls.name = name
        return cls

    return wrap


def register_stream(name: str) -> Callable:
    def wrap(cls):
        STREAMS[name] = cls
        cls.name = name
        return cls

    return wrap
