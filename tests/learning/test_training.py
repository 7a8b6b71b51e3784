"""Training (SBX SAC on the vector env), SAC+BC pieces, teleop recording, and the policy navigator."""

from __future__ import annotations

import json
import math
import pathlib

import numpy as np
import pytest

from extras_skip import needs_extra
from hybridnav.envs.nav import NavEnv
from hybridnav.policy import NumpyPolicy, PolicyError, shipped_policy_path


@pytest.mark.parametrize("trainer", ["fast", pytest.param("sbx", marks=pytest.mark.slow)])  # sbx: ~35-60 s
@needs_extra("learn")
def test_short_sac_run_on_map1_improves_and_resumes(tmp_path: pathlib.Path, trainer: str) -> None:
    from hybridnav.learning.config import TrainConfig
    from hybridnav.learning.evaluation import evaluate_policy
    from hybridnav.learning.train import train

    cfg = TrainConfig(
        map="map1",
        method="sac",
        trainer=trainer,  # type: ignore[arg-type]
        steps=32_000,
        net_arch=(64, 64),
        log_every=4_000,
        eval_every=16_000,
        checkpoint_every=16_000,
        eval_episodes=10,
    )
    out = tmp_path / "run"
    s = train(cfg, out, progress=False)
    assert s["env_steps"] == 32_000
    logs = [h for h in s["history"] if "mean_reward" in h and h["mean_reward"] is not None]
    # the training return over the last 100 episodes rises well above the first window's
    assert logs[-1]["mean_reward"] > logs[0]["mean_reward"] + 30.0
    assert all(h["env_steps_per_s"] > 0 for h in logs)
    untrained = TrainConfig(map="map1", method="sac", steps=0, net_arch=(64, 64), eval_episodes=10)
    s0 = train(untrained, tmp_path / "untrained", progress=False)
    pol = NumpyPolicy.load(out / "policy.npz")
    env_kw = {"map": "map1", "lidar": {"beams": 24}}
    after = evaluate_policy(pol, env_kw, 10, seed=123)
    before = evaluate_policy(NumpyPolicy.load(tmp_path / "untrained" / "policy.npz"), env_kw, 10, seed=123)
    assert after["mean_reward"] > before["mean_reward"] + 20.0
    assert s0["env_steps"] == 0
    # files: the deployable policy, the best one by evaluation, the checkpoint + buffer, the summary
    for name in ("policy.npz", "best_policy.npz", "best.json", "checkpoint.json", "train.json"):
        assert (out / name).exists(), name
    manifest = json.loads((out / "checkpoint.json").read_text())
    assert set(manifest["parts"]) == ({"state"} if trainer == "fast" else {"model", "buffer"})
    assert all((out / p["file"]).stat().st_size == p["bytes"] for p in manifest["parts"].values())
    assert len(list(out.glob("ckpt*"))) == len(manifest["parts"])  # the earlier generation is gone
    assert list((out / "tb").rglob("events.out.tfevents.*")), "TensorBoard event files"
    assert pol.meta["steps"] == 32_000 and pol.meta["method"] == "sac"
    # resuming continues from the checkpoint's step count, not from zero
    more = TrainConfig(**{**cfg.__dict__, "steps": 36_000})
    s2 = train(more, out, resume=True, progress=False)
    assert s2["env_steps"] == 36_000
    hist = json.loads((out / "train.json").read_text())["history"]
    assert hist[0]["steps"] == 4_000 and hist[-1]["steps"] >= 36_000


