"""hybridnav: indoor mobile-robot navigation (a fast 2D simulator, learned and classical navigators)."""

from __future__ import annotations

__version__ = "0.1.0"

from hybridnav.envs import register_envs

register_envs()

__all__ = ["__version__", "register_envs"]
