"""Evaluation conditions: the target position the map-based navigators are told, as a person would mark it."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from hybridnav.closed_loop import marked_target
from hybridnav.conditions import Conditions, TargetError, paper_target_error
from hybridnav.config import ConfigError
from hybridnav.envs.config import EnvConfig
from hybridnav.envs.nav import NavEnv
from hybridnav.eval.runner import evaluate
from hybridnav.eval.spec import RunSpec


def test_the_marked_target_is_the_true_one_plus_an_error_off_the_obstacles() -> None:
    env = NavEnv(map="map2")
    true = np.array([1.0, 0.62])  # 0.47 m from a cylinder's centre: many draws would land on it
    assert np.array_equal(marked_target(env, true, None, None), true)
    assert np.array_equal(marked_target(env, true, TargetError(), np.random.default_rng(0)), true)
    err = TargetError("gaussian", 0.3)
    rng = np.random.default_rng(3)
    marks = np.array([marked_target(env, true, err, rng) for _ in range(300)])
    # the error has the configured size: 0.3 m per axis, and the marks avoid the cylinder at (1, 1)
    d = marks - true
    assert d.std(axis=0).min() > 0.24 and d.std(axis=0).max() < 0.36
    assert np.all(np.hypot(marks[:, 0] - 1.0, marks[:, 1] - 1.0) >= 0.15 + 0.05 - 1e-9)
    assert np.all(np.abs(marks) <= 2.5 - 0.075 - 0.05 + 1e-9)  # inside the walls
    disc = np.array([marked_target(env, true, TargetError("disc", 0.2), rng) for _ in range(300)])
    assert np.hypot(*(disc - true).T).max() <= 0.2 + 1e-12
    # seeded
    a = marked_target(env, true, err, np.random.default_rng(9))
    assert np.array_equal(a, marked_target(env, true, err, np.random.default_rng(9)))
    assert paper_target_error().size_m == 0.15 and paper_target_error().kind == "gaussian"
    with pytest.raises(ConfigError, match="needs size_m > 0"):
        TargetError("gaussian", 0.0)
    with pytest.raises(ConfigError, match="finite"):
        TargetError("gaussian", math.nan)


def test_a_wrong_map_position_costs_the_map_based_navigator_but_success_is_the_true_target() -> None:
    far = Conditions("far", TargetError("disc", 0.6))
    ideal, recs0 = evaluate(RunSpec.create("navigation", "map2", 6, 40, workers=1), progress=False)
    worse, recs = evaluate(RunSpec.create("navigation", "map2", 6, 40, workers=1, conditions=far), progress=False)
    assert worse["conditions"]["target_error"]["size_m"] == 0.6 and ideal["conditions"]["name"] == "ideal"
    for r0, r in zip(recs0, recs, strict=True):
        assert r0.goal == r.goal and r0.marked_goal == r0.goal  # the same episodes; ideal marks the true target
        assert 0 < math.dist(r.marked_goal, r.goal) <= 0.6 + 1e-9
    assert worse["success_rate"] < ideal["success_rate"] == 1.0
    # an episode that ends at a marked position far from the target is not a success: it times out there
    off = [r for r in recs if math.dist(r.marked_goal, r.goal) > 0.45]
    assert off and not any(r.success for r in off)


def test_the_target_error_experiment_writes_its_table_and_resumes(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    import json

    from hybridnav.cli import main

    out = tmp_path / "te"
    argv = ["experiment", "target-error", "--maps", "map2", "--errors", "0", "0.4", "--methods", "navigation"]
    argv += ["--episodes", "3", "--workers", "1", "--out", str(out)]
    assert main(argv) == 0
    assert "## map2" in capsys.readouterr().out
    rows = json.loads((out / "results.json").read_text())
    assert [(r["method"], r["target_error_m"]) for r in rows] == [("navigation", 0.0), ("navigation", 0.4)]
    assert rows[0]["success_rate"] >= rows[1]["success_rate"] and rows[0]["episodes"] == 3
    assert (out / "map2.png").read_bytes()[:4] == b"\x89PNG" and (out / "results.csv").exists()
    cell = out / "cells" / "map2_navigation_0.4.json"
    stamp = cell.stat().st_mtime_ns
    assert main(argv) == 0  # a finished cell is read back, not run again
    assert cell.stat().st_mtime_ns == stamp
    bad = ["experiment", "target-error", "--maps", "map2", "--errors", "-1", "--episodes", "1", "--out", str(out)]
    with pytest.raises(SystemExit) as e:  # the flag's own range: argparse's one-line usage error
        main(bad)
    assert e.value.code == 2 and "argument --errors: must be a number >= 0, got -1" in capsys.readouterr().err


def test_latency_delays_what_the_navigator_sees_and_when_its_commands_act() -> None:
    from hybridnav.closed_loop import DelayLine
    from hybridnav.conditions import Latency
    from hybridnav.types import LaserScan, NavObservation, Pose2D, Twist

    scan = LaserScan(np.full(4, 1.0), np.arange(4) * np.pi / 2, 0.1, 3.5)
    d = DelayLine(Latency(sense_steps=2, act_steps=1), np.random.default_rng(0))
    seen, applied = [], []
    for t in range(6):
        obs = NavObservation(scan=scan, pose=Pose2D(float(t), 0.0), time_s=0.1 * t)
        seen.append(d.sensed(obs).time_s)
        applied.append(d.actuated(Twist(0.01 * (t + 1), 0.0)).v)
    assert seen == pytest.approx([0.0, 0.0, 0.0, 0.1, 0.2, 0.3])  # two periods late (the first one until then)
    assert applied == pytest.approx([0.0, 0.01, 0.02, 0.03, 0.04, 0.05])  # one period late, zero at first
    jit = DelayLine(Latency(sense_steps=0, jitter_prob=1.0), np.random.default_rng(0))
    lags = [jit.sensed(NavObservation(scan=scan, pose=Pose2D(0, 0), time_s=0.1 * t)).time_s for t in range(3)]
    assert lags == pytest.approx([0.0, 0.0, 0.1])
    with pytest.raises(ConfigError, match="jitter_prob"):
        Latency(jitter_prob=2.0)
    # in an evaluation: recorded, and it costs the classical navigator time on the same episodes
    slow = Conditions("late", latency=Latency(sense_steps=2, act_steps=1))
    fast, recs0 = evaluate(RunSpec.create("navigation", "map2", 4, 3, workers=1), progress=False)
    late, recs = evaluate(RunSpec.create("navigation", "map2", 4, 3, workers=1, conditions=slow), progress=False)
    assert late["conditions"]["latency"] == {"sense_steps": 2, "act_steps": 1, "jitter_prob": 0.0}
    assert [r.steps for r in recs] != [r.steps for r in recs0]


def test_the_slope_experiment_measures_oscillation(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    import json

    from hybridnav.cli import main
    from hybridnav.eval.runner import oscillation

    # the measure itself: w alternating +-1 rad/s over 2 m changes sign 5 times (2.5 per m), |dw| = 2 each period
    o = oscillation(np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0]), 2.0)
    assert o == {"w_sign_changes_per_m": 2.5, "mean_abs_dw_radps": 2.0}
    assert oscillation(np.array([0.5, 0.5, 0.01, 0.5]), 1.0)["w_sign_changes_per_m"] == 0.0  # dead band
    out = tmp_path / "slope"
    argv = ["experiment", "slope", "--slopes", "1", "0.25", "--episodes", "2", "--workers", "1", "--detector"]
    assert main([*argv, "exact", "--out", str(out)]) == 0
    assert "Tanh slope against oscillation" in capsys.readouterr().out
    rows = json.loads((out / "results.json").read_text())
    assert [(r["latency"][:4], r["slope"]) for r in rows] == [
        ("none", 1.0),
        ("none", 0.25),
        ("2+1 ", 1.0),
        ("2+1 ", 0.25),
    ]
    # a smaller slope turns more gently: the mean change of w per period falls
    assert rows[1]["mean_abs_dw_radps"] < rows[0]["mean_abs_dw_radps"]
    for name in ("trajectories.png", "trajectories_latency.png", "oscillation.png", "results.csv", "summary.md"):
        assert (out / name).stat().st_size > 0, name
    with pytest.raises(SystemExit) as e:
        main([*argv, "exact", "--slopes", "1.5", "--out", str(out)])
    assert e.value.code == 2 and "--slopes: must be a number in (0, 1], got 1.5" in capsys.readouterr().err


def test_named_conditions_and_the_knobs_that_change_them() -> None:
    from hybridnav.conditions import IDEAL, TB3_ACCELERATION, make_conditions, named_conditions
    from hybridnav.eval.spec import RunSpec

    paper = named_conditions("paper")
    assert paper.pose == "amcl" and paper.detector == "onnx" and paper.acceleration == TB3_ACCELERATION
    assert paper.target_error == paper_target_error() and paper.latency.act_steps == 1
    assert named_conditions("ideal") is IDEAL
    with pytest.raises(ConfigError, match="did you mean 'paper'"):
        named_conditions("papr")
    assert make_conditions() is IDEAL and make_conditions(0.0, (0, 0)) is IDEAL
    c = make_conditions(0.3, None, paper)
    assert c.name == "paper+target_error_0.3m" and c.target_error.size_m == 0.3 and c.pose == "amcl"
    assert make_conditions(None, (2, 1)).name == "latency_2+1"
    # a method gets the parts it reads: the pose source and the detector, and every env the base's limits
    run = RunSpec.create("navigation", "map2", conditions=paper)
    assert run.options.pose == "amcl" and run.options.detector == "threshold"
    body = EnvConfig().robot
    assert run.env.robot == replace(body, acc_lim_v_mps2=2.5, acc_lim_w_radps2=3.2)
    run = RunSpec.create("sac_bc", "map2", conditions=paper, env={"robot": {"radius_m": 0.2}})
    assert run.options.pose == "noisy" and run.options.detector == "onnx"
    assert run.env.robot == replace(body, acc_lim_v_mps2=2.5, acc_lim_w_radps2=3.2, radius_m=0.2)
    with pytest.raises(ConfigError, match="may not set the map"):
        RunSpec.create("sac_bc", "map2", env={"map": "map3"})
    with pytest.raises(ConfigError, match="acceleration"):
        Conditions(acceleration=(0.0, 1.0))


def test_evaluate_under_paper_conditions_records_them(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    import json

    from hybridnav.cli import main

    out = tmp_path / "nav.json"
    argv = ["evaluate", "--method", "navigation", "--map", "map2", "--episodes", "2", "--workers", "1"]
    assert main([*argv, "--conditions", "paper", "--json", str(out)]) == 0
    s = json.loads(out.read_text())
    assert s["conditions"]["name"] == "paper" and s["options"]["pose"] == "amcl"
    assert s["localization"]["name"] == "amcl" and s["env"]["robot"]["acc_lim_v_mps2"] == 2.5
    assert s["conditions"]["latency"] == {"sense_steps": 1, "act_steps": 1, "jitter_prob": 0.2}
    # an explicit flag changes one part and the name says so
    assert main([*argv, "--conditions", "paper", "--pose", "noisy", "--json", str(out)]) == 0
    s = json.loads(out.read_text())
    assert s["options"]["pose"] == "noisy" and s["conditions"]["name"] == "paper+pose_noisy"
    with pytest.raises(SystemExit):
        main([*argv, "--conditions", "real"])
    assert "invalid choice: 'real'" in capsys.readouterr().err


def test_the_benchmark_table_names_its_conditions(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import json

    from hybridnav.conditions import named_conditions
    from hybridnav.experiments.table1 import benchmark

    cond = named_conditions("paper")
    from dataclasses import replace

    sums = benchmark(
        tmp_path, ["map1"], ["navigation"], 2, workers=1, progress=False, conditions=replace(cond, detector="exact")
    )
    assert sums[0]["conditions"]["name"] == "paper" and sums[0]["options"]["pose"] == "amcl"
    md = (tmp_path / "table1.md").read_text()
    assert "Conditions: `paper` (target position gaussian 0.15 m, pose amcl" in md
    assert json.loads((tmp_path / "results.json").read_text())[0]["conditions"]["acceleration"] == [2.5, 3.2]


def test_a_run_spec_resolves_each_setting_once_and_names_the_ones_that_disagree() -> None:
    from hybridnav.conditions import named_conditions
    from hybridnav.eval.spec import RunSpec

    paper = named_conditions("paper")
    # the pose given beats the conditions', which beat the options'; the conditions record the one used
    run = RunSpec.create("navigation", "map2", conditions=paper, pose="ground_truth")
    assert run.options.pose == "ground_truth" and run.conditions.pose == "ground_truth"
    assert RunSpec.create("navigation", "map2", options={"pose": "odometry"}).options.pose == "odometry"
    assert RunSpec.create("navigation", "map2", options={"pose": "odometry"}, conditions=paper).options.pose == "amcl"
    with pytest.raises(ConfigError, match="pose 'amcl' and the options' pose 'odometry' disagree"):
        RunSpec.create("navigation", "map2", options={"pose": "odometry"}, pose="amcl")
    with pytest.raises(ConfigError, match="--pose: method 'sac_bc' does not use a pose estimate"):
        RunSpec.create("sac_bc", "map2", pose="amcl")
    with pytest.raises(ConfigError, match="--detector: method 'navigation' does not look"):
        RunSpec.create("navigation", "map2", detector="onnx")
    with pytest.raises(ConfigError, match="--any-robot: method 'navigation' drives no policy"):
        RunSpec.create("navigation", "map2", any_robot=True)
    # a robot profile does not take the conditions' acceleration limits away (paper applies them to every robot)
    limo = RunSpec.create("navigation", "map2", robot="limo", conditions=paper)
    assert limo.env.robot.name == "limo" and limo.env.robot.acc_lim_v_mps2 == 2.5
    assert limo.env.robot.acc_lim_w_radps2 == 3.2 and limo.env.lidar.beams == 360
    assert RunSpec.create("navigation", "map2", robot="limo").env.robot.acc_lim_v_mps2 == 0.0
    # the method's needs: its beams, and camera frames for a detector; the map's step limit unless one is given
    assert RunSpec.create("sac_bc", "map2", detector="onnx").env.frames is True
    assert RunSpec.create("sac_bc", "map2", detector="exact").env.frames is False
    assert RunSpec.create("navigation", "map2").env.task == replace(EnvConfig().task, max_steps=500)
    assert RunSpec.create("navigation", "map2", max_steps=7).env.task == replace(EnvConfig().task, max_steps=7)
