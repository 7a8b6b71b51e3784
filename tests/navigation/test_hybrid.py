"""Algorithm 1's obstacle override (Eqs. 10-11) and the hybrid navigator (Fig. 11)."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from extras_skip import needs_extra
from hybridnav.navigation.hybrid import HybridConfig, HybridNavigator
from hybridnav.navigation.policy import ObstacleOverride, PolicyNavigator
from hybridnav.policy import NumpyPolicy, PolicyError, shipped_policy_path
from hybridnav.types import LaserScan, NavObservation, Pose2D, Twist


def _scan(ranges: np.ndarray) -> LaserScan:
    k = len(ranges)
    return LaserScan(np.asarray(ranges, dtype=np.float64), np.arange(k) * (2 * np.pi / k), 0.12, 3.5)


def test_eq11_table_entry_by_entry() -> None:
    c = 8
    phi = 2.5 / (c / 2)
    # [0, phi, 2 phi, (c/2 - 1) phi, 2.5, -(c/2 - 1) phi, ..., -phi] (the wrap-around 0 at +pi is index 0 again)
    expected = [0.0, phi, 2 * phi, 3 * phi, 2.5, -3 * phi, -2 * phi, -phi]
    np.testing.assert_allclose(ObstacleOverride(samples=c).omega_table(), expected)
    t24 = ObstacleOverride(samples=24).omega_table()
    assert len(t24) == 24 and t24[0] == 0.0 and t24[12] == 2.5 and t24[11] == pytest.approx(11 * 2.5 / 12)
    assert t24[13] == pytest.approx(-11 * 2.5 / 12) and t24[23] == pytest.approx(-2.5 / 12)
    for bad in (0, 3, 7):
        with pytest.raises(PolicyError, match="even"):
            ObstacleOverride(samples=bad)


@pytest.mark.parametrize(
    ("angle_deg", "index"),
    [(180.0, 0), (-90.0, 2), (-45.0, 3), (0.0, 4), (45.0, 5), (90.0, 6), (135.0, 7)],
)
def test_override_turns_by_the_nearest_return(angle_deg: float, index: int) -> None:
    ov = ObstacleOverride(samples=8, threshold_m=0.3)
    r = np.full(360, np.inf)
    r[int(round(angle_deg)) % 360] = 0.2  # one close return (robot frame, counter-clockwise from ahead)
    cmd = ov.command(_scan(r))
    assert cmd is not None and cmd.v == pytest.approx(0.22)
    assert cmd.w == pytest.approx(ov.omega_table()[index])
    far = np.full(360, 1.0)
    assert ov.command(_scan(far)) is None  # nothing within z: the policy drives
    r2 = np.full(360, 1.0)
    r2[0] = np.nan  # a broken beam ahead counts as an obstacle
    c2 = ov.command(_scan(r2))
    assert c2 is not None and c2.w == pytest.approx(2.5)


class _Fixed:
    """A stand-in navigator that always answers the same command and records its calls."""

    def __init__(self, cmd: Twist, mode: str) -> None:
        self.cmd, self.mode, self.calls = cmd, mode, 0

    def reset(self, goal: tuple[float, float], world: object, rng: np.random.Generator) -> None:
        self.calls = 0

    def act(self, obs: NavObservation) -> Twist:
        self.calls += 1
        return self.cmd


class _FixedPolicy(PolicyNavigator):
    def __init__(self) -> None:
        rng = np.random.default_rng(0)
        pol = NumpyPolicy([(rng.normal(size=(25, 4)), np.zeros(4)), (np.zeros((4, 2)), np.array([3.0, 0.0]))])
        super().__init__(pol)


def test_hybrid_switches_with_hysteresis_and_keeps_the_classical_side_current() -> None:
    classical = _Fixed(Twist(0.1, 0.5), "navigate")
    hyb = HybridNavigator(_FixedPolicy(), classical, config=HybridConfig(seen_frames=2, lost_frames=3, near_m=None))  # type: ignore[arg-type]
    hyb.reset((1.0, 1.0), None, np.random.default_rng(0))  # type: ignore[arg-type]
    seen = [None, 0.1, None, 0.1, 0.2, None, None, 0.3, None, None, None, None]
    modes, vs = [], []
    for col in seen:
        obs = NavObservation(scan=_scan(np.full(24, 2.0)), pose=Pose2D(0, 0, 0), target_column=col)
        cmd = hyb.act(obs)
        modes.append("P" if hyb.using_policy else "C")
        vs.append(cmd.v)
    # policy after 2 consecutive sightings; classical again only after 3 consecutive misses
    assert "".join(modes) == "CCCCPPPPPPCC"
    assert classical.calls == len(seen)  # the map side runs every step
    assert all(v == pytest.approx(0.1) for v, m in zip(vs, modes, strict=True) if m == "C")
    assert all(v == pytest.approx(0.22 * math.tanh(3.0)) for v, m in zip(vs, modes, strict=True) if m == "P")
    assert hyb.switches == 2


class _Staged(_Fixed):
    """A stand-in with the classical navigator's two stages: it counts what the hybrid asks of it."""

    def __init__(self, cmd: Twist, mode: str) -> None:
        super().__init__(cmd, mode)
        self.observed = self.decided = self.standby = 0

    def observe(self, obs: NavObservation) -> Pose2D:
        self.observed += 1
        return obs.pose

    def decide(self, pose: Pose2D) -> Twist:
        self.decided += 1
        return self.cmd

    def stand_by(self) -> None:
        self.standby += 1


