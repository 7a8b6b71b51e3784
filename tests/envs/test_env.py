"""Gymnasium environments: API checks, determinism, vector == singles, rewards, collisions, camera."""

from __future__ import annotations

import math
import pathlib
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from extras_skip import needs_extra
from hybridnav.config import ConfigError
from hybridnav.envs import ENV_IDS
from hybridnav.envs.nav import NavEnv, NavVectorEnv


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_gymnasium_check_env_passes_without_warnings(env_id: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(env_id, render_mode="rgb_array")
        check_env(env.unwrapped, skip_render_check=False)


@pytest.mark.parametrize("env_id", ["hybridnav/Map2-v0", "hybridnav/Map3-v0"])
@needs_extra("sb3")
def test_sb3_check_env_passes(env_id: str) -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check(gym.make(env_id).unwrapped, warn=True)


def rollout(env: NavEnv, seed: int, steps: int, act_seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(act_seed)
    obs, _ = env.reset(seed=seed)
    out_obs, out_rew = [obs], []
    for _ in range(steps):
        obs, r, te, tr, _ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        out_obs.append(obs)
        out_rew.append(r)
        if te or tr:
            obs, _ = env.reset()
            out_obs.append(obs)
    return np.array(out_obs), np.array(out_rew)


def test_same_seed_same_trajectory() -> None:
    kw = {"map": "map3", "lidar": {"noise_std_m": 0.02}, "obstacle_motion": "wander"}
    a = rollout(NavEnv(**kw), seed=5, steps=300)
    b = rollout(NavEnv(**kw), seed=5, steps=300)
    c = rollout(NavEnv(**kw), seed=6, steps=300)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[0][:10], c[0][:10])


@pytest.mark.parametrize(
    "kw",
    [
        {"map": "map3", "lidar": {"noise_std_m": 0.03, "dropout_prob": 0.05}},
        {"map": "map3", "obstacle_motion": "wander", "task": {"max_steps": 40}},
        {"map": "irsim_world"},
        {"map": "turtlebot3_world", "task": {"max_steps": 30}, "frames": True},
    ],
)
def test_vector_env_equals_single_envs_with_the_same_seeds(kw: dict) -> None:
    n, steps, seed = 5, 120, 11
    rng = np.random.default_rng(3)
    actions = rng.uniform(-1, 1, size=(steps, n, 2))
    venv = NavVectorEnv(n, **kw)
    vobs, _ = venv.reset(seed=seed)
    singles = [NavEnv(**kw) for _ in range(n)]
    sobs = [e.reset(seed=seed + i)[0] for i, e in enumerate(singles)]
    assert np.array_equal(vobs, np.array(sobs))
    ended = 0
    for t in range(steps):
        vobs, vrew, vte, vtr, vinfo = venv.step(actions[t])
        for i, e in enumerate(singles):
            o, r, te, tr, info = e.step(actions[t, i])
            assert r == vrew[i] and te == vte[i] and tr == vtr[i]
            np.testing.assert_array_equal(info["pose"], vinfo["pose"][i])
            if te or tr:
                ended += 1
                np.testing.assert_array_equal(o, vinfo["final_obs"][i])
                o, _ = e.reset()
            np.testing.assert_array_equal(o, vobs[i])
    assert ended > 0  # autoreset was exercised


def test_observation_layout_is_eq3_by_default_and_options_append() -> None:
    env = NavEnv(map="map2", lidar={"beams": 50})
    obs, info = env.reset(seed=0)
    assert obs.shape == (51,) and obs.dtype == np.float32
    scans = env.sim.scans[0]
    expect = np.where(np.isfinite(scans), scans, 3.5) / 3.5
    np.testing.assert_allclose(obs[1:], expect, rtol=1e-6)
    assert not info["target_visible"] and obs[0] == 2.0  # seed 0 starts with the target out of view
    env2 = NavEnv(map="map2", observation={"target_flag": True, "goal": True, "last_action": True})
    obs2, info2 = env2.reset(seed=0)
    assert obs2.shape == (1 + 24 + 1 + 2 + 2,)
    assert env2.observation_space.contains(obs2)
    d, bearing = obs2[26], obs2[27]
    x, y, th = info2["pose"]
    gx, gy = info2["goal"]
    assert d == pytest.approx(math.hypot(gx - x, gy - y) / math.hypot(5, 5), rel=1e-5)
    ang = math.atan2(gy - y, gx - x) - th
    assert bearing == pytest.approx(math.atan2(math.sin(ang), math.cos(ang)) / math.pi, abs=1e-6)


def test_reward_terms_follow_the_paper() -> None:
    env = NavEnv(map="map2")
    env.reset(seed=0, options={"start": (-1.5, 0.0, 0.3), "goal": (1.5, 0.2)})
    _, r, te, tr, info = env.step(np.array([1.0, 0.4], dtype=np.float32))
    x, y, th = info["pose"]
    v, w = 0.22, 0.4 * 2.5
    assert tuple(info["velocity"]) == pytest.approx((v, w))
    d = math.hypot(1.5 - x, 0.2 - y)
    rc = env.sim.reward_config
    assert info["r_dis"] == pytest.approx(rc.w_distance / (d + rc.lambda_m))  # Eq. 4
    err = math.atan2(0.2 - y, 1.5 - x) - th
    assert info["r_angle"] == pytest.approx(-rc.w_angle * abs(math.atan2(math.sin(err), math.cos(err))))  # Eq. 5
    assert info["r_action"] == pytest.approx(rc.w_action * (v - abs(w)))  # Eq. 6
    scan_pen = -rc.w_scan if info["min_range"] < rc.scan_threshold_m else 0.0
    assert info["r_scan"] == scan_pen
    assert r == pytest.approx(info["r_dis"] + info["r_angle"] + info["r_action"] + info["r_scan"])
    assert not te and not tr
    # map 1 uses no scan term (the paper's scheme)
    assert NavEnv(map="map1").sim.reward_config.w_scan == 0.0


def test_driving_into_a_wall_collides_at_the_right_step() -> None:
    env = NavEnv(map="map1", target={"kind": "box"})
    env.reset(seed=0, options={"start": (1.5, 0.0, 0.0), "goal": (-1.5, -1.5)})
    # inner wall face at x = 2.35; the 0.105 m robot touches it once x > 2.245, at 0.022 m per step
    expected = math.floor((2.245 - 1.5) / 0.022) + 1
    for k in range(1, 200):
        _, r, te, tr, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
        if te:
            break
    assert info["collision"] and not info["success"]
    assert k == expected
    assert info["r_terminal"] == -env.sim.reward_config.collision_penalty
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2, dtype=np.float32))