@needs_extra("learn")
def test_demonstrations_seed_the_replay_buffer_and_the_bc_term_pulls_towards_them() -> None:
    import jax

    from hybridnav.envs.sb3 import SB3VecEnv
    from hybridnav.learning.demos import record_seeker
    from hybridnav.learning.sacbc import sac_with_bc, seed_replay_buffer

    demos = record_seeker(NavEnv(map="map1"), 3, seed=1000)
    assert demos.has_transitions and len(demos.reward) == len(demos)
    # the recorded transitions chain: each next observation is the following step's observation
    same_ep = demos.episode[1:] == demos.episode[:-1]
    np.testing.assert_array_equal(demos.next_obs[:-1][same_ep], demos.obs[1:][same_ep])
    assert demos.terminated.sum() == demos.meta["successful"]
    cls = sac_with_bc(demos, weight=1000.0, decay_updates=10**9, batch_size=64)
    model = cls("MlpPolicy", SB3VecEnv(4, map="map1"), seed=0, policy_kwargs={"net_arch": [32, 32]}, learning_starts=0)
    added = seed_replay_buffer(model, demos)
    rb = model.replay_buffer
    assert added >= len(demos) and rb.pos * rb.n_envs == added
    stored = rb.rewards[: rb.pos].ravel()[: len(demos)]
    np.testing.assert_allclose(stored, demos.reward, rtol=1e-6)

    def bc_error() -> float:
        mode = model.policy.actor_state.apply_fn(model.policy.actor_state.params, demos.obs).mode()
        return float(np.mean((np.asarray(mode) - demos.act) ** 2))

    from stable_baselines3.common.logger import configure

    model.set_logger(configure(None, []))
    before = bc_error()
    model.train(gradient_steps=200, batch_size=64)  # SAC updates on the demo buffer with a dominant BC term
    jax.block_until_ready(model.policy.actor_state.params)
    assert bc_error() < 0.5 * before
    with pytest.raises(ValueError, match="decay_updates"):
        sac_with_bc(demos, weight=1.0, decay_updates=0)


def test_teleop_records_an_operator_who_drives_to_the_target(tmp_path: pathlib.Path) -> None:
    from hybridnav.learning.demos import Demonstrations
    from hybridnav.learning.teleop import TeleopState, apply_keys, ascii_view, decode_keys, teleop

    assert decode_keys("\x1b[A\x1b[Dxw q") == ["up", "left", "up", "stop", "quit"]
    st = apply_keys(TeleopState(), ["up"] * 10 + ["left"], 0.05, 0.4, (-0.22, 0.22), 2.5)
    assert st.v == pytest.approx(0.22) and st.w == pytest.approx(0.4)

    env = NavEnv(map="map1")

    def operator() -> list[str]:
        """Presses keys like a person watching the robot: turn towards the target, then drive."""
        x, y, th = env.sim.poses[0]
        gx, gy = env.sim.tgt[0, :2]
        err = math.atan2(math.sin(math.atan2(gy - y, gx - x) - th), math.cos(math.atan2(gy - y, gx - x) - th))
        keys = ["stop"]
        if abs(err) > 0.3:
            keys += ["left"] * 3 if err > 0 else ["right"] * 3
        else:
            keys += ["up"] * 5 + (["left"] if err > 0.05 else ["right"] if err < -0.05 else [])
        return keys

    frames: list[str] = []
    d = teleop(env, 3, seed=0, keys=operator, realtime=False, show=frames.append)
    assert d.meta["source"].startswith("keyboard teleop") and d.meta["successful"] == 3
    assert len(np.unique(d.episode)) == 3 and np.all(np.abs(d.act) <= 1.0)
    assert frames and "@" in frames[0] and "T" in frames[0]
    d.save(tmp_path / "teleop.npz")
    assert len(Demonstrations.load(tmp_path / "teleop.npz")) == len(d)
    _, info = env.reset(seed=0)
    assert ascii_view(env, info).count("\n") >= 24