def test_the_map_half_observes_every_step_and_decides_only_when_its_command_is_used() -> None:
    classical = _Staged(Twist(0.1, 0.5), "navigate")
    hyb = HybridNavigator(_FixedPolicy(), classical, config=HybridConfig(seen_frames=2, lost_frames=3, near_m=None,
                                                                           shield_horizon_s=None))  # type: ignore[arg-type]  # fmt: skip
    hyb.reset((1.0, 1.0), None, np.random.default_rng(0))  # type: ignore[arg-type]
    seen = [None, 0.1, 0.1, 0.2, 0.3, None, None, None, None]
    modes = []
    for col in seen:
        hyb.act(NavObservation(scan=_scan(np.full(24, 2.0)), pose=Pose2D(0, 0, 0), target_column=col))
        modes.append("P" if hyb.using_policy else "C")
    assert "".join(modes) == "CCPPPPPCC"
    assert classical.observed == len(seen) and classical.calls == 0  # never act(): observe, then decide or not
    assert classical.decided == modes.count("C") and classical.standby == modes.count("P")
    # with the shield on and the policy driving at a wall: the shield needs the map half's command
    shielded = _Staged(Twist(0.0, 0.5), "navigate")
    hyb = HybridNavigator(_FixedPolicy(), shielded, config=HybridConfig(seen_frames=1, near_m=None))  # type: ignore[arg-type]
    hyb.reset((1.0, 1.0), None, np.random.default_rng(0))  # type: ignore[arg-type]
    wall = np.full(360, 3.0)
    wall[0] = 0.3  # a return straight ahead, the target far to the right
    cmd = hyb.act(NavObservation(scan=_scan(wall), pose=Pose2D(0, 0, 0), target_column=-0.9))
    assert hyb.mode == "classical:shield" and (cmd.v, cmd.w) == (0.0, 0.5)
    assert (shielded.decided, shielded.standby) == (1, 0)


def test_standing_by_drops_a_recovery_and_restarts_the_progress_check_and_the_plan() -> None:
    from hybridnav.navigation.classical import ClassicalConfig, ClassicalNavigator
    from hybridnav.planning.localization import GroundTruthPose
    from hybridnav.world.registry import load_map

    nav = ClassicalNavigator(load_map("map1"), ClassicalConfig(track_moving=False), GroundTruthPose())
    start = Pose2D(-1.0, -1.0, 0.0)
    nav.reset((1.5, 1.5), rng=np.random.default_rng(0), start=start)
    obs = NavObservation(scan=_scan(np.full(24, 3.0)), pose=start, time_s=0.0)
    nav.act(obs)
    assert nav.path is not None and nav._progress_ref is not None
    nav._recovery = [Twist(0.0, 1.0)] * 5
    nav.stand_by()
    assert nav.path is None and nav._progress_ref is None and nav._recovery == []
    pose = nav.observe(NavObservation(scan=_scan(np.full(24, 3.0)), pose=start, time_s=0.1))
    plans = nav.stats["plans"]
    nav.decide(pose)
    assert nav.stats["plans"] == plans + 1  # planned afresh from where the robot is


