"""The paper's method carried over to BARN: a learned policy on [goal direction and distance, LiDAR] in place of
[target column, LiDAR], and the hybrid switch, the policy driving while the goal is in the LiDAR's line of sight
(the analog of the camera seeing the target), the mapless classical navigator otherwise.

The observation (:func:`barn_features`, 4 + :data:`SECTORS` entries, each in [-1, 1]): the goal's bearing in the
robot frame / pi, its distance / :data:`GOAL_CAP_M` (capped at 1), the measured v and w over the robot's limits, and
the LiDAR as :data:`SECTORS` sectors of equal width over the scan, each the nearest return in it, capped at
:data:`RANGE_CAP_M` and divided by it (no return: 1). The goal comes from the pose estimate (the wheel odometry, as the
classical navigator's), never from the true pose. The action is (v / max v, w / max w) in [-1, 1].

Training is :mod:`~hybridnav.experiments.barn.training` (``hybridnav barn train``).
"""

from __future__ import annotations

import math

import numpy as np

from hybridnav.config import ConfigError
from hybridnav.navigation.classical import ClassicalNavigator
from hybridnav.planning.localization import OdometryPose
from hybridnav.policy import NumpyPolicy
from hybridnav.robot import RobotConfig
from hybridnav.types import LaserScan, NavObservation, Pose2D, Twist
from hybridnav.world.maps import WorldMap

#: LiDAR sectors in the observation (720 UST-10 beams: 10 per sector, 3.75 deg)
SECTORS = 72
#: ranges beyond this count as free (m)
RANGE_CAP_M = 5.0
#: goal distances beyond this read as 1 (m)
GOAL_CAP_M = 10.0
#: the observation's size
OBS_DIM = 4 + SECTORS
#: the policy stops within this of the goal estimate (m), as the classical navigators do
GOAL_STOP_M = 0.5
#: the half-width of the corridor to the goal that must be clear for the goal to count as in sight (m): the
#: Jackal's half width
SIGHT_HALF_WIDTH_M = 0.22
#: the meta ``observation`` of a BARN policy
OBSERVATION = "barn_goal_lidar"


def barn_features(
    scan: LaserScan, pose: Pose2D, velocity: Twist, goal: tuple[float, float], limits: tuple[float, float, float]
) -> np.ndarray:
    """The policy's observation (float32 (:data:`OBS_DIM`,), see the module docstring) from ``scan`` (robot frame),
    the pose estimate ``pose`` and ``goal`` (odom frame, m), the measured ``velocity`` and the robot's ``limits``
    (min v, max v m/s, max w rad/s)."""
    dx, dy = goal[0] - pose.x, goal[1] - pose.y
    bearing = math.atan2(dy, dx) - pose.theta
    bearing = math.atan2(math.sin(bearing), math.cos(bearing))
    dist = math.hypot(dx, dy)
    _, vmax, wmax = limits
    r = np.asarray(scan.ranges, dtype=np.float64)
    r = np.where(np.isfinite(r) & (r >= scan.range_min) & (r < scan.range_max), r, RANGE_CAP_M)
    r = np.minimum(r, RANGE_CAP_M) / RANGE_CAP_M
    k = len(r) // SECTORS
    if k < 1:
        raise ConfigError(f"a BARN policy needs a scan of at least {SECTORS} beams, got {len(r)}")
    sectors = r[: k * SECTORS].reshape(SECTORS, k).min(axis=1)
    head = [bearing / math.pi, min(dist, GOAL_CAP_M) / GOAL_CAP_M, velocity.v / vmax, velocity.w / wmax]
    out = np.concatenate([np.clip(head, -1.0, 1.0), sectors]).astype(np.float32)
    return out


