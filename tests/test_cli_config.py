"""Command line, configuration files, the demo."""

from __future__ import annotations

import json
import pathlib
import subprocess
import sys

import pytest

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


def test_plan_command_prints_length_and_draws(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "plan.png"
    assert main(["plan", "--map", "map2", "--start", "-2", "-2", "--goal", "2", "2", "--png", str(png)]) == 0
    out = capsys.readouterr().out
    assert "length" in out and "expansions" in out and png.read_bytes()[:4] == b"\x89PNG"
    assert main(["plan", "--map", "map2", "--start", "1", "1", "--goal", "2", "2"]) == 2
    assert "lethal" in capsys.readouterr().err
