"""Typed conversion between nested dataclasses and plain trees (dicts, lists, scalars).

Configs are plain ``@dataclass`` trees, possibly nesting the packages' own configs. This module turns a
YAML-shaped tree into such a dataclass with strict checks (unknown keys and wrongly typed values are
rejected with the dotted key named), and back into a tree of primitives for YAML, MLflow params and
Lightning checkpoints (which must not hold dataclass instances: torch's ``weights_only`` load rejects them).
"""

from __future__ import annotations

import dataclasses
import enum
import math
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    """A config tree that does not fit its dataclass; the message names the dotted key."""


def _join(path: str, key: str | int) -> str:
    return f"{path}.{key}" if path else str(key)


def _where(path: str) -> str:
    return f"'{path}'" if path else "the config root"


def _hints(cls: type) -> dict[str, Any]:
    # get_type_hints resolves the string annotations that `from __future__ import annotations` leaves.
    return typing.get_type_hints(cls)


def from_tree(cls: type[T], tree: Any, *, path: str = "") -> T:
    """Build the dataclass ``cls`` from a mapping, recursively, rejecting unknown keys and bad values.

    Missing keys keep the dataclass defaults. Errors are ``ConfigError`` naming the dotted key, e.g.
    ``'optim.lr': expected a float, got 'fast' (str)``. Errors raised by a dataclass's own validation
    (``__post_init__``) are re-raised with the key of that dataclass prefixed.
    """
    return _convert(cls, tree, path)


def _convert_dataclass(cls: type, tree: Any, path: str) -> Any:
    if dataclasses.is_dataclass(tree) and isinstance(tree, cls):
        return tree
    if not isinstance(tree, Mapping):
        raise ConfigError(f"{_where(path)}: expected a mapping of {cls.__name__} fields, got {tree!r}")
    hints = _hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = [k for k in tree if k not in fields]
    if unknown:
        known = ", ".join(sorted(fields))
        where = _where(_join(path, unknown[0]))
        raise ConfigError(f"{where}: unknown key (known keys of {cls.__name__}: {known})")
    kwargs = {name: _convert(hints[name], value, _join(path, name)) for name, value in tree.items()}
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (ValueError, TypeError) as err:
        raise ConfigError(f"{_where(path)}: {err}") from err


def _type_name(value: Any) -> str:
    return f"{value!r} ({type(value).__name__})"


def _convert(tp: Any, value: Any, path: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any:
        return value
    if dataclasses.is_dataclass(tp):
        return _convert_dataclass(tp, value, path)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in (a for a in args if a is not type(None)):
            try:
                return _convert(arg, value, path)
            except ConfigError as err:
                errors.append(str(err))
        if len(errors) == 1:
            raise ConfigError(errors[0])
        raise ConfigError(f"{_where(path)}: {_type_name(value)} fits none of {tp}")
    if origin is typing.Literal:
        if value in args and not (isinstance(value, bool) and not any(isinstance(a, bool) for a in args)):
            return value
        raise ConfigError(f"{_where(path)}: {value!r} is not one of {list(args)}")
    if origin in (tuple, list):
        if isinstance(value, str | bytes) or not isinstance(value, list | tuple):
            raise ConfigError(f"{_where(path)}: expected a list, got {_type_name(value)}")
        if origin is list or (len(args) == 2 and args[1] is Ellipsis) or not args:
            item = args[0] if args else Any
            items = [_convert(item, v, _join(path, i)) for i, v in enumerate(value)]
        else:
            if len(value) != len(args):
                raise ConfigError(f"{_where(path)}: expected {len(args)} items, got {len(value)}")
            items = [_convert(a, v, _join(path, i)) for i, (a, v) in enumerate(zip(args, value))]
        return tuple(items) if origin is tuple else items
    if origin in (dict, Mapping) or tp is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{_where(path)}: expected a mapping, got {_type_name(value)}")
        kt, vt = args if args else (Any, Any)
        return {_convert(kt, k, _join(path, k)): _convert(vt, v, _join(path, k)) for k, v in value.items()}
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        for member in tp:
            if value == member or value == member.value or value == member.name:
                return member
        raise ConfigError(f"{_where(path)}: {value!r} is not one of {[m.value for m in tp]}")
    return _convert_scalar(tp, value, path)


def _convert_scalar(tp: Any, value: Any, path: str) -> Any:
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{_where(path)}: expected true or false, got {_type_name(value)}")
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        raise ConfigError(f"{_where(path)}: expected an integer, got {_type_name(value)}")
    if tp is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, str):
            # PyYAML reads `1e-4` (no dot) as a string; accept what float() reads, nothing else.
            try:
                return float(value)
            except ValueError:
                pass
        raise ConfigError(f"{_where(path)}: expected a number, got {_type_name(value)}")
    if tp is str:
        if isinstance(value, str):
            return value
        raise ConfigError(f"{_where(path)}: expected a string, got {_type_name(value)}")
    if tp is Path:
        if isinstance(value, str | Path):
            return Path(value)
        raise ConfigError(f"{_where(path)}: expected a path string, got {_type_name(value)}")
    if isinstance(tp, type):
        if isinstance(value, tp):
            return value
        raise ConfigError(f"{_where(path)}: expected {tp.__name__}, got {_type_name(value)}")
    raise ConfigError(f"{_where(path)}: unsupported field type {tp!r}")


def to_tree(obj: Any) -> Any:
    """The primitive tree of a dataclass (dicts, lists, scalars, None), for YAML and checkpoints."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_tree(getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.init}
    if isinstance(obj, Mapping):
        return {str(k) if not isinstance(k, int | float | bool) else k: to_tree(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | set | frozenset):
        return [to_tree(v) for v in obj]
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, float) and not math.isfinite(obj):
        return obj
    if hasattr(obj, "item") and callable(obj.item):  # numpy scalars
        return obj.item()
    return obj


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Dotted keys to leaf values (lists kept whole), e.g. ``{"optim.lr": 3e-4}``, for MLflow params."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        dotted = _join(prefix, key)
        if isinstance(value, Mapping) and value:
            flat.update(flatten(value, dotted))
        else:
            flat[dotted] = value
    return flat


def deep_merge(base: Mapping[str, Any], update: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``update`` laid over it: mappings merge key by key, anything else replaces."""
    merged = dict(base)
    for key, value in update.items():
        if isinstance(value, Mapping) and isinstance(merged.get(key), Mapping):
            merged[key] = deep_merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def set_dotted(tree: dict[str, Any], dotted: str, value: Any) -> dict[str, Any]:
    """A copy of ``tree`` with the leaf at ``a.b.c`` set (intermediate mappings created as needed)."""
    parts = dotted.split(".")
    if not dotted or any(not p for p in parts):
        raise ConfigError(f"override key {dotted!r} is not a dotted key like 'optim.lr'")
    update: Any = value
    for part in reversed(parts):
        update = {part: update}
    return deep_merge(tree, update)
