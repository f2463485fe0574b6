"""Typed configuration dataclasses: dict round trip with errors that name the field.

Every stage keeps its own frozen dataclass with documented defaults; presets in
files only override them. ``from_dict`` refuses unknown keys (a typo must not
silently fall back to a default) and converts lists to tuples so that a config
read back from JSON compares equal to the one written.
"""

from __future__ import annotations

import dataclasses
import re
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

from activescene.errors import ConfigError

T = TypeVar("T")


def to_dict(config: Any) -> dict[str, Any]:
    """Plain JSON-ready dict of a (nested) config dataclass; tuples become lists."""

    def plain(value: Any) -> Any:
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
        if isinstance(value, (tuple, list)):
            return [plain(v) for v in value]
        return value

    return plain(config)


def set_dotted(data: dict[str, Any], key: str, value: Any, where: str = "") -> None:
    """Set ``a.b.c`` in a nested dict in place, making missing sections; ``where`` names the setting in the error
    when a part of the path is not a section."""
    *parents, leaf = key.strip().split(".")
    node = data
    for part in parents:
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ConfigError(f"{where or key}: {part} is not a section")
    node[leaf] = value


def from_dict(cls: type[T], data: dict[str, Any] | None, path: str = "") -> T:
    """Build dataclass ``cls`` from ``data``; missing keys take the defaults.

    Raises ``ConfigError`` naming the dotted field path for unknown keys and
    values of the wrong type.
    """
    data = {} if data is None else data
    where = path or cls.__name__
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    aliases = getattr(cls, "ALIASES", {})  # old names that still mean the same thing (the files they are in are read)
    for old, new in aliases.items():
        if old in data:
            if new in data:
                raise ConfigError(f"{where}: both {old} and {new}, which is its newer name; keep one")
            data = {(new if k == old else k): v for k, v in data.items()}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        renamed = getattr(cls, "RENAMED", {})  # old names a config of an earlier version may still use
        moves = [f"{name} is now {renamed[name]}" for name in unknown if name in renamed]
        hint = f" ({'; '.join(moves)})" if moves else ""
        raise ConfigError(f"{where}: unknown field(s) {unknown}{hint}; known fields are {sorted(fields)}")
    kwargs = {}
    for name, value in data.items():
        kwargs[name] = _coerce(hints[name], value, f"{path}.{name}" if path else name)
    config = cls(**kwargs)
    check = getattr(config, "validate", None)
    if check is not None:
        check()
    return config


_NUMBER = re.compile(r"[-+]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][-+]?[0-9]+)?")
"""A decimal number as text, e.g. ``1e-5`` or ``1e4``, which PyYAML (YAML 1.1) leaves a string: it reads a
number in exponent form only with a dot and a signed exponent (``1.0e-5``)."""


def _coerce(hint: Any, value: Any, path: str) -> Any:
    origin = typing.get_origin(hint)
    if dataclasses.is_dataclass(hint):
        return from_dict(hint, value, path)
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(hint)
        if value is None and type(None) in options:
            return None
        errors = []
        for option in options:
            if option is type(None):
                continue
            try:
                return _coerce(option, value, path)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError("; ".join(errors))
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v, f"{path}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise ConfigError(f"{path}: expected {len(args)} values, got {len(value)}")
        return tuple(_coerce(a, v, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True)))
    if hint is float:
        if isinstance(value, str) and _NUMBER.fullmatch(value.strip()):  # PyYAML (YAML 1.1) reads 1e-5 as text
            return float(value)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{path}: expected a number, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, str) and _NUMBER.fullmatch(value.strip()) and float(value).is_integer():
            value = float(value)  # 1e4, as PyYAML leaves it
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConfigError(f"{path}: expected an integer, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {value!r}")
        return value
    return value


def read_config_file(path: Path | str) -> dict[str, Any]:
    """The mapping in a YAML (``.yaml``, ``.yml``) or JSON file; every way it can be unreadable is a
    ``ConfigError`` naming the file."""
    import json

    import yaml

    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{path}: no such config file")
    if not path.is_file():
        raise ConfigError(f"{path}: is a folder, not a config file")
    try:
        text = path.read_text()
        data = yaml.safe_load(text) if path.suffix in (".yaml", ".yml") else json.loads(text)
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: unreadable ({exc})") from exc
    except (yaml.YAMLError, json.JSONDecodeError) as exc:
        kind = "YAML" if path.suffix in (".yaml", ".yml") else "JSON"
        raise ConfigError(f"{path}: not valid {kind} ({' '.join(str(exc).split())})") from exc
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of fields, got {type(data).__name__}")
    return data


def field_docs(cls: type) -> dict[str, str]:
    """{field: doc} of a config dataclass, from the string literal under each field in its source (the
    attribute-docstring convention every config class here follows); undocumented fields map to ""."""
    import ast
    import inspect
    import textwrap

    docs = {f.name: "" for f in dataclasses.fields(cls)}
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError, SyntaxError):  # no source (a frozen app): names and defaults still print
        return docs
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    for node, after in zip(body, [*body[1:], None], strict=True):
        named = isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and node.target.id in docs
        doc = after.value.value if isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant) else None
        if named and isinstance(doc, str):
            docs[node.target.id] = " ".join(doc.split())
    return docs


def describe(config: Any, prefix: str = "") -> list[str]:
    """One line per field of a (nested) config dataclass: ``section.field: value`` with the default where the
    value differs from it, then the field's doc; what ``activescene train --print-config`` prints."""
    lines = []
    defaults = type(config)()
    docs = field_docs(type(config))
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        name = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value) and not isinstance(value, type) and not hasattr(value, "summary"):
            lines.append(f"{name}:")
            lines.extend(describe(value, name + "."))
            continue
        default = getattr(defaults, f.name)

        def plain(v: Any) -> Any:  # a value that sums itself up (a world) in one phrase, else as a config file has it
            return v.summary() if hasattr(v, "summary") else to_dict(v)

        shown = plain(value)
        note = "" if value == default else f"   (default {plain(default)})"
        lines.append(f"{name}: {shown}{note}")
        if docs[f.name]:
            lines.append(f"    {docs[f.name]}")
    return lines


def check_finite(config: Any, prefix: str = "") -> None:
    """Refuse NaN or infinity in any float field of a (nested) config dataclass, tuples of floats included,
    naming the field: a NaN passes every ``<`` and ``>`` range check, so ranges alone cannot catch it."""
    import math

    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        name = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            check_finite(value, name + ".")
            continue
        values = value if isinstance(value, tuple | list) else (value,)
        for v in values:
            if isinstance(v, float) and not math.isfinite(v):
                raise ConfigError(f"{name}: must be a finite number, got {value}")
