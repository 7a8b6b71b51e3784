"""The pose graph of the keyframes, solved by gtsam (``hybridnav[slam]``): iSAM2 as it grows, Levenberg-Marquardt
once at the end. Poses are (x, y, yaw) in the map frame (m, rad); a constraint ``(i, j, z)`` says keyframe ``j``
sits at ``z`` in keyframe ``i``'s frame."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hybridnav.slam.logs import SlamInputError


def import_gtsam() -> Any:
    """gtsam, or a one-line error that names the extra to install."""
    try:
        import gtsam
    except ImportError:
        raise SlamInputError("SLAM needs gtsam: pip install 'hybridnav[slam]'") from None
    return gtsam


@dataclass(frozen=True)
class Constraint:
    """A relative-pose measurement between two keyframes, with its standard deviations (m, m, rad): the first
    two along axes turned by ``axis`` (rad) from the measurement's own x and y (0: along them)."""

    #: "prior", "match" (consecutive keyframes), "odometry" (a match that failed), "loop", or "relocalized" (a
    #: keyframe placed by global localization on a keyframe of the map, in place of the odometry a kidnap broke)
    kind: str
    i: int
    j: int
    z: tuple[float, float, float]
    sigmas: tuple[float, float, float]
    #: Huber's threshold on the whitened error (0: plain least squares)
    huber: float = 0.0
    axis: float = 0.0

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "kind": self.kind,
            "i": self.i,
            "j": self.j,
            "z": list(self.z),
            "sigmas": list(self.sigmas),
            "huber": self.huber,
        }
        if self.axis != 0.0:
            out["axis"] = self.axis
        return out

    def whitened(self, e: np.ndarray) -> float:
        """The norm of the error ``e`` (x, y in the measurement's frame (m), yaw (rad)) in standard deviations."""
        c, s = math.cos(self.axis), math.sin(self.axis)
        u, v = c * e[0] + s * e[1], -s * e[0] + c * e[1]
        return math.sqrt((u / self.sigmas[0]) ** 2 + (v / self.sigmas[1]) ** 2 + (e[2] / self.sigmas[2]) ** 2)

    @staticmethod
    def from_json(d: dict[str, Any]) -> Constraint:
        kind = str(d["kind"])
        if kind not in KINDS:
            raise ValueError(f"constraint kind {kind!r} is not one of {', '.join(KINDS)}")
        sig = triple(d["sigmas"], "sigmas")
        if min(sig) <= 0:
            raise ValueError(f"constraint sigmas {sig} must be > 0")
        axis = float(d.get("axis", 0.0))
        if not math.isfinite(axis):
            raise ValueError(f"constraint axis {axis} is not finite")
        return Constraint(kind, int(d["i"]), int(d["j"]), triple(d["z"], "z"), sig, float(d.get("huber", 0.0)), axis)


def triple(v: Any, what: str) -> tuple[float, float, float]:
    """Three finite numbers, or a ValueError naming ``what``."""
    if not isinstance(v, list | tuple) or len(v) != 3:
        raise ValueError(f"{what} must be 3 numbers, got {v!r}")
    a, b, c = (float(x) for x in v)
    if not all(np.isfinite((a, b, c))):
        raise ValueError(f"{what} {v!r} is not finite")
    return a, b, c


KINDS = ("prior", "match", "odometry", "loop", "relocalized")


