"""Compile the package's numba kernels into their on-disk cache before the suite runs (``make test`` runs this beside
lint, the type check, the docs and the smoke install, on the second core): a fresh clone has no cache, and the
suite's first tests would otherwise compile them one after another on its one core (the demo alone: 72 s cold,
10 s warm, here). Each job is a small real run of the commands the tests run, so the kernels are compiled for the
argument types the tests call them with; a job whose extra is not installed is left out. It checks nothing:
the suite does."""

from __future__ import annotations

import contextlib
import io
import sys
import tempfile
import time
from collections.abc import Callable


def _jobs(tmp: str) -> list[tuple[str, Callable[[], object]]]:
    from hybridnav.cli import main

    def slam() -> object:
        import pathlib

        log = pathlib.Path(__file__).resolve().parent / "data" / "slam" / "intel_excerpt.log.xz"
        return main(["slam", "build", "--log", str(log), "--out", f"{tmp}/slam"])

    def localization() -> object:
        from hybridnav.bench.localization import bench_update

        return bench_update(particles=60, repeats=1, reference_repeats=1)

    return [
        ("demo", lambda: main(["demo", "--out", f"{tmp}/demo"])),
        (
            "evaluate",
            lambda: main(
                [
                    "evaluate",
                    "--method",
                    "hybrid",
                    "--map",
                    "map2",
                    "--episodes",
                    "1",
                    "--workers",
                    "1",
                    "--json",
                    f"{tmp}/eval.json",
                ]
            ),
        ),
        ("localization", localization),
        ("slam", slam),
        ("explore", lambda: main(["explore", "--map", "map2", "--minutes", "0.5", "--out", f"{tmp}/explore"])),
        (
            "paper conditions",
            lambda: main(["demo", "--maps", "map2", "--conditions", "paper", "--out", f"{tmp}/paper"]),
        ),
    ]


def main() -> int:
    t0 = time.perf_counter()
    done = []
    with tempfile.TemporaryDirectory(prefix="hybridnav-warm-") as tmp:
        for name, job in _jobs(tmp):
            t = time.perf_counter()
            out = io.StringIO()
            try:
                with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
                    job()
            except (ImportError, SystemExit):
                continue  # an extra not installed, or a command that refused: the suite will say why
            done.append(f"{name} {time.perf_counter() - t:.0f} s")
    print(f"kernels compiled into the cache in {time.perf_counter() - t0:.0f} s ({', '.join(done)})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
