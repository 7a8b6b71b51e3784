"""Slow, obvious references of the planning kernels, one sample at a time in plain Python: the tests hold the
compiled kernels equal to them, and ``hybridnav bench dwa`` reports the kernels' speed-up over them."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hybridnav.geometry import wrap_angle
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
    MOVING_MPS,
)
from hybridnav.planning.heap import replace_root, sift_up
from hybridnav.planning.wavefront import SQRT2, UNREACHABLE
from hybridnav.types import Pose2D


def _outline_cost_reference(cm: Costmap, fp: np.ndarray, px: float, py: float, th: float) -> int:
    """The highest cost under the polygon ``fp`` (robot frame) posed at (px, py, th), sampled every half cell
    along its edges; LETHAL off the map."""
    c, s = math.cos(th), math.sin(th)
    corners = [(px + c * u - s * v, py + s * u + c * v) for u, v in fp]
    best = 0
    for k, (ax, ay) in enumerate(corners):
        bx, by = corners[(k + 1) % len(corners)]
        m = max(1, math.ceil(math.hypot(bx - ax, by - ay) / (0.5 * cm.resolution)))
        for q in range(m):
            ci = math.floor((ax + q / m * (bx - ax) - cm.origin[0]) / cm.resolution)
            cj = math.floor((ay + q / m * (by - ay) - cm.origin[1]) / cm.resolution)
            if not (0 <= ci < cm.shape[1] and 0 <= cj < cm.shape[0]):
                return LETHAL
            cc = int(cm.cost[cj, ci])
            cc = LETHAL - 2 if cc == NO_INFORMATION else cc
            if cc >= LETHAL:
                return LETHAL
            best = max(best, cc)
    return best


def _forbidden_reference(forbid: np.ndarray, v: float, om: float) -> bool:
    """Whether the sample (v, om) goes a way ``forbid`` rules out."""
    return bool(
        (forbid[FORBID_TURN_LEFT] and om > 1e-9)
        or (forbid[FORBID_TURN_RIGHT] and om < -1e-9)
        or (forbid[FORBID_FORWARD] and v > 1e-9)
        or (forbid[FORBID_BACKWARD] and v < -1e-9)
    )


def _rollout_reference(pose: Pose2D, v: float, om: float, n_steps: int, dt: float) -> list[tuple[float, float, float]]:
    """The poses after each of ``n_steps`` steps of ``dt`` at constant (v, om), in closed form per step."""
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
    return traj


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
    footprint: np.ndarray | None = None,
    circ_cost: int = INSCRIBED,
    start_outline_hit: bool = False,
    body: np.ndarray | None = None,
) -> np.ndarray:
    """The critics of :func:`~hybridnav.planning.dwa.score_samples`, one sample at a time in plain Python, with
    trigonometry per rollout step instead of the kernel's incremental rotation (the slow, obvious twin)."""
    fp = np.zeros((0, 2)) if footprint is None else np.asarray(footprint, dtype=float)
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
            if _forbidden_reference(forbid, v, om):
                out[k] = -1.0
                continue
            traj = _rollout_reference(pose, v, om, n_steps, dt)
            worst = 0
            valid = True
            escaping = start_inscribed
            fp_escaping = start_outline_hit
            dyn_pen, clear = 0.0, 1e9
            for s_, (px, py, pt) in enumerate(traj, start=1):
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
                if len(fp) and c >= circ_cost:
                    fc = _outline_cost_reference(cm, fp, px, py, pt)
                    if fc >= LETHAL:
                        # escaping the padded outline's wall: the body's own outline may not meet it
                        body_hit = body is not None and len(body) and _outline_cost_reference(cm, body, px, py, pt)
                        if not fp_escaping or (body_hit and body_hit >= LETHAL):
                            valid = False
                            break
                    else:
                        fp_escaping = False
                        c = max(c, fc)
                worst = max(worst, c)
                if dyn_pen == 0.0:
                    for ox_, oy_, vx_, vy_, r_ in dyn:
                        gap = math.hypot(px - ox_ - vx_ * t, py - oy_ - vy_ * t) - r_ - weights[CRIT_RADIUS_M]
                        if gap < 0:
                            dyn_pen = weights[CRIT_DYN_COLLISION] * (n_steps - s_ + 1) / n_steps
                        if math.hypot(vx_, vy_) > MOVING_MPS:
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


