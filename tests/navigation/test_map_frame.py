"""The built map as a condition: its frame, the navigator that works in it, the folders it reads, the flag."""

from __future__ import annotations

import json
import math
import pathlib

import numpy as np
import pytest

from hybridnav.conditions import make_conditions, paper_conditions, parse_map_source
from hybridnav.config import ConfigError
from hybridnav.geometry import compose_all
from hybridnav.navigation.map_frame import MapFrameNavigator
from hybridnav.types import LaserScan, NavObservation, Pose2D, Twist
from hybridnav.world.built import BuiltMap, load_built_map


def test_map_source_text_and_the_conditions_it_names() -> None:
    assert parse_map_source("truth") == ("truth", None)
    assert parse_map_source("built") == ("built", None)
    assert parse_map_source("built:/x/y") == ("built", "/x/y")
    for bad in ("", "built:", "map", "Built"):
        with pytest.raises(ConfigError, match="truth, built or built:DIR"):
            parse_map_source(bad)
    c = make_conditions(base=paper_conditions(), map_source="built")
    assert c.name == "paper+map_built" and c.map_source == "built" and c.map_dir is None
    assert make_conditions(base=paper_conditions(), map_source="truth") == paper_conditions()
    assert paper_conditions().map_source == "truth"  # paper keeps the true map by default


def test_the_built_frame_is_the_inverse_of_the_start_pose() -> None:
    rng = np.random.default_rng(0)
    start = np.array([1.3, -0.7, 2.2])
    built = BuiltMap(None, (1.3, -0.7, 2.2), "")
    poses = np.column_stack((rng.uniform(-5, 5, (20, 2)), rng.uniform(-3, 3, 20)))
    back = compose_all(start, np.array([built.to_map(*p) for p in poses]))
    np.testing.assert_allclose(back[:, :2], poses[:, :2], atol=1e-12)
    np.testing.assert_allclose(np.cos(back[:, 2] - poses[:, 2]), 1.0, atol=1e-12)


class _Recorder:
    mode = "navigate"

    def __init__(self) -> None:
        self.goals: list[tuple[float, float]] = []
        self.poses: list[Pose2D] = []
        self.stats = {"plans": 7}

    def reset(self, goal: tuple[float, float], world: object, rng: object) -> None:
        self.goals.append(goal)
        self.world = world

    def act(self, obs: NavObservation) -> Twist:
        self.poses.append(obs.pose)
        return Twist(0.1, 0.0)


def test_the_navigator_sees_poses_and_the_goal_in_the_built_frame() -> None:
    inner = _Recorder()
    built = BuiltMap("the built world", (2.0, 1.0, math.pi / 2), "")
    nav = MapFrameNavigator(inner, built)
    nav.reset((2.0, 3.0), "the true world", np.random.default_rng(0))
    assert inner.world == "the built world"
    np.testing.assert_allclose(inner.goals[0], (2.0, 0.0), atol=1e-12)  # 2 m ahead of the start
    scan = LaserScan(np.ones(4), np.linspace(-1, 1, 4), 0.1, 3.5)
    assert nav.act(NavObservation(scan=scan, pose=Pose2D(3.0, 1.0, math.pi / 2))) == Twist(0.1, 0.0)
    p = inner.poses[0]
    assert (p.x, p.y, p.theta) == pytest.approx((0.0, -1.0, 0.0), abs=1e-12)
    assert nav.mode == "navigate" and nav.stats == {"plans": 7}  # the rest is the wrapped navigator's


def _room(folder: pathlib.Path, data: np.ndarray, origin: tuple[float, float], start: list[float] | None) -> None:
    """A map_server map of ``data`` (row 0 the bottom row; 100 occupied, 0 free) and explore.json's start pose."""
    folder.mkdir(parents=True, exist_ok=True)
    img = np.where(data == 100, 0, 254).astype(np.uint8)[::-1]
    h, w = img.shape
    (folder / "map.pgm").write_bytes(f"P5\n{w} {h}\n255\n".encode() + img.tobytes())
    (folder / "map.yaml").write_text(
        f"image: map.pgm\nresolution: 0.05\norigin: [{origin[0]}, {origin[1]}, 0.0]\noccupied_thresh: 0.65\n"
        "free_thresh: 0.196\nnegate: 0\n"
    )
    if start is not None:
        (folder / "explore.json").write_text(json.dumps({"start_pose": start}))


def test_navigation_on_a_built_map_in_another_frame_reaches_the_true_targets(tmp_path: pathlib.Path) -> None:
    from hybridnav.eval.runner import evaluate
    from hybridnav.eval.spec import RunSpec

    data = np.zeros((80, 120), np.int8)  # 6 m x 4 m, walled, with a pillar
    data[:3], data[-3:], data[:, :3], data[:, -3:] = 100, 100, 100, 100
    data[35:45, 55:65] = 100
    _room(tmp_path / "world", data, (0.0, 0.0), None)
    # the same room as a robot would have built it, started at (1, 0.5) facing +y: its frame is turned 90 degrees
    sx, sy = 1.0, 0.5
    _room(tmp_path / "built", data.T[::-1], (-sy, sx - 6.0), [sx, sy, math.pi / 2])
    built = load_built_map(tmp_path / "built")
    assert built.origin_in_world == (sx, sy, pytest.approx(math.pi / 2))
    world = str(tmp_path / "world" / "map.yaml")
    results = {}
    for source in ("truth", f"built:{tmp_path / 'built'}"):
        cond = make_conditions(map_source=source)
        run = RunSpec.create("navigation", world, 4, 0, conditions=cond, workers=1)
        summary, records = evaluate(run, progress=False)
        results[source] = [r.success for r in records]
        assert summary["conditions"]["map_source"] == cond.map_source
    assert sum(results["truth"]) >= 3 and results[f"built:{tmp_path / 'built'}"] == results["truth"]
    # the same map placed by a wrong start pose: the marked targets land elsewhere and episodes fail
    _room(tmp_path / "wrong", data.T[::-1], (-sy, sx - 6.0), [sx + 0.6, sy, math.pi / 2])
    wrong = make_conditions(map_source=f"built:{tmp_path / 'wrong'}")
    run = RunSpec.create("navigation", world, 4, 0, conditions=wrong, workers=1)
    _, records = evaluate(run, progress=False)
    assert sum(r.success for r in records) < sum(results["truth"])


def test_a_folder_without_the_start_pose_is_a_config_error(tmp_path: pathlib.Path) -> None:
    data = np.zeros((20, 20), np.int8)
    _room(tmp_path / "a", data, (0.0, 0.0), None)
    with pytest.raises(ConfigError, match="needs map.yaml and explore.json"):
        load_built_map(tmp_path / "a")
    _room(tmp_path / "b", data, (0.0, 0.0), [1.0, "x"])  # type: ignore[list-item]
    with pytest.raises(ConfigError, match="no readable start_pose"):
        load_built_map(tmp_path / "b")


def test_the_map_source_flag(capsys: pytest.CaptureFixture[str], tmp_path: pathlib.Path) -> None:
    from hybridnav.cli import main

    argv = ["evaluate", "--method", "navigation", "--map", "map2", "--episodes", "1", "--workers", "1"]
    assert main([*argv, "--map-source", "atlas"]) == 2
    assert "truth, built or built:DIR" in capsys.readouterr().err
    assert main([*argv, "--map-source", f"built:{tmp_path}"]) == 2
    assert "write them with `hybridnav explore --out DIR`" in capsys.readouterr().err
