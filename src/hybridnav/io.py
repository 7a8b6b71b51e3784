"""Files written atomically: a temporary file beside the target, then a rename, so that a killed run leaves the
old file or the new one, never half of one."""

from __future__ import annotations

import contextlib
import os
import pathlib
import tempfile
from collections.abc import Iterator
from typing import IO, Any

from hybridnav.errors import HybridnavError


def atomic_write_bytes(path: str | pathlib.Path, data: bytes) -> pathlib.Path:
    """Write ``data`` to ``path`` atomically (its folder is created if needed)."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def atomic_write_text(path: str | pathlib.Path, text: str) -> pathlib.Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode())


def atomic_savez(path: str | pathlib.Path, **arrays: Any) -> pathlib.Path:
    """``numpy.savez`` to ``path`` atomically (uncompressed; its folder is created if needed)."""
    import numpy as np

    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp.npz")
    os.close(fd)
    try:
        np.savez(tmp, **arrays)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


@contextlib.contextmanager
def atomic_path(path: str | pathlib.Path) -> Iterator[pathlib.Path]:
    """A temporary path beside ``path`` (same suffix, so writers that pick a format by extension still do) that
    is renamed over ``path`` when the block ends without an exception, and removed otherwise::

        with atomic_path(out / "curve.png") as tmp:
            fig.savefig(tmp)
    """
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}")
    os.close(fd)
    try:
        yield pathlib.Path(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


@contextlib.contextmanager
def atomic_open(path: str | pathlib.Path, mode: str = "w", **kwargs: Any) -> Iterator[IO[Any]]:
    """``open(path, mode)`` that writes a temporary file beside ``path`` and renames it over ``path`` on success."""
    with atomic_path(path) as tmp, open(tmp, mode, **kwargs) as f:
        yield f


def check_writable(path: str | pathlib.Path, what: str = "output") -> None:
    """Raise :class:`OutputError` now, before any work, if ``path`` (a file or folder to be written, existing or
    not) cannot be written. Tried for real (permissions alone say nothing for root or on a read-only mount): an
    existing file is opened for appending, else a temporary file is created and removed in the folder that will
    hold it (or its nearest existing ancestor)."""
    p = pathlib.Path(path)
    try:
        if p.is_file():
            with open(p, "ab"):
                return
        folder = p if p.is_dir() else p.parent
        while not folder.exists() and folder != folder.parent:
            folder = folder.parent
        if not folder.is_dir():
            raise OutputError(f"{what} {str(p)!r}: {str(folder)!r} is a file, not a folder; choose another path")
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=".hybridnav-write-check.")
        os.close(fd)
        os.unlink(tmp)
    except OutputError:
        raise
    except OSError as e:
        raise OutputError(f"{what} {str(p)!r} cannot be written ({e.strerror or e}); choose another path") from None


class OutputError(HybridnavError, OSError):
    """An output cannot be written (checked before the work that produces it)."""


class OutputLockedError(OutputError):
    """Another run is writing the same output folder."""


@contextlib.contextmanager
def locked_folder(folder: str | pathlib.Path, what: str = "run") -> Iterator[pathlib.Path]:
    """Hold an exclusive lock on ``folder`` (created if needed) while the block runs; a second holder (another
    process) gets :class:`OutputLockedError` at once. The lock dies with its process: a killed run leaves none."""
    import fcntl
    import json
    import time

    folder = pathlib.Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    lock = folder / ".lock"
    f = open(lock, "a+")  # noqa: SIM115 - held for the block
    try:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.seek(0)
            try:
                h = json.loads(f.read())
                holder = f"pid {h['pid']}, since {h['since']}"
            except (ValueError, KeyError, TypeError):
                holder = "another process"
            raise OutputLockedError(
                f"{str(folder)!r} is being written by another {what} ({holder}); wait for it to finish or choose "
                "another --out"
            ) from None
        f.seek(0)
        f.truncate()
        f.write(json.dumps({"pid": os.getpid(), "since": time.strftime("%Y-%m-%d %H:%M:%S")}))
        f.flush()
        yield folder
    finally:
        f.close()


def read_npz(path: str | pathlib.Path, what: str, error: type[Exception]) -> dict[str, Any]:
    """Every array of a ``.npz`` (no pickles), read at once; ``error`` (one of ours) when the file is missing,
    truncated, corrupt or not an ``.npz`` at all (numpy and zipfile raise a dozen exception types for those)."""
    import numpy as np

    path = pathlib.Path(path)
    if not path.is_file():
        raise error(f"{what} {path} does not exist")
    try:
        with np.load(path, allow_pickle=False) as z:
            if not hasattr(z, "files"):
                raise ValueError("a single .npy array, not an .npz archive")
            return {k: z[k] for k in z.files}
    except MemoryError:
        raise
    except Exception as e:  # the decoder's errors (BadZipFile, EOFError, zlib.error, ...): all mean a bad file
        detail = " ".join(str(e).split()) or type(e).__name__
        raise error(f"{path}: not a readable {what} ({detail}); write it again with hybridnav") from e
