"""BARN: the challenge's score and clock on hand-made runs, the worlds' source and selection, and one small
hand-written world run end to end through the command line."""

from __future__ import annotations

import json
import math
import pathlib
from dataclasses import replace

import numpy as np
import pytest

from barn_world import small_barn_folder
from extras_skip import needs_extra
from hybridnav.config import ConfigError
from hybridnav.experiments.barn.protocol import (
    GOAL,
    START,
    TEST_WORLDS,
    RunClock,
    optimal_time_s,
    path_to_world,
    run_score,
    world_means,
)
from hybridnav.experiments.barn.worlds import load_worlds, parse_selection
from hybridnav.types import LaserScan, Pose2D, Twist


def test_the_score_clips_the_time_at_two_and_eight_optimal_times() -> None:
    assert run_score(True, 8.0, 5.0) == pytest.approx(0.5)  # faster than 2 OT counts as 2 OT
    assert run_score(True, 10.0, 5.0) == pytest.approx(0.5)
    assert run_score(True, 20.0, 5.0) == pytest.approx(0.25)
    assert run_score(True, 40.0, 5.0) == pytest.approx(0.125)
    assert run_score(True, 95.0, 5.0) == pytest.approx(0.125)  # slower than 8 OT counts as 8 OT
    assert run_score(False, 10.0, 5.0) == 0.0
    with pytest.raises(ValueError):
        run_score(True, math.nan, 5.0)
    # the challenge's figure: the mean over worlds of each world's mean
    assert world_means({0: [0.5, 0.0], 6: [0.25]}) == pytest.approx((0.25 + 0.25) / 2)


def test_the_optimal_time_runs_start_path_goal_with_the_challenge_offsets() -> None:
    cells = np.array([[15, 0], [15, 29]])
    pts = path_to_world(cells)
    assert pts == pytest.approx(np.array([[-2.325, 5.075], [-2.325, 9.425]]))
    length = math.hypot(0.075, 2.075) + 4.35 + math.hypot(0.075, 13.0 - 9.425)
    assert optimal_time_s(cells) == pytest.approx(length / 2.0)


def test_the_clock_starts_at_ten_centimetres_and_a_contact_ends_the_run_first() -> None:
    clock = RunClock(0.5)
    sx, sy = START[:2]
    for _ in range(4):  # 2 s standing: the clock does not run
        assert clock.step((sx, sy), False) is None
    assert clock.step((sx, sy + 0.1), False) is None  # moved 0.1 m at t = 2.5 s: the clock starts
    assert clock.started_s == pytest.approx(2.5) and clock.elapsed_s == 0.0
    outcome = None
    while outcome is None:
        outcome = clock.step((sx, sy + 0.1), False)
    assert outcome == "timeout" and clock.t_s == pytest.approx(102.5)
    # never moving: a timeout 100 s after the start
    still = RunClock(1.0)
    while (o := still.step((sx, sy), False)) is None:
        pass
    assert o == "timeout" and still.t_s == pytest.approx(100.0)
    # at the goal and touching an obstacle in the same step: a collision
    assert RunClock(0.1).step((GOAL[0], GOAL[1] - 0.5), True) == "collision"
    assert RunClock(0.1).step((GOAL[0], GOAL[1] - 0.99), False) == "success"
    assert RunClock(0.1).step((GOAL[0], GOAL[1] - 1.0), False) is None  # within 1 m, not at it


def test_the_selection_reads_names_lists_ranges_and_slices() -> None:
    assert parse_selection("all") is None
    assert parse_selection("test") == TEST_WORLDS and len(TEST_WORLDS) == 50 and TEST_WORLDS[-1] == 294
    assert parse_selection("0-2,10") == (0, 1, 2, 10)
    assert parse_selection("0:13:6, 6") == (0, 6, 12)
    for bad in ("first", "300", "1-x", "0:1:2:3"):
        with pytest.raises(ConfigError, match="--select"):
            parse_selection(bad)


# ---------------------------------------------------------------------------------- a world end to end