def test_a_failing_detector_falls_back_to_the_map(caplog: pytest.LogCaptureFixture) -> None:
    class Broken:
        def detect(self, frame: np.ndarray) -> list:  # type: ignore[type-arg]
            raise RuntimeError("camera driver died")

    classical = _Fixed(Twist(0.05, 0.0), "navigate")
    hyb = HybridNavigator(_FixedPolicy(), classical, detector=Broken(), config=HybridConfig(seen_frames=1, near_m=None))  # type: ignore[arg-type]
    frame = np.zeros((120, 160, 3), dtype=np.uint8)
    with caplog.at_level(logging.WARNING):
        for _ in range(3):
            cmd = hyb.act(NavObservation(_scan(np.full(24, 2.0)), Pose2D(0, 0, 0), target_column=0.0, frame=frame))
            assert cmd.v == pytest.approx(0.05) and not hyb.using_policy
    assert sum("detector failed" in r.message for r in caplog.records) == 1


@settings(max_examples=60, deadline=None)
@given(
    ranges=st.lists(
        st.one_of(st.floats(0.0, 10.0), st.just(math.inf), st.just(-math.inf), st.just(math.nan)),
        min_size=8,
        max_size=400,
    ),
    col=st.one_of(st.none(), st.floats(-5.0, 5.0)),
    avoid=st.booleans(),
)
def test_learned_commands_stay_within_the_robot_limits(ranges: list[float], col: float | None, avoid: bool) -> None:
    pol = NumpyPolicy.load(shipped_policy_path("map2"))
    nav = PolicyNavigator(pol, override=ObstacleOverride() if avoid else None)
    cmd = nav.act(NavObservation(scan=_scan(np.array(ranges)), pose=Pose2D(0, 0, 0), target_column=col))
    assert math.isfinite(cmd.v) and math.isfinite(cmd.w)
    assert -0.22 - 1e-9 <= cmd.v <= 0.22 + 1e-9 and abs(cmd.w) <= 2.5 + 1e-9


def test_hybrid_with_the_override_reaches_targets_on_map2() -> None:
    from hybridnav.eval.runner import evaluate
    from hybridnav.eval.spec import RunSpec

    summary, records = evaluate(
        RunSpec.create("hybrid", "map2", 6, 0, workers=1, options={"avoid": {"threshold_m": 0.25}}), progress=False
    )
    assert summary["success_rate"] >= 5 / 6
    # both halves drove: the map while the target was out of view, the policy once it was seen
    assert any(any(k.startswith("classical") for k in r.modes) for r in records)
    assert any(any(k.startswith("policy") for k in r.modes) for r in records)


def test_a_seen_but_far_target_leaves_the_map_in_charge() -> None:
    classical = _Fixed(Twist(0.1, 0.0), "navigate")
    hyb = HybridNavigator(_FixedPolicy(), classical, config=HybridConfig(seen_frames=1, near_m=0.7))  # type: ignore[arg-type]
    far = np.full(360, 2.0)
    near = far.copy()
    near[355:] = near[:6] = 0.5  # a return 0.5 m ahead, where a target at column 0 is
    obs = NavObservation(scan=_scan(far), pose=Pose2D(0, 0, 0), target_column=0.0)
    hyb.act(obs)
    assert not hyb.using_policy and hyb.target_range(obs, 0.0) == pytest.approx(2.0)
    hyb.act(NavObservation(scan=_scan(near), pose=Pose2D(0, 0, 0), target_column=0.0))
    assert hyb.using_policy
    # column +1 is the image's right edge: 30 degrees to the robot's right
    right = far.copy()
    right[330] = 0.4
    assert hyb.target_range(NavObservation(scan=_scan(right), pose=Pose2D(0, 0, 0)), 1.0) == pytest.approx(0.4)


