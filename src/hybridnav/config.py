"""Frozen configuration dataclasses built from plain mappings (YAML, keyword arguments).

``from_mapping(Cls, data)`` builds ``Cls`` recursively, and rejects an unknown key with an error that names
the closest valid keys, so a typo never passes silently::

    >>> from_mapping(LidarConfig, {"beam": 24})
    Traceback (most recent call last):
    ConfigError: unknown key 'beam' in LidarConfig; did you mean 'beams'? valid keys: ...
"""

from __future__ import annotations

import ast
import dataclasses
import difflib
import functools
import inspect
import math
import pathlib
import textwrap
import types
import typing
from collections.abc import Mapping
from typing import Annotated, Any, TypeVar

from hybridnav.errors import HybridnavError

T = TypeVar("T")

#: the magnitude no integer setting may exceed (what numpy's int64 holds)
INT_LIMIT = 2**63 - 1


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


def _num(v: float | None) -> str:
    """A bound as people write it: whole numbers in full, others as short as exact."""
    if v is None:
        return ""
    return str(int(v)) if float(v).is_integer() and abs(v) < 1e15 else f"{v:g}"


@dataclasses.dataclass(frozen=True)
class Range:
    """The interval a numeric setting must lie in, declared with its type: ``Annotated[int, Range(1, 4096)]``.
    A bound of None is open-ended; ``lo_open`` / ``hi_open`` exclude the bound itself."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False

    def describe(self) -> str:
        """The interval in words: "in [1, 4096]", "> 0", ">= 0"."""
        lo, hi = _num(self.lo), _num(self.hi)
        if self.lo is not None and self.hi is not None:
            return f"in {'(' if self.lo_open else '['}{lo}, {hi}{')' if self.hi_open else ']'}"
        if self.lo is not None:
            return f"{'>' if self.lo_open else '>='} {lo}"
        return f"{'<' if self.hi_open else '<='} {hi}" if self.hi is not None else "any number"

    def contains(self, v: float) -> bool:
        if self.lo is not None and (v < self.lo or (self.lo_open and v == self.lo)):
            return False
        return not (self.hi is not None and (v > self.hi or (self.hi_open and v == self.hi)))

    def check(self, v: Any, where: str) -> None:
        """:class:`ConfigError` naming ``where`` unless ``v`` (a number, or numbers) lies in the interval."""
        for x in v if isinstance(v, tuple) else (v,):
            if isinstance(x, int | float) and not isinstance(x, bool) and not self.contains(x):
                raise ConfigError(f"{where}: must be {self.describe()}, got {x!r}")


#: common ranges (SI units, as the field names say)
Positive = Annotated[float, Range(0.0, None, lo_open=True)]
NonNegative = Annotated[float, Range(0.0)]
Fraction = Annotated[float, Range(0.0, 1.0)]


def _convert(tp: Any, value: Any, where: str, allow_inf: bool = False) -> Any:
    origin = typing.get_origin(tp)
    if origin is Annotated:
        base, *extras = typing.get_args(tp)
        out = _convert(base, value, where, allow_inf)
        for extra in extras:
            if isinstance(extra, Range) and out is not None:
                extra.check(out, where)
        return out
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
        real = [a for a in args if a is not type(None)]
        if len(real) == 1:  # Optional[X]: X's own error
            return _convert(real[0], value, where, allow_inf)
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
        if abs(value) > INT_LIMIT:
            raise ConfigError(f"{where}: {value} is out of range (at most 2**63 - 1 in magnitude)")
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


def load_config(cls: type[T], path: str | None, overrides: Mapping[str, Any], what: str, where: str | None = None) -> T:
    """``cls`` (a frozen dataclass) from the YAML mapping of its fields at ``path`` (None: none; ``what`` names it
    in errors), then the ``overrides`` that are not None (a command's flags); unknown keys name the close matches
    (``where``: how the errors name the whole, default the class's name)."""
    extra: dict[str, Any] = {}
    if path:
        loaded = read_yaml(path, what)
        if loaded is not None and not isinstance(loaded, dict):
            raise ConfigError(f"{path}: a {what} must be a mapping of {cls.__name__} fields")
        extra = dict(loaded or {})
    return from_mapping(cls, {**extra, **{k: v for k, v in overrides.items() if v is not None}}, where)


def from_mapping(cls: type[T], data: Mapping[str, Any], where: str | None = None) -> T:
    """Build the frozen dataclass ``cls`` from ``data``; unknown keys raise ``ConfigError`` with hints."""
    where = where or cls.__name__
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a mapping, got {type(data).__name__}")
    assert dataclasses.is_dataclass(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = _hints(cls)
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key not in fields:
            raise unknown_key_error(key, where, fields)
        default = fields[key].default
        unbounded = isinstance(default, float) and math.isinf(default)  # e.g. "no limit": inf stays allowed
        kwargs[key] = _convert(hints[key], value, f"{where}.{key}", allow_inf=unbounded)
    missing = [
        n
        for n, f in fields.items()
        if f.init and n not in kwargs and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        raise ConfigError(f"{where}: missing required key {missing[0]!r}")
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as e:
        if isinstance(e, ConfigError):
            raise
        raise ConfigError(f"{where}: {e}") from e


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    """The resolved field types of a dataclass, ``Annotated`` ranges kept."""
    return typing.get_type_hints(cls, include_extras=True)


def check_fields(obj: Any) -> None:
    """Check every field of the dataclass instance ``obj`` against its declared type and range (for a
    ``__post_init__``, so that objects built in Python are held to what the loaders check)."""
    cls = type(obj)
    hints = _hints(cls)  # type: ignore[arg-type]
    for f in dataclasses.fields(obj):
        default = f.default
        unbounded = isinstance(default, float) and math.isinf(default)
        _convert(hints[f.name], getattr(obj, f.name), f"{cls.__name__}.{f.name}", allow_inf=unbounded)


def merge(base: T, overrides: Mapping[str, Any] | None) -> T:
    """A copy of the dataclass ``base`` with nested ``overrides`` applied (validated like ``from_mapping``)."""
    if not overrides:
        return base
    assert dataclasses.is_dataclass(base) and not isinstance(base, type)
    cls = type(base)
    fields = [f.name for f in dataclasses.fields(base)]
    hints = _hints(cls)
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


@functools.cache
def field_docs(cls: type) -> dict[str, str]:
    """Each field's ``#:`` doc comment, searched through the class and its bases (the nearest one wins)."""
    docs: dict[str, str] = {}
    source_of_defaults = getattr(cls, "defaults_from", None)
    classes = [*([source_of_defaults] if source_of_defaults is not None else []), *reversed(cls.__mro__)]
    for klass in classes:
        if not (isinstance(klass, type) and dataclasses.is_dataclass(klass)):
            continue
        try:
            source = textwrap.dedent(inspect.getsource(klass))
        except (OSError, TypeError):
            continue
        lines = source.splitlines()
        body = ast.parse(source).body[0]
        assert isinstance(body, ast.ClassDef)
        for node in body.body:
            if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
                comment: list[str] = []
                i = node.lineno - 2
                while i >= 0 and lines[i].strip().startswith("#:"):
                    comment.insert(0, lines[i].strip()[2:].strip())
                    i -= 1
                if comment:
                    docs[node.target.id] = " ".join(comment).replace("``", "`")
    return docs