def goal_in_sight(scan: LaserScan, pose: Pose2D, goal: tuple[float, float],
                  half_width_m: float = SIGHT_HALF_WIDTH_M) -> bool:  # fmt: skip
    """Whether the LiDAR sees the way to ``goal`` (odom frame, m) from ``pose``: the goal within the scan's angles
    and range, and every beam within the angle that ``half_width_m`` subtends at each range returning beyond the
    goal's distance (or nothing): a corridor the robot's width clear to the goal."""
    ox = pose.x + math.cos(pose.theta) * scan.origin_x_m - math.sin(pose.theta) * scan.origin_y_m
    oy = pose.y + math.sin(pose.theta) * scan.origin_x_m + math.cos(pose.theta) * scan.origin_y_m
    dx, dy = goal[0] - ox, goal[1] - oy
    dist = math.hypot(dx, dy)
    if dist >= scan.range_max:
        return False
    bearing = math.atan2(dy, dx) - pose.theta
    bearing = math.atan2(math.sin(bearing), math.cos(bearing))
    a = np.asarray(scan.angles, dtype=np.float64)
    if not a.min() <= bearing <= a.max():
        return False
    r = np.asarray(scan.ranges, dtype=np.float64)
    ret = np.isfinite(r) & (r >= scan.range_min) & (r < scan.range_max)
    off = np.abs(np.arctan2(np.sin(a - bearing), np.cos(a - bearing)))
    # a return at range q lies within the corridor when its lateral offset q sin(off) < half width, q cos(off) ahead
    lateral = r * np.sin(off)
    ahead = r * np.cos(off)
    blocking = ret & (off < math.pi / 2) & (lateral < half_width_m) & (ahead < dist)
    return not bool(blocking.any())


def action_twist(a: np.ndarray, limits: tuple[float, float, float]) -> Twist:
    """The command for a normalized action ``a`` (v / max v, w / max w): scaled, clamped to ``limits``."""
    _, vmax, wmax = limits
    return Twist(float(a[0]) * vmax, float(a[1]) * wmax).clamped(*limits)


def policy_twist(policy: NumpyPolicy, features: np.ndarray, limits: tuple[float, float, float]) -> Twist:
    """The policy's command for ``features`` (:func:`action_twist` of its action)."""
    return action_twist(policy.act(features), limits)


def expert_label(cmd: Twist, limits: tuple[float, float, float]) -> np.ndarray:
    """The action (v / max v, w / max w, clipped to [-1, 1]) the policy learns for the expert's ``cmd``."""
    _, vmax, wmax = limits
    return np.clip(np.array([cmd.v / vmax, cmd.w / wmax], dtype=np.float32), -1.0, 1.0)


def check_policy(policy: NumpyPolicy, where: str) -> None:
    """A policy that is not a BARN policy (its observation) is a :class:`~hybridnav.policy.PolicyError`."""
    from hybridnav.policy import PolicyError

    if policy.obs_dim != OBS_DIM or policy.meta.get("observation") != OBSERVATION:
        raise PolicyError(
            f"{where}: not a BARN policy (it reads {policy.obs_dim} entries, observation "
            f"{policy.meta.get('observation')!r}; a BARN policy reads {OBS_DIM}, {OBSERVATION!r}); train one with "
            "`hybridnav barn train` or leave --policy out for the shipped one"
        )


class PolicyDriver:
    """The learned policy alone (a :class:`~hybridnav.navigation.base.Navigator`): its pose from ``pose_source``
    (the wheel odometry), its command from the goal and the scan; it stops within :data:`GOAL_STOP_M` of the goal."""

    def __init__(self, policy: NumpyPolicy, robot: RobotConfig, pose_source: OdometryPose, world: WorldMap) -> None:
        """``world``: the (blank) map of the area, for the run's bookkeeping; the policy does not read it."""
        check_policy(policy, "--policy")
        self.policy, self.robot, self.pose_source, self.world = policy, robot, pose_source, world
        self.limits = robot.body.limits
        self.dt = robot.dt_s
        self.goal = (0.0, 0.0)
        self.mode = "idle"
        self.modes: dict[str, int] = {}
        self._rng = np.random.default_rng(0)
        self._started = False

    def reset(self, goal: tuple[float, float], world: WorldMap | None = None, rng: np.random.Generator | None = None,
              start: Pose2D | None = None) -> None:  # fmt: skip
        self.goal = (float(goal[0]), float(goal[1]))
        self._rng = rng or np.random.default_rng(0)
        self._started = start is not None
        if start is not None:
            self.pose_source.reset(start, self._rng)
        self.mode = "policy"
        self.modes = {}

    def act(self, obs: NavObservation) -> Twist:
        if not self._started:
            self.pose_source.reset(obs.pose, self._rng)
            self._started = True
        pose = self.pose_source.estimate(obs.pose, obs.velocity, self.dt, obs.scan)
        if math.hypot(self.goal[0] - pose.x, self.goal[1] - pose.y) < GOAL_STOP_M:
            self.mode = "goal_reached"
            return Twist(0.0, 0.0)
        self.mode = "policy"
        self.modes["policy"] = self.modes.get("policy", 0) + 1
        return policy_twist(self.policy, barn_features(obs.scan, pose, obs.velocity, self.goal, self.limits),
                            self.limits)  # fmt: skip