def test_policy_navigator_equals_the_policy_in_the_env_and_reads_real_scans() -> None:
    from hybridnav.eval.runner import evaluate
    from hybridnav.eval.spec import RunSpec
    from hybridnav.learning.evaluation import evaluate_policy
    from hybridnav.navigation.policy import PolicyNavigator
    from hybridnav.types import LaserScan, NavObservation, Pose2D

    pol = NumpyPolicy.load(_shipped("map1"))
    summary, records = evaluate(
        RunSpec.create("sac_bc", "map1", 6, 50_000, workers=1, options={"policy": "map1"}), progress=False
    )
    direct = evaluate_policy(pol, {"map": "map1", "lidar": {"beams": pol.obs_dim - 1}}, 6, seed=50_000)
    assert summary["success_rate"] == pytest.approx(direct["success_rate"])
    # the same episodes up to float rounding (the navigator rebuilds the observation from the scan in float64)
    assert np.mean([r.reward for r in records]) == pytest.approx(direct["mean_reward"], rel=1e-3)

    nav = PolicyNavigator(pol)
    k = 360
    ranges = np.full(k, np.inf)
    ranges[15] = np.nan  # a broken reading counts as an obstacle at the minimum range
    scan = LaserScan(ranges, np.linspace(0, 2 * np.pi, k, endpoint=False), 0.12, 3.5)
    o = nav.observation(NavObservation(scan=scan, pose=Pose2D(0, 0, 0), target_column=None))
    assert o.shape == (pol.obs_dim,) and o[0] == 2.0  # absent target
    assert o[2] == pytest.approx(0.12 / 3.5) and np.all(np.delete(o[1:], 1) == 1.0)  # 360 -> 24 beams
    cmd = nav.act(NavObservation(scan=scan, pose=Pose2D(0, 0, 0), target_column=0.1))
    assert -0.22 <= cmd.v <= 0.22 and abs(cmd.w) <= 2.5
    with pytest.raises(PolicyError, match="no pretrained sac policy"):
        shipped_policy_path("turtlebot3_world", "sac")


def _shipped(name: str) -> pathlib.Path:
    return shipped_policy_path(name)


@pytest.mark.slow  # ~35 s
def test_beams_experiment_writes_curves_plots_and_resumes(tmp_path: pathlib.Path) -> None:
    import csv

    from hybridnav.experiments.beams import beams_experiment
    from hybridnav.learning.config import TrainConfig

    base = TrainConfig(
        steps=1_600,
        n_envs=4,
        learning_starts=400,
        log_every=400,
        eval_every=10**9,
        eval_episodes=2,
        checkpoint_every=10**9,
        demo_episodes=3,
        bc_iterations=20,
        critic_warmup_steps=400,
        env_overrides={"task": {"max_steps": 200}},
        tensorboard=False,
    )
    kw = {"maps": ["map1"], "beams": [8, 12], "methods": ["sac", "sac_bc"], "seeds": [0], "base": base}
    res = beams_experiment(tmp_path, progress=False, **kw)  # type: ignore[arg-type]
    assert len(res["runs"]) == 4 and {r["beams"] for r in res["runs"]} == {8, 12}
    with open(tmp_path / "curves.csv") as f:
        rows = list(csv.DictReader(f))
    assert {(r["beams"], r["method"]) for r in rows} == {("8", "sac"), ("12", "sac"), ("8", "sac_bc"), ("12", "sac_bc")}
    assert all(int(r["steps"]) % 400 == 0 for r in rows)
    for name in ("map1_beams.png", "map1_bc.png", "summary.md", "summary.json"):
        assert (tmp_path / name).stat().st_size > 0, name
    # a second call finds every run finished and trains nothing
    stamp = (tmp_path / "runs" / "map1_8_sac_s0" / "train.json").stat().st_mtime_ns
    beams_experiment(tmp_path, progress=False, **kw)  # type: ignore[arg-type]
    assert (tmp_path / "runs" / "map1_8_sac_s0" / "train.json").stat().st_mtime_ns == stamp


