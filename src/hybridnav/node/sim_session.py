"""The simulator as a robot, whatever the transport: what ``hybridnav ros sim`` (ROS 1) and ``hybridnav ros2 sim``
(ROS 2 over DDS) publish and how they step, so that the two bridges differ only in their messages' classes."""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from hybridnav.geometry import compose, inverse
from hybridnav.types import Twist

log = logging.getLogger(__name__)


@dataclass
class RobotState:
    """One step's outputs (map frame = odom frame: the simulator's exact pose; SI units)."""

    t: float  # the simulation clock (s)
    x: float
    y: float
    theta: float
    v: float  # m/s
    w: float  # rad/s
    ranges: list[float]  # m, at ``SimSession.angles``
    frame: np.ndarray | None  # RGB camera frame (H, W, 3) uint8
    status: dict[str, Any]  # t, pose, goal, distance, success, collision, done
    #: the wheel odometry's pose (odom frame; the exact pose unless the session has odometry slip)
    odom: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def map_to_odom(self) -> tuple[float, float, float]:
        """The ``map -> odom`` transform that puts the odometry pose on the exact one (the simulator's exact
        localization): pose * inv(odom)."""
        x, y, yaw = compose(np.array([self.x, self.y, self.theta]), inverse(np.asarray(self.odom)))
        return (float(x), float(y), float(yaw))


