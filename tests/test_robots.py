"""Robot profiles end to end: the simulator's polygon collisions, sensor mounts, the planners and the hybrid's
safety checks with a footprint, and the robot recorded in (and checked against) policies and results."""

from __future__ import annotations

import json
import math
import pathlib

import numpy as np
import pytest

from extras_skip import needs_extra
from hybridnav.cli import main
from hybridnav.envs.nav import NavEnv
from hybridnav.navigation.factory import build_navigator, check_policy_robot, options_for
from hybridnav.navigation.policy import ObstacleOverride
from hybridnav.planning.costmap import Costmap
from hybridnav.policy import NumpyPolicy, PolicyError
from hybridnav.policy.shipped import shipped_policy_path
from hybridnav.robot import TURTLEBOT3_BURGER, robot_profile, robot_summary
from hybridnav.types import LaserScan, Pose2D
from hybridnav.world.registry import load_map

LIMO = robot_profile("limo")


def limo_env(**kw: object) -> NavEnv:
    from hybridnav.envs.config import map_env_config, with_profile

    return NavEnv(config=with_profile(map_env_config("map1"), "limo"), **kw)


def test_the_limo_collides_with_its_corner_where_a_circle_would_not() -> None:
    """Spinning in place 0.15 m from map1's east wall: the Limo's corners (0.194 m from its centre) reach the
    wall, a Burger at the same spot turns freely; and driving straight at the wall the Limo stops at its front
    edge (0.161 m), not at a radius."""
    start = (2.35 - 0.15, 0.0, math.pi / 2)
    env = limo_env()
    env.reset(seed=0, options={"start": start, "goal": (-1.5, -1.5)})
    for _ in range(20):
        _, _, te, _, info = env.step(np.array([0.0, 1.0], dtype=np.float32))  # v = 0: turning only
        if te:
            break
    assert info["collision"]
    burger = NavEnv(map="map1")
    burger.reset(seed=0, options={"start": start, "goal": (-1.5, -1.5)})
    for _ in range(20):
        _, _, te, _, info = burger.step(np.array([0.0, 1.0], dtype=np.float32))
        assert not info["collision"]
    env.reset(seed=0, options={"start": (1.5, 0.0, 0.0), "goal": (-1.5, -1.5)})
    for _ in range(200):
        _, _, te, _, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
        if te:
            break
    x = env.sim.poses[0, 0]  # the first pose (0.022 m a step) where the front edge is in the wall
    assert info["collision"] and 2.35 - 0.161 < x <= 2.35 - 0.161 + 0.022 + 1e-9


def test_a_start_that_puts_the_rectangle_into_a_wall_is_refused() -> None:
    env = limo_env()
    with pytest.raises(ValueError, match="limo"):
        env.reset(seed=0, options={"start": (2.35 - 0.15, 0.0, 0.0), "goal": (-1.5, -1.5)})  # nose in the wall


def test_the_lidar_sees_from_its_mount() -> None:
    """The Limo's LiDAR sits 0.103 m ahead of the centre: facing a wall, its forward range is that much shorter
    than the centre's distance, its backward one that much longer."""
    env = limo_env()
    env.reset(seed=0, options={"start": (0.0, 0.0, 0.0), "goal": (-1.5, -1.5)})
    ranges, angles = env.sim.scans[0], env.sim.angles
    ahead = ranges[int(np.argmin(np.abs(angles)))]
    behind = ranges[int(np.argmin(np.abs(np.abs(angles) - math.pi)))]
    assert ahead == pytest.approx(2.35 - 0.103, abs=1e-9)
    assert behind == pytest.approx(2.35 + 0.103, abs=1e-9)


def test_costmap_marks_returns_where_the_lidar_saw_them() -> None:
    cm = Costmap.from_world(load_map("map1"))
    free = cm.copy()
    angles = np.zeros(1)
    # a return 1.0 m ahead of a LiDAR mounted 0.3 m ahead of the centre: an obstacle 1.3 m ahead
    cm.update_from_scan(Pose2D(-1.5, 0.0, 0.0), LaserScan(np.array([1.0]), angles, 0.1, 3.5, 0.3, 0.0))
    marked = np.argwhere(cm.obstacle & ~free.obstacle)
    assert len(marked) == 1
    x, _ = cm.cell_to_world(*marked[0])
    assert x == pytest.approx(-1.5 + 1.3, abs=cm.resolution)


