"""Frozen configuration dataclasses built from plain mappings (YAML, keyword arguments).

``from_mapping(Cls, data)`` builds ``Cls`` recursively, and rejects an unknown key with an error that names
the closest valid keys, so a typo never passes silently::

    >>> from_mapping(LidarConfig, {"beam": 24})
    Traceback (most recent call last):
    ConfigError: unknown key 'beam' in LidarConfig; did you mean 'beams'? valid keys: ...
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import pathlib
import types
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

from hybridnav.errors import HybridnavError

T = TypeVar("T")


class ConfigError(HybridnavError, ValueError):
    """A configuration value or key is wrong; the message says which and how to fix it."""


class WorkerDiedError(HybridnavError, RuntimeError):
    """A worker process died (killed, out of memory) while running a parallel job, twice."""


def close_matches(word: str, choices: typing.Iterable[str]) -> list[str]:
    """The valid names closest to ``word`` (for 'did you mean' hints)."""
    return difflib.get_close_matches(word, list(choices), n=3, cutoff=0.5)


def unknown_key_error(key: object, where: str, valid: typing.Iterable[str]) -> ConfigError:
    """The error for a key that ``where`` does not have, naming the closest valid keys."""
    valid = list(valid)
    hint = close_matches(str(key), valid)
    msg = f"unknown key {key!r} in {where}"
    if hint:
        msg += f"; did you mean {' or '.join(repr(h) for h in hint)}?"
    return ConfigError(msg + f" valid keys: {', '.join(valid)}")


def unknown_name_message(kind: str, name: str, valid: typing.Iterable[str]) -> str:
    valid = sorted(valid)
    hint = close_matches(name, valid)
    msg = f"unknown {kind} {name!r}"
    if hint:
        msg += f"; did you mean {' or '.join(repr(h) for h in hint)}?"
    return msg + f" valid: {', '.join(valid)}"


def _convert(tp: Any, value: Any, where: str, allow_inf: bool = False) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where}: expected a mapping for {tp.__name__}, got {value!r}")
        return from_mapping(tp, value, where=where)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(a, value, where)
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(f"{where}: {value!r} fits none of {tp}: {'; '.join(errors)}")
    if origin is typing.Literal:
        allowed = typing.get_args(tp)
        if value not in allowed:
            raise ConfigError(f"{where}: {value!r} is not one of {', '.join(repr(a) for a in allowed)}")
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{where}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
        return tuple(_convert(a, v, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True)))
    if origin in (dict, Mapping):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where}: expected a mapping, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        if math.isnan(value) or (math.isinf(value) and not allow_inf):
            raise ConfigError(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return int(value)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    return value


def check_value(tp: Any, value: Any, where: str) -> Any:
    """``value`` checked against (and converted to) the type ``tp`` (float, int, bool, str, Literal, tuples,
    unions, dataclasses); :class:`ConfigError` naming ``where`` otherwise. Floats must be finite."""
    return _convert(tp, value, where)


def read_yaml(path: str | pathlib.Path, what: str = "YAML file", error: type[Exception] = ConfigError) -> Any:
    """The parsed contents of a YAML file; ``error`` (one of ours) saying why when it cannot be read or parsed."""
    import yaml

    try:
        return yaml.safe_load(pathlib.Path(path).read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
        detail = " ".join(str(e).split())
        raise error(f"{path}: cannot read the {what}: {detail}") from e
    except RecursionError as e:
        raise error(f"{path}: cannot read the {what}: nested too deeply") from e


def from_mapping(cls: type[T], data: Mapping[str, Any], where: str | None = None) -> T:
    """Build the frozen dataclass ``cls`` from ``data``; unknown keys raise ``ConfigError`` with hints."""
    where = where or cls.__name__
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a mapping, got {type(data).__name__}")
    assert dataclasses.is_dataclass(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key not in fields:
            raise unknown_key_error(key, where, fields)
        default = fields[key].default
        unbounded = isinstance(default, float) and math.isinf(default)  # e.g. "no limit": inf stays allowed
        kwargs[key] = _convert(hints[key], value, f"{where}.{key}", allow_inf=unbounded)
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as e:
        if isinstance(e, ConfigError):
            raise
        raise ConfigError(f"{where}: {e}") from e


def merge(base: T, overrides: Mapping[str, Any] | None) -> T:
    """A copy of the dataclass ``base`` with nested ``overrides`` applied (validated like ``from_mapping``)."""
    if not overrides:
        return base
    assert dataclasses.is_dataclass(base) and not isinstance(base, type)
    cls = type(base)
    fields = [f.name for f in dataclasses.fields(base)]
    hints = typing.get_type_hints(cls)
    changes: dict[str, Any] = {}
    for key, value in overrides.items():
        if key not in fields:
            raise unknown_key_error(key, cls.__name__, fields)
        current = getattr(base, key)
        if dataclasses.is_dataclass(current) and isinstance(value, Mapping):
            changes[key] = merge(current, value)
        else:
            changes[key] = _convert(hints[key], value, f"{cls.__name__}.{key}")
    try:
        return dataclasses.replace(base, **changes)
    except (TypeError, ValueError) as e:
        if isinstance(e, ConfigError):
            raise
        raise ConfigError(f"{cls.__name__}: {e}") from e


def to_dict(obj: Any) -> Any:
    """Plain nested dict/list form of a config dataclass (for JSON and YAML output)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple | list):
        return [to_dict(v) for v in obj]
    return obj
