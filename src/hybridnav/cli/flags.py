"""Command-line flags from dataclass fields: each field of a command's spec is one flag, its type (with its
:class:`~hybridnav.config.Range`) the flag's parser, its default the flag's default, and its ``#:`` doc comment
the flag's help. A field shared by several commands is declared once, in a base class the specs inherit (a spec may
give it another default; the help stays the base's).

Field metadata (``arg(...)``) says what a type cannot: ``positional``, ``flag`` (another name), ``short`` (e.g.
``-p``), ``metavar``, ``nargs``, ``const`` (a value for the bare flag), ``append``, ``exclusive`` (a group name:
at most one of the group's flags), ``required``, ``cli=False`` (not a flag: filled by the command line itself).
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import math
import types
import typing
from collections.abc import Callable
from typing import Annotated, Any

from hybridnav.config import Range, _hints, check_fields, field_docs


def arg(default: Any = dataclasses.MISSING, *, factory: Any = dataclasses.MISSING, **meta: Any) -> Any:
    """A spec field with command-line metadata (see the module docstring)."""
    if factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _unwrap(tp: Any) -> tuple[Any, bool, Range | None]:
    """(the type without Optional and Annotated, whether None is allowed, its Range)."""
    optional = False
    rng = None
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        optional = len(args) < len(typing.get_args(tp))
        tp = args[0] if len(args) == 1 else tp
    if typing.get_origin(tp) is Annotated:
        tp, *extras = typing.get_args(tp)
        rng = next((e for e in extras if isinstance(e, Range)), None)
    return tp, optional, rng


def number_parser(tp: type, rng: Range | None) -> Callable[[str], Any]:
    """An argparse type: a finite number of ``tp`` (int or float) within ``rng`` (a bad one is a one-line usage
    error naming the flag and the range)."""
    what = "a whole number" if tp is int else "a number"
    where = f" {rng.describe()}" if rng is not None else ""

    def parse(text: str) -> Any:
        try:
            v = int(text) if tp is int else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {what}{where}, got {text!r}") from None
        if isinstance(v, float) and not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"must be a finite number{where}, got {text!r}")
        if rng is not None and not rng.contains(v):
            raise argparse.ArgumentTypeError(f"must be {what}{where}, got {v:g}")
        return v

    parse.__name__ = tp.__name__  # argparse names the type in its messages
    return parse


def _element(tp: Any) -> tuple[Any, Range | None, tuple[Any, ...] | None]:
    """A scalar type's (parser type, range, choices)."""
    base, _, rng = _unwrap(tp)
    if typing.get_origin(base) is typing.Literal:
        return type(typing.get_args(base)[0]), None, typing.get_args(base)
    return base, rng, None


def flag_name(name: str) -> str:
    return "--" + name.replace("_", "-")


def add_flags(parser: argparse.ArgumentParser, cls: type) -> None:
    """One argparse argument per field of the dataclass ``cls`` (see the module docstring)."""
    docs = field_docs(cls)
    hints = _hints(cls)
    groups: dict[str, Any] = {}
    own = set(inspect.get_annotations(cls))
    # the command's own flags first, then the shared ones
    for f in sorted(dataclasses.fields(cls), key=lambda f: f.name not in own):
        meta = f.metadata
        if not meta.get("cli", True):
            continue
        tp, optional, rng = _unwrap(hints[f.name])
        kw: dict[str, Any] = {"help": docs.get(f.name, "")}
        default = f.default if f.default is not dataclasses.MISSING else None
        if f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        if tp is bool:
            kw.update(action="store_true", default=default)
        else:
            origin = typing.get_origin(tp)
            if origin is tuple:
                args = typing.get_args(tp)
                nargs: Any = "+" if len(args) == 2 and args[1] is Ellipsis else len(args)
                elem = args[0]
                kw["nargs"] = meta.get("nargs", nargs)
                default = list(default) if isinstance(default, tuple) else default
            else:
                elem = hints[f.name] if not optional else tp
                if "nargs" in meta:
                    kw["nargs"] = meta["nargs"]
            etype, erng, choices = _element(elem)
            erng = erng or rng
            if etype in (int, float):
                kw["type"] = number_parser(etype, erng)
            elif etype is not str:
                raise TypeError(f"{cls.__name__}.{f.name}: no command-line form for {etype}")
            if choices is not None:
                kw["choices"] = list(choices)
            kw["default"] = default
            if "const" in meta:
                kw["const"] = meta["const"]
            if "metavar" in meta:
                kw["metavar"] = meta["metavar"]
        if meta.get("append"):
            kw.update(action="append", default=None)
            kw.pop("nargs", None)
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING and not meta.get("positional"):
            kw["required"] = True
        shown = default
        if default is None and hasattr(cls, "defaults_from"):  # not given: the defaults class's value
            shown = getattr(cls.defaults_from(), f.name, None)
        says_default = "default" in kw["help"] or meta.get("positional")
        if not (shown is None or shown is False or shown == () or says_default) and kw["help"]:
            text = " ".join(map(str, shown)) if isinstance(shown, list | tuple) else shown
            kw["help"] += f" (default: {text})"
        kw["help"] = kw["help"].replace("%", "%%")
        if meta.get("positional"):
            kw.pop("required", None)
            if f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING:
                kw.setdefault("nargs", "?")
            parser.add_argument(f.name, **kw)
            continue
        names = [meta.get("flag", flag_name(f.name))]
        if "short" in meta:
            names.insert(0, meta["short"])
        target: Any = parser
        if "exclusive" in meta:
            if meta["exclusive"] not in groups:
                groups[meta["exclusive"]] = parser.add_mutually_exclusive_group()
            target = groups[meta["exclusive"]]
        target.add_argument(*names, dest=f.name, **kw)


def spec_from(ns: argparse.Namespace, cls: type) -> Any:
    """The spec ``cls`` from the parsed flags (lists become tuples; the spec checks its fields' types and ranges)."""
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if not hasattr(ns, f.name):
            continue
        v = getattr(ns, f.name)
        if v is None and f.default is not None and f.default is not dataclasses.MISSING:
            v = f.default  # an appending flag given no times
        values[f.name] = tuple(v) if isinstance(v, list) else v
    spec = cls(**values)
    check_fields(spec)
    return spec
