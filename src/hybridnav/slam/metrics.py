"""How good a SLAM result is: the relation metric of Kuemmerle et al. 2009 ("On measuring the accuracy of SLAM
algorithms"), the absolute trajectory error against known true poses, and a built map against a true one."""

from __future__ import annotations

import math
import pathlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from hybridnav.geometry import dilate8, wrap_angles
from hybridnav.slam.logs import SlamInputError


@dataclass(frozen=True)
class RelationScore:
    """Mean and standard deviation of the translational (m) and absolute rotational (deg) relation errors."""

    relations: int  #: how many relations were scored
    missing: int  #: relations naming a stamp the poses do not have
    trans_mean_m: float
    trans_std_m: float
    rot_mean_deg: float
    rot_std_deg: float

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def read_poses(path: str | pathlib.Path) -> tuple[np.ndarray, np.ndarray]:
    """``poses.txt`` (``t x y yaw`` per line; s, m, rad): the stamps (n,) and poses (n, 3)."""
    data = _read_table(path, 4, "poses (t x y yaw)")
    return data[:, 0], data[:, 1:4]


def read_relations(path: str | pathlib.Path) -> np.ndarray:
    """A relations file (``t1 t2 x y z roll pitch yaw`` per line; s, m, rad) as (n, 8)."""
    return _read_table(path, 8, "relations (t1 t2 x y z roll pitch yaw)")


def _read_table(path: str | pathlib.Path, cols: int, what: str) -> np.ndarray:
    p = pathlib.Path(path)
    if not p.is_file():
        raise SlamInputError(f"{p}: no such file")
    rows = []
    for n, line in enumerate(p.read_text(errors="replace").splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split()
        if len(parts) < cols:
            raise SlamInputError(f"{p}:{n}: {len(parts)} fields, {what} needs {cols}")
        try:
            row = [float(v) for v in parts[:cols]]
        except ValueError:
            raise SlamInputError(f"{p}:{n}: not a number in {line[:60]!r}") from None
        if not all(math.isfinite(v) for v in row):
            raise SlamInputError(f"{p}:{n}: a value is not finite")
        rows.append(row)
    if not rows:
        raise SlamInputError(f"{p}: empty; expected lines of {what}")
    return np.asarray(rows)


def relation_errors(
    times: np.ndarray, poses: np.ndarray, relations: np.ndarray, tolerance_s: float = 1e-4
) -> tuple[np.ndarray, np.ndarray, int]:
    """Per relation: the translational error (m) and absolute rotational error (rad) of the estimated relative pose
    inv(P(t1)) * P(t2) against the relation's, both as the difference delta_est (-) delta_ref = inv(delta_ref) *
    delta_est (Kuemmerle 2009); and how many relations named a stamp not within ``tolerance_s`` of a pose's."""
    order = np.argsort(times)
    ts, ps = times[order], poses[order]

    def find(t: np.ndarray) -> np.ndarray:
        k = np.clip(np.searchsorted(ts, t), 1, len(ts) - 1)
        k = np.where(np.abs(ts[k - 1] - t) <= np.abs(ts[k] - t), k - 1, k)
        return np.where(np.abs(ts[k] - t) <= tolerance_s, k, -1)

    i1, i2 = find(relations[:, 0]), find(relations[:, 1])
    ok = (i1 >= 0) & (i2 >= 0)
    a, b, ref = ps[i1[ok]], ps[i2[ok]], relations[ok]
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    ex, ey, eth = c * dx + s * dy, -s * dx + c * dy, b[:, 2] - a[:, 2]
    rx, ry, rth = ref[:, 2], ref[:, 3], ref[:, 7]
    cr, sr = np.cos(rth), np.sin(rth)
    tx, ty = cr * (ex - rx) + sr * (ey - ry), -sr * (ex - rx) + cr * (ey - ry)
    rot = np.abs(wrap_angles(eth - rth))
    return np.hypot(tx, ty), rot, int((~ok).sum())


def score_relations(times: np.ndarray, poses: np.ndarray, relations: np.ndarray) -> RelationScore:
    """:func:`relation_errors` summarized (the benchmark's figures)."""
    tr, rot, missing = relation_errors(times, poses, relations)
    if tr.size == 0:
        raise SlamInputError("no relation names two stamps of the poses; are they from the same drive?")
    deg = np.degrees(rot)
    return RelationScore(int(tr.size), missing, float(tr.mean()), float(tr.std()), float(deg.mean()), float(deg.std()))


def align_2d(est: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, float]:
    """The rigid 2D transform (x, y, yaw) that best maps ``est`` (n, 2) onto ``truth`` (n, 2) in least squares
    (Umeyama without scale), and the RMS residual (m)."""
    me, mt = est.mean(axis=0), truth.mean(axis=0)
    e, t = est - me, truth - mt
    hxx = (e * t).sum(axis=0)
    cross = (e[:, 0] * t[:, 1] - e[:, 1] * t[:, 0]).sum()
    th = math.atan2(cross, hxx.sum())
    c, s = math.cos(th), math.sin(th)
    tx = mt[0] - (c * me[0] - s * me[1])
    ty = mt[1] - (s * me[0] + c * me[1])
    moved = np.column_stack((tx + c * est[:, 0] - s * est[:, 1], ty + s * est[:, 0] + c * est[:, 1]))
    return np.array([tx, ty, th]), float(np.sqrt(((moved - truth) ** 2).sum(axis=1).mean()))


def absolute_trajectory_error(est: np.ndarray, truth: np.ndarray) -> float:
    """ATE (m): the RMS position error of ``est`` (n, >= 2) against ``truth`` after the best rigid alignment."""
    return align_2d(np.asarray(est)[:, :2], np.asarray(truth)[:, :2])[1]


def map_agreement(built: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """Two boolean occupancy grids on the same cells: the share of ``truth``'s occupied cells within one cell
    (8-neighbourhood) of an occupied cell of ``built`` (completeness), and the reverse (precision)."""

    nt, nb = int(truth.sum()), int(built.sum())
    complete = float((truth & dilate8(built)).sum() / nt) if nt else 1.0
    precise = float((built & dilate8(truth)).sum() / nb) if nb else 1.0
    return complete, precise
