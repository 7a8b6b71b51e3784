"""The optional extras (``pip install 'hybridnav[EXTRA]'``): the modules each one brings, and the one-line error a
command gives when one it needs is missing.

A command declares what it needs (:class:`hybridnav.cli.shared.Command`'s ``needs``); the command line checks
it before any work starts, by looking the modules up without importing them (:func:`importlib.util.find_spec`).
A module that is still missing when the work imports it (a path no declaration foresaw) is named by
:func:`extra_of`, so that even then the user reads one line with the install command, not a traceback.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Iterable
from typing import NamedTuple

from hybridnav.errors import HybridnavError

#: extra -> the top-level modules it installs (import names, not distribution names), as pyproject.toml lists them
EXTRAS: dict[str, tuple[str, ...]] = {
    "learn": ("sbx", "stable_baselines3", "torch", "tensorboard"),
    "sb3": ("stable_baselines3", "torch"),
    "detect": ("torch", "pycocotools", "onnx", "onnxruntime"),
    "bench": ("pyastar2d", "pathfinding"),
    "ros2": ("cyclonedds", "rosbags", "mcap", "mcap_ros2"),
    "viz": ("foxglove",),
    "slam": ("gtsam", "rosbags"),
    "ray": ("ray",),
    "docs": ("mkdocs",),
}

#: modules a package of an extra imports (not listed above, so not checked up front) -> the extra that brings them
_INDIRECT: dict[str, str] = {"jax": "learn", "jaxlib": "learn", "optax": "learn", "flax": "learn"}

#: which extra to name for a module several extras bring (torch: training first, it is the larger need)
_PREFERENCE = ("learn", "detect", "ros2", "slam", "viz", "ray", "bench", "sb3", "docs")


class Need(NamedTuple):
    """What a command needs: an extra, and the modules of it that this use imports (empty: all of them)."""

    extra: str
    modules: tuple[str, ...] = ()


class MissingExtraError(HybridnavError, ImportError):
    """A command needs an optional extra that is not installed."""


def need(extra: str, *modules: str) -> Need:
    """A :class:`Need` of ``extra`` (only ``modules`` of it, where given); an unknown extra is a bug here."""
    if extra not in EXTRAS:
        raise KeyError(f"no extra {extra!r}; the extras: {', '.join(EXTRAS)}")
    unknown = [m for m in modules if m not in EXTRAS[extra]]
    if unknown:
        raise KeyError(f"the {extra} extra does not bring {unknown}")
    return Need(extra, modules)


def installed(module: str) -> bool:
    """Whether a top-level module can be imported here (found, not imported)."""
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def missing_modules(n: Need) -> list[str]:
    """The modules of ``n`` that are not installed."""
    return [m for m in (n.modules or EXTRAS[n.extra]) if not installed(m)]


def install_line(extra: str) -> str:
    """The README's install command for one extra."""
    return f"pip install 'hybridnav[{extra}]'"


def missing_message(what: str, extra: str, modules: Iterable[str]) -> str:
    """``slam build needs the slam extra (gtsam not installed): pip install 'hybridnav[slam]'``."""
    names = ", ".join(modules)
    return f"{what} needs the {extra} extra ({names} not installed): {install_line(extra)}"


def require(what: str, needs: Iterable[Need]) -> None:
    """Raise :class:`MissingExtraError` for the first need of ``what`` (a command, e.g. ``slam build``) whose
    modules are not all installed."""
    for n in needs:
        absent = missing_modules(n)
        if absent:
            raise MissingExtraError(missing_message(what, n.extra, absent))


def extra_of(module: str | None) -> str | None:
    """The extra that brings a module (``cyclonedds.idl`` -> ``ros2``), or None for one no extra brings."""
    if not module:
        return None
    top = module.split(".")[0]
    if top in _INDIRECT:
        return _INDIRECT[top]
    return next((e for e in _PREFERENCE if top in EXTRAS[e]), None)
