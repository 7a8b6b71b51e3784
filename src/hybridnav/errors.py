"""The project's error type. Every error hybridnav raises for bad input (a file, a flag, a message, a checkpoint, an
output that cannot be written) derives from :class:`HybridnavError` (and from the built-in type it refines, e.g.
``ValueError`` or ``OSError``); its message says what was wrong, where, and how to fix it. The command line prints
it as one line; anything else that escapes is a bug."""

from __future__ import annotations


class HybridnavError(Exception):
    """Bad input, reported with what was wrong, where, and how to fix it."""