def test_a_small_world_runs_end_to_end_and_writes_its_figures(tmp_path: pathlib.Path) -> None:
    from hybridnav.cli.parser import main

    src = small_barn_folder(tmp_path / "barn")
    worlds = load_worlds(src, (0,))
    assert len(worlds[0].world.circles) > 150
    x0, y0, x1, y1 = worlds[0].world.bounds
    assert x0 < START[0] < x1 and y0 < START[1] and GOAL[1] < y1  # open ground past the goal
    out = tmp_path / "out"
    assert main(["barn", "run", "--worlds", str(src), "--select", "0", "--runs", "2", "--workers", "1",
                 "--out", str(out)]) == 0  # fmt: skip
    data = json.loads((out / "barn.json").read_text())
    s, runs = data["summary"], data["runs"]
    assert s["method"] == "navigation" and s["worlds"] == 1 and s["runs"] == 2 and len(runs) == 2
    assert s["success"] == 1.0 and s["collision"] == 0.0 and 0.1 < s["score"] <= 0.5
    # the robot went round through the gap: farther than the 9 m from the start to 1 m short of the goal, and
    # longer than 8.9 m (less the 0.1 m before the clock starts) take at 2 m/s
    assert all(r["success"] and r["time_s"] > 8.9 / 2.0 and r["distance_m"] > 9.3 for r in runs)
    assert s["score"] == pytest.approx(np.mean([r["score"] for r in runs]))
    assert runs[0]["distance_m"] != runs[1]["distance_m"]  # the runs differ by their seed (noise)
    assert (out / "barn.csv").read_text().count("\n") == 3
    assert (out / "score_by_world.png").stat().st_size > 1000 and (out / "hardest.png").stat().st_size > 1000
    assert "| navigation | 1 x 2 |" in (out / "barn.md").read_text()
    # the challenge's baseline parameters: at most 0.5 m/s, so at least four times slower
    base = tmp_path / "base"
    assert main(["barn", "run", "--worlds", str(src), "--select", "0", "--method", "movebase_dwa", "--workers", "1",
                 "--out", str(base)]) == 0  # fmt: skip
    b = json.loads((base / "barn.json").read_text())["runs"][0]
    assert b["success"] and b["time_s"] > 8.9 / 0.5 and b["score"] < s["score"]


