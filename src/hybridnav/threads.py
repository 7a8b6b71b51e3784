"""One BLAS thread: every matrix product here is small (a policy's MLP on tens of robots, AMCL's poses), and an
idle multi-threaded OpenBLAS keeps its threads spinning on the cores the simulator's numba threads need.

``hybridnav bench`` and the training loops call :func:`single_blas_thread` first; docs/results.md gives the
figures.
"""

from __future__ import annotations

from typing import Any

_LIMIT: Any = None


def single_blas_thread() -> None:
    """Limit numpy's BLAS to one thread for the rest of the process (idempotent; no-op without threadpoolctl)."""
    global _LIMIT
    if _LIMIT is not None:
        return
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - a dependency; kept optional for embedding users
        _LIMIT = False
        return
    _LIMIT = threadpool_limits(limits=1, user_api="blas")


#: XLA on one thread: the SAC update's matrices are small, and on a small machine one XLA thread beside the
#: simulator's thread does better than XLA's thread pool fighting it for the cores
XLA_ONE_THREAD = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"


def single_thread_xla() -> bool:
    """Ask XLA for one CPU thread, unless JAX is already running or ``XLA_FLAGS`` is set (the user's choice
    wins); returns whether the setting took effect."""
    import os
    import sys

    if "jax" in sys.modules or os.environ.get("XLA_FLAGS"):
        return False
    os.environ["XLA_FLAGS"] = XLA_ONE_THREAD
    return True


def single_numba_thread() -> None:
    """Run numba's parallel kernels on one thread in this process: an evaluation steps one env, and a ``prange``
    over its single camera frame costs more in waking threads (which onnxruntime's and the other workers' threads
    also want) than it saves (``hybridnav bench evaluate --profile`` shows the parts of a control step)."""
    import numba

    numba.set_num_threads(1)