# ---------------------------------------------------------------------------------------------- AMCL


def motion_update_reference(
    particles: np.ndarray, delta: tuple[float, float, float], noise: np.ndarray, alphas: tuple[float, ...]
) -> np.ndarray:
    """The odometry motion model (Probabilistic Robotics, Table 5.6, with AMCL's backward-driving rotation noise),
    one particle at a time; returns the moved copy."""
    rot1, trans, rot2 = delta
    a1, a2, a3, a4 = alphas

    r1n = min(abs(wrap_angle(rot1)), abs(wrap_angle(rot1 - math.pi)))
    r2n = min(abs(wrap_angle(rot2)), abs(wrap_angle(rot2 - math.pi)))
    out = particles.copy()
    for k in range(len(out)):
        r1h = rot1 - math.sqrt(a1 * r1n**2 + a2 * trans**2) * noise[k, 0]
        th = trans - math.sqrt(a3 * trans**2 + a4 * r1n**2 + a4 * r2n**2) * noise[k, 1]
        r2h = rot2 - math.sqrt(a1 * r2n**2 + a2 * trans**2) * noise[k, 2]
        x, y, t = out[k]
        out[k] = (x + th * math.cos(t + r1h), y + th * math.sin(t + r1h), wrap_angle(t + r1h + r2h))
    return out


def likelihood_reference(
    particle: np.ndarray,
    ranges: np.ndarray,
    angles: np.ndarray,
    distance_m: np.ndarray,
    origin: tuple[float, float],
    resolution: float,
    range_min: float,
    range_max: float,
    z_hit: float,
    z_rand: float,
    sigma_hit: float,
    max_dist: float,
) -> float:
    """AMCL's likelihood-field factor of one particle: p = 1 + sum over beams with a return of pz^3, pz = z_hit
    N(d; 0, sigma) (unnormalized) + z_rand / range_max, d the capped distance of the beam's end to an obstacle
    (``distance_m`` per cell; off the map: ``max_dist``)."""
    h, w = distance_m.shape
    p = 1.0
    for r, a in zip(ranges, angles, strict=True):
        if not (math.isfinite(r) and range_min <= r < range_max):
            continue
        ex = particle[0] + r * math.cos(particle[2] + a)
        ey = particle[1] + r * math.sin(particle[2] + a)
        i = math.floor((ex - origin[0]) / resolution)
        j = math.floor((ey - origin[1]) / resolution)
        d = min(float(distance_m[j, i]), max_dist) if (0 <= i < w and 0 <= j < h) else max_dist
        pz = z_hit * math.exp(-(d * d) / (2.0 * sigma_hit**2)) + z_rand / range_max
        p += pz**3
    return p


def distance_reference(occupied: np.ndarray, resolution: float) -> np.ndarray:
    """Distance (m) from each cell centre to the nearest occupied cell centre, by trying every occupied cell."""
    occ = np.argwhere(occupied)
    out = np.full(occupied.shape, math.inf)
    for j in range(occupied.shape[0]):
        for i in range(occupied.shape[1]):
            for oj, oi in occ:
                out[j, i] = min(out[j, i], math.hypot(float(j - oj), float(i - oi)) * resolution)
    return out


def low_variance_reference(weights: np.ndarray, m: int, u0: float) -> list[int]:
    """Low-variance resampling as Probabilistic Robotics (Table 4.4) writes it: pointer k is (u0 + k) / m; it takes
    the first particle whose cumulative weight reaches it."""
    out = []
    c = float(weights[0])
    i = 0
    for k in range(m):
        u = (u0 + k) / m
        while u > c and i < len(weights) - 1:
            i += 1
            c += float(weights[i])
        out.append(i)
    return out


def kld_limit_reference(k: int, err: float, z: float, n_min: int, n_max: int) -> int:
    """Fox's KLD bound in the Wilson-Hilferty form AMCL uses, clamped to [n_min, n_max]; k <= 1 -> n_max."""
    if k <= 1:
        return n_max
    n = math.ceil((k - 1) / (2 * err) * (1 - 2 / (9 * (k - 1)) + math.sqrt(2 / (9 * (k - 1))) * z) ** 3)
    return min(max(n, n_min), n_max)


