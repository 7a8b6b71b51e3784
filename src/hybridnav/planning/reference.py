"""Slow, obvious references of the planning kernels, one sample at a time in plain Python: the tests hold the
compiled kernels equal to them, and ``hybridnav bench dwa`` reports the kernels' speed-up over them."""

from __future__ import annotations

import math

import numpy as np

from hybridnav.planning.costmap import INSCRIBED, LETHAL, NO_INFORMATION, Costmap
from hybridnav.planning.dwa import (
    CRIT_BACKWARD,
    CRIT_DYN_COLLISION,
    CRIT_DYN_MARGIN_M,
    CRIT_DYN_SCALE,
    CRIT_FORWARD_M,
    CRIT_GOAL,
    CRIT_OCC,
    CRIT_PATH,
    CRIT_RADIUS_M,
    FORBID_BACKWARD,
    FORBID_FORWARD,
    FORBID_TURN_LEFT,
    FORBID_TURN_RIGHT,
    UNREACHABLE,
)
from hybridnav.types import Pose2D


def score_samples_reference(
    pose: Pose2D,
    vs: np.ndarray,
    ws: np.ndarray,
    n_steps: int,
    dt: float,
    cm: Costmap,
    path_map: np.ndarray,
    goal_map: np.ndarray,
    j0: int,
    i0: int,
    weights: np.ndarray,
    forbid: np.ndarray,
    dyn: np.ndarray,
    start_inscribed: bool = False,
) -> np.ndarray:
    """The critics of :func:`~hybridnav.planning.dwa.score_samples`, one sample at a time in plain Python, with
    trigonometry per rollout step instead of the kernel's incremental rotation (the slow, obvious twin)."""
    res = cm.resolution
    ox, oy = cm.origin
    h, w = cm.shape
    out = np.empty(len(vs) * len(ws))

    def lookup(dmap: np.ndarray, px: float, py: float) -> float:
        i = math.floor((px - ox) / res) - i0
        j = math.floor((py - oy) / res) - j0
        if j < 0 or i < 0 or j >= dmap.shape[0] or i >= dmap.shape[1]:
            return UNREACHABLE
        return float(dmap[j, i])

    for a, v in enumerate(vs):
        for b, om in enumerate(ws):
            k = a * len(ws) + b
            if (
                (forbid[FORBID_TURN_LEFT] and om > 1e-9)
                or (forbid[FORBID_TURN_RIGHT] and om < -1e-9)
                or (forbid[FORBID_FORWARD] and v > 1e-9)
                or (forbid[FORBID_BACKWARD] and v < -1e-9)
            ):
                out[k] = -1.0
                continue
            traj = []
            for s in range(1, n_steps + 1):
                t = s * dt
                if abs(om) > 1e-9:
                    pt = pose.theta + om * t
                    px = pose.x + v / om * (math.sin(pt) - math.sin(pose.theta))
                    py = pose.y - v / om * (math.cos(pt) - math.cos(pose.theta))
                else:
                    pt = pose.theta
                    px = pose.x + v * t * math.cos(pose.theta)
                    py = pose.y + v * t * math.sin(pose.theta)
                traj.append((px, py, pt))
            worst = 0
            valid = True
            escaping = start_inscribed
            dyn_pen, clear = 0.0, 1e9
            for s_, (px, py, _) in enumerate(traj, start=1):
                t = s_ * dt
                ci, cj = math.floor((px - ox) / res), math.floor((py - oy) / res)
                if not (0 <= ci < w and 0 <= cj < h):
                    valid = False
                    break
                c = int(cm.cost[cj, ci])
                if c == NO_INFORMATION:
                    c = LETHAL - 2
                if c >= INSCRIBED:
                    if not (escaping and c < LETHAL):
                        valid = False
                        break
                else:
                    escaping = False
                worst = max(worst, c)
                if dyn_pen == 0.0:
                    for ox_, oy_, vx_, vy_, r_ in dyn:
                        gap = math.hypot(px - ox_ - vx_ * t, py - oy_ - vy_ * t) - r_ - weights[CRIT_RADIUS_M]
                        if gap < 0:
                            dyn_pen = weights[CRIT_DYN_COLLISION] * (n_steps - s_ + 1) / n_steps
                        clear = min(clear, gap)
            if not valid:
                out[k] = -1.0
                continue
            px, py, pt = traj[-1]
            pd, gd = lookup(path_map, px, py), lookup(goal_map, px, py)
            if pd >= UNREACHABLE or gd >= UNREACHABLE:
                out[k] = -1.0
                continue
            fx, fy = px + weights[CRIT_FORWARD_M] * math.cos(pt), py + weights[CRIT_FORWARD_M] * math.sin(pt)
            fpd, fgd = lookup(path_map, fx, fy), lookup(goal_map, fx, fy)
            if fpd >= UNREACHABLE:
                fpd = pd + weights[CRIT_FORWARD_M] / res
            if fgd >= UNREACHABLE:
                fgd = gd + weights[CRIT_FORWARD_M] / res
            total = (
                0.5 * weights[CRIT_PATH] * (pd + fpd) * res
                + 0.5 * weights[CRIT_GOAL] * (gd + fgd) * res
                + weights[CRIT_OCC] * worst
            )
            if v < 0:
                total += weights[CRIT_BACKWARD] * (-v)
            total += dyn_pen
            if clear < weights[CRIT_DYN_MARGIN_M]:
                margin = weights[CRIT_DYN_MARGIN_M]
                total += weights[CRIT_DYN_SCALE] * (margin - clear) / margin
            out[k] = total
    return out