def test_moving_obstacle_hits_a_standing_robot() -> None:
    env = NavEnv(map="map3", task={"max_steps": 600})
    # stand on the orbit (radius sqrt 2) a quarter turn ahead of the cylinder that starts at (1, 1)
    env.reset(seed=0, options={"start": (-1.0, 1.0 + 0.3, 0.0), "goal": (0.0, -0.3)})
    for _ in range(600):
        _, _, te, tr, info = env.step(np.array([0.0, 0.0], dtype=np.float32))
        if te or tr:
            break
    assert info["collision"]
    assert info["time_s"] < 10.0


def test_reaching_the_target_succeeds() -> None:
    env = NavEnv(map="map1")
    env.reset(seed=0, options={"start": (0.0, 0.0, 0.0), "goal": (1.0, 0.0)})
    for _ in range(100):
        _, r, te, tr, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
        if te:
            break
    assert info["success"] and not info["collision"]
    assert info["goal_distance"] <= 0.3
    assert info["r_terminal"] == env.sim.reward_config.reach_bonus


def test_bad_input_is_a_clear_error() -> None:
    env = NavEnv(map="map2")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not finite"):
        env.step(np.array([np.nan, 0.0], dtype=np.float32))
    with pytest.raises(ValueError, match="inside or touching an obstacle"):
        env.reset(options={"start": (1.0, 1.0, 0.0)})  # a cylinder of map 2
    with pytest.raises(ValueError, match="goal .* is not free"):
        env.reset(options={"goal": (0.0, 2.42)})  # in the wall
    with pytest.raises(ConfigError, match="did you mean 'beams'"):
        NavEnv(map="map2", lidar={"beam": 24})
    with pytest.raises(ConfigError, match="did you mean 'lidar'"):
        NavEnv(map="map2", lidra={"beams": 24})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"strat": (0, 0, 0)})