def test_the_shield_hands_an_unsafe_policy_command_to_the_map() -> None:
    classical = _Fixed(Twist(0.0, 1.0), "navigate")
    cfg = HybridConfig(seen_frames=1, near_m=None, shield_horizon_s=1.0)
    hyb = HybridNavigator(_FixedPolicy(), classical, config=cfg)  # type: ignore[arg-type]
    clear = np.full(360, 3.0)
    wall = clear.copy()
    wall[80:100] = 0.3  # a return 0.3 m to the left (90 deg): beside the straight path, not on it
    wall[0] = 0.3  # and one straight ahead: 0.22 m/s for 1 s would hit it
    target_right = -0.9  # the target far to the right, so the return ahead is not taken for it
    cmd = hyb.act(NavObservation(scan=_scan(clear), pose=Pose2D(0, 0, 0), target_column=target_right))
    assert hyb.mode == "policy" and cmd.v > 0.2
    cmd = hyb.act(NavObservation(scan=_scan(wall), pose=Pose2D(0, 0, 0), target_column=target_right))
    assert hyb.mode == "classical:shield" and cmd.w == pytest.approx(1.0)
    # the same return, when it is the target straight ahead, is no obstacle
    cmd = hyb.act(NavObservation(scan=_scan(wall), pose=Pose2D(0, 0, 0), target_column=0.0))
    assert hyb.mode == "policy"


def test_the_shield_also_stops_the_policy_driving_into_a_moving_obstacle_that_is_coming() -> None:
    classical = _Fixed(Twist(0.0, 1.0), "navigate")
    classical.pose_estimate = Pose2D(1.0, 2.0, math.pi / 2)  # type: ignore[attr-defined]
    # a cylinder 0.45 m to the right (map frame: the robot faces +y) that crosses its path at 0.3 m/s: within
    # the shield's second the two meet
    classical.dynamic = np.array([[1.45, 2.2, -0.3, 0.0, 0.15]])  # type: ignore[attr-defined]
    cfg = HybridConfig(seen_frames=1, near_m=None, shield_horizon_s=1.0)
    hyb = HybridNavigator(_FixedPolicy(), classical, config=cfg)  # type: ignore[arg-type]
    obs = NavObservation(scan=_scan(np.full(360, 3.0)), pose=Pose2D(1.0, 2.0, math.pi / 2), target_column=-0.9)
    hyb.act(obs)
    assert hyb.mode == "classical:shield"
    # the same obstacle going away from the path: the policy drives
    classical.dynamic = np.array([[1.45, 2.2, 0.3, 0.0, 0.15]])  # type: ignore[attr-defined]
    hyb.act(obs)
    assert hyb.mode == "policy"


def test_bad_goals_and_policies_are_clear_errors(tmp_path: object) -> None:
    from hybridnav.config import ConfigError
    from hybridnav.navigation.factory import build_navigator
    from hybridnav.world.registry import load_map

    world = load_map("map2")
    nav = build_navigator("hybrid", world)
    with pytest.raises(ConfigError, match="off the map"):
        nav.reset((7.0, 0.0), world, np.random.default_rng(0))
    with pytest.raises(ConfigError, match="inside an obstacle"):
        nav.reset((1.0, 1.0), world, np.random.default_rng(0))  # a cylinder's centre
    with pytest.raises(ConfigError, match="finite"):
        nav.reset((math.nan, 0.0), world, np.random.default_rng(0))
    with pytest.raises(PolicyError, match="does not exist"):
        build_navigator("hybrid", world, options={"policy": "missing_policy.npz"})
    with pytest.raises(ConfigError, match="did you mean 'slope'"):
        build_navigator("hybrid", world, options={"slop": 0.5})
    with pytest.raises(ConfigError, match="'navigation' does not use the option"):
        build_navigator("navigation", world, options={"slope": 0.5})


