"""AMCL: adaptive Monte Carlo localization from wheel odometry and the LiDAR scan against the map.

The model and defaults are Nav2 ``amcl``'s (and ROS 1's), so a result here transfers to a robot that runs it:

* **motion**: the odometry model of *Probabilistic Robotics* (Table 5.6, "diff" in AMCL): the odometry change
  between two filter updates is split into rotate / translate / rotate, each perturbed with a variance from
  ``alpha1``-``alpha4`` (all 0.2). As AMCL does, the rotation noise uses the smaller of the rotation and the
  rotation minus pi, so driving backwards is not taken for a half turn.
* **sensor**: the likelihood field. Each of ``max_beams`` (60) beams, evenly picked from the scan, ends at a point
  whose distance d to the nearest occupied map cell (from the exact EDT, capped at 2.0 m) gives
  ``pz = z_hit exp(-d^2 / (2 sigma_hit^2)) + z_rand / range_max``; beams combine as AMCL combines them,
  ``p = 1 + sum pz^3`` (a product would make the filter overconfident), and each particle's weight is
  multiplied by p. Beams without a return (inf, NaN, at or beyond range_max, below range_min) are skipped.
* **update** only after the odometry moved ``update_min_d`` (0.25 m) or turned ``update_min_a`` (0.2 rad), and
  on the first scan after (re)initialisation; between updates the pose follows the odometry, through the
  map->odom transform the last update left (exactly what a robot's TF tree does).
* **resampling**: low variance (systematic), with KLD sampling (Fox 2003) choosing the particle count between
  500 and 2000: samples are drawn until their count exceeds the bound for the number k of occupied histogram
  bins (0.5 m x 0.5 m x 10 deg, AMCL's). The bound is AMCL's Wilson-Hilferty form
  ``(k-1)/(2 err) (1 - 2/(9(k-1)) + sqrt(2/(9(k-1))) z)^3`` with err 0.05 and z 0.99; note that AMCL puts its
  ``pf_z`` parameter (0.99) into that formula as the normal quantile itself, and so do we. Low-variance draws
  come in CDF order, so the KLD loop reads them in a random permutation, which keeps any prefix an unbiased
  sample of the weighted set.
* **estimate**: the weighted mean of the heaviest cluster (the particles within ``cluster_radius_m`` and
  ``cluster_radius_rad`` of the heaviest histogram bin), as AMCL publishes its heaviest cluster's mean.
* **initial pose**: particles from N(start, ``initial_sigma_xy_m`` = 0.25 m per axis, ``initial_sigma_theta_rad``
  = 0.2 rad): a careful "2D Pose Estimate" on a 0.05 m map (ROS 1 AMCL's default initial covariance is 0.5 m,
  0.26 rad). ``initial_mark_error_*`` (0 by default) moves the start as given away from the true one, as a
  person's click would.

Beyond AMCL's defaults, both optional: recovery by random particles (``recovery_alpha_slow`` /
``recovery_alpha_fast``, AMCL's 0.001 / 0.1 turn it on; 0 = off, AMCL's default) and global localization from a
uniform start over the free space (``global_localization``).

The wheel odometry is simulated here from the true motion: each control period's increment in the robot frame is
scaled by a per-episode calibration error (``odom_scale_sigma``, 2 %: a wheel radius off by a few tenths of a mm)
and by per-period slip (``odom_slip``, 5 %). The compiled kernels (:mod:`hybridnav.planning.amcl_kernels`) are
held equal to the plain-Python references in :mod:`hybridnav.planning.reference` by the tests.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from hybridnav.config import ConfigError
from hybridnav.geometry import compose, inverse, wrap_angles
from hybridnav.planning.amcl_kernels import (
    cluster_mean,
    kld_count,
    likelihood_field,
    low_variance_resample,
    motion_update,
)
from hybridnav.planning.costmap import Costmap, CostmapConfig, squared_edt
from hybridnav.sim.kernels import wrap_angle
from hybridnav.types import LaserScan, Pose2D, Twist
from hybridnav.world.maps import WorldMap


@dataclass(frozen=True)
class AmclConfig:
    """Nav2 amcl's parameters (their names, Nav2's defaults) plus the simulated odometry's noise."""

    min_particles: int = 500
    max_particles: int = 2000
    pf_err: float = 0.05
    pf_z: float = 0.99
    #: rotation noise from rotation
    alpha1: float = 0.2
    #: rotation noise from translation
    alpha2: float = 0.2
    #: translation noise from translation
    alpha3: float = 0.2
    #: translation noise from rotation
    alpha4: float = 0.2
    max_beams: int = 60
    z_hit: float = 0.5
    z_rand: float = 0.5
    sigma_hit: float = 0.2
    laser_likelihood_max_dist: float = 2.0
    update_min_d: float = 0.25
    update_min_a: float = 0.2
    resample_interval: int = 1
    recovery_alpha_slow: float = 0.0
    recovery_alpha_fast: float = 0.0
    #: the KLD histogram's bins (AMCL: 0.5 m, 0.5 m, 10 deg)
    bin_xy_m: float = 0.5
    bin_theta_rad: float = math.radians(10.0)
    #: the estimate: particles within this of the heaviest bin's mean
    cluster_radius_m: float = 1.0
    cluster_radius_rad: float = 0.8
    #: the initial pose: the particles' spread around it (m per axis, rad)
    initial_sigma_xy_m: float = 0.25
    initial_sigma_theta_rad: float = 0.2
    #: the error of the initial pose as given (a person's click: m per axis, rad); 0: the true start
    initial_mark_error_xy_m: float = 0.0
    initial_mark_error_theta_rad: float = 0.0
    #: start from particles spread uniformly over the free space instead
    global_localization: bool = False
    #: simulated wheel odometry: per-period slip and per-episode calibration error (fractions)
    odom_slip: float = 0.05
    odom_scale_sigma: float = 0.02
    #: raster resolution of maps made of primitives (m); grid maps keep theirs
    resolution_m: float = 0.05

    def __post_init__(self) -> None:
        if not 1 <= self.min_particles <= self.max_particles:
            raise ConfigError(
                f"amcl: need 1 <= min_particles <= max_particles, got {self.min_particles}, {self.max_particles}"
            )
        if self.max_beams < 2:
            raise ConfigError(f"amcl: max_beams must be >= 2, got {self.max_beams}")
        for name in ("alpha1", "alpha2", "alpha3", "alpha4", "z_hit", "z_rand", "odom_slip", "odom_scale_sigma"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"amcl: {name} must be finite and >= 0, got {v}")
        for name in ("sigma_hit", "laser_likelihood_max_dist", "pf_err", "bin_xy_m", "bin_theta_rad"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"amcl: {name} must be finite and > 0, got {v}")
        if not 0 <= self.recovery_alpha_slow <= 1 or not 0 <= self.recovery_alpha_fast <= 1:
            raise ConfigError("amcl: recovery_alpha_slow and recovery_alpha_fast must lie in [0, 1]")