def test_lidar_noise_and_no_return_conventions() -> None:
    clean = NavEnv(map="map2", lidar={"beams": 360})
    noisy = NavEnv(map="map2", lidar={"beams": 360, "noise_std_m": 0.05})
    clean.reset(seed=1)
    noisy.reset(seed=1)
    a, b = clean.sim.scans[0], noisy.sim.scans[0]
    both = np.isfinite(a) & np.isfinite(b)
    assert both.sum() > 200
    assert np.std(b[both] - a[both]) == pytest.approx(0.05, rel=0.15)
    zero = NavEnv(map="map2", lidar={"beams": 360, "max_range_m": 1.0, "no_return": "zero"})
    obs, _ = zero.reset(seed=1)
    r = zero.sim.scans[0]
    assert np.all(np.isfinite(r)) and np.any(r == 0.0)
    assert np.all((r == 0.0) | ((r >= 0.12) & (r <= 1.0)))


def visible_case() -> NavEnv:
    env = NavEnv(map="map2", frames=True, render_mode="rgb_array")
    env.reset(seed=3, options={"start": (-1.5, -1.8, math.atan2(1.8, 1.5)), "goal": (0.2, 0.0)})
    return env


def test_camera_frame_binarization_equals_the_ray_cast_target() -> None:
    rng = np.random.default_rng(0)
    env = NavEnv(map="map2", frames=True)
    fast = NavEnv(map="map2", frames=False)
    seen = 0
    for k in range(60):
        start = (float(rng.uniform(-2, 2)), float(rng.uniform(-2, 2)), float(rng.uniform(-math.pi, math.pi)))
        goal = (float(rng.uniform(-2, 2)), float(rng.uniform(-2, 2)))
        try:
            obs, info = env.reset(seed=k, options={"start": start, "goal": goal})
            obs2, info2 = fast.reset(seed=k, options={"start": start, "goal": goal})
        except ValueError:
            continue
        frame = info["frame"]
        red = (frame[..., 0] >= 50) & (frame[..., 0] >= 2 * frame[..., 1].astype(int))
        red &= frame[..., 0] >= 2 * frame[..., 2].astype(int)
        rows, cols = np.nonzero(red)
        if len(cols):
            seen += 1
            assert tuple(info["target_bbox"]) == (cols.min(), rows.min(), cols.max(), rows.max())
        else:
            assert info["target_bbox"][0] == -1
        assert obs[0] == obs2[0]  # Eq. 2 from the frame == from the ray casts
        np.testing.assert_array_equal(info["target_bbox"], info2["target_bbox"])
    assert seen >= 5


def test_camera_geometry_of_a_target_straight_ahead() -> None:
    env = NavEnv(map="map1", camera={"width": 161, "height": 121, "hfov_deg": 60.0})
    d = 1.5
    _, info = env.reset(seed=0, options={"start": (-1.0, 0.0, 0.0), "goal": (-1.0 + d, 0.0)})
    left, top, right, bottom = info["target_bbox"]
    assert info["target_column"] == pytest.approx(80.0)  # centre column of an odd-width image
    f = 80.5 / math.tan(math.radians(30))
    near = d - 0.1  # the box's front face
    assert right - left + 1 == pytest.approx(f * 0.2 / near, abs=2)
    # rows: floor contact below the horizon, top 0.3 - 0.12 m above the camera
    assert bottom == pytest.approx(60.5 + f * 0.12 / near, abs=1.5)
    assert top == pytest.approx(60.5 - f * 0.18 / near, abs=1.5)


def test_target_hidden_behind_an_obstacle_is_not_visible() -> None:
    env = NavEnv(map="map2")
    # cylinder at (1, 1) stands between the robot and the target
    _, info = env.reset(seed=0, options={"start": (0.0, 0.0, math.pi / 4), "goal": (1.6, 1.6)})
    assert not info["target_visible"] and info["target_column"] == -1.0
    obs, info = env.reset(seed=0, options={"start": (0.0, 0.0, math.pi / 4), "goal": (0.7, 0.7)})
    assert info["target_visible"] and abs(obs[0]) < 0.05


def test_render_returns_a_top_down_view_with_camera_inset() -> None:
    env = visible_case()
    img = env.render()
    assert img is not None and img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
    assert img.shape[1] > img.shape[0]  # the camera inset sits to the right
    cam = env.camera_frame()
    assert cam.shape == (120, 160, 3)
    assert np.any((cam[..., 0] > 150) & (cam[..., 1] < 60))  # the red box is in the frame


