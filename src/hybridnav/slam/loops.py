"""What the mapper keeps of its loop closures and what it says of them: a record per loop closure (its responses,
what became of it, its residual and spread) and the summary of what makes a map doubtful, with a warning per
finding that names the place (m, map frame) and the time in the drive (s)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from hybridnav.geometry import between
from hybridnav.slam.graph import Constraint


class _Stamped(Protocol):
    @property
    def t(self) -> float: ...


class MapperState(Protocol):
    """What the doubt summary reads of a mapper (:class:`mapper.Mapper`): its loop records, keyframes (their
    stamps, s), counters, keyframe poses (map frame) and configuration."""

    @property
    def loop_records(self) -> Sequence[LoopRecord]: ...
    @property
    def keyframes(self) -> Sequence[_Stamped]: ...
    @property
    def counts(self) -> dict[str, int]: ...
    @property
    def poses(self) -> np.ndarray: ...
    @property
    def cfg(self) -> Any: ...


@dataclass
class LoopRecord:
    """One loop closure that passed both responses: keyframes ``i`` (the older) and ``j`` (the new one), their
    stamps (s), the coarse and fine responses, what became of it, and its residual in the final graph."""

    i: int
    j: int
    t_i: float
    t_j: float
    coarse: float
    fine: float
    #: "kept", "rejected" (the graph disagreed as it took it in), "downweighted" (the final optimization's GNC
    #: weighed it below one half) or "rejected_final" (its residual after the final optimization)
    status: str = "kept"
    #: the measurement's disagreement with the final poses: translation (m), rotation (rad), whitened
    residual_m: float = 0.0
    residual_rad: float = 0.0
    residual_sigmas: float = 0.0
    #: the measurement: keyframe ``j``'s pose in keyframe ``i``'s frame (m, m, rad)
    z: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: its standard deviations along its principal axes (m), the larger (the axis the match pinned down least:
    #: a corridor's length) first, and that axis's direction in the measurement's frame (rad); 0: the loop sigmas
    spread: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: the weight the final optimization's GNC gave it (1: an inlier; None: not judged)
    weight: float | None = None

    def constraint(self, sigma_rad: float, huber: float = 0.0) -> Constraint:
        """The loop closure as the graph takes it: its measurement, its spread's sigmas along their axis, and
        ``sigma_rad`` (rad) in yaw."""
        return Constraint("loop", self.i, self.j, self.z, (self.spread[0], self.spread[1], sigma_rad), huber,
                          self.spread[2])  # fmt: skip

    def to_json(self) -> dict[str, Any]:
        return {
            "i": self.i, "j": self.j, "t_i": self.t_i, "t_j": self.t_j, "coarse": round(self.coarse, 4),
            "fine": round(self.fine, 4), "status": self.status, "residual_m": round(self.residual_m, 4),
            "residual_deg": round(math.degrees(self.residual_rad), 3),
            "residual_sigmas": round(self.residual_sigmas, 2), "z": [round(float(v), 5) for v in self.z],
            "sigma_along_m": round(self.spread[0], 4),
            "gnc_weight": None if self.weight is None else round(self.weight, 4),
        }  # fmt: skip


#: a kept loop closure whose residual (whitened) is above this is strained: a warning says where
STRAINED_SIGMAS = 5.0
#: a map is doubtful when more than this share of its keyframes matched only weakly or needed the wide search
DOUBTFUL_WEAK_SHARE = 0.05


def doubt_summary(m: MapperState) -> dict[str, Any]:
    """What says a map may be wrong: the loop closures the graph disagreed with (left out), the largest residual
    of those kept, the share of keyframes whose match was weak or needed the wide search; and a warning per
    finding, saying where on the map (m, map frame) and when in the drive (s after its first scan)."""
    recs = m.loop_records
    t0 = min((kf.t for kf in m.keyframes), default=0.0)
    rejected = [r for r in recs if r.status != "kept"]
    kept = [r for r in recs if r.status == "kept"]
    n = max(len(m.keyframes), 1)
    weak = m.counts.get("weak_matches", 0)
    wide = m.counts.get("wide_kept", 0)
    warnings: list[str] = []
    groups: list[list[LoopRecord]] = []  # the rejected loops of one place (within 2 m of each other) together
    for r in rejected:
        if r.j >= len(m.poses):
            continue
        for g in groups:
            if math.hypot(*(m.poses[g[0].j, :2] - m.poses[r.j, :2])) <= 2.0:
                g.append(r)
                break
        else:
            groups.append([r])
    for g in groups:
        x, y = (float(v) for v in m.poses[g[0].j, :2])
        worst_m = max(r.residual_m for r in g)
        what = "a loop closure" if len(g) == 1 else f"{len(g)} loop closures"
        warnings.append(
            f"{what} at ({x:.1f}, {y:.1f}) m, joining the drive at {min(r.t_j for r in g) - t0:.0f}"
            f"-{max(r.t_j for r in g) - t0:.0f} s to its part at {g[0].t_i - t0:.0f} s, disagreed with the rest of "
            f"the graph by up to {worst_m:.2f} m and {'was' if len(g) == 1 else 'were'} left out: a place that looks "
            "like another (a corridor, twin rooms); check the map there"
        )
    worst = max(kept, key=lambda r: r.residual_sigmas, default=None)
    if worst is not None and worst.residual_sigmas > min(STRAINED_SIGMAS, m.cfg.loop_reject_sigmas):
        x, y = (float(v) for v in m.poses[worst.j, :2])
        warnings.append(
            f"the loop closure at ({x:.1f}, {y:.1f}) m (drive at {worst.t_j - t0:.0f} s) is kept but strained: "
            f"residual {worst.residual_m:.2f} m / {math.degrees(worst.residual_rad):.1f} deg"
        )
    if (weak + wide) / n > DOUBTFUL_WEAK_SHARE:
        warnings.append(
            f"{weak} keyframes matched weakly and {wide} needed the wide search ({100 * (weak + wide) / n:.0f} % of "
            f"{n}): the odometry slipped often or the laser saw little; check the map where it did"
        )
    return {
        "doubtful": bool(warnings),
        "loops_rejected": len(rejected),
        # kept loops whose match pinned the pose only across (a corridor): they bind nothing along it
        "loops_on_a_ridge": sum(1 for r in kept if r.spread[0] >= m.cfg.loop_window_m / 2),
        "largest_residual_m": round(max((r.residual_m for r in kept), default=0.0), 4),
        "largest_residual_deg": round(math.degrees(max((r.residual_rad for r in kept), default=0.0)), 3),
        "weak_match_share": round(weak / n, 4),
        "wide_search_share": round(wide / n, 4),
        "warnings": warnings,
    }


def residual(con: Constraint, poses: np.ndarray) -> tuple[float, float, float]:
    """How far ``poses`` are from ``con``'s measurement: translation (m), rotation (rad), whitened norm."""
    e = between(between(poses[con.i], poses[con.j]), np.asarray(con.z))
    return math.hypot(e[0], e[1]), abs(float(e[2])), con.whitened(e)


def kept_record(records: list[LoopRecord], con: Constraint) -> LoopRecord | None:
    """The kept loop record of the loop constraint ``con`` (the latest), or None."""
    for rec in reversed(records):
        if rec.i == con.i and rec.j == con.j and rec.status == "kept":
            return rec
    return None
