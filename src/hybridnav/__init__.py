"""hybridnav: indoor mobile-robot navigation (a fast 2D simulator, learned and classical navigators).

Importing ``hybridnav`` (or any of its packages below the envs) starts neither the simulator nor Gymnasium;
``import hybridnav.envs`` registers the Gymnasium ids ``hybridnav/Map1-v0``, ``Map2-v0``, ``Map3-v0`` and ``Nav-v0``
(``gym.make("hybridnav.envs:hybridnav/Map2-v0")`` imports it on the way).
"""

from __future__ import annotations

__version__ = "0.1.0"


def register_envs() -> None:
    """Register the hybridnav ids with Gymnasium (idempotent)."""
    from hybridnav.envs import register_envs as register

    register()


__all__ = ["__version__", "register_envs"]
