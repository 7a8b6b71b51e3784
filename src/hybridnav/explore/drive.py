"""Map construction where the truth is known: a simulated drive that tours a map (A* between waypoints that cover
its free space, pure pursuit on the path) with the LiDAR's noise and the wheel odometry's slip, written as the
bag a ``hybridnav ros2 record`` of the same session holds (``/scan``, ``/odom``, ``/tf``, and the simulator's
true pose on ``/hybridnav_sim/status``); then the SLAM result scored against the truth: the trajectory's ATE and
the built map against the world's surfaces.

Frames: the world's map frame (m, rad). The drive's odometry starts at the true start pose, so the built map's
frame is the world's up to the drift SLAM leaves; the scores align the two with the best rigid transform."""

from __future__ import annotations

import json
import math
import pathlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from hybridnav.geometry import wrap_angle
from hybridnav.slam.logs import Drive

#: the sensors' beams per turn: LDS-01 360 (one per degree), X2L about 430
SENSOR_BEAMS = {None: 360, "turtlebot3_burger": 360, "limo": 430}


@dataclass
class SimulatedDrive:
    """A drive with its truth: ``drive`` as SLAM reads it, ``truth`` (n, 3) the true pose at each scan."""

    drive: Drive
    truth: np.ndarray
    map_name: str
    robot: str | None
    path_m: float
    collided: bool


def _costmap(world: Any, inscribed: float, circumscribed: float) -> Any:
    from hybridnav.planning.costmap import Costmap, CostmapConfig

    cfg = CostmapConfig(inscribed_radius_m=inscribed + 0.02, circumscribed_radius_m=circumscribed + 0.02,
                        inflation_radius_m=circumscribed + 0.35)  # fmt: skip
    return Costmap.from_world(world, cfg)