class BarnHybrid:
    """The hybrid switch on BARN (a :class:`~hybridnav.navigation.base.Navigator`): the classical navigator observes
    every step (its costmap and pose estimate stay current; its command is computed only when used, as the paper
    hybrid's); its command drives unless the goal is in the LiDAR's line of sight (:func:`goal_in_sight`), when the
    policy's does. A safety shield, as the paper hybrid's: a policy command whose arc, held for
    ``shield_horizon_s``, would bring the body's outline onto a lethal cell of the classical navigator's costmap is
    replaced by the classical command (None: no shield). A policy that stalls (the goal less than
    ``stall_progress_m`` nearer after ``stall_s`` of driving) hands over to the classical navigator for ``hold_s``.
    ``modes`` counts the steps of each (policy, classical, shield)."""

    def __init__(self, classical: ClassicalNavigator, policy: NumpyPolicy, stall_s: float = 3.0,
                 stall_progress_m: float = 0.3, hold_s: float = 3.0,
                 shield_horizon_s: float | None = 1.0) -> None:  # fmt: skip
        check_policy(policy, "--policy")
        self.classical, self.policy = classical, policy
        self.stall_s, self.stall_progress_m, self.hold_s = stall_s, stall_progress_m, hold_s
        self.shield_horizon_s = shield_horizon_s
        self.limits = classical.limits
        self.mode = "idle"
        self.modes: dict[str, int] = {}
        self._policy_since: tuple[float, float] | None = None  # (time, goal distance) when the policy took over
        self._hold_until = -math.inf

    @property
    def world(self) -> WorldMap:
        return self.classical.world

    def reset(self, goal: tuple[float, float], world: WorldMap | None = None, rng: np.random.Generator | None = None,
              start: Pose2D | None = None) -> None:  # fmt: skip
        self.classical.reset(goal, world, rng, start=start)
        self.mode = "navigate"
        self.modes = {}
        self._policy_since = None
        self._hold_until = -math.inf

    def act(self, obs: NavObservation) -> Twist:
        nav = self.classical
        pose = nav.observe(obs)  # its costmap and pose estimate follow every step; its command only when used
        goal = nav.goal
        dist = math.hypot(goal[0] - pose.x, goal[1] - pose.y)
        use = (
            dist >= nav.config.xy_goal_tolerance_m and obs.time_s >= self._hold_until
            and goal_in_sight(obs.scan, pose, goal)
        )  # fmt: skip
        if use:
            if self._policy_since is None:
                self._policy_since = (obs.time_s, dist)
            t0, d0 = self._policy_since
            if obs.time_s - t0 >= self.stall_s:
                if d0 - dist < self.stall_progress_m:  # stalled: the classical navigator drives for a while
                    self._hold_until, use = obs.time_s + self.hold_s, False
                self._policy_since = (obs.time_s, dist)
        cmd: Twist | None = None
        if use:
            mine = policy_twist(self.policy, barn_features(obs.scan, pose, obs.velocity, goal, self.limits),
                                self.limits)  # fmt: skip
            if self.safe(mine, pose):
                self.mode, cmd = "policy", mine
                nav.stand_by()
            else:
                self.mode = "shield"
        else:
            self.mode = "classical"
            self._policy_since = None
        if cmd is None:
            cmd = nav.decide(pose)
        self.modes[self.mode] = self.modes.get(self.mode, 0) + 1
        return cmd

    def safe(self, cmd: Twist, pose: Pose2D) -> bool:
        """Whether ``cmd`` held for the shield's horizon from ``pose`` (odom frame) keeps the body's padded outline
        off the lethal cells of the classical navigator's costmap (checked every 0.05 s of the arc)."""
        from hybridnav.planning.outline import outline_free

        if self.shield_horizon_s is None:
            return True
        outline = self.classical.outline
        cm = self.classical.costmap
        x, y, th = pose.x, pose.y, pose.theta
        dt = 0.05
        for _ in range(max(1, int(round(self.shield_horizon_s / dt)))):
            th_mid = th + 0.5 * cmd.w * dt
            x, y, th = x + cmd.v * dt * math.cos(th_mid), y + cmd.v * dt * math.sin(th_mid), th + cmd.w * dt
            if not outline_free(cm, outline, x, y, th):
                return False
        return True