def test_the_vectorized_evaluation_equals_single_env_episodes() -> None:
    """``evaluate_policy`` steps all episodes in one vector env; the reference drives them one by one."""
    from hybridnav.envs.nav import NavEnv
    from hybridnav.learning.evaluation import evaluate_policy
    from hybridnav.policy import load_policy

    pol = load_policy("map2", "sac_bc")
    kw = {"map": "map2", "lidar": {"beams": pol.beams}}
    env = NavEnv(**kw)
    succ, rewards = [], []
    for i in range(8):
        obs, _ = env.reset(seed=300 + i)
        total, done = 0.0, False
        while not done:
            obs, r, te, tr, info = env.step(pol.act(obs, 0.8))
            total += r
            done = te or tr
        succ.append(info["success"])
        rewards.append(total)
    fast = evaluate_policy(pol, kw, 8, seed=300, slope=0.8)
    assert fast["success_rate"] == np.mean(succ)
    assert fast["mean_reward"] == pytest.approx(np.mean(rewards), rel=1e-9)


@needs_extra("learn")
def test_the_fast_sac_log_probability_is_the_squashed_gaussian_density() -> None:
    """log pi(a|s) of the tanh-squashed Gaussian against the change-of-variables formula in plain numpy."""
    import jax

    from hybridnav.learning.fastsac import actor_forward, init_params, sample_action

    params = init_params(jax.random.PRNGKey(3), 7, (16, 16))
    obs = np.random.default_rng(0).random((64, 7)).astype(np.float32)
    key = jax.random.PRNGKey(4)
    a, logp = sample_action(params["actor"], obs, key)
    mean, log_std = (np.asarray(x, dtype=np.float64) for x in actor_forward(params["actor"], obs))
    a = np.asarray(a, dtype=np.float64)
    u = np.arctanh(np.clip(a, -1 + 1e-7, 1 - 1e-7))
    std = np.exp(log_std)
    ref = np.sum(-0.5 * ((u - mean) / std) ** 2 - log_std - 0.5 * np.log(2 * np.pi) - np.log(1 - a**2), axis=1)
    np.testing.assert_allclose(np.asarray(logp), ref, rtol=2e-3, atol=2e-3)
    # the deployable actor is the mean head through tanh
    from hybridnav.learning.fastsac import to_numpy_policy

    np.testing.assert_allclose(to_numpy_policy(params["actor"], {}).act(obs), np.tanh(mean), atol=1e-5)


@needs_extra("learn")
def test_the_fast_sac_bc_term_pulls_the_actor_towards_the_demonstrations() -> None:
    import jax
    import jax.numpy as jnp

    from hybridnav.learning.config import TrainConfig
    from hybridnav.learning.demos import record_seeker
    from hybridnav.learning.fastsac import ReplayBuffer, actor_forward, init_params, make_update

    demos = record_seeker(NavEnv(map="map1"), 3, seed=1000)
    cfg = TrainConfig(method="sac_bc", bc_weight=1000.0, bc_decay_updates=10**9, batch_size=64)
    update = make_update(cfg, 0.005, (jnp.asarray(demos.obs), jnp.asarray(demos.act)))
    state = update.init_state(init_params(jax.random.PRNGKey(0), demos.obs.shape[1], (32, 32)), 1.0)
    rb = ReplayBuffer(10_000, demos.obs.shape[1])
    rb.add(demos.obs, demos.act, demos.reward, demos.next_obs, demos.terminated.astype(np.float32))

    def bc_error() -> float:
        mean, _ = actor_forward(state["params"]["actor"], demos.obs)
        return float(np.mean((np.tanh(np.asarray(mean)) - demos.act) ** 2))

    before = bc_error()
    rng, key = np.random.default_rng(0), jax.random.PRNGKey(1)
    for _ in range(25):
        state, key, _m = update(state, rb.sample(rng, 8, 64), key, jnp.asarray(True))
    assert bc_error() < 0.5 * before
    # frozen actor (the critic warm-up): the actor does not move
    frozen = jax.tree.map(np.asarray, state["params"]["actor"])
    state, key, _m = update(state, rb.sample(rng, 8, 64), key, jnp.asarray(False))
    for a, b in zip(jax.tree.leaves(frozen), jax.tree.leaves(state["params"]["actor"]), strict=True):
        np.testing.assert_array_equal(a, np.asarray(b))
