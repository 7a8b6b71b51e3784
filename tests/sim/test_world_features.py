"""World features beyond the paper's maps: polygons, waypoint and random-walk obstacles, limits, detector."""

from __future__ import annotations

import math
import pathlib

import numpy as np
import pytest

from hybridnav.envs.nav import NavEnv
from hybridnav.perception import ThresholdDetector

WORLD = """
name: custom
bounds: [0, 0, 6, 4]
lines:
  - {vertices: [[0, 0], [6, 0], [6, 4], [0, 4]], closed: true}
polygons:
  - {vertices: [[2.5, 1.5], [3.5, 1.5], [3.0, 2.5]]}
moving:
  - shape: box
    size: [0.3, 0.2]
    motion: {type: waypoints, waypoints: [[1, 1], [5, 1]], speed_mps: 0.5}
  - shape: circle
    radius: 0.2
    motion: {type: random_walk, speed_mps: 0.3, region: [0, 0, 6, 4]}
"""


@pytest.fixture()
def world_path(tmp_path: pathlib.Path) -> pathlib.Path:
    p = tmp_path / "custom.yaml"
    p.write_text(WORLD)
    return p


def test_custom_yaml_world_with_polygon_and_moving_obstacles(world_path: pathlib.Path) -> None:
    env = NavEnv(map=str(world_path), task={"min_goal_distance_m": 0.5})
    env.reset(seed=0, options={"start": (1.0, 3.0, -math.pi / 2), "goal": (5.0, 3.0)})
    with pytest.raises(ValueError, match="inside or touching"):
        env.reset(options={"start": (3.0, 1.8, 0.0)})  # inside the triangle
    # the waypoint box shuttles along y = 1 at 0.5 m/s: 4 m out, 4 m back
    sim = env.sim
    env.reset(seed=0, options={"start": (1.0, 3.0, 0.0), "goal": (5.0, 3.0)})
    x0 = sim.obst[0, 0].copy()
    assert x0[:2] == pytest.approx([1.0, 1.0])
    for _ in range(20):  # 2 s
        env.step(np.zeros(2, dtype=np.float32))
    assert sim.obst[0, 0, :2] == pytest.approx([2.0, 1.0])
    for _ in range(100):  # 12 s: 6 m along the loop -> 2 m back from (5, 1)
        env.step(np.zeros(2, dtype=np.float32))
    assert sim.obst[0, 0, :2] == pytest.approx([3.0, 1.0])
    # the random walker stays in its region, moving at its speed
    w = sim.obst[0, 1]
    assert 0.2 <= w[0] <= 5.8 and 0.2 <= w[1] <= 3.8


def test_every_moving_obstacle_wanders_on_request() -> None:
    env = NavEnv(map="map3", obstacle_motion="wander", task={"max_steps": 100})
    env.reset(seed=1)
    a = env.sim.obst[0].copy()
    for _ in range(50):
        env.step(np.zeros(2, dtype=np.float32))
    b = env.sim.obst[0]
    moved = np.hypot(*(b[:, :2] - a[:, :2]).T)
    assert np.all(moved > 0.05)
    # not the orbit: the set no longer keeps its square shape about the centre
    assert np.ptp(np.hypot(b[:, 0], b[:, 1])) > 1e-3


def test_acceleration_limits_ramp_the_velocity() -> None:
    env = NavEnv(map="map1", robot={"acc_lim_v_mps2": 0.5, "acc_lim_w_radps2": 3.2})
    env.reset(seed=0, options={"start": (0.0, 0.0, 0.0), "goal": (-2.0, -2.0)})
    vs = []
    for _ in range(6):
        _, _, _, _, info = env.step(np.array([1.0, 1.0], dtype=np.float32))
        vs.append(tuple(info["velocity"]))
    assert [v for v, _ in vs] == pytest.approx([0.05, 0.10, 0.15, 0.20, 0.22, 0.22])
    assert [w for _, w in vs] == pytest.approx([0.32, 0.64, 0.96, 1.28, 1.60, 1.92])


def test_threshold_detector_follows_eq2_and_rejects_bad_frames() -> None:
    frame = np.full((120, 160, 3), 90, dtype=np.uint8)
    frame[40:60, 30:51] = (200, 20, 20)
    det = ThresholdDetector().detect(frame)
    assert len(det) == 1 and (det[0].left, det[0].top, det[0].right, det[0].bottom) == (30, 40, 50, 59)
    assert det[0].center_column == 40.0
    assert ThresholdDetector().detect(np.full((120, 160, 3), 90, dtype=np.uint8)) == []
    assert ThresholdDetector(min_pixels=500).detect(frame) == []
    with pytest.raises(ValueError, match="shape"):
        ThresholdDetector().detect(np.zeros((120, 160), dtype=np.uint8))
    with pytest.raises(ValueError, match="uint8"):
        ThresholdDetector().detect(np.zeros((120, 160, 3), dtype=np.float32))
    with pytest.raises(ValueError, match="shape"):
        ThresholdDetector().detect(np.zeros((0, 160, 3), dtype=np.uint8))


def test_detector_on_simulated_frames_matches_the_env() -> None:
    env = NavEnv(map="map2")
    obs, info = env.reset(seed=3, options={"start": (-1.5, -1.8, math.atan2(1.8, 1.5)), "goal": (0.2, 0.0)})
    det = ThresholdDetector().detect(env.camera_frame())
    assert len(det) == 1
    assert (det[0].left, det[0].top, det[0].right, det[0].bottom) == tuple(info["target_bbox"])
    assert det[0].normalized_center(160) == pytest.approx(float(obs[0]))


def test_trophy_target_renders_and_is_located() -> None:
    env = NavEnv(map="map1", target={"kind": "trophy"})
    _, info = env.reset(seed=0, options={"start": (-1.0, 0.0, 0.0), "goal": (0.5, 0.0)})
    assert info["target_visible"] and info["target_column"] == pytest.approx(79.5, abs=1.0)
    frame = env.camera_frame()
    left, t, r, b = info["target_bbox"]
    gold = (frame[..., 0] > 60) & (frame[..., 2] < 0.5 * frame[..., 0]) & (frame[..., 1] > 0.6 * frame[..., 0])
    rows, cols = np.nonzero(gold)
    assert (cols.min(), rows.min(), cols.max(), rows.max()) == (left, t, r, b)
    # the cup is wider than the stem
    assert gold[t + 2].sum() > 2 * gold[(t + b) // 2 + 3].sum()