def tour(
    cm: Any, start: tuple[float, float], spacing_m: float, avoid: list[tuple[float, float, float]]
) -> list[tuple[float, float]]:
    """Waypoints every ``spacing_m`` over the free space reachable from ``start`` (cost below the inflation's
    middle), in greedy nearest-first order; none within ``avoid``'s circles (x, y, r)."""
    from hybridnav.planning.astar import reachable_from

    res = cm.resolution
    h, w = cm.shape
    col = int((start[0] - cm.origin[0]) / res)
    row = int((start[1] - cm.origin[1]) / res)
    reach = reachable_from(cm.cost, row, col, False)
    step = max(1, int(round(spacing_m / res)))
    pts = []
    for i in range(step // 2, h, step):
        for j in range(step // 2, w, step):
            if reach[i, j] and cm.cost[i, j] < 100:
                x, y = cm.origin[0] + (j + 0.5) * res, cm.origin[1] + (i + 0.5) * res
                if all(math.hypot(x - ax, y - ay) > ar for ax, ay, ar in avoid):
                    pts.append((x, y))
    order: list[tuple[float, float]] = []
    cur = start
    left = list(pts)
    while left:
        k = min(range(len(left)), key=lambda q: math.hypot(left[q][0] - cur[0], left[q][1] - cur[1]))
        cur = left.pop(k)
        order.append(cur)
    return order


def _pursue(path: np.ndarray, k: int, pose: np.ndarray, vmax: float, wmax: float) -> tuple[float, float, int] | None:
    """The command (m/s, rad/s) that follows ``path`` (n, 2; map frame) from ``pose`` (x, y, theta): toward the
    first point 0.3 m ahead of the nearest one at or after index ``k``, turning on the spot beyond 0.7 rad of
    heading error; with the new ``k``. None at the path's end."""
    x, y, th = (float(v) for v in pose)
    d = np.hypot(path[:, 0] - x, path[:, 1] - y)
    k = max(k, int(np.argmin(d[k : k + 40])) + k)
    if k >= len(path) - 1 and d[-1] < 0.1:
        return None
    look = k
    while look < len(path) - 1 and d[look] < 0.3:
        look += 1
    ang = wrap_angle(math.atan2(path[look, 1] - y, path[look, 0] - x) - th)
    if abs(ang) > 0.7:
        return 0.0, math.copysign(wmax * 0.6, ang), k
    return vmax * (1.0 - abs(ang) / 0.9), max(-wmax, min(wmax, 2.0 * ang / 0.8)), k


def simulated_drive(
    map_name: str,
    robot: str | None = None,
    seed: int = 0,
    lidar_noise_m: float = 0.01,
    odometry_slip: float = 0.05,
    spacing_m: float | None = None,
    max_steps: int = 40_000,
) -> SimulatedDrive:
    """Tour ``map_name`` with ``robot`` (a profile; None: the TurtleBot3 Burger) from the seeded episode's start:
    its real LiDAR (beams per :data:`SENSOR_BEAMS`, range and field of view from the profile) with Gaussian range
    noise ``lidar_noise_m`` (m), odometry integrated from the measured velocity with ``odometry_slip`` (the
    fractional std of v and w per step, :class:`~hybridnav.planning.localization.OdometryPose`)."""
    from hybridnav.envs.config import robot_env_config, with_lidar_noise
    from hybridnav.envs.nav import NavEnv
    from hybridnav.planning.astar import AStarPlanner, densify
    from hybridnav.planning.localization import OdometryPose
    from hybridnav.slam.logs import DriveBuilder
    from hybridnav.types import Pose2D, Twist

    env = NavEnv(
        config=with_lidar_noise(robot_env_config(map_name, robot, SENSOR_BEAMS.get(robot, 360)), lidar_noise_m)
    )
    rng = np.random.default_rng(seed)
    _, info = env.reset(seed=seed)
    sim = env.sim
    body = env.config.robot
    lidar = env.config.lidar
    cm = _costmap(sim.world, float(body.inscribed_radius_m), float(body.circumscribed_radius_m))
    gx, gy = (float(v) for v in info["goal"][:2])
    start = (float(sim.poses[0, 0]), float(sim.poses[0, 1]), float(sim.poses[0, 2]))
    spacing = spacing_m or min(1.5, 0.5 * lidar.max_range_m)
    waypoints = tour(cm, start[:2], spacing, [(gx, gy, 1.0)])
    planner = AStarPlanner(goal_tolerance_m=0.3)
    odo = OdometryPose(slip_v=odometry_slip, slip_w=odometry_slip)
    odo.reset(Pose2D(*start), rng)
    angles = np.asarray(sim.angles, float)
    b = DriveBuilder(f"simulated drive on {map_name}")
    b.range_max, b.range_min = lidar.max_range_m, lidar.min_range_m
    truth: list[np.ndarray] = []
    dt = env.config.dt_s
    vmax, wmax = min(body.max_v_mps, 0.22), min(body.max_w_radps, 1.5)
    steps, travelled, collided, t = 0, 0.0, False, 0.0

    def record(vel: Twist) -> None:
        pose = sim.poses[0].copy()
        est = odo.estimate(Pose2D(*pose), vel, dt).as_array()
        b.add(t, np.asarray(sim.scans[0], float), angles, (float(est[0]), float(est[1]), float(est[2])))
        truth.append(pose)

    record(Twist(0.0, 0.0))
    for wx, wy in waypoints:
        x, y, _ = sim.poses[0]
        if math.hypot(wx - x, wy - y) < 0.3:
            continue
        plan = planner.plan(cm, (float(x), float(y)), (wx, wy))
        if not plan.ok or plan.path is None:
            continue
        path = densify(plan.path.points, 0.05)
        k = 0
        while steps < max_steps:
            command = _pursue(path, k, sim.poses[0], vmax, wmax)
            if command is None:
                break
            v, w, k = command
            sim.step(np.asarray([body.to_action(Twist(v, w))]))
            steps += 1
            t += dt
            travelled += abs(v) * dt
            record(Twist(float(sim.vels[0, 0]), float(sim.vels[0, 1])))
            if sim.collision[0]:
                collided = True
                break
        if collided or steps >= max_steps:
            break
    if len(b.times) < 2:
        raise ValueError(f"the simulated drive on {map_name} could not move from its start {start}")
    drive = b.drive()
    drive.mount = (float(lidar.mount_x_m), float(lidar.mount_y_m), 0.0)
    return SimulatedDrive(drive, np.asarray(truth), map_name, robot, travelled, collided)


def _drive_messages(M: Any, stamp: Any, d: Drive, i: int, truth: np.ndarray, t: float) -> tuple[Any, Any, Any, Any]:
    """Scan ``i`` of the drive as ROS 2 messages stamped ``stamp`` (``M``: the typestore's types): the LaserScan
    (no return: inf), the Odometry and the odom -> base_footprint transform of its odometry pose, and the
    simulator's status with the true pose ``truth`` (world frame) at ``t`` (s)."""
    scan_header = M["std_msgs/msg/Header"](stamp=stamp, frame_id="base_scan")
    odom_header = M["std_msgs/msg/Header"](stamp=stamp, frame_id="odom")
    r = np.nan_to_num(d.ranges[i].astype(np.float32), nan=0.0)
    r = np.where(r >= d.range_max, np.float32(np.inf), r).astype(np.float32)
    inc = float(d.angles[1] - d.angles[0]) if len(d.angles) > 1 else 0.0
    scan = M["sensor_msgs/msg/LaserScan"](
        header=scan_header,
        angle_min=float(d.angles[0]),
        angle_max=float(d.angles[-1]),
        angle_increment=inc,
        time_increment=0.0,
        scan_time=0.1,
        range_min=float(d.range_min),
        range_max=float(d.range_max),
        ranges=r,
        intensities=np.zeros(0, np.float32),
    )
    x, y, th = (float(v) for v in d.odom[i])
    q = M["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(th / 2), w=math.cos(th / 2))
    pose = M["geometry_msgs/msg/Pose"](position=M["geometry_msgs/msg/Point"](x=x, y=y, z=0.0), orientation=q)
    cov = np.zeros(36)
    twist = M["geometry_msgs/msg/Twist"](
        linear=M["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
        angular=M["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
    )
    odom = M["nav_msgs/msg/Odometry"](
        header=odom_header,
        child_frame_id="base_footprint",
        pose=M["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
        twist=M["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=cov),
    )
    tf = M["tf2_msgs/msg/TFMessage"](
        transforms=[
            M["geometry_msgs/msg/TransformStamped"](
                header=odom_header,
                child_frame_id="base_footprint",
                transform=M["geometry_msgs/msg/Transform"](
                    translation=M["geometry_msgs/msg/Vector3"](x=x, y=y, z=0.0), rotation=q
                ),
            )
        ]
    )
    tx, ty, tth = (float(v) for v in truth)
    status = M["std_msgs/msg/String"](data=json.dumps({"t": t, "pose": [tx, ty, tth]}))
    return scan, odom, tf, status


def write_drive_bag(sd: SimulatedDrive, path: str | pathlib.Path) -> pathlib.Path:
    """The drive as a rosbag2 (mcap) folder: /scan (LaserScan), /odom (Odometry), /tf (odom -> base_footprint)
    and /hybridnav_sim/status (std_msgs/String JSON with the true pose), as ``hybridnav ros2 record`` writes a
    ``ros2 sim`` session. Written under ``path + '.partial'`` and moved to ``path`` when complete."""
    import shutil

    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    M = ts.types
    out = pathlib.Path(path)
    staging = out.with_name(out.name + ".partial")
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    tmp = staging / out.name
    d = sd.drive
    with Writer(tmp, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        c_scan = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=ts)
        c_odom = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
        c_tf = w.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=ts)
        c_st = w.add_connection("/hybridnav_sim/status", "std_msgs/msg/String", typestore=ts)
        c_static = w.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=ts)
        Time = M["builtin_interfaces/msg/Time"]
        Header = M["std_msgs/msg/Header"]
        mount = M["tf2_msgs/msg/TFMessage"](transforms=[M["geometry_msgs/msg/TransformStamped"](
            header=Header(stamp=Time(sec=1, nanosec=0), frame_id="base_footprint"), child_frame_id="base_scan",
            transform=M["geometry_msgs/msg/Transform"](
                translation=M["geometry_msgs/msg/Vector3"](x=float(d.mount[0]), y=float(d.mount[1]), z=0.0),
                rotation=M["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)))])  # fmt: skip
        w.write(c_static, 10**9, ts.serialize_cdr(mount, "tf2_msgs/msg/TFMessage"))
        for i in range(len(d)):
            t = float(d.times[i]) + 1.0
            ns = int(round(t * 1e9))
            stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
            scan, odom, tf, status = _drive_messages(M, stamp, d, i, sd.truth[i], t)
            w.write(c_scan, ns, ts.serialize_cdr(scan, "sensor_msgs/msg/LaserScan"))
            w.write(c_odom, ns, ts.serialize_cdr(odom, "nav_msgs/msg/Odometry"))
            w.write(c_tf, ns, ts.serialize_cdr(tf, "tf2_msgs/msg/TFMessage"))
            w.write(c_st, ns, ts.serialize_cdr(status, "std_msgs/msg/String"))
    shutil.rmtree(out, ignore_errors=True)
    tmp.rename(out)
    staging.rmdir()
    return out


def truth_from_bag(path: str | pathlib.Path, topic: str = "/hybridnav_sim/status") -> tuple[np.ndarray, np.ndarray]:
    """The simulator's true poses in a session bag: (simulation times (n,) s, the stamps of its scans; poses
    (n, 3)), from its status messages."""
    from rosbags.highlevel import AnyReader

    ts, ps = [], []
    with AnyReader([pathlib.Path(path)]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, t_ns, raw in reader.messages(connections=conns):
            msg: Any = reader.deserialize(raw, conn.msgtype)
            st = json.loads(msg.data)
            ts.append(float(st.get("t", t_ns * 1e-9)))
            ps.append(st["pose"])
    return np.asarray(ts), np.asarray(ps, float).reshape(-1, 3)


def truth_at(times: np.ndarray, truth_t: np.ndarray, truth: np.ndarray, tolerance_s: float = 1e-3) -> np.ndarray:
    """The true pose at each of ``times`` (the status with that simulation time); NaN where none is."""
    order = np.argsort(truth_t)
    tt, tp = truth_t[order], truth[order]
    k = np.clip(np.searchsorted(tt, times), 1, max(len(tt) - 1, 1))
    k = np.where(np.abs(tt[k - 1] - times) <= np.abs(tt[np.minimum(k, len(tt) - 1)] - times), k - 1, k)
    k = np.minimum(k, len(tt) - 1)
    out = tp[k].copy()
    out[np.abs(tt[k] - times) > tolerance_s] = np.nan
    return out


def score_session(bag: str | pathlib.Path, out: str | pathlib.Path) -> dict[str, Any]:
    """``slam build`` on a recorded simulator session (``ros record`` / ``ros2 record`` of ``ros sim`` /
    ``ros2 sim``) into ``out``, scored against the simulator's status messages: how many scans have a true pose
    (status messages can be dropped), and the ATE (m) of the SLAM poses and of the odometry on those scans."""
    from hybridnav.slam.build import run_build
    from hybridnav.slam.logs import read_bag
    from hybridnav.slam.metrics import absolute_trajectory_error

    r = run_build(bag, out, kind="bag")
    truth = truth_at(r.scan_times, *truth_from_bag(bag))
    ok = np.isfinite(truth[:, 0])
    return {
        "scans": int(ok.size),
        "with_truth": int(ok.sum()),
        "ate_m": absolute_trajectory_error(r.scan_poses[ok], truth[ok]) if ok.sum() >= 2 else math.nan,
        "ate_odometry_m": absolute_trajectory_error(read_bag(bag).odom[ok], truth[ok]) if ok.sum() >= 2 else math.nan,
    }


def remove_target(sim: Any) -> None:
    """Take the target object out of the simulated world (far beyond its bounds, where no ray reaches)."""
    _, _, x1, y1 = sim.world.bounds
    sim.tgt[0, :2] = (x1 + 1e4, y1 + 1e4)
    sim.place(0, None, None)  # the observation again, without it


def kidnap(sim: Any, rng: np.random.Generator) -> None:
    """Move the robot to a random free place far from where it is (the kidnapped-robot fault)."""
    x0, y0, x1, y1 = sim.world.bounds
    here = sim.poses[0, :2].copy()
    for _ in range(1000):
        x, y = float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1))
        if math.hypot(x - here[0], y - here[1]) > 2.0 and sim.static_clearance(x, y, 0.4) >= 0.4:
            sim.poses[0] = (x, y, float(rng.uniform(-math.pi, math.pi)))
            sim.step(np.zeros((1, 2), np.float32))
            return
