"""The ``hybridnav`` command line: parse the flags into the command's typed spec, run its handler.

The commands are :data:`hybridnav.cli.table.TABLE`: each names the module that defines it (its specs and handlers:
:mod:`hybridnav.cli.run`, :mod:`~hybridnav.cli.experiments`, :mod:`~hybridnav.cli.train`,
:mod:`~hybridnav.cli.bench`, :mod:`~hybridnav.cli.mapping`, :mod:`~hybridnav.cli.ros`, :mod:`~hybridnav.cli.detect`,
:mod:`~hybridnav.cli.info`, :mod:`~hybridnav.cli.barn`, :mod:`~hybridnav.cli.soak`), and only the module of the
command on the command line is imported. The flags several commands share are :mod:`hybridnav.cli.shared`'s bases.
Before a command runs, the extras it needs for its flags are looked up (:mod:`hybridnav.extras`): a missing one is a
one-line error with its install command.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import logging
import pathlib
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from hybridnav.cli.table import TABLE, Entry

if TYPE_CHECKING:
    from hybridnav.cli.shared import Command

#: the options ``hybridnav`` itself takes before the command (none takes a value)
GLOBAL_OPTIONS = ("-h", "--help", "-v", "--verbose")


def commands() -> dict[str, Command[Any] | dict[str, Command[Any]]]:
    """Every command: name -> its spec and handler, or a group of them (imports every command's module)."""
    return {name: entry.load() for name, entry in TABLE.items()}


def _add_command(sub: Any, name: str, command: Command[Any], summary: str | None = None) -> None:
    from hybridnav.cli.flags import add_flags

    cls = command.spec
    doc = inspect.cleandoc(cls.__doc__ or "")
    p = sub.add_parser(
        name,
        help=_percent(summary or doc.split("\n\n")[0].replace("\n", " ")),
        description=doc,
        epilog=command.epilog() if command.epilog else None,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_flags(p, cls)
    p.set_defaults(command_entry=command)


def _percent(text: str) -> str:
    """``text`` as argparse's help (which formats it with ``%``)."""
    return text.replace("%", "%%")


def _add_entry(sub: Any, name: str, entry: Entry) -> None:
    """A command, or a group with its commands, from its module (imported here)."""
    loaded = entry.load()
    if not isinstance(loaded, dict):
        _add_command(sub, name, loaded, entry.summary)
        return
    g = sub.add_parser(name, help=_percent(entry.summary), description=_percent(entry.summary))
    gsub = g.add_subparsers(dest="subcommand", metavar="WHAT", required=True)
    for sname, command in loaded.items():
        _add_command(gsub, sname, command)


def command_of(argv: Sequence[str]) -> str | None:
    """The command an argument list names: its first word that is not one of ``hybridnav``'s own options."""
    return next((a for a in argv if a not in GLOBAL_OPTIONS), None)


def build_parser(only: str | None = None, *, everything: bool = True) -> argparse.ArgumentParser:
    """The ``hybridnav`` parser, generated from the commands' specs. Every command's module is imported
    (``everything``), or only that of the command ``only`` (the one on the command line, if any): the others stand
    in the list by their summaries alone."""
    p = argparse.ArgumentParser(
        prog="hybridnav",
        description=(
            "hybridnav: indoor mobile-robot navigation to a target object with a 2D LiDAR and a camera. "
            "A fast vectorized simulator (the paper's maps 1-3 and real ROS maps) with Gymnasium environments "
            "hybridnav/Map1-v0, Map2-v0, Map3-v0 and Nav-v0."
        ),
        epilog="Examples: hybridnav demo | hybridnav maps --png out/ | hybridnav bench sim --json",
    )
    p.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for name, entry in TABLE.items():
        if everything or name == only:
            _add_entry(sub, name, entry)
        else:
            sub.add_parser(name, help=_percent(entry.summary), add_help=False)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Parse the command line into the command's spec and run its handler; an input
    error is one line on stderr (exit 2), a bug one line and a logged traceback (exit 1)."""
    args = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(command_of(args), everything=False)
    ns, extra = parser.parse_known_args(args)
    command = " ".join(c for c in (getattr(ns, "command", None), getattr(ns, "subcommand", None)) if c)
    if extra and getattr(ns, "command", None) != "ros":
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    ns.ros_args = extra  # ROS remappings and private parameters (name:=value, _param:=value)
    logging.basicConfig(level=logging.DEBUG if ns.verbose else logging.INFO, format="%(levelname)s %(message)s")
    logging.getLogger("jax._src.xla_bridge").setLevel(logging.WARNING)  # "no TPU" notices on every CPU machine
    if not command:
        parser.print_help()
        return 0
    from hybridnav.cli.flags import spec_from
    from hybridnav.cli.shared import flag_needs, with_backend
    from hybridnav.errors import HybridnavError
    from hybridnav.extras import require
    from hybridnav.procs import Terminated, terminate_as_interrupt
    from hybridnav.threads import single_blas_thread, single_thread_xla

    single_blas_thread()
    if command in ("train", "experiment beams", "bench train"):
        single_thread_xla()
    try:
        todo: Command[Any] = ns.command_entry
        spec = spec_from(ns, todo.spec)
        require(command, [*todo.needs(spec), *flag_needs(spec)])
        _check_outputs(spec)
        with terminate_as_interrupt():  # SIGTERM runs the cleanup Ctrl-C runs: records written, children stopped
            rc: int = with_backend(spec, lambda: int(todo.run(spec)))
    except Terminated:
        print(f"hybridnav {command}: terminated (SIGTERM)", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print(f"hybridnav {command}: interrupted", file=sys.stderr)
        return 130
    except (HybridnavError, ValueError, OSError) as e:  # ConfigError, PolicyError, bad files, outputs: say what
        if ns.verbose:
            raise
        print(f"hybridnav {command}: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except Exception as e:  # a bug: a short message, and the traceback where it can be read and reported
        if ns.verbose:
            raise
        if isinstance(e, ModuleNotFoundError) and (extra_needed := _missing_extra(command, e)):
            print(f"hybridnav {command}: error: {extra_needed}", file=sys.stderr)
            return 2
        where = _log_traceback(command)
        print(
            f"hybridnav {command}: error: unexpected {type(e).__name__}: {_one_line(e)} (a bug in hybridnav; "
            f"the traceback is in {where}; run with -v to see it here)",
            file=sys.stderr,
        )
        return 1
    return rc


#: arguments that name a file or folder a command writes (checked before any work)
OUTPUT_ARGS = ("out", "json", "png", "mcap")


def _check_outputs(spec: Any) -> None:
    """Every output named on the command line must be writable before the work that fills it starts."""
    from hybridnav.io import check_writable

    for f in dataclasses.fields(spec):
        value = getattr(spec, f.name)
        if f.name in OUTPUT_ARGS and isinstance(value, str) and value:
            check_writable(value, f"--{f.name}")


def _missing_extra(command: str, e: ModuleNotFoundError) -> str | None:
    """The one line for a module of an extra that a command imported without declaring it (None: not an extra's)."""
    from hybridnav.extras import extra_of, missing_message

    extra = extra_of(e.name)
    return missing_message(command, extra, [e.name or ""]) if extra else None


def _one_line(e: BaseException) -> str:
    """An exception's message on one line (``OSError``s as 'what: file')."""
    if isinstance(e, OSError) and e.strerror and e.filename is not None and not str(e).startswith(str(e.filename)):
        text = f"{e.filename}: {e.strerror}"
    else:
        text = str(e) or type(e).__name__
    return " ".join(text.split())


def _log_traceback(command: str) -> str:
    """Write the current exception's traceback to a log file (``$HYBRIDNAV_LOG_DIR``, else the user cache
    folder, else the temporary folder); returns its path."""
    import os
    import tempfile
    import time
    import traceback

    text = f"hybridnav {' '.join(sys.argv[1:]) or command}\n{traceback.format_exc()}"
    name = f"crash-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.log"
    homes = [os.environ.get("HYBRIDNAV_LOG_DIR"), os.path.join(os.path.expanduser("~"), ".cache", "hybridnav")]
    for folder in [h for h in homes if h] + [tempfile.gettempdir()]:
        try:
            from hybridnav.io import atomic_write_text

            return str(atomic_write_text(pathlib.Path(folder) / name, text))
        except OSError:
            continue
    return "(nowhere: no writable log folder)"


if __name__ == "__main__":
    sys.exit(main())
