"""Training checkpoints as consistent sets: the parts (model state, replay buffer, data set) are written first, each
atomically under a new generation's name, and ``checkpoint.json`` last, atomically: it names the parts with their
sizes and SHA-256 digests and carries the run's history and best evaluation so far. A checkpoint is "the latest"
only once its manifest is written, so a run killed at any moment leaves the previous complete set (whose files are
deleted only after the new manifest is in place). Resuming verifies every part against the manifest, so a
truncated, missing or replaced file (a pickle among them) is refused with a clear error instead of being loaded.
"""

from __future__ import annotations

import hashlib
import json
import pathlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from hybridnav.errors import HybridnavError
from hybridnav.io import atomic_path, atomic_write_text

MANIFEST = "checkpoint.json"
FORMAT = "hybridnav-checkpoint/1"
#: files earlier hybridnav versions wrote as checkpoints, without a manifest
LEGACY = ("checkpoint.zip", "checkpoint.npz", "replay_buffer.pkl", "dagger.npz")


class CheckpointError(HybridnavError, ValueError):
    """A checkpoint is missing, incomplete, from another trainer, or does not match its manifest."""


@dataclass
class Checkpoint:
    """A verified checkpoint: its parts' paths, the env steps it holds, and the run state saved with it."""

    folder: pathlib.Path
    trainer: str
    steps: int
    generation: int
    parts: dict[str, pathlib.Path]
    state: dict[str, Any] = field(default_factory=dict)

    def describe(self) -> str:
        return f"{self.folder / MANIFEST} (generation {self.generation}, {self.steps} env steps)"


def _digest(path: pathlib.Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(1 << 22):
            h.update(chunk)
    return h.hexdigest()


def _read_manifest(folder: pathlib.Path) -> dict[str, Any] | None:
    path = folder / MANIFEST
    if not path.exists():
        return None
    try:
        m = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise CheckpointError(f"{path}: cannot read the checkpoint manifest ({e}); start again with --overwrite") from e
    if not isinstance(m, dict) or m.get("format") != FORMAT or not isinstance(m.get("parts"), dict):
        raise CheckpointError(f"{path}: not a {FORMAT} manifest; start again with --overwrite")
    return m


def has_checkpoint(folder: str | pathlib.Path) -> bool:
    """Whether ``folder`` holds a checkpoint manifest (not verified)."""
    return (pathlib.Path(folder) / MANIFEST).exists()


def save_checkpoint(
    folder: str | pathlib.Path,
    trainer: str,
    steps: int,
    parts: Mapping[str, tuple[str, Callable[[pathlib.Path], None]]],
    state: Mapping[str, Any],
) -> Checkpoint:
    """Write a new checkpoint generation: ``parts`` maps a part's name to (file suffix, a function that writes the
    part to the path it is given); ``state`` (JSON: history, best evaluation, ...) goes into the manifest. Returns
    the checkpoint; the previous generation's files are removed once the manifest names the new ones."""
    folder = pathlib.Path(folder)
    old = _read_manifest(folder)
    gen = int(old["generation"]) + 1 if old else 1
    entries: dict[str, dict[str, Any]] = {}
    paths: dict[str, pathlib.Path] = {}
    for name, (suffix, write) in parts.items():
        path = folder / f"ckpt{gen:06d}.{name}{suffix}"
        with atomic_path(path) as tmp:
            write(tmp)
        entries[name] = {"file": path.name, "bytes": path.stat().st_size, "sha256": _digest(path)}
        paths[name] = path
    manifest = {"format": FORMAT, "trainer": trainer, "steps": int(steps), "generation": gen, "parts": entries}
    atomic_write_text(folder / MANIFEST, json.dumps({**manifest, "state": dict(state)}))
    keep = {e["file"] for e in entries.values()}
    for f in folder.glob("ckpt*.*"):
        if f.name not in keep and not f.name.startswith("."):
            f.unlink(missing_ok=True)
    return Checkpoint(folder, trainer, int(steps), gen, paths, dict(state))


def load_checkpoint(folder: str | pathlib.Path, trainer: str) -> Checkpoint:
    """The verified latest checkpoint in ``folder`` for ``trainer``; :class:`CheckpointError` saying why not."""
    folder = pathlib.Path(folder)
    m = _read_manifest(folder)
    if m is None:
        legacy = [n for n in LEGACY if (folder / n).exists()]
        if legacy:
            raise CheckpointError(
                f"{folder}: {', '.join(legacy)} were written without a {MANIFEST} (an older hybridnav), so they cannot "
                "be checked; start again with --overwrite or into another --out"
            )
        raise CheckpointError(f"{folder}: no checkpoint to resume (no {MANIFEST}); run without --resume to start")
    if m.get("trainer") != trainer:
        raise CheckpointError(
            f"{folder / MANIFEST}: the checkpoint was written by the {m.get('trainer')!r} trainer, this run uses "
            f"{trainer!r}; resume with the run's own config, or start again with --overwrite"
        )
    paths: dict[str, pathlib.Path] = {}
    for name, e in m["parts"].items():
        path = folder / str(e.get("file", ""))
        if not path.is_file():
            raise CheckpointError(f"{folder / MANIFEST}: its part {path.name} is missing; start again with --overwrite")
        size = path.stat().st_size
        if size != e.get("bytes") or _digest(path) != e.get("sha256"):
            raise CheckpointError(
                f"{path}: {size} bytes that do not match the checkpoint manifest ({e.get('bytes')} bytes and its "
                "SHA-256): truncated or changed since it was written; start again with --overwrite"
            )
        paths[name] = path
    return Checkpoint(folder, trainer, int(m["steps"]), int(m["generation"]), paths, dict(m.get("state") or {}))


def prepare_output(folder: str | pathlib.Path, resume: bool, overwrite: bool) -> None:
    """Refuse to start a new run over a folder that holds a training (unless ``overwrite``: its checkpoint goes)."""
    folder = pathlib.Path(folder)
    if resume:
        return
    found = has_checkpoint(folder) or any((folder / n).exists() for n in LEGACY)
    if found and not overwrite:
        raise CheckpointError(
            f"{folder} already holds a training checkpoint; pass --resume to continue it, --overwrite to start "
            "again in its place, or choose another --out"
        )
    if found:
        (folder / MANIFEST).unlink(missing_ok=True)
        for f in [*folder.glob("ckpt*.*"), *(folder / n for n in LEGACY)]:
            f.unlink(missing_ok=True)
