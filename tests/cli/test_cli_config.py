"""Command line, configuration files, the demo."""

from __future__ import annotations

import json
import pathlib
import subprocess
import sys
import typing

import numpy as np
import pytest

from extras_skip import needs_extra
from hybridnav.cli import main
from hybridnav.config import ConfigError, from_mapping, to_dict
from hybridnav.envs.config import EnvConfig, env_config_from_yaml


def test_help_lists_the_commands(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for word in ("demo", "bench", "maps", "Map2-v0"):
        assert word in out


def test_console_script_runs() -> None:
    exe = pathlib.Path(sys.executable).parent / "hybridnav"
    r = subprocess.run([str(exe), "maps"], capture_output=True, text=True, check=True)
    assert "map1" in r.stdout and "turtlebot3_world" in r.stdout


def test_yaml_env_config_round_trips_and_rejects_typos() -> None:
    cfg = env_config_from_yaml("map: map3\nlidar: {beams: 100, noise_std_m: 0.01}\ntask: {max_steps: 300}\n")
    assert cfg.map == "map3" and cfg.lidar.beams == 100 and cfg.task.max_steps == 300
    assert from_mapping(EnvConfig, to_dict(cfg)) == cfg
    with pytest.raises(ConfigError, match="did you mean 'max_steps'"):
        env_config_from_yaml("task: {max_step: 3}\n")
    with pytest.raises(ConfigError, match="expected an integer"):
        env_config_from_yaml("lidar: {beams: 2.5}\n")
    with pytest.raises(ConfigError, match="not one of"):
        env_config_from_yaml("lidar: {no_return: nan}\n")
    with pytest.raises(ConfigError, match="fov_deg"):
        env_config_from_yaml("lidar: {fov_deg: 400}\n")


def test_demo_writes_gif_png_and_summary(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "demo.json").read_text())
    assert [r["map"] for r in summary] == ["map3", "map2"] and all(r["reached"] for r in summary)
    for r in summary:  # the hybrid navigator: both halves drove, and the shares add up
        assert any(m.startswith("classical") for m in r["modes"]) and any(m.startswith("policy") for m in r["modes"])
        assert abs(sum(r["modes"].values()) - 1.0) < 1e-9
    for name in ("demo.gif", "demo.png", "demo_map2.gif", "demo_map2.png"):
        data = (tmp_path / name).read_bytes()
        assert len(data) > 1000
    assert (tmp_path / "demo.gif").read_bytes()[:6] == b"GIF89a"
    assert (tmp_path / "demo.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "reached the target" in capsys.readouterr().out
    assert summary[0]["conditions"]["name"] == "ideal"


@needs_extra("detect")
def test_the_demo_runs_under_the_papers_conditions(tmp_path: pathlib.Path) -> None:
    assert main(["demo", "--maps", "map2", "--conditions", "paper", "--out", str(tmp_path)]) == 0
    (r,) = json.loads((tmp_path / "demo.json").read_text())
    assert r["reached"] and r["conditions"]["name"] == "paper" and r["conditions"]["detector"] == "onnx"
    assert r["conditions"]["latency"]["sense_steps"] == 1


def test_plan_command_prints_length_and_draws(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "plan.png"
    assert main(["plan", "--map", "map2", "--start", "-2", "-2", "--goal", "2", "2", "--png", str(png)]) == 0
    out = capsys.readouterr().out
    assert "length" in out and "expansions" in out and png.read_bytes()[:4] == b"\x89PNG"
    assert main(["plan", "--map", "map2", "--start", "1", "1", "--goal", "2", "2"]) == 2
    assert "lethal" in capsys.readouterr().err


def test_evaluate_through_the_command_line(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "ev" / "nav.json"
    argv = ["evaluate", "--method", "navigation", "--map", "map2", "--episodes", "2", "--workers", "1"]
    assert main([*argv, "--seed", "3", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| navigation | map2 | 2 |" in text and f"wrote {out}" in text
    summary = json.loads(out.read_text())
    assert summary["episodes"] == 2 and summary["seed"] == 3 and summary["pose_source"] == "noisy"
    episodes = json.loads(out.with_name("nav_episodes.json").read_text())
    assert [e["seed"] for e in episodes] == [3, 4] and all(e["steps"] <= 500 for e in episodes)
    assert out.with_suffix(".png").read_bytes()[:4] == b"\x89PNG"
    # --max-steps truncates every episode there
    assert main([*argv, "--max-steps", "5", "--json", str(out)]) == 0
    capsys.readouterr()
    assert [e["steps"] for e in json.loads(out.with_name("nav_episodes.json").read_text())] == [5, 5]
    # options a method does not read, unknown methods and bad limits are one-line errors
    assert main([*argv, "--slope", "0.5"]) == 2
    assert "does not use the option(s) slope" in capsys.readouterr().err
    assert main([*argv, "--detector", "onnx"]) == 2
    assert "does not look for the target with a camera" in capsys.readouterr().err
    assert main(["evaluate", "--method", "hybird", "--episodes", "1"]) == 2
    assert "did you mean 'hybrid'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as bad_steps:  # argparse's usage error names the flag
        main([*argv, "--max-steps", "0"])
    assert bad_steps.value.code == 2
    assert "argument --max-steps: must be a whole number in [1, 1000000000], got 0" in capsys.readouterr().err


def test_evaluate_help_lists_every_method(capsys: pytest.CaptureFixture[str]) -> None:
    from hybridnav.navigation.factory import METHODS

    with pytest.raises(SystemExit):
        main(["evaluate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for name in METHODS:
        assert f"{name} (" in text, name
    assert "--max-steps" in text


def test_the_hybrid_runs_on_a_map_without_a_policy_of_its_own(
    tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    import logging

    import numpy as np

    res = 0.05
    img = np.full((80, 120), 254, dtype=np.uint8)  # 6 m x 4 m, walled, with a pillar
    img[:3], img[-3:], img[:, :3], img[:, -3:] = 0, 0, 0, 0
    img[35:45, 55:65] = 0
    (tmp_path / "shop.pgm").write_bytes(b"P5\n120 80\n255\n" + img.tobytes())
    (tmp_path / "shop.yaml").write_text(f"image: shop.pgm\nresolution: {res}\norigin: [0.0, 0.0, 0.0]\n")
    argv = ["evaluate", "--method", "hybrid", "--map", str(tmp_path / "shop.yaml"), "--episodes", "2"]
    with caplog.at_level(logging.INFO, logger="hybridnav.navigation.factory"):
        assert main([*argv, "--workers", "1", "--detector", "exact"]) == 0
    assert "has no shipped policy; using the learned policy of map3" in caplog.text
    assert "| hybrid |" in capsys.readouterr().out


def test_benchmark_and_record_through_the_command_line(
    tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "t1"
    argv = ["benchmark", "--maps", "map1", "--methods", "navigation", "bc", "--episodes", "1", "--workers", "1"]
    assert main([*argv, "--max-steps", "60", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "Behavior cloning" in text and "(126)" in text  # the paper's navigation figure beside ours
    rows = json.loads((out / "results.json").read_text())
    assert [r["method"] for r in rows] == ["navigation", "bc"] and all(
        r["env"]["task"]["max_steps"] == 60 for r in rows
    )
    demos = tmp_path / "demos.npz"
    assert main(["record", "--expert", "navigator", "--episodes", "2", "--seed", "1", "--out", str(demos)]) == 0
    assert "successful episodes" in capsys.readouterr().out
    from hybridnav.learning.demos import Demonstrations

    d = Demonstrations.load(demos)
    assert len(d) > 20 and d.obs.shape[1] == 25 and np.abs(d.act).max() <= 1.0


@needs_extra("learn")
def test_train_through_the_command_line(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "bc.yaml"
    cfg.write_text("demo_episodes: 3\nbc_iterations: 50\neval_episodes: 2\ntensorboard: false\n")
    out = tmp_path / "run"
    assert main(["train", "--method", "bc", "--map", "map1", "--config", str(cfg), "--out", str(out)]) == 0
    assert "trained bc on map1 (24 beams)" in capsys.readouterr().out
    from hybridnav.policy import NumpyPolicy

    pol = NumpyPolicy.load(out / "policy.npz")
    assert pol.obs_dim == 25 and pol.meta["method"] == "bc"
    cfg.write_text("demo_episode: 3\n")
    assert main(["train", "--method", "bc", "--config", str(cfg), "--out", str(out)]) == 2
    assert "did you mean 'demo_episodes'" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["evaluate", "--episodes", "0"], "--episodes"),
        (["evaluate", "--workers", "-2"], "--workers"),
        (["train", "--steps", "-5"], "--steps"),
        (["benchmark", "--episodes", "ten"], "--episodes"),
        (["evaluate", "--latency", "-1", "0"], "--latency"),
    ],
)
def test_counts_below_their_minimum_are_one_line_usage_errors(
    argv: list[str], flag: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from hybridnav.cli import main

    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert f"argument {flag}: must be a whole number" in err


def _leaves() -> list[tuple[str, type]]:
    from hybridnav.cli import commands

    out = []
    for name, entry in commands().items():
        for sub, command in entry.items() if isinstance(entry, dict) else [("", entry)]:
            out.append((f"{name} {sub}".strip(), command.spec))
    return out


def test_every_command_has_help_and_every_numeric_flag_its_range(capsys: pytest.CaptureFixture[str]) -> None:
    """The command line comes from the specs: each command's --help renders; every int or float flag parses
    through a range check, so an out-of-range or non-finite value is a one-line usage error, never a traceback."""
    import dataclasses

    from hybridnav.cli import build_parser
    from hybridnav.cli.flags import _element, _unwrap
    from hybridnav.config import _hints

    parser = build_parser()
    numeric = 0
    for path, cls in _leaves():
        with pytest.raises(SystemExit) as e:
            main([*path.split(), "--help"])
        assert e.value.code == 0 and "usage: hybridnav " + path in capsys.readouterr().out
        for f in dataclasses.fields(cls):
            tp, _, rng = _unwrap(_hints(cls)[f.name])
            elem = typing.get_args(tp)[0] if typing.get_origin(tp) is tuple else _hints(cls)[f.name]
            etype, erng, _ = _element(elem)
            if etype in (int, float) and f.metadata.get("cli", True):
                numeric += 1
                assert (erng or rng) is not None, f"{path} --{f.name} declares no range"
    assert numeric >= 40
    assert parser.prog == "hybridnav"
    for argv, says in [
        (["evaluate", "--foxglove", "70000"], "argument --foxglove: must be a whole number in [1, 65535], got 70000"),
        (["evaluate", "--episodes", "1e400"], "argument --episodes: must be a whole number"),
        (["evaluate", "--target-error", "inf"], "argument --target-error: must be a finite number >= 0"),
        (["evaluate", "--slope", "1.5"], "argument --slope: must be a number in (0, 1], got 1.5"),
        (["ros2", "sim", "--speed", "-1"], "argument --speed: must be a number in [0.01, 100], got -1"),
        (["experiment", "slope", "--slopes", "0.5", "nan"], "argument --slopes: must be a finite number"),
        (["plan", "--start", "0", "0", "--goal", "1", "1", "--radius", "0"], "argument --radius: must be a number"),
    ]:
        with pytest.raises(SystemExit) as e:
            main(argv)
        err = capsys.readouterr().err
        assert e.value.code == 2 and says in err and "Traceback" not in err, err


def test_each_shared_flag_is_declared_once_with_one_help_text() -> None:
    """A flag many commands take (--seed, --detector, --robot, ...) has one declaration with a doc comment; the
    commands that give it another default redeclare only the default."""
    import inspect

    from hybridnav.cli import bench, detect, experiments, info, mapping, ros, run, shared, train
    from hybridnav.config import field_docs

    documented: dict[str, list[str]] = {}
    modules = (bench, detect, experiments, info, mapping, ros, run, shared, train)
    for cls in [c for m in modules for _, c in inspect.getmembers(m, inspect.isclass) if c.__module__ == m.__name__]:
        if not hasattr(cls, "__dataclass_fields__"):
            continue
        source = inspect.getsource(cls).splitlines()
        for name in inspect.get_annotations(cls):
            line = next(i for i, s in enumerate(source) if s.strip().startswith(f"{name}:"))
            if source[line - 1].strip().startswith("#:"):
                documented.setdefault(name, []).append(cls.__name__)
    shared = ["seed", "map", "maps", "robot", "any_robot", "episodes", "workers", "conditions", "target_error"]
    shared += ["max_steps", "backend", "ray_address", "foxglove", "foxglove_host", "mcap", "policy"]
    for name in shared:
        assert len(documented[name]) == 1, (name, documented[name])
    # --detector: one for the single detector, one for the benchmark's list of them (a different type)
    assert sorted(documented["detector"]) == ["BenchmarkCmd", "DetectorFlag"]
    # --latency: the conditions' knob, and the slope experiment's second case (a required pair, 2 1 by default)
    assert sorted(documented["latency"]) == ["ConditionKnobs", "SlopeCmd"]
    # and a command that redeclares a default keeps the shared help
    assert field_docs(run.DemoCmd)["seed"] == field_docs(run.EvaluateCmd)["seed"]
