"""A robot's outline on the costmap: the highest cost under a posed polygon footprint (the DWA's and the
recoveries' collision check, as Nav2's footprint cost), whether a body can turn where it stands, and the rear half a
back-up moves into. Polygons are counter-clockwise, in the robot frame (m); the costmap in the map frame."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hybridnav.planning.costmap import LETHAL, NO_INFORMATION, Costmap
from hybridnav.types import Pose2D


@njit(cache=True)
def outline_cost(
    px: float, py: float, cs: float, sn: float, fp: np.ndarray, cost: np.ndarray, ox: float, oy: float, res: float
) -> int:
    """The highest cost (uint8 scale) of the cells under the outline of the footprint ``fp`` (n, 2, robot frame)
    posed at (px, py) with heading (cos, sin) = (cs, sn); LETHAL if it leaves the map. Edges are sampled every
    half cell, unknown cells count as LETHAL - 2 (as the centre's)."""
    h, w = cost.shape
    n = fp.shape[0]
    best = 0
    for k in range(n):
        ax = px + cs * fp[k, 0] - sn * fp[k, 1]
        ay = py + sn * fp[k, 0] + cs * fp[k, 1]
        k2 = (k + 1) % n
        bx = px + cs * fp[k2, 0] - sn * fp[k2, 1]
        by = py + sn * fp[k2, 0] + cs * fp[k2, 1]
        m = max(1, int(math.ceil(math.hypot(bx - ax, by - ay) / (0.5 * res))))
        for q in range(m):
            u = q / m
            ci = int(math.floor((ax + u * (bx - ax) - ox) / res))
            cj = int(math.floor((ay + u * (by - ay) - oy) / res))
            if ci < 0 or cj < 0 or ci >= w or cj >= h:
                return LETHAL
            c = int(cost[cj, ci])
            if c == NO_INFORMATION:
                c = LETHAL - 2
            if c >= LETHAL:
                return LETHAL
            best = max(best, c)
    return best


def outline_free(cm: Costmap, outline: np.ndarray, x: float, y: float, theta: float) -> bool:
    """Whether ``outline`` (n, 2) posed at (x, y, theta) touches no lethal cell of ``cm`` (an empty outline: a round
    robot, whose centre's cell says it: True)."""
    if not len(outline):
        return True
    ox, oy = cm.origin
    c, sn = math.cos(theta), math.sin(theta)
    return int(outline_cost(x, y, c, sn, outline, cm.cost, ox, oy, cm.resolution)) < LETHAL


def can_turn(cm: Costmap, outline: np.ndarray, pose: Pose2D, step_deg: float = 5.0) -> bool:
    """Whether a body of ``outline`` can turn a full circle where it stands (checked every ``step_deg``)."""
    headings = pose.theta + np.radians(np.arange(0.0, 360.0, step_deg))
    return all(outline_free(cm, outline, pose.x, pose.y, float(a)) for a in headings)


def rear_half(polygon: np.ndarray) -> np.ndarray:
    """The part of a counter-clockwise polygon (n, 2, robot frame) behind its centre (x <= 0), closed across x = 0:
    what a robot backing up moves into new space. Empty for an empty polygon."""
    if not len(polygon):
        return polygon
    n = len(polygon)
    behind = polygon[:, 0] <= 0.0
    if behind.all() or not behind.any():
        return polygon
    start = next(k for k in range(n) if behind[k] and not behind[k - 1])
    chain = []
    for q in range(n):
        v = polygon[(start + q) % n]
        if v[0] > 0.0:
            break
        chain.append(v)
    return np.concatenate([[[0.0, chain[0][1]]], np.asarray(chain), [[0.0, chain[-1][1]]]])