def test_algorithm1_measures_the_gap_to_the_body() -> None:
    """A return 0.27 m ahead of the centre: beyond the paper's z = 0.25 m for a round robot, but only 0.11 m from
    the Limo's nose, inside its clearance z - r_inscribed = 0.1425 m: the override turns the Limo only."""
    c = 24
    angles = -np.pi + np.arange(c) * (2 * np.pi / c)
    ranges = np.full(c, np.inf)
    ranges[c // 2] = 0.27 - LIMO.lidar.mount_x_m  # straight ahead, from the LiDAR
    scan = LaserScan(ranges, angles, 0.1, 8.0, LIMO.lidar.mount_x_m, 0.0)
    assert ObstacleOverride(body=LIMO.body).command(scan) is not None
    round_scan = LaserScan(np.where(np.isfinite(ranges), 0.27, np.inf), angles, 0.12, 3.5)
    assert ObstacleOverride(body=TURTLEBOT3_BURGER.body).command(round_scan) is None
    assert ObstacleOverride().command(round_scan) is None  # the paper's test, unchanged


def test_policies_refuse_another_robot_unless_told() -> None:
    pol = NumpyPolicy.load(_shipped("map2"))
    check_policy_robot(pol, TURTLEBOT3_BURGER)  # shipped ones: the Burger's
    with pytest.raises(PolicyError, match="trained for robot 'turtlebot3_burger'.*not 'limo'.*--any-robot"):
        check_policy_robot(pol, LIMO)
    check_policy_robot(pol, LIMO, allow=True)
    mine = NumpyPolicy(pol.weights, {**pol.meta, "robot": robot_summary(LIMO)})
    check_policy_robot(mine, LIMO)
    with pytest.raises(PolicyError, match="'limo'"):
        check_policy_robot(mine, TURTLEBOT3_BURGER)
    with pytest.raises(PolicyError, match="not 'limo'"):
        build_navigator("hybrid", load_map("map2"), LIMO, options_for("hybrid", {"policy": str(_shipped("map2"))}))


def _shipped(map_name: str) -> pathlib.Path:
    return shipped_policy_path(map_name, "dagger")


def test_cli_robot_errors_and_records(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["evaluate", "--robot", "limoo", "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "did you mean 'limo'" in err[0]
    pol = _shipped("map2")
    args = ["evaluate", "--method", "hybrid", "--robot", "limo", "--map", "map2", "--episodes", "2"]
    assert main([*args, "--workers", "1", "--policy", str(pol)]) == 2
    assert "--any-robot" in capsys.readouterr().err
    out = tmp_path / "limo.json"
    assert main([*args, "--workers", "1", "--policy", str(pol), "--any-robot", "--json", str(out)]) == 0
    rec = json.loads(out.read_text())
    assert rec["robot"]["name"] == "limo" and rec["robot"]["body"]["footprint"][0] == [0.161, 0.1075]
    assert main(["evaluate", "--method", "navigation", "--any-robot", "--episodes", "1"]) == 2


def test_the_ros_core_builds_the_profile_and_places_its_scans() -> None:
    from hybridnav.node.core import NavigatorCore
    from hybridnav.node.params import NodeParams

    core = NavigatorCore(NodeParams(method="navigation", robot="limo"))
    assert core.robot.name == "limo" and core.robot.body.footprint is not None
    scan = LaserScan(np.full(360, 2.0), np.linspace(-math.pi, math.pi, 360, endpoint=False), 0.1, 8.0)
    core.on_scan(scan, 0.0)
    assert core.scan is not None and core.scan.value.origin_x_m == pytest.approx(0.103)


def _expert_success(robot: str | None, body_aware: bool, episodes: int = 60) -> float:
    from hybridnav.envs.nav import NavVectorEnv
    from hybridnav.learning.config import TrainConfig, env_config
    from hybridnav.learning.dagger import with_memory
    from hybridnav.learning.demos import MemorySeeker

    env = NavVectorEnv(episodes, with_memory(env_config(TrainConfig(map="map2", robot=robot))))
    obs, _ = env.reset(seed=0)
    expert = MemorySeeker(env.config, env.sim.angles)
    if not body_aware:
        expert._body = None
    done = np.zeros(episodes, bool)
    success = np.zeros(episodes, bool)
    for _ in range(600):
        obs, _, te, tr, info = env.step(expert.act(obs))
        success |= (te | tr) & ~done & info["success"]
        done |= te | tr
        if done.all():
            break
    return float(success.mean())


def test_the_expert_reads_the_limo_body_and_reaches_the_target() -> None:
    """DAgger's expert with its rules read for the Limo's body (returns as gaps to the rectangle, the close target
    not an obstacle) reaches the target far more often than the same rules reading the raw ranges."""
    aware = _expert_success("limo", True)
    raw = _expert_success("limo", False)
    assert aware >= 0.85 and aware > raw + 0.2, (aware, raw)


def test_robots_lists_the_profiles_and_checks_files(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["robots"]) == 0
    out = capsys.readouterr().out
    assert "limo" in out and "4-gon" in out and "turtlebot3_burger" in out
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot: {max_v_mps: .inf}\n")
    assert main(["robots", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.yaml" in err[0] and "max_v_mps" in err[0]


def test_the_shield_keeps_the_rectangle_clear_where_a_circle_would_spin() -> None:
    """A return 0.235 m from the centre, 45 degrees ahead-left and 0.059 m from the Limo's corner: the Burger may spin
    in place (its body stays 0.13 m from it), the Limo may not (its corners sweep to 0.194 m from the centre, inside
    the 0.05 m margin); both may back away from it."""
    from hybridnav.navigation.hybrid import HybridNavigator
    from hybridnav.types import NavObservation, Twist

    pt = np.array([0.235, 0.235]) / math.sqrt(2)  # robot frame
    world = load_map("map2")
    options = options_for("hybrid", {"detector": "exact", "pose": "ground_truth"})
    for robot, spin_ok in ((TURTLEBOT3_BURGER, True), (LIMO, False)):
        lx, ly = robot.lidar.mount_x_m, robot.lidar.mount_y_m
        a = math.atan2(pt[1] - ly, pt[0] - lx)  # one beam, from the LiDAR's mount to the point
        scan = LaserScan(np.array([math.hypot(pt[0] - lx, pt[1] - ly)]), np.array([a]), 0.05, 8.0, lx, ly)
        nav = build_navigator("hybrid", world, robot, options)
        assert isinstance(nav, HybridNavigator)
        obs = NavObservation(scan=scan, pose=Pose2D(0.0, 0.0, 0.0), velocity=Twist(0.0, 0.0), time_s=0.0)
        assert nav.safe(Twist(0.0, 2.5), obs, None) is spin_ok, robot.name
        assert nav.safe(Twist(-0.1, 0.0), obs, None), robot.name


@needs_extra("learn")
def test_train_for_the_limo_records_it_and_its_policy_drives_only_the_limo(
    tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    cfg = tmp_path / "c.yaml"
    cfg.write_text("demo_episodes: 3\nbc_iterations: 50\neval_episodes: 4\ntensorboard: false\n")
    args = ["train", "--robot", "limo", "--method", "bc", "--map", "map1", "--config", str(cfg), "--out", str(out)]
    assert main(args) == 0
    assert "robot limo" in capsys.readouterr().out
    pol = NumpyPolicy.load(out / "policy.npz")
    assert pol.meta["robot"]["name"] == "limo" and "--robot limo" in pol.meta["command"]
    policy = str(out / "policy.npz")
    ev = ["evaluate", "--method", "sac", "--map", "map1", "--episodes", "1", "--workers", "1", "--policy", policy]
    assert main([*ev, "--robot", "limo"]) == 0
    assert main(ev) == 2  # the Burger: refused
    assert "trained for robot 'limo'" in capsys.readouterr().err


def test_demo_drives_the_limo_draws_its_rectangle_and_records_it(tmp_path: pathlib.Path) -> None:
    assert main(["demo", "--robot", "limo", "--maps", "map2", "--out", str(tmp_path)]) == 0
    rec = json.loads((tmp_path / "demo.json").read_text())[0]
    assert rec["robot"]["name"] == "limo" and rec["reached"]
    # the renderer draws the footprint: a 0.322 m long dark rectangle, not a disc of its circumscribed radius
    env = limo_env(render_mode="rgb_array")
    env.reset(seed=0, options={"start": (0.0, 0.0, 0.0), "goal": (-1.5, -1.5)})
    img = env.render()
    burger = NavEnv(map="map1", render_mode="rgb_array")
    burger.reset(seed=0, options={"start": (0.0, 0.0, 0.0), "goal": (-1.5, -1.5)})
    dark = lambda im: int(np.sum(np.all(np.asarray(im)[..., :3] < 60, axis=-1)))  # noqa: E731
    assert dark(img) > 1.5 * dark(burger.render())


def test_the_sim_bridge_simulates_the_profile() -> None:
    from hybridnav.node.sim_session import SimSession

    session = SimSession("map2", seed=0, beams=90, robot="limo")
    assert session.env.config.robot.name == "limo" and session.lidar.mount_x_m == pytest.approx(0.103)
    assert len(session.angles) == 90