@needs_extra("detect")
def test_detector_names_and_the_navigators_that_use_them() -> None:
    from hybridnav.closed_loop import observation
    from hybridnav.config import ConfigError
    from hybridnav.envs.nav import NavEnv
    from hybridnav.eval.spec import RunSpec
    from hybridnav.navigation.factory import build_navigator
    from hybridnav.perception.detectors import TargetFinder, make_detector
    from hybridnav.perception.onnx_detector import OnnxDetector
    from hybridnav.perception.threshold import ThresholdDetector

    assert isinstance(make_detector("threshold"), ThresholdDetector)
    assert isinstance(make_detector(None), ThresholdDetector)  # the default
    assert isinstance(make_detector("onnx"), OnnxDetector)
    assert make_detector("exact") is None
    with pytest.raises(ConfigError, match="did you mean 'threshold'"):
        make_detector("treshold")
    with pytest.raises(ConfigError, match="does not exist"):
        make_detector("onnx:missing.onnx")
    # a camera method renders frames unless the detector is exact; the classical one never needs them
    assert RunSpec.create("sac_bc", "map2", detector="onnx").env.frames is True
    assert RunSpec.create("sac_bc", "map2", detector="exact").env.frames is False
    assert RunSpec.create("navigation", "map2").env.frames is False
    # the policy navigator's Target comes from the detector on the frame, not from the simulator's column
    env = NavEnv(config=RunSpec.create("sac_bc", "map2", detector="onnx").env)
    _, info = env.reset(seed=0)
    x, y, _ = info["pose"]
    gx, gy = info["goal"]
    _, info = env.reset(options={"start": (x, y, math.atan2(gy - y, gx - x)), "goal": (gx, gy)})
    obs = observation(env, info)
    assert obs.frame is not None and obs.target_column is not None
    nav = build_navigator("sac_bc", env.sim.world, env.config.robot_config(), {"detector": "onnx"})
    col = nav.finder.column(obs)  # type: ignore[attr-defined]
    assert col is not None and abs(col - obs.target_column) < 0.05
    blind = TargetFinder(ThresholdDetector(min_red=256))  # sees nothing
    assert blind.column(obs) is None


class _Tracking(_Fixed):
    """A stand-in map-based navigator with a pose estimate, a goal, retargeting and a plausibility check."""

    def __init__(self, mode: str = "navigate", blocked: tuple[float, float] | None = None) -> None:
        super().__init__(Twist(0.1, 0.0), mode)
        self.pose_estimate = Pose2D(0.0, 0.0, 0.0)
        self.goal = (0.0, 0.0)
        self.retargeted: list[tuple[float, float]] = []
        self.blocked = blocked

    def reset(self, goal: tuple[float, float], world: object, rng: np.random.Generator) -> None:
        self.goal = goal

    def retarget(self, goal: tuple[float, float]) -> None:
        self.goal = goal
        self.retargeted.append(goal)

    def could_stand_at(self, xy: tuple[float, float], radius_m: float) -> bool:
        return self.blocked is None or math.dist(xy, self.blocked) > 0.3


def test_the_hybrid_aims_the_map_half_at_the_target_it_sees() -> None:
    classical = _Tracking()
    hyb = HybridNavigator(_FixedPolicy(), classical, config=HybridConfig(near_m=0.5))  # type: ignore[arg-type]
    hyb.reset((1.5, 0.4), None, np.random.default_rng(0))  # type: ignore[arg-type]
    # the camera sees the target 15 degrees to the left (column -0.5 of a 60-degree image), the LiDAR 1.2 m away
    r = np.full(360, 3.0)
    r[15] = 1.2
    obs = NavObservation(scan=_scan(r), pose=Pose2D(0, 0, 0), target_column=-0.5)
    m = hyb.measure_target(obs, -0.5)
    assert m is not None and m == pytest.approx((1.3 * math.cos(math.radians(15)), 1.3 * math.sin(math.radians(15))))
    for k in range(3):
        hyb.act(obs)
        assert len(classical.retargeted) == (1 if k == 2 else 0)  # from the third consistent measurement on
    assert classical.goal == pytest.approx(m) and hyb.target_estimate == pytest.approx(m) and not hyb.using_policy
    # far from where the map says (beyond track_gate_m), or where an obstacle stands: not the target
    for marked, blocked in (((3.5, -2.0), None), ((1.5, 0.4), m)):
        classical = _Tracking(blocked=blocked)
        hyb = HybridNavigator(_FixedPolicy(), classical, config=HybridConfig(near_m=0.5))  # type: ignore[arg-type]
        hyb.reset(marked, None, np.random.default_rng(0))  # type: ignore[arg-type]
        for _ in range(5):
            hyb.act(obs)
        assert classical.retargeted == [] and hyb.target_estimate is None