# ---------------------------------------------------------------------------------------------- odometry


def odometry_delta(old: np.ndarray, new: np.ndarray) -> tuple[float, float, float]:
    """(rot1, trans, rot2) of the odometry model between two odometry poses; rot1 is 0 under 1 cm (AMCL)."""
    dx, dy = new[0] - old[0], new[1] - old[1]
    trans = math.hypot(dx, dy)
    rot1 = 0.0 if trans < 0.01 else wrap_angle(math.atan2(dy, dx) - old[2])
    rot2 = wrap_angle(new[2] - old[2] - rot1)
    return rot1, trans, rot2


# ---------------------------------------------------------------------------------------------- the map


@dataclass
class LikelihoodField:
    """The map as the laser model reads it: exp(-d^2 / (2 sigma_hit^2)) per cell, d the distance (m, capped at
    ``laser_likelihood_max_dist``) to the nearest occupied cell; and the free cells for random particles."""

    gauss: np.ndarray
    outside: float
    origin: tuple[float, float]
    resolution: float
    #: (x, y) of the free cells' centres (m)
    free_xy: np.ndarray
    #: the occupied cells (row j = y)
    occupied: np.ndarray = field(repr=False)
    #: the capped distance (m) to the nearest occupied cell, per cell
    distance_m: np.ndarray = field(repr=False)

    @staticmethod
    def from_world(world: WorldMap, cfg: AmclConfig) -> LikelihoodField:
        """From the static map (moving obstacles are not in it); unknown cells are not occupied (AMCL's map)."""
        cm = Costmap.from_world(world, CostmapConfig(resolution_m=cfg.resolution_m, track_unknown=True))
        occ = cm.static_lethal
        res = cm.resolution
        if occ.any():
            d = np.sqrt(squared_edt(occ)) * res
        else:
            d = np.full(occ.shape, np.inf)
        d = np.minimum(d, cfg.laser_likelihood_max_dist)
        denom = 2.0 * cfg.sigma_hit**2
        gauss = np.exp(-(d**2) / denom)
        outside = math.exp(-(cfg.laser_likelihood_max_dist**2) / denom)
        free = ~occ & ~cm.unknown
        j, i = np.nonzero(free)
        xy = np.column_stack([cm.origin[0] + (i + 0.5) * res, cm.origin[1] + (j + 0.5) * res])
        return LikelihoodField(np.ascontiguousarray(gauss), outside, cm.origin, res, xy, occ, d)


