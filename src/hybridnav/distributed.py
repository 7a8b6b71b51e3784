"""Ray, when it is asked for: imported with a clear error when it is missing, started (or joined) without a
dashboard, so that nothing listens beyond this machine."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from hybridnav.config import ConfigError


@dataclass(frozen=True)
class Backend:
    """Where episodes and trainings run: ``local`` (processes on this machine, the default) or ``ray`` (a local Ray
    instance, or the cluster at ``address``, e.g. ``ray://head:10001`` or ``auto``)."""

    name: str = "local"
    address: str | None = None
    #: episodes each worker steps side by side, their camera frames detected as one batch
    #: (:mod:`hybridnav.eval.lockstep`); 1: one at a time
    lockstep: int = 1

    def __post_init__(self) -> None:
        if self.name not in ("local", "ray"):
            raise ConfigError(f"backend must be local or ray, got {self.name!r}")
        if not (isinstance(self.lockstep, int) and 1 <= self.lockstep <= 1024):
            raise ConfigError(f"lockstep must be an integer in [1, 1024] (episodes per worker), got {self.lockstep!r}")


def import_ray() -> Any:
    """``ray``, or a :class:`ConfigError` saying how to install it."""
    try:
        import ray
    except ImportError as e:
        raise ConfigError(f"--backend ray needs Ray: pip install 'hybridnav[ray]' ({e})") from e
    return ray


def ray_init(address: str | None, num_cpus: int | None = None) -> bool:
    """Connect to Ray (``address``) or start a local instance (dashboard off: nothing listens beyond this
    machine); returns whether this call started it (and so should shut it down)."""
    ray = import_ray()
    if ray.is_initialized():
        return False
    kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
    if address:
        ray.init(address=address, **kw)
    else:
        ray.init(num_cpus=num_cpus, **kw)
    return True