def kld_count_reference(
    samples: np.ndarray, bin_xy: float, bin_theta: float, err: float, z: float, n_min: int, n_max: int
) -> int:
    """How many of ``samples`` KLD sampling keeps: add them in order to a set of histogram bins until the count
    exceeds the bound for the bins seen (AMCL's loop)."""
    bins: set[tuple[int, int, int]] = set()
    for t, (x, y, th) in enumerate(samples):
        bins.add((math.floor(x / bin_xy), math.floor(y / bin_xy), math.floor(th / bin_theta)))
        if t + 1 >= n_max or t + 1 > kld_limit_reference(len(bins), err, z, n_min, n_max):
            return t + 1
    return len(samples)


@njit(cache=True)
def wavefront_dijkstra(cost: np.ndarray, seeds: np.ndarray, j0: int, j1: int, i0: int, i1: int) -> np.ndarray:
    """:func:`wavefront` by Dijkstra over a binary heap: the reference its sweeps are checked against."""
    h = j1 - j0
    w = i1 - i0
    dist = np.full((h, w), UNREACHABLE)
    cap = 8 * h * w + seeds.shape[0] + 16  # each cell is pushed at most once per neighbour
    hf = np.empty(cap)
    hn = np.empty(cap, dtype=np.int64)
    size = 0
    for s in range(seeds.shape[0]):
        j = seeds[s, 0] - j0
        i = seeds[s, 1] - i0
        if 0 <= j < h and 0 <= i < w and cost[seeds[s, 0], seeds[s, 1]] < INSCRIBED and dist[j, i] > 0.0:
            dist[j, i] = 0.0
            sift_up(hf, hn, size, 0.0, j * w + i)
            size += 1
    dj = (0, 1, 0, -1, 1, 1, -1, -1)
    di = (1, 0, -1, 0, 1, -1, 1, -1)
    while size > 0:
        d0 = hf[0]
        node = hn[0]
        size -= 1
        replace_root(hf, hn, size)
        j = node // w
        i = node - j * w
        if d0 > dist[j, i]:
            continue
        for d in range(8):
            nj = j + dj[d]
            ni = i + di[d]
            if nj < 0 or nj >= h or ni < 0 or ni >= w:
                continue
            if cost[nj + j0, ni + i0] >= INSCRIBED:
                continue
            step = 1.0
            if d >= 4:
                if cost[j + j0, ni + i0] >= INSCRIBED or cost[nj + j0, i + i0] >= INSCRIBED:
                    continue
                step = SQRT2
            nd = d0 + step
            if nd < dist[nj, ni]:
                dist[nj, ni] = nd
                if size >= cap:
                    continue
                sift_up(hf, hn, size, nd, nj * w + ni)
                size += 1
    return dist


def runs_reference(pts: np.ndarray, idx: np.ndarray, gap: float) -> list[list[int]]:
    """:func:`hybridnav.planning.tracker.runs` as lists, one point at a time."""
    groups: list[list[int]] = [[int(idx[0])]] if len(idx) else []
    for k in idx[1:]:
        prev = groups[-1][-1]
        if k == prev + 1 and math.hypot(*(pts[k] - pts[prev])) <= gap:
            groups[-1].append(int(k))
        else:
            groups.append([int(k)])
    return groups


def path_ahead_blocked_reference(path: np.ndarray, pose: Pose2D, costmap: Costmap, lookahead_m: float) -> bool:
    """:func:`hybridnav.planning.astar.path_ahead_blocked` in NumPy array operations."""
    from hybridnav.planning.astar import densify

    d = np.hypot(path[:, 0] - pose.x, path[:, 1] - pose.y)
    ahead = path[int(np.argmin(d)) :]
    seg = np.hypot(*np.diff(ahead, axis=0).T) if len(ahead) > 1 else np.zeros(0)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    keep = ahead[: max(2, int(np.searchsorted(cum, lookahead_m, side="right")))]
    dense = densify(keep, 0.5 * costmap.resolution)
    c = costmap.cost_at(dense[1:])  # the first point is where the (estimated) robot is
    return bool(np.any((c >= INSCRIBED) & (c != NO_INFORMATION)))