class PoseGraph:
    """Keyframe poses and their constraints; :meth:`add` grows it, iSAM2 keeps the estimate."""

    def __init__(self) -> None:
        self.gtsam = import_gtsam()
        params = self.gtsam.ISAM2Params()
        params.setRelinearizeThreshold(0.01)
        self.isam = self.gtsam.ISAM2(params)
        self.constraints: list[Constraint] = []
        #: constraints taken out again (:meth:`remove`): loop closures the rest of the graph disagreed with
        self.removed: list[Constraint] = []
        #: iSAM2's factor index of each constraint (-1 until handed over by :meth:`update`)
        self._factor_ids: list[int] = []
        self.n = 0
        self._pending = (self.gtsam.NonlinearFactorGraph(), self.gtsam.Values())

    def _noise(self, c: Constraint) -> Any:
        g = self.gtsam
        if c.axis == 0.0:
            base = g.noiseModel.Diagonal.Sigmas(np.asarray(c.sigmas, float))
        else:
            rot = np.array([[math.cos(c.axis), -math.sin(c.axis)], [math.sin(c.axis), math.cos(c.axis)]])
            cov = np.zeros((3, 3))
            cov[:2, :2] = rot @ np.diag([c.sigmas[0] ** 2, c.sigmas[1] ** 2]) @ rot.T
            cov[2, 2] = c.sigmas[2] ** 2
            base = g.noiseModel.Gaussian.Covariance(cov)
        if c.huber > 0:
            return g.noiseModel.Robust.Create(g.noiseModel.mEstimator.Huber.Create(c.huber), base)
        return base

    def _factor(self, c: Constraint, robust: bool = True) -> Any:
        g = self.gtsam
        noise = self._noise(c if robust or c.huber == 0 else replace(c, huber=0.0))
        if c.kind == "prior":
            return g.PriorFactorPose2(c.j, g.Pose2(*c.z), noise)
        return g.BetweenFactorPose2(c.i, c.j, g.Pose2(*c.z), noise)

    def add_node(self, guess: np.ndarray) -> int:
        """A new keyframe at ``guess`` (map frame); its constraints follow with :meth:`add`."""
        self._pending[1].insert(self.n, self.gtsam.Pose2(float(guess[0]), float(guess[1]), float(guess[2])))
        self.n += 1
        return self.n - 1

    def add(self, c: Constraint) -> int:
        """Add ``c`` (handed to iSAM2 by the next :meth:`update`); returns its index in :attr:`constraints`."""
        self.constraints.append(c)
        self._factor_ids.append(-1)
        self._pending[0].add(self._factor(c))
        return len(self.constraints) - 1

    def update(self, extra_iterations: int = 0) -> None:
        """Hand the new nodes and constraints to iSAM2 (``extra_iterations`` more relinearizations after a loop)."""
        graph, values = self._pending
        result = self.isam.update(graph, values)
        ids = list(result.getNewFactorsIndices())
        waiting = [q for q, f in enumerate(self._factor_ids) if f < 0]
        for q, f in zip(waiting, ids, strict=False):
            self._factor_ids[q] = int(f)
        for _ in range(extra_iterations):
            self.isam.update()
        self._pending = (self.gtsam.NonlinearFactorGraph(), self.gtsam.Values())

    def remove(self, index: int, iterations: int = 2) -> Constraint:
        """Take constraint ``index`` (of :attr:`constraints`, already handed over) out of the graph and iSAM2's
        estimate; it moves to :attr:`removed`."""
        c = self.constraints.pop(index)
        fid = self._factor_ids.pop(index)
        self.removed.append(c)
        if fid >= 0:
            g = self.gtsam
            self.isam.update(g.NonlinearFactorGraph(), g.Values(), [fid])
            for _ in range(iterations):
                self.isam.update()
        return c

    def poses(self) -> np.ndarray:
        """(n, 3) the current estimate of every keyframe."""
        return self._array(self.isam.calculateEstimate())

    def _whole(self, initial: np.ndarray, robust: bool = True) -> tuple[Any, Any]:
        """The whole graph as gtsam's factor graph (``robust``: with the constraints' Huber losses) and ``initial``
        (n, 3) as its values."""
        g = self.gtsam
        graph, values = g.NonlinearFactorGraph(), g.Values()
        for c in self.constraints:
            graph.add(self._factor(c, robust))
        for k in range(self.n):
            values.insert(k, g.Pose2(*(float(v) for v in initial[k])))
        return graph, values

    def _array(self, est: Any) -> np.ndarray:
        """(n, 3) the keyframe poses of gtsam's ``est``."""
        out = np.empty((self.n, 3))
        for k in range(self.n):
            p = est.atPose2(k)
            out[k] = (p.x(), p.y(), p.theta())
        return out

    def optimize(self, initial: np.ndarray, max_iterations: int = 100) -> np.ndarray:
        """Levenberg-Marquardt over the whole graph from ``initial`` (n, 3); returns the optimum (n, 3)."""
        g = self.gtsam
        params = g.LevenbergMarquardtParams()
        params.setMaxIterations(max_iterations)
        return self._array(g.LevenbergMarquardtOptimizer(*self._whole(initial), params).optimize())

    def gnc_weights(self, initial: np.ndarray, judged: str, threshold_sigmas: float) -> tuple[np.ndarray, np.ndarray]:
        """Graduated non-convexity (Yang et al. 2020; gtsam's ``GncLMOptimizer``, truncated least squares) over the
        whole graph from ``initial`` (n, 3): the constraints of kind ``judged`` are weighed, every other one is a
        known inlier; a constraint counts as an inlier up to a whitened residual of ``threshold_sigmas``. Returns
        the optimum (n, 3) and each constraint's weight (1 for the known inliers, 0 to 1 for the judged)."""
        g = self.gtsam
        params = g.GncLMParams(g.LevenbergMarquardtParams())
        params.setLossType(g.GncLossType.TLS)
        params.setKnownInliers([q for q, c in enumerate(self.constraints) if c.kind != judged])
        # plain Gaussian factors: GNC is the robust loss
        opt = g.GncLMOptimizer(*self._whole(initial, robust=False), params)
        opt.setInlierCostThresholds(0.5 * threshold_sigmas**2)  # a factor's error is half its whitened square
        poses = self._array(opt.optimize())
        return poses, np.asarray(opt.getWeights(), float)
