"""The ``hybridnav`` command line (:func:`main`); each command's flags are a typed spec, each handler takes one."""

from __future__ import annotations

from hybridnav.cli.parser import build_parser, commands, main

__all__ = ["build_parser", "commands", "main"]
