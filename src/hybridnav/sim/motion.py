"""The robot's motion (numba): the unicycle model of a differential drive, integrated exactly over a period."""

from __future__ import annotations

import math

from numba import njit

from hybridnav.sim import kernels as K


@njit(cache=True, inline="always")
def integrate_unicycle(x: float, y: float, th: float, v: float, w: float, dt: float) -> tuple[float, float, float]:
    """Exact constant-(v, w) arc over ``dt`` (s) of a differential-drive robot."""
    if abs(w) > 1e-9:
        th2 = th + w * dt
        x2 = x + v / w * (math.sin(th2) - math.sin(th))
        y2 = y - v / w * (math.cos(th2) - math.cos(th))
    else:
        th2 = th
        x2 = x + v * dt * math.cos(th)
        y2 = y + v * dt * math.sin(th)
    return x2, y2, K.wrap_angle(th2)