class SimSession:
    """One seeded episode of ``map_name`` driven by velocity commands: ``command`` when one arrives, ``step`` each
    control period (a command older than ``cmd_timeout_s`` of simulated time counts as zero, as a base
    controller's timeout does), ``state`` to publish."""

    def __init__(
        self,
        map_name: str,
        seed: int = 0,
        beams: int = 360,
        cmd_timeout_s: float = 0.5,
        speed: float = 1.0,
        robot: str | None = None,
        odometry_slip: float = 0.0,
        lidar_noise_m: float = 0.0,
        continuous: bool = False,
        dt_s: float | None = None,
    ):
        """``robot``: a robot profile name or file (None: the default TurtleBot3 Burger); ``beams`` its LiDAR's;
        ``odometry_slip``: the odometry integrates the measured velocity with this fractional std on v and w per
        step (:class:`~hybridnav.planning.localization.OdometryPose`), so that it drifts from the exact pose;
        ``lidar_noise_m``: Gaussian range noise (m); ``continuous``: the robot lives on (a soak): reaching the target
        or the step limit does not end the run, and touching an obstacle puts the robot back where it was the step
        before (a bumper stop), counted in the status as ``bumps``; ``dt_s``: the step (s; None: the map's, 0.1 s),
        one scan per step."""
        from dataclasses import replace

        from hybridnav.envs.config import robot_env_config, with_lidar_noise, with_max_steps
        from hybridnav.envs.nav import NavEnv
        from hybridnav.planning.costmap import Costmap, CostmapConfig

        config = replace(with_lidar_noise(robot_env_config(map_name, robot, beams), lidar_noise_m), frames=True)
        if dt_s is not None:
            config = replace(config, dt_s=float(dt_s))
        self.continuous = continuous
        self.env = NavEnv(config=with_max_steps(config, 2**40) if continuous else config)
        _, self.info = self.env.reset(seed=seed)
        from hybridnav.planning.localization import OdometryPose
        from hybridnav.types import Pose2D

        self.odometry = OdometryPose(slip_v=odometry_slip, slip_w=odometry_slip) if odometry_slip > 0 else None
        if self.odometry is not None:
            self.odometry.reset(Pose2D(*(float(v) for v in self.info["pose"])), np.random.default_rng(seed + 7919))
        self._odom = tuple(float(v) for v in self.info["pose"])
        self.dt = self.env.config.dt_s
        self.robot = self.env.config.robot
        self.lidar = self.env.config.lidar
        self.goal = (float(self.info["goal"][0]), float(self.info["goal"][1]))
        self.cmd_timeout_s = cmd_timeout_s
        self.speed = speed
        self.t = 0.0
        self.done = False
        self._cmd: tuple[float, float] | None = None
        self._cmd_wall = -1e9
        #: the command applied in the last step (m/s, rad/s)
        self.applied = (0.0, 0.0)
        #: touches of an obstacle (continuous runs) and teleports so far
        self.bumps = 0
        self.teleports = 0
        #: the odometry frame's offset from the map frame a teleport leaves (the wheels do not see one)
        self._odom_offset = np.zeros(3)
        self._teleport: tuple[float, float, float] | None = None
        self.costmap = Costmap.from_world(
            self.env.sim.world, CostmapConfig(inflation_radius_m=0.0, inscribed_radius_m=0.0)
        )

    @property
    def angles(self) -> np.ndarray:
        """The LiDAR's beam angles (rad, robot frame)."""
        return np.asarray(self.env.sim.angles)

    def grid_fields(self) -> tuple[float, int, int, tuple[float, float], np.ndarray]:
        """The static map as a map server serves it: resolution (m), height, width, origin (m), data (row 0 bottom)."""
        from hybridnav.node.convert import grid_to_msg_fields

        cm = self.costmap
        h, w = cm.shape
        return (
            cm.resolution,
            int(h),
            int(w),
            (float(cm.origin[0]), float(cm.origin[1])),
            grid_to_msg_fields(cm.static_lethal, cm.unknown),
        )

    def command(self, v: float, w: float) -> None:
        """A velocity command (m/s, rad/s); a non-finite one is ignored."""
        if math.isfinite(v) and math.isfinite(w):
            self._cmd, self._cmd_wall = (v, w), time.monotonic()

    def request_teleport(self, x: float, y: float, theta: float) -> None:
        """Teleport the robot (:meth:`teleport`) before the next step (from another thread: a message callback)."""
        self._teleport = (x, y, theta)

    def teleport_from_msg(self, msg: Any) -> None:
        """:meth:`request_teleport` from a geometry_msgs/PoseStamped (map frame) of either ROS; a malformed or
        non-finite pose is refused with a warning."""
        from hybridnav.node.convert import MessageError, yaw_from_quaternion

        p = msg.pose.position
        try:
            yaw = yaw_from_quaternion(msg.pose.orientation)
        except MessageError as e:
            log.warning("teleport refused: %s", e)
            return
        if not (math.isfinite(float(p.x)) and math.isfinite(float(p.y))):
            log.warning("teleport refused: the position (%s, %s) is not finite", p.x, p.y)
            return
        self.request_teleport(float(p.x), float(p.y), yaw)

    def step(self) -> None:
        """One control period with the newest fresh command (zero without one); the episode's end freezes it
        (a continuous run goes on: see the constructor). A requested teleport happens first."""
        pending, self._teleport = self._teleport, None
        if pending is not None:
            try:
                self.teleport(*pending)
            except ValueError as e:
                log.warning("teleport refused: %s", e)
        if not self.done:
            fresh = self._cmd is not None and (time.monotonic() - self._cmd_wall) * self.speed <= self.cmd_timeout_s
            v, w = self._cmd if fresh and self._cmd is not None else (0.0, 0.0)
            self.applied = (v, w)
            px, py, pth = (float(q) for q in self.info["pose"])
            before = (px, py, pth)
            _, _, terminated, truncated, self.info = self.env.step(self.robot.to_action(Twist(v, w)))
            if self.continuous and (terminated or truncated):
                if self.info.get("collision"):
                    self.bumps += 1
                    self.env.sim.place(0, before, None)  # a bumper stop: back to the last free pose, at rest
                    self.env.sim.vels[0] = 0.0
                    self.info = {**self.info, "pose": np.asarray(before), "velocity": np.zeros(2)}
                self.env.continue_episode()
                terminated = truncated = False
            self.done = bool(terminated or truncated)
            self._odom = self._odometry_pose()
        self.t += self.dt

    def _odometry_pose(self) -> tuple[float, float, float]:
        """The wheel odometry's pose after a step: dead reckoning with slip, else the exact pose (in the odometry
        frame a teleport left)."""
        if self.odometry is not None:
            from hybridnav.types import Pose2D

            vel = self.info["velocity"]
            est = self.odometry.estimate(
                Pose2D(*(float(q) for q in self.info["pose"])), Twist(float(vel[0]), float(vel[1])), self.dt
            )
            return (est.x, est.y, est.theta)
        pose = compose(self._odom_offset, np.asarray(self.info["pose"], dtype=np.float64))
        return (float(pose[0]), float(pose[1]), float(pose[2]))

    def teleport(self, x: float, y: float, theta: float) -> None:
        """Put the robot at (x, y, theta) (map frame; m, rad) at rest, as a kidnapper would: the odometry does not
        see it. A pose in or touching an obstacle is a ``ValueError`` that says so."""
        if self.odometry is None:
            # keep the odometry pose where it was: offset * new pose = the odometry pose before
            self._odom_offset = compose(np.asarray(self._odom), inverse(np.array([x, y, theta], dtype=np.float64)))
        self.env.sim.place(0, (x, y, theta), None)
        self.env.sim.vels[0] = 0.0
        self.info = {**self.info, "pose": self.env.sim.poses[0].copy(), "velocity": np.zeros(2)}
        self.teleports += 1

    def state(self) -> RobotState:
        x, y, th = (float(v) for v in self.info["pose"])
        vel = self.info["velocity"]
        status = {
            "t": self.t,
            "pose": [x, y, th],
            "goal": list(self.goal),
            "distance": math.hypot(self.goal[0] - x, self.goal[1] - y),
            "success": bool(self.info.get("success", False)),
            "collision": bool(self.info.get("collision", False)),
            "done": self.done,
            "bumps": self.bumps,
            "teleports": self.teleports,
            "cmd": [float(self.applied[0]), float(self.applied[1])],
        }
        ranges = [float(r) for r in self.env.sim.scans[0]]
        odom = (float(self._odom[0]), float(self._odom[1]), float(self._odom[2]))
        return RobotState(self.t, x, y, th, float(vel[0]), float(vel[1]), ranges, self.info.get("frame"), status, odom)


def show(view: Any, session: SimSession, s: RobotState) -> None:
    """One state to a live :class:`~hybridnav.viz.foxglove.FoxgloveView` (if any)."""
    if view is None:
        return
    from hybridnav.viz.foxglove import moving_obstacles

    view.step(
        s.t, (s.x, s.y, s.theta), ranges=s.ranges, angles=session.angles, frame=s.frame, target=session.goal,
        moving=moving_obstacles(session.env), command=session.applied,
    )  # fmt: skip


def run_paced(session: SimSession, publish: Any, running: Any, exit_when_done: bool = False, view: Any = None) -> None:
    """Step ``session`` every ``dt / speed`` wall seconds and ``publish(state)`` after each step, while
    ``running()``; with ``exit_when_done`` until the episode ends; each state also to ``view``."""

    def out(s: RobotState) -> None:
        publish(s)
        show(view, session, s)

    out(session.state())
    next_wall = time.monotonic()
    while running():
        next_wall += session.dt / session.speed
        session.step()
        out(session.state())
        if session.done and exit_when_done:
            break
        delay = next_wall - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        else:
            next_wall = time.monotonic()