def test_a_world_the_source_lacks_is_one_clear_error(
    tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from hybridnav.cli.parser import main

    src = small_barn_folder(tmp_path / "barn")
    assert main(["barn", "run", "--worlds", str(src), "--select", "0,6", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "worlds [6] are not in it" in err[0]
    assert main(["barn", "run", "--out", str(tmp_path / "o")]) == 2
    assert "needs --worlds" in capsys.readouterr().err


@needs_extra("ray")
def test_ray_and_local_workers_give_the_same_runs(ray_instance: None, tmp_path: pathlib.Path) -> None:
    """The runs of a world are seeded by (seed, world, run): the same records on Ray, on local workers reading the
    worlds from their source, and in this process."""
    from hybridnav.distributed import Backend
    from hybridnav.experiments.barn.run import BarnSpec, barn_run

    src = small_barn_folder(tmp_path / "barn")
    worlds = load_worlds(src, (0,))
    rows = {}
    for name, spec, source in (
        ("here", BarnSpec(runs=2, workers=1), None),
        ("pool", BarnSpec(runs=2, workers=2), (str(src), (0,))),
        ("ray", BarnSpec(runs=2, workers=2, backend=Backend("ray")), None),
    ):
        _, records = barn_run("navigation", worlds, spec, progress=False, source=source)
        rows[name] = [r.row() for r in records]
    assert rows["here"] == rows["pool"] == rows["ray"]


# ---------------------------------------------------------------------------------- the learned policy, the hybrid


def _scan(ranges: np.ndarray) -> LaserScan:
    """A UST-10-like scan: ``ranges`` over 270 degrees, 0.1-30 m, mounted at the robot's centre."""
    angles = np.linspace(-0.75 * math.pi, 0.75 * math.pi, len(ranges))
    return LaserScan(np.asarray(ranges, dtype=np.float64), angles, 0.1, 30.0)


def test_the_policy_features_pool_sectors_and_place_the_goal() -> None:
    from hybridnav.experiments.barn.learned import OBS_DIM, RANGE_CAP_M, SECTORS, barn_features

    rng = np.random.default_rng(3)
    r = rng.uniform(0.05, 12.0, 720)
    r[rng.integers(0, 720, 40)] = np.inf  # no return
    r[rng.integers(0, 720, 20)] = np.nan  # invalid
    f = barn_features(_scan(r), Pose2D(1.0, 2.0, math.pi / 2), Twist(1.0, -2.0), (0.0, 2.0), (-2.0, 2.0, 4.0))
    assert f.shape == (OBS_DIM,) and f.dtype == np.float32 and np.all(np.abs(f) <= 1.0)
    # facing +y, the goal 1 m along -x lies to the robot's left: bearing +pi/2, distance 1 m of the 10 m cap
    assert f[0] == pytest.approx(0.5) and f[1] == pytest.approx(0.1) and f[2:4] == pytest.approx([0.5, -0.5])
    for s in range(SECTORS):  # the slow reference: each sector's nearest return, capped; no return or bad: the cap
        vals = []
        for q in r[s * 10 : (s + 1) * 10]:
            ok = math.isfinite(q) and 0.1 <= q < 30.0
            vals.append(min(q, RANGE_CAP_M) if ok else RANGE_CAP_M)
        assert f[4 + s] == pytest.approx(min(vals) / RANGE_CAP_M, abs=1e-6)


def test_the_goal_is_in_sight_only_through_a_clear_corridor() -> None:
    from hybridnav.experiments.barn.learned import goal_in_sight

    free = np.full(720, np.inf)
    at = Pose2D(0.0, 0.0, 0.0)
    assert goal_in_sight(_scan(free), at, (3.0, 0.0))
    angles = _scan(free).angles

    def with_post(x: float, y: float) -> LaserScan:  # a post seen by the beam nearest its bearing
        r = free.copy()
        r[int(np.argmin(np.abs(angles - math.atan2(y, x))))] = math.hypot(x, y)
        return _scan(r)

    assert not goal_in_sight(with_post(1.5, 0.0), at, (3.0, 0.0))  # in the way
    assert not goal_in_sight(with_post(1.5, 0.15), at, (3.0, 0.0))  # within the robot's half width
    assert goal_in_sight(with_post(1.5, 0.5), at, (3.0, 0.0))  # beside the corridor
    assert goal_in_sight(with_post(4.0, 0.0), at, (3.0, 0.0))  # beyond the goal
    assert not goal_in_sight(_scan(free), at, (-3.0, 0.0))  # behind: outside the 270 degrees
    assert not goal_in_sight(_scan(free), at, (40.0, 0.0))  # beyond the LiDAR's range
    # the robot's heading turns the scan: facing +y, the goal at +y is straight ahead
    assert goal_in_sight(with_post(1.5, 0.5), Pose2D(0.0, 0.0, math.pi / 2), (0.0, 3.0))


@needs_extra("learn")
def test_dagger_on_barn_worlds_imitates_its_expert_and_resumes(tmp_path: pathlib.Path) -> None:
    """Two iterations on two training worlds: the fitted actor imitates the expert's labels far better than the
    untrained one; a resumed run keeps the done iterations and adds one."""
    from hybridnav.experiments.barn.learned import OBS_DIM, check_policy
    from hybridnav.experiments.barn.training import CHECKPOINT, BarnTrainSpec, barn_dagger
    from hybridnav.learning.dagger import ActorFit
    from hybridnav.policy import NumpyPolicy

    src = small_barn_folder(tmp_path / "barn", (1, 2))
    spec = BarnTrainSpec(iterations=2, runs_per_iteration=2, updates=300, hidden=(64, 64), run_limit_s=12.0,
                         workers=1)  # fmt: skip
    out = tmp_path / "train"
    rec = barn_dagger(str(src), (1, 2), spec, out, say=lambda m: None)
    hist = rec["history"]
    assert [h["iteration"] for h in hist] == [0, 1] and hist[0]["expert_success"] == 1.0
    assert hist[1]["labelled_steps"] > hist[0]["labelled_steps"] > 100
    policy = NumpyPolicy.load(out / "barn_policy.npz")
    check_policy(policy, "trained")
    with np.load(out / CHECKPOINT) as z:
        obs, act = z["obs"], z["act"]
        trained = NumpyPolicy([(z["W0"], z["b0"]), (z["W1"], z["b1"]), (z["W2"], z["b2"])])
    untrained = ActorFit([OBS_DIM, 64, 64, 2], 1e-3, 0).policy({})
    err = float(np.mean((trained.act(obs) - act) ** 2))
    assert err < 0.3 * float(np.mean((untrained.act(obs) - act) ** 2))
    assert (out / "training.md").read_text().count("\n| ") == 3 and (out / "training.png").stat().st_size > 1000
    again = barn_dagger(str(src), (1, 2), replace(spec, iterations=3), out, resume=True, say=lambda m: None)
    assert again["history"][:2] == hist and len(again["history"]) == 3
    assert again["history"][2]["labelled_steps"] > hist[1]["labelled_steps"]


def test_the_learned_methods_run_end_to_end_and_a_foreign_policy_is_refused(
    tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The shipped BARN policy alone and in the hybrid through ``barn run``; the hybrid hands the drive to the
    policy once the goal is in sight past the wall's gap; a policy of the paper's maps is one clear error."""
    from hybridnav.cli.parser import main
    from hybridnav.policy.shipped import shipped_policy_path

    src = small_barn_folder(tmp_path / "barn")
    for method in ("hybrid", "policy"):
        out = tmp_path / method
        assert main(["barn", "run", "--worlds", str(src), "--select", "0", "--method", method, "--workers", "1",
                     "--out", str(out)]) == 0  # fmt: skip
        data = json.loads((out / "barn.json").read_text())
        (run,) = data["runs"]
        assert data["summary"]["method"] == method and 0.0 < data["summary"]["policy_share"] <= 1.0
        if method == "policy":
            assert run["policy_steps"] == run["steps"]
        else:  # through the gap on the map half, the last stretch on the policy
            assert run["success"] and 0 < run["policy_steps"] < run["steps"]
    foreign = shipped_policy_path("map1", "dagger")
    capsys.readouterr()  # the runs' progress lines
    assert main(["barn", "run", "--worlds", str(src), "--select", "0", "--method", "hybrid", "--policy",
                 str(foreign), "--out", str(tmp_path / "x")]) == 2  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a BARN policy" in err[0]


def test_the_hybrid_drives_the_policy_in_sight_and_hands_a_stalled_one_to_the_map_half() -> None:
    """Goal in sight: the policy drives; a policy that stands still (zero weights) hands over to the classical
    navigator for 3 s after 3 s without 0.3 m of progress, then gets the goal back; out of sight: classical."""
    from hybridnav.experiments.barn.learned import OBS_DIM, OBSERVATION, BarnHybrid
    from hybridnav.experiments.barn.methods import jackal_navigation
    from hybridnav.navigation.mapless import blank_world
    from hybridnav.planning.localization import OdometryPose
    from hybridnav.policy import NumpyPolicy
    from hybridnav.robot import robot_profile
    from hybridnav.types import NavObservation

    still = NumpyPolicy([(np.zeros((OBS_DIM, 8)), np.zeros(8)), (np.zeros((8, 2)), np.zeros(2))],
                        {"observation": OBSERVATION})  # fmt: skip
    robot = robot_profile("jackal")
    hybrid = BarnHybrid(jackal_navigation(robot, blank_world((-10.0, -10.0, 10.0, 10.0)), OdometryPose(0, 0)), still)
    start = Pose2D(0.0, 0.0, 0.0)
    hybrid.reset((5.0, 0.0), None, np.random.default_rng(0), start=start)
    modes, cmds = [], []
    for k in range(200):  # 10 s at 20 Hz, the robot held where it is (the policy's command is zero)
        cmd = hybrid.act(NavObservation(_scan(np.full(720, np.inf)), start, Twist(0.0, 0.0), time_s=0.05 * k))
        modes.append(hybrid.mode)
        cmds.append(cmd)
    first = modes.index("classical")
    assert set(modes[:first]) == {"policy"} and all(c.v == 0.0 and c.w == 0.0 for c in cmds[:first])
    assert first == 60 and modes[60:120] == ["classical"] * 60 and cmds[60].v > 0  # 3 s, then 3 s classical
    assert modes[120:180] == ["policy"] * 60 and modes[180] == "classical"
    assert hybrid.modes == {"policy": modes.count("policy"), "classical": modes.count("classical")}
    wall = np.full(720, np.inf)
    wall[350:370] = 2.0  # a post straight ahead: the goal out of sight
    hybrid.reset((5.0, 0.0), None, np.random.default_rng(0), start=start)
    hybrid.act(NavObservation(_scan(wall), start, Twist(0.0, 0.0), time_s=0.0))
    assert hybrid.mode == "classical"


def test_the_hybrids_shield_replaces_a_policy_command_that_would_touch_an_obstacle() -> None:
    """The goal is in sight past a post just beside the corridor; the policy's straight drive would sweep the body
    over the post within 1 s: the shield gives the classical command instead; the same post farther aside: not."""
    from hybridnav.experiments.barn.learned import OBS_DIM, OBSERVATION, BarnHybrid
    from hybridnav.experiments.barn.methods import jackal_navigation
    from hybridnav.navigation.mapless import blank_world
    from hybridnav.planning.localization import OdometryPose
    from hybridnav.policy import NumpyPolicy
    from hybridnav.robot import robot_profile
    from hybridnav.types import NavObservation

    ahead = NumpyPolicy(
        [(np.zeros((OBS_DIM, 8)), np.zeros(8)), (np.zeros((8, 2)), np.array([math.atanh(0.5), 0.0]))],
        {"observation": OBSERVATION},
    )  # fmt: skip: v = 1 m/s, w = 0
    robot = robot_profile("jackal")
    angles = _scan(np.zeros(720)).angles
    start = Pose2D(0.0, 0.0, 0.0)
    for y, shielded in ((0.25, True), (0.8, False)):
        r = np.full(720, np.inf)
        r[int(np.argmin(np.abs(angles - math.atan2(y, 0.6))))] = math.hypot(0.6, y)
        nav = jackal_navigation(robot, blank_world((-10.0, -10.0, 10.0, 10.0)), OdometryPose(0, 0))
        hybrid = BarnHybrid(nav, ahead)
        hybrid.reset((5.0, 0.0), None, np.random.default_rng(0), start=start)
        cmd = hybrid.act(NavObservation(_scan(r), start, Twist(0.0, 0.0), time_s=0.0))
        assert hybrid.mode == ("shield" if shielded else "policy"), y
        assert (cmd.v, cmd.w) != (1.0, 0.0) if shielded else (cmd.v, cmd.w) == pytest.approx((1.0, 0.0))
