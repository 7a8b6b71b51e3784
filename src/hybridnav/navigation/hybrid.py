"""The paper's hybrid navigator (section 3.5, Fig. 11): the learned policy when the target is seen, A* + DWA on
the map (with the imperfect pose) when it is not.

Each control step the detector looks at the camera frame (or, without a frame, the observation's target column,
which the simulator computes exactly); ``seen_frames`` consecutive detections hand control to the policy and
``lost_frames`` consecutive misses hand it back, so the mode does not chatter at the edge of the field of view.
The classical navigator observes every step either way (its pose estimate, costmap and moving-obstacle tracker stay
current); its command (the goal check, recoveries, the global plan, the DWA) is computed only on the steps that use
it: while the policy drives it stands by (a recovery under way is dropped, the progress checker starts again, the
path is planned afresh from where the robot is when it drives again), unless the shield needs its command. A
detector that raises is logged once and counted as "not seen": the robot keeps going on the map, never on a stale
detection.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace

import numpy as np
from numba import njit

from hybridnav.navigation.base import Navigator, StagedNavigator
from hybridnav.navigation.policy import PolicyNavigator
from hybridnav.perception.detectors import Detector, TargetFinder
from hybridnav.robot import TURTLEBOT3_BURGER, RobotConfig
from hybridnav.types import NavObservation, Twist
from hybridnav.world.maps import WorldMap

log = logging.getLogger(__name__)


@njit(cache=True)
def nearest_in_cone(angles: np.ndarray, ranges: np.ndarray, bearing: float, cone: float, range_min: float) -> float:
    """The nearest finite range (m) at least ``range_min`` among the beams whose angle (rad, robot frame) is within
    ``cone`` (rad) of ``bearing``; inf when there is none. The angle between them is ``atan2(sin, cos)`` of the
    difference, the same floats as NumPy's ``angle(exp(1j d))``: beams exactly on the cone's edge (1-degree beams,
    a 5-degree cone) stay in or out as they were."""
    best = math.inf
    for b in range(angles.shape[0]):
        r = ranges[b]
        d = angles[b] - bearing
        if abs(math.atan2(math.sin(d), math.cos(d))) <= cone and math.isfinite(r) and r >= range_min and r < best:
            best = r
    return best


@dataclass(frozen=True)
class HybridConfig:
    #: consecutive frames with the target seen before the policy takes over
    seen_frames: int = 2
    #: consecutive frames without it before the classical navigator takes over again
    lost_frames: int = 5
    #: the policy takes over only when the target is also nearer than this (m), by the LiDAR range along the
    #: target's bearing (the paper's abstract: "when the target object is far away, A* and DWA ... are employed");
    #: None: whenever it is seen (Fig. 11 as drawn). The value chosen among 0.7 / 1.0 / 1.5 / None on map2 + map3
    #: (docs/results.md)
    near_m: float | None = 0.7
    #: half-width (deg) of the LiDAR cone around the target's bearing that measures its distance
    range_cone_deg: float = 5.0
    #: the policy takes over only for a target within this distance of the goal (m; where the detection's bearing,
    #: the LiDAR range along it and the pose estimate put it): the goal is where the map says the target is, so a
    #: target object seen elsewhere (beside the path to a goal that is not it) is not driven to. None: any target
    #: seen. The map's position is approximate (``track_gate_m`` bounds how far off it is believed to be)
    switch_gate_m: float | None = 1.0
    #: safety shield: the policy's command is followed along its arc for this long (s); if the robot's footprint
    #: would come within ``shield_margin_m`` of a LiDAR return (the target itself excepted), the map-based
    #: navigator's command is used this step instead. None: no shield
    shield_horizon_s: float | None = 1.0
    shield_margin_m: float = 0.05
    #: aim the map-based half at where the camera and the LiDAR put the target (the detection's bearing, the LiDAR
    #: range along it, the pose estimate), not only where the map says it is: the map position is approximate
    track_target: bool = True
    #: the estimate is the median of the last ``track_window`` measurements, used from ``track_min_obs`` on
    track_window: int = 8
    track_min_obs: int = 3
    #: measurements farther than this are not used (m): the LiDAR's range along a bearing is less sure far away
    track_max_range_m: float = 3.0
    #: half-width (deg) of the LiDAR cone around the bearing that measures the target's distance for tracking:
    #: narrow, so that an obstacle beside the line of sight is not taken for the target
    track_cone_deg: float = 1.0
    #: re-plan to the estimate when it is this far from the current goal (m)
    retarget_m: float = 0.1
    #: from the LiDAR return on the target's face to its centre (m): half the target's depth
    target_half_depth_m: float = 0.1
    #: measurements farther than this from where the map says the target is are not used (m): the map position is
    #: approximate, not wrong (a LiDAR range along the bearing that meets an obstacle in front of the target is)
    track_gate_m: float = 1.0
    #: when the map-based half has arrived where the map says the target is and the camera does not see it, turn
    #: on the spot at this rate (rad/s) to look for it; 0: stand still there, as the classical navigator does
    search_turn_radps: float = 1.0

    def __post_init__(self) -> None:
        if self.seen_frames < 1 or self.lost_frames < 1:
            raise ValueError("hybrid: seen_frames and lost_frames must be >= 1")
        if self.near_m is not None and not self.near_m > 0:
            raise ValueError(f"hybrid: near_m must be > 0 or None, got {self.near_m}")
        if self.switch_gate_m is not None and not self.switch_gate_m > 0:
            raise ValueError(f"hybrid: switch_gate_m must be > 0 or None, got {self.switch_gate_m}")
        if self.track_window < 1 or not 1 <= self.track_min_obs <= self.track_window:
            raise ValueError("hybrid: need 1 <= track_min_obs <= track_window")
        if not (self.track_max_range_m > 0 and self.retarget_m >= 0 and self.target_half_depth_m >= 0):
            raise ValueError("hybrid: track_max_range_m must be > 0, retarget_m and target_half_depth_m >= 0")
        if not self.track_gate_m > 0:
            raise ValueError(f"hybrid: track_gate_m must be > 0, got {self.track_gate_m}")


class HybridNavigator:
    """Switches between a :class:`PolicyNavigator` and a map-based navigator (``mode`` says which drives)."""

    def __init__(
        self,
        policy: PolicyNavigator,
        classical: Navigator,
        detector: Detector | None = None,
        config: HybridConfig | None = None,
        robot: RobotConfig = TURTLEBOT3_BURGER,
    ) -> None:
        """``robot``: its limits clamp every command, its camera's field of view turns the target's image column
        into a bearing, its footprint (circle or polygon) is what the safety shield keeps clear."""
        self.policy = policy
        self.robot = robot
        self.hfov = robot.hfov_rad
        self.radius = robot.radius_m
        self.classical = classical
        #: the map half's two stages, when it has them (checked once: a Protocol isinstance is slow per step)
        self._staged = classical if isinstance(classical, StagedNavigator) else None
        self.finder = TargetFinder(detector)
        self.config = config or HybridConfig()
        self.limits = robot.limits
        self.mode = "classical"
        self.using_policy = False
        self._seen = 0
        self._lost = 0
        self.switches = 0
        #: measured target positions (map frame, m), newest last, and the current estimate (None before enough)
        self._measured: list[tuple[float, float]] = []
        self._marked: tuple[float, float] | None = None
        self.target_estimate: tuple[float, float] | None = None
        self.retargets = 0

    @property
    def detector(self) -> Detector | None:
        """The detector run on each camera frame (None: the observation's own target column)."""
        return self.finder.detector

    def reset(self, goal: tuple[float, float], world: WorldMap, rng: np.random.Generator) -> None:
        """A new episode: the classical navigator plans to ``goal`` (the target's map position, m)."""
        self.classical.reset(goal, world, rng)
        self.policy.reset(goal, world, rng)
        self.using_policy = False
        self._seen = self._lost = 0
        self.switches = 0
        self._measured = []
        self._marked = (float(goal[0]), float(goal[1]))
        self.target_estimate = None
        self.retargets = 0
        self.mode = "classical"

    def target_column(self, obs: NavObservation) -> float | None:
        """The target's normalized image column this step, or None (see :class:`TargetFinder`)."""
        return self.finder.column(obs)

    def target_range(self, obs: NavObservation, col: float, cone_deg: float | None = None) -> float:
        """The LiDAR's distance (m) along the target's bearing (``col`` in [-1, 1], image right = robot right): the
        nearest return within ``cone_deg`` (default ``range_cone_deg``) of it."""
        cone = self.config.range_cone_deg if cone_deg is None else cone_deg
        return float(nearest_in_cone(
            np.asarray(obs.scan.angles, dtype=np.float64), np.asarray(obs.scan.ranges, dtype=np.float64),
            -col * self.hfov / 2.0, math.radians(cone), float(obs.scan.range_min),
        ))  # fmt: skip

    def measure_target(self, obs: NavObservation, col: float) -> tuple[float, float] | None:
        """Where the target is (map frame, m) by this detection: the bearing of image column ``col``, the LiDAR
        range along it plus half the target's depth, from the map-based half's pose estimate; None when the LiDAR
        has no return there within ``track_max_range_m`` or there is no pose estimate."""
        pose = getattr(self.classical, "pose_estimate", None)
        if pose is None:
            return None
        d = self.target_range(obs, col, self.config.track_cone_deg)
        if not (np.isfinite(d) and d <= self.config.track_max_range_m):
            return None
        a = pose.theta - col * self.hfov / 2.0
        r = d + self.config.target_half_depth_m
        return (float(pose.x + r * np.cos(a)), float(pose.y + r * np.sin(a)))

    def _near_the_goal(self, obs: NavObservation, col: float) -> bool:
        """Whether the target seen at image column ``col`` is within ``switch_gate_m`` of the goal, where
        :meth:`measure_target` puts it (its narrow cone: an obstacle beside the line of sight is not taken for the
        target); True when that cannot be told (no gate, no pose estimate, no return along the bearing)."""
        gate, goal = self.config.switch_gate_m, self._marked
        if gate is None or goal is None:
            return True
        m = self.measure_target(obs, col)
        return m is None or math.hypot(m[0] - goal[0], m[1] - goal[1]) <= gate

    def _track(self, obs: NavObservation, col: float) -> None:
        """Add this frame's measurement; once there are enough, re-aim the map-based half at their median."""
        m = self.measure_target(obs, col)
        if m is None:
            return
        cfg = self.config
        if self._marked is not None and np.hypot(m[0] - self._marked[0], m[1] - self._marked[1]) > cfg.track_gate_m:
            return
        plausible = getattr(self.classical, "could_stand_at", None)
        if plausible is not None and not plausible(m, cfg.target_half_depth_m):
            return  # on a static obstacle or a tracked moving one: the LiDAR met that, not the target
        self._measured = [*self._measured[-(cfg.track_window - 1) :], m]
        if len(self._measured) < cfg.track_min_obs:
            return
        est = np.median(np.asarray(self._measured), axis=0)
        self.target_estimate = (float(est[0]), float(est[1]))
        retarget = getattr(self.classical, "retarget", None)
        goal = getattr(self.classical, "goal", None)
        if retarget is None or goal is None or np.hypot(est[0] - goal[0], est[1] - goal[1]) < cfg.retarget_m:
            return
        try:
            retarget(self.target_estimate)
            self.retargets += 1
        except ValueError:  # the estimate lies in an obstacle or off the map: keep the goal it has
            log.debug("target estimate %s not on free map; goal kept", self.target_estimate)

    def safe(self, cmd: Twist, obs: NavObservation, col: float | None) -> bool:
        """Whether following ``cmd`` for the shield horizon keeps the robot clear of the current LiDAR returns."""
        horizon = float(self.config.shield_horizon_s or 0.0)
        pts = obs.scan.points()  # robot frame, from the LiDAR's mount
        px, py = pts[:, 0], pts[:, 1]
        if col is not None:  # returns from the target are not obstacles: drop those near its estimated position
            b = -col * self.hfov / 2.0
            d = self.target_range(obs, col)
            if np.isfinite(d):
                tx, ty = (d + 0.1) * np.cos(b), (d + 0.1) * np.sin(b)
                keep = np.hypot(px - tx, py - ty) > 0.3
                px, py = px[keep], py[keep]
        t = np.linspace(0.1, horizon, max(1, int(round(horizon / 0.1))))
        if abs(cmd.w) < 1e-6:
            ax, ay = cmd.v * t, np.zeros_like(t)
        else:
            ax, ay = cmd.v / cmd.w * np.sin(cmd.w * t), cmd.v / cmd.w * (1.0 - np.cos(cmd.w * t))
        if abs(cmd.w) < 1e-6:
            ath = np.zeros_like(t)
        else:
            ath = cmd.w * t
        seen = getattr(self.classical, "pose_estimate", None)
        margin = self.config.shield_margin_m
        body = self.robot.body
        if px.size:
            # the returns in the body frame of each pose along the arc, and their distance to the footprint
            c, s = np.cos(ath)[:, None], np.sin(ath)[:, None]
            dx, dy = px[None, :] - ax[:, None], py[None, :] - ay[:, None]
            local = np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)
            if np.min(body.distance_to(local)) <= margin:
                return False
        # the moving obstacles the map half tracks, where they will be along the arc
        dyn = getattr(self.classical, "dynamic", None)
        if seen is None or dyn is None or len(dyn) == 0:
            return True
        c0, s0 = np.cos(seen.theta), np.sin(seen.theta)
        rx = c0 * (dyn[:, 0] - seen.x) + s0 * (dyn[:, 1] - seen.y)
        ry = -s0 * (dyn[:, 0] - seen.x) + c0 * (dyn[:, 1] - seen.y)
        rvx = c0 * dyn[:, 2] + s0 * dyn[:, 3]
        rvy = -s0 * dyn[:, 2] + c0 * dyn[:, 3]
        ox = rx[None, :] + rvx[None, :] * t[:, None] - ax[:, None]
        oy = ry[None, :] + rvy[None, :] * t[:, None] - ay[:, None]
        c, s = np.cos(ath)[:, None], np.sin(ath)[:, None]
        local = np.stack([c * ox + s * oy, -s * ox + c * oy], axis=-1)
        gap = body.distance_to(local) - dyn[None, :, 4]
        return bool(np.min(gap) > margin)

    def act(self, obs: NavObservation) -> Twist:
        col = self.target_column(obs)
        col_for_switch = col
        if col is not None:
            if self.config.near_m is not None and self.target_range(obs, col) > self.config.near_m:
                col_for_switch = None  # seen but far: the map still drives
            elif not self._near_the_goal(obs, col):
                col_for_switch = None  # a target object, not the goal's: the map drives on to the goal
        if col_for_switch is not None:
            self._seen += 1
            self._lost = 0
        else:
            self._lost += 1
            self._seen = 0
        was = self.using_policy
        if not self.using_policy and self._seen >= self.config.seen_frames:
            self.using_policy = True
        elif self.using_policy and self._lost >= self.config.lost_frames:
            self.using_policy = False
        if was != self.using_policy:
            self.switches += 1
            log.debug("t = %.1f s: %s drives", obs.time_s, "the policy" if self.using_policy else "the map")
        # the map-based half's state (pose estimate, tracker, costmap) follows every step; its command (the goal
        # check, recoveries, the plan, the DWA) is computed only when it is used
        staged = self._staged
        pose = staged.observe(obs) if staged is not None else None
        classical_cmd = None if staged is not None else self.classical.act(obs)

        def classical() -> Twist:
            if classical_cmd is not None:
                return classical_cmd
            assert staged is not None and pose is not None
            return staged.decide(pose)

        if self.using_policy:
            cmd = self.policy.act(replace(obs, target_column=col))
            self.mode = self.policy.mode
            if self.config.shield_horizon_s is not None and not self.safe(cmd, obs, col):
                cmd = classical()
                self.mode = "classical:shield"
            elif staged is not None:
                staged.stand_by()
        else:
            cmd = classical()
            if self.classical.mode == "goal_reached" and col is None and self.config.search_turn_radps:
                # at the map's target position and the target is not in view: the position was wrong; look around
                cmd = Twist(0.0, self.config.search_turn_radps)
                self.mode = "classical:search"
            else:
                self.mode = f"classical:{self.classical.mode}"
        if col is not None and self.config.track_target:
            self._track(obs, col)
        return cmd.clamped(*self.limits)