def test_at_the_maps_target_position_without_the_target_in_view_the_hybrid_looks_around() -> None:
    classical = _Tracking(mode="goal_reached")
    hyb = HybridNavigator(_FixedPolicy(), classical)  # type: ignore[arg-type]
    hyb.reset((0.0, 0.0), None, np.random.default_rng(0))  # type: ignore[arg-type]
    cmd = hyb.act(NavObservation(scan=_scan(np.full(360, 2.0)), pose=Pose2D(0, 0, 0), target_column=None))
    assert hyb.mode == "classical:search" and cmd == Twist(0.0, 1.0)
    still = HybridNavigator(_FixedPolicy(), classical, config=HybridConfig(search_turn_radps=0.0))  # type: ignore[arg-type]
    still.reset((0.0, 0.0), None, np.random.default_rng(0))  # type: ignore[arg-type]
    assert still.act(NavObservation(scan=_scan(np.full(360, 2.0)), pose=Pose2D(0, 0, 0))).w == pytest.approx(0.0)


def test_the_classical_navigator_retargets_and_knows_where_an_object_could_stand() -> None:
    from hybridnav.config import ConfigError
    from hybridnav.navigation.classical import ClassicalNavigator
    from hybridnav.world.registry import load_map

    world = load_map("map2")
    nav = ClassicalNavigator(world)
    nav.reset((1.5, -1.5), world, np.random.default_rng(0))
    nav.path = np.zeros((2, 2))
    nav.retarget((0.5, 0.5))
    assert nav.goal == (0.5, 0.5) and nav.path is None  # re-planned on the next step
    with pytest.raises(ConfigError, match="inside an obstacle"):
        nav.retarget((1.0, 1.0))
    assert nav.goal == (0.5, 0.5)
    assert nav.could_stand_at((0.0, 0.0), 0.1) and not nav.could_stand_at((1.0, 1.2), 0.1)  # beside a cylinder
    assert not nav.could_stand_at((9.0, 0.0), 0.1)
    nav.dynamic = np.array([[0.0, 0.0, 0.2, 0.0, 0.15]])  # a tracked moving obstacle at the origin
    assert not nav.could_stand_at((0.1, 0.0), 0.1) and nav.could_stand_at((0.6, 0.0), 0.1)
    # a tracked cluster that stands still may be the object itself (the map does not have it)
    nav.dynamic = np.array([[0.0, 0.0, 0.02, 0.01, 0.15]])
    assert nav.could_stand_at((0.1, 0.0), 0.1)


def test_a_target_object_seen_far_from_the_goal_does_not_take_the_robot_off_its_way() -> None:
    """The policy takes over for a target within switch_gate_m of the goal (the map's approximate target position),
    not for the target object beside the path to a goal elsewhere; without the gate, for either."""
    r = np.full(360, 3.0)
    r[355:] = r[:6] = 0.5  # the target 0.5 m ahead of the robot at the origin: at (0.6, 0) with its half depth
    obs = NavObservation(scan=_scan(r), pose=Pose2D(0, 0, 0), target_column=0.0)
    for goal, gate, drives in (((1.3, 0.5), 1.0, True), ((2.0, 1.0), 1.0, False), ((2.0, 1.0), None, True)):
        classical = _Tracking()
        hyb = HybridNavigator(_FixedPolicy(), classical, config=HybridConfig(seen_frames=2, switch_gate_m=gate))  # type: ignore[arg-type]
        hyb.reset(goal, None, np.random.default_rng(0))  # type: ignore[arg-type]
        for _ in range(3):
            hyb.act(obs)
        assert hyb.using_policy is drives, (goal, gate, hyb.mode)
    with pytest.raises(ValueError, match="switch_gate_m"):
        HybridConfig(switch_gate_m=0.0)