def test_gym_make_vec_uses_the_native_vector_env() -> None:
    venv = gym.make_vec("hybridnav/Map2-v0", num_envs=8, vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (8, 25)
    assert isinstance(venv.unwrapped, NavVectorEnv)
    obs, r, te, tr, info = venv.step(venv.action_space.sample())
    assert r.shape == (8,) and info["pose"].shape == (8, 3)


@needs_extra("sb3")
def test_sb3_vec_env_adapter() -> None:
    from hybridnav.envs.sb3 import SB3VecEnv

    venv = SB3VecEnv(4, map="map1", task={"max_steps": 20})
    venv.seed(0)
    obs = venv.reset()
    assert obs.shape == (4, 25)
    ended = 0
    for _ in range(25):
        obs, rew, dones, infos = venv.step(np.random.default_rng(0).uniform(-1, 1, (4, 2)))
        for i in np.flatnonzero(dones):
            ended += 1
            assert infos[i]["terminal_observation"].shape == (25,)
            assert "TimeLimit.truncated" in infos[i]
    assert ended >= 4
    assert rew.dtype == np.float32


@needs_extra("sb3")
def test_sb3_can_learn_on_the_vector_env_for_a_few_steps() -> None:
    import torch
    from stable_baselines3 import SAC

    from hybridnav.envs.sb3 import SB3VecEnv

    venv = SB3VecEnv(4, map="map1")
    model = SAC("MlpPolicy", venv, learning_starts=50, batch_size=32, seed=0, policy_kwargs={"net_arch": [32, 32]})
    before = [p.detach().clone() for p in model.actor.parameters()]
    model.learn(total_timesteps=200)
    # 50 vector steps of 4 envs went into the buffer, with finite rewards and observations in the space
    assert model.num_timesteps == 200 and model.replay_buffer.size() == 50
    rb = model.replay_buffer
    assert np.isfinite(rb.rewards[:50]).all() and (np.abs(rb.actions[:50]) <= 1.0).all()
    assert venv.observation_space.contains(rb.observations[0, 0].astype(np.float32))
    # and SAC took gradient steps that changed the actor
    assert model._n_updates > 0
    assert any(not torch.equal(a, b.detach()) for a, b in zip(before, model.actor.parameters(), strict=True))


def _room_map(tmp_path: pathlib.Path, w_m: float = 8.0, h_m: float = 3.0) -> str:
    """A ROS map_server map of an empty walled room (0.05 m cells), with no env_defaults of its own."""
    res = 0.05
    h, w = round(h_m / res), round(w_m / res)
    img = np.full((h, w), 254, dtype=np.uint8)
    img[:3], img[-3:], img[:, :3], img[:, -3:] = 0, 0, 0, 0
    (tmp_path / "room.pgm").write_bytes(f"P5\n{w} {h}\n255\n".encode() + img.tobytes())
    (tmp_path / "room.yaml").write_text("image: room.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n")
    return str(tmp_path / "room.yaml")


def test_the_step_limit_follows_the_shortest_path_unless_the_map_sets_one(tmp_path: pathlib.Path) -> None:
    from hybridnav.planning.shortest import ShortestPaths

    env = NavEnv(map=_room_map(tmp_path), lidar={"beams": 24})
    assert env.config.task.max_steps is None
    paths = ShortestPaths(env.sim.world, env.config.robot.radius_m)
    for seed in range(4):
        _, info = env.reset(seed=seed)
        # an empty room: the shortest path is the straight line to the reach circle
        length = paths.to_reach(info["pose"], info["goal"], 0.3)
        straight = math.hypot(*(info["goal"] - info["pose"][:2])) - 0.3
        assert length == pytest.approx(straight, abs=0.08)
        assert info["step_limit"] == math.ceil((2.0 * length / 0.22 + 30.0) / 0.1)
    # placing the robot and the target recomputes it; the episode is truncated exactly there
    _, info = env.reset(options={"start": (0.5, 1.5, 0.0), "goal": (7.5, 1.5)})
    limit = info["step_limit"]
    assert limit == math.ceil((2.0 * paths.to_reach(np.array([0.5, 1.5]), np.array([7.5, 1.5]), 0.3) / 0.22 + 30) / 0.1)
    steps, truncated = 0, False
    while not truncated:
        _, _, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))  # stand still
        steps += 1
        assert not terminated
    assert steps == limit
    # the paper maps and a flag keep a fixed limit
    assert NavEnv(map="map2").reset(seed=0)[1]["step_limit"] == 500
    assert NavEnv(map=_room_map(tmp_path), task={"max_steps": 40}).reset(seed=0)[1]["step_limit"] == 40
    vec = NavVectorEnv(3, map=_room_map(tmp_path))
    _, infos = vec.reset(seed=5)
    assert np.all(infos["step_limit"] > 300)