# ---------------------------------------------------------------------------------------------- the filter


class AmclPose:
    """A pose source that localizes as AMCL does (see the module docstring): wheel odometry simulated from the true
    motion, a particle filter on the scan, the map->odom transform between updates."""

    def __init__(self, world: WorldMap, config: AmclConfig | None = None) -> None:
        self.config = cfg = config or AmclConfig()
        self.world = world
        self.field = LikelihoodField.from_world(world, cfg)
        if len(self.field.free_xy) == 0:
            raise ConfigError(f"amcl: map {world.name!r} has no free cell to localize in")
        self._rng = np.random.default_rng(0)
        self.particles = np.zeros((cfg.max_particles, 3))
        self.weights = np.full(cfg.max_particles, 1.0 / cfg.max_particles)
        self.update_times_s: list[float] = []
        self.updates = 0
        self.estimate_info = np.zeros(6)
        self._odom = np.zeros(3)
        self._true_prev: np.ndarray | None = None
        self._scale = np.ones(2)
        self._pf_odom: np.ndarray | None = None
        self._map_odom = np.zeros(3)
        self._odom_map = np.zeros(3)
        self._w_slow = 0.0
        self._w_fast = 0.0
        self._resample_count = 0
        self._beam_cache: tuple[int, np.ndarray, np.ndarray, np.ndarray] | None = None

    # ------------------------------------------------------------------------------------------ PoseSource

    def reset(self, pose: Pose2D, rng: np.random.Generator) -> None:
        """A new episode that starts at ``pose`` (the true start): odometry from there, particles around the start
        as marked (or over the whole free space with ``global_localization``)."""
        cfg = self.config
        self._rng = rng
        self._scale = 1.0 + rng.normal(0.0, cfg.odom_scale_sigma, 2)
        start = pose.as_array()
        self._true_prev = start.copy()
        self._odom = start.copy()  # the odom frame starts where the map frame puts the robot
        n = cfg.max_particles
        s_xy, s_th = cfg.initial_mark_error_xy_m, cfg.initial_mark_error_theta_rad
        mark = start + (rng.normal(0.0, 1.0, 3) * [s_xy, s_xy, s_th] if s_xy > 0 or s_th > 0 else 0.0)
        mark[2] = wrap_angle(mark[2])
        if cfg.global_localization:
            self.particles = self.uniform_particles(n)
        else:
            self.particles = self.gaussian_particles(mark, n)
        self.weights = np.full(n, 1.0 / n)
        # odometry-only localization starts from the pose as given (with global localization, a reference only)
        self._odom_map = compose(mark, inverse(self._odom))
        self._pf_odom = None
        self._w_slow = self._w_fast = 0.0
        self._resample_count = 0
        self.updates = 0
        self.update_times_s = []
        self._set_estimate()

    def start(self, map_pose: Pose2D, odom_pose: Pose2D, rng: np.random.Generator) -> None:
        """Start on a robot: particles around ``map_pose`` (the initial pose, map frame), and the odometry read
        from then on as increments of ``odom_pose`` (odom frame) and the poses passed to :meth:`estimate` after it.
        With ``odom_slip`` = ``odom_scale_sigma`` = 0 the increments are taken as they are."""
        self.reset(map_pose, rng)
        self._true_prev = odom_pose.as_array()

    def estimate(self, pose: Pose2D, velocity: Twist, dt: float, scan: LaserScan | None = None) -> Pose2D:
        """The pose in the map frame after this control period: odometry moves it, the filter updates on ``scan``
        when the odometry has moved enough (or on the first scan)."""
        self._integrate_odometry(pose)
        if scan is not None:
            if self._pf_odom is None:
                self._pf_odom = self._odom.copy()
                self._timed_update(scan, None)
            else:
                rot1, trans, rot2 = odometry_delta(self._pf_odom, self._odom)
                turn = abs(wrap_angle(self._odom[2] - self._pf_odom[2]))
                if trans >= self.config.update_min_d or turn >= self.config.update_min_a:
                    self._timed_update(scan, (rot1, trans, rot2))
        return Pose2D.from_array(compose(self._map_odom, self._odom))

    # ------------------------------------------------------------------------------------------ parts

    @property
    def odometry(self) -> Pose2D:
        """Odometry-only localization: the initial pose as given, moved by the wheel odometry (map frame)."""
        return Pose2D.from_array(compose(self._odom_map, self._odom))

    @property
    def map_to_odom(self) -> Pose2D:
        """The map->odom transform the last update left (what the ROS node broadcasts)."""
        return Pose2D.from_array(self._map_odom)

    def gaussian_particles(self, mean: np.ndarray, n: int) -> np.ndarray:
        cfg = self.config
        p: np.ndarray = mean + self._rng.normal(0.0, 1.0, (n, 3)) * [
            cfg.initial_sigma_xy_m,
            cfg.initial_sigma_xy_m,
            cfg.initial_sigma_theta_rad,
        ]
        p[:, 2] = wrap_angles(p[:, 2])
        return p

    def uniform_particles(self, n: int) -> np.ndarray:
        """``n`` poses uniform over the free cells (and within each cell), headings uniform."""
        f = self.field
        idx = self._rng.integers(0, len(f.free_xy), n)
        xy = f.free_xy[idx] + self._rng.uniform(-0.5, 0.5, (n, 2)) * f.resolution
        th = self._rng.uniform(-math.pi, math.pi, n)
        return np.column_stack([xy, th])

    def set_pose(self, pose: Pose2D, sigma_xy_m: float | None = None, sigma_theta_rad: float | None = None) -> None:
        """Re-initialise around ``pose`` (map frame), as AMCL does on /initialpose."""
        cfg = self.config
        sx = cfg.initial_sigma_xy_m if sigma_xy_m is None else sigma_xy_m
        st = cfg.initial_sigma_theta_rad if sigma_theta_rad is None else sigma_theta_rad
        n = cfg.max_particles
        self.particles = pose.as_array() + self._rng.normal(0.0, 1.0, (n, 3)) * [sx, sx, st]
        self.particles[:, 2] = wrap_angles(self.particles[:, 2])
        self.weights = np.full(n, 1.0 / n)
        self._pf_odom = None
        self._set_estimate()

    def _integrate_odometry(self, pose: Pose2D) -> None:
        """Advance the simulated wheel odometry by the true motion since the last call, with its errors."""
        true = pose.as_array()
        if self._true_prev is None or not np.all(np.isfinite(true)):
            self._true_prev = true if np.all(np.isfinite(true)) else self._true_prev
            return
        d = compose(inverse(self._true_prev), true)  # the increment in the previous robot frame
        self._true_prev = true
        cfg = self.config
        n = self._rng.normal(0.0, cfg.odom_slip, 2) if cfg.odom_slip > 0 else np.zeros(2)
        lin = self._scale[0] * (1.0 + n[0])
        d_noisy = np.array([d[0] * lin, d[1] * lin, d[2] * self._scale[1] * (1.0 + n[1])])
        self._odom = compose(self._odom, d_noisy)

    def _beams(self, scan: LaserScan) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ranges, cos, sin) of the up to ``max_beams`` evenly picked beams with a valid return."""
        k = len(scan.ranges)
        cache = self._beam_cache
        if cache is None or cache[0] != k or not np.array_equal(cache[3], scan.angles):
            idx = np.unique(np.linspace(0, k - 1, min(self.config.max_beams, k)).round().astype(np.int64))
            ang = np.asarray(scan.angles, dtype=np.float64)
            cache = (k, idx, np.stack([np.cos(ang[idx]), np.sin(ang[idx])]), ang.copy())
            self._beam_cache = cache
        idx, cs = cache[1], cache[2]
        r = np.asarray(scan.ranges, dtype=np.float64)[idx]
        ok = np.isfinite(r) & (r >= scan.range_min) & (r < scan.range_max)
        r, ca, sa = r[ok], cs[0][ok], cs[1][ok]
        if scan.origin_x_m or scan.origin_y_m:
            # a LiDAR off the robot centre: the end points (robot frame) as unit "ranges" along themselves
            ca, sa = scan.origin_x_m + r * ca, scan.origin_y_m + r * sa
            r = np.ones_like(r)
        return np.ascontiguousarray(r), np.ascontiguousarray(ca), np.ascontiguousarray(sa)

    def _timed_update(self, scan: LaserScan, delta: tuple[float, float, float] | None) -> None:
        t0 = time.perf_counter()
        self.update(scan, delta)
        self.update_times_s.append(time.perf_counter() - t0)

    def update(self, scan: LaserScan, delta: tuple[float, float, float] | None) -> None:
        """One filter update: motion by the odometry change ``delta`` (rot1, trans, rot2; None: none), the
        likelihood field on ``scan``, resampling (KLD, low variance, random particles when recovering), the
        estimate and the map->odom transform."""
        cfg = self.config
        rng = self._rng
        n = len(self.particles)
        if delta is not None:
            noise = rng.standard_normal((n, 3))
            motion_update(self.particles, *delta, noise, cfg.alpha1, cfg.alpha2, cfg.alpha3, cfg.alpha4)
        ranges, ca, sa = self._beams(scan)
        if len(ranges) > 0:
            f = self.field
            total = likelihood_field(
                self.particles,
                self.weights,
                ranges,
                ca,
                sa,
                f.gauss,
                f.outside,
                f.origin[0],
                f.origin[1],
                f.resolution,
                cfg.z_hit,
                cfg.z_rand / scan.range_max,
            )
            if not (math.isfinite(total) and total > 0):
                self.weights = np.full(n, 1.0 / n)
            else:
                w_avg = total / n
                self.weights /= total
                if cfg.recovery_alpha_slow > 0 or cfg.recovery_alpha_fast > 0:
                    self._w_slow = (
                        w_avg if self._w_slow == 0 else self._w_slow + cfg.recovery_alpha_slow * (w_avg - self._w_slow)
                    )
                    self._w_fast = (
                        w_avg if self._w_fast == 0 else self._w_fast + cfg.recovery_alpha_fast * (w_avg - self._w_fast)
                    )
                self._resample_count += 1
                if self._resample_count % max(1, cfg.resample_interval) == 0:
                    self.resample()
        self._pf_odom = self._odom.copy()
        self.updates += 1
        self._set_estimate()

    def resample(self) -> None:
        """Low-variance resampling to max_particles candidates, kept by KLD sampling in a random order; with
        recovery on, each kept sample is a random free pose with probability max(0, 1 - w_fast / w_slow)."""
        cfg = self.config
        rng = self._rng
        m = cfg.max_particles
        idx = low_variance_resample(self.weights, m, float(rng.random()))
        cand = self.particles[idx][rng.permutation(m)]
        count, _ = kld_count(cand, cfg.bin_xy_m, cfg.bin_theta_rad, cfg.pf_err, cfg.pf_z, cfg.min_particles, m)
        new = np.ascontiguousarray(cand[:count])
        if self._w_slow > 0:
            p_rand = max(0.0, 1.0 - self._w_fast / self._w_slow)
            if p_rand > 0:
                swap = rng.random(count) < p_rand
                if swap.any():
                    new[swap] = self.uniform_particles(int(swap.sum()))
        self.particles = new
        self.weights = np.full(count, 1.0 / count)

    def _set_estimate(self) -> None:
        cfg = self.config
        est = cluster_mean(
            self.particles, self.weights, cfg.bin_xy_m, cfg.bin_theta_rad, cfg.cluster_radius_m, cfg.cluster_radius_rad
        )
        self.estimate_info = est
        if est[3] > 0:
            self._map_odom = compose(est[:3], inverse(self._odom))
