"""The memory observation: TargetMemory, the memory expert, DAgger and the deployable memory policy."""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from extras_skip import needs_extra
from hybridnav.envs.nav import NavEnv, NavVectorEnv
from hybridnav.geometry import between_all
from hybridnav.policy.memory import MEMORY_FEATURES, TargetMemory, memory_size


def _compose(p: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Pose p followed by the robot-frame motion d (plain trigonometry, the reference)."""
    c, s = np.cos(p[2]), np.sin(p[2])
    return np.array([p[0] + c * d[0] - s * d[1], p[1] + s * d[0] + c * d[1], p[2] + d[2]])


def test_motion_in_frame_inverts_composition() -> None:
    rng = np.random.default_rng(0)
    for _ in range(50):
        p = rng.uniform([-3, -3, -np.pi], [3, 3, np.pi])
        d = rng.uniform([-0.5, -0.5, -1.0], [0.5, 0.5, 1.0])
        q = _compose(p, d)
        np.testing.assert_allclose(between_all(p[None], q[None])[0], d, atol=1e-12)


def test_a_remembered_target_stays_put_in_the_world_while_the_robot_moves() -> None:
    rng = np.random.default_rng(1)
    angles = np.arange(24) * (2 * np.pi / 24)
    mem = TargetMemory(1, angles, 3.5, np.radians(60.0))
    obs = np.ones((1, 25))
    obs[0, 0] = 0.0  # the target dead ahead
    obs[0, 1] = 2.0 / 3.5  # 2 m by the beam straight ahead
    mem.reset(obs)
    pose = np.array([0.5, -0.2, 0.3])
    world = _compose(pose, np.array([2.0, 0.0, 0.0]))[:2]
    hidden = obs.copy()
    hidden[0, 0] = 2.0
    for step in range(40):
        new = _compose(pose, rng.uniform([-0.02, -0.01, -0.25], [0.022, 0.01, 0.25]))
        f = mem.step(hidden, between_all(pose[None], new[None]), 0.1)[0]
        pose = new
        x, y = f[24 + 1 : 24 + 3] * 3.5
        np.testing.assert_allclose(_compose(pose, np.array([x, y, 0.0]))[:2], world, atol=1e-6)
        assert f[24] == 1.0 and f[24 + 3] == pytest.approx(min(1.0, (step + 1) * 0.1 / 10.0), abs=1e-6)
    np.testing.assert_allclose(f[:24], hidden[0, 1:], atol=1e-6)  # the previous scan (float32), beam for beam


def test_the_memory_env_passes_check_env_and_the_vector_env_reproduces_single_envs() -> None:
    env = NavEnv(map="map2", observation={"memory": True})
    check_env(env, skip_render_check=True)
    assert env.observation_space.shape == (1 + 24 + memory_size(24),)
    vec = NavVectorEnv(3, map="map2", observation={"memory": True})
    vo, _ = vec.reset(seed=5)
    singles = [NavEnv(map="map2", observation={"memory": True}) for _ in range(3)]
    so = [e.reset(seed=5 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_allclose(vo, np.array(so), atol=1e-6)
    rng = np.random.default_rng(2)
    for _ in range(60):
        a = rng.uniform(-1, 1, (3, 2))
        vo, *_ = vec.step(a)
        outs = [e.step(a[i]) for i, e in enumerate(singles)]
        for i, (o, _r, te, tr, _info) in enumerate(outs):
            if te or tr:
                o, _ = singles[i].reset()
            np.testing.assert_allclose(vo[i], o, atol=1e-6)
    assert MEMORY_FEATURES == 5


def _episodes(policy: object, env_kwargs: dict[str, object], n: int, seed: int) -> dict[str, float]:
    from hybridnav.learning.evaluation import evaluate_vector

    return evaluate_vector(policy, env_kwargs, n, seed)


def test_the_memory_expert_masters_the_obstacle_maps() -> None:
    from hybridnav.learning.demos import MemorySeeker

    for name, floor in (("map2", 0.9), ("map3", 0.88)):
        env = NavVectorEnv(1, map=name, observation={"memory": True})
        expert = MemorySeeker(env.config, env.sim.angles)
        ev = _episodes(expert, {"map": name, "observation": {"memory": True}}, 100, 0)
        assert ev["success_rate"] >= floor, (name, ev)


@needs_extra("learn")
def test_dagger_learns_and_resumes_and_the_navigator_reproduces_the_env(tmp_path: pathlib.Path) -> None:
    from hybridnav.eval.runner import evaluate
    from hybridnav.eval.spec import RunSpec
    from hybridnav.learning.config import TrainConfig
    from hybridnav.learning.train import train
    from hybridnav.policy import NumpyPolicy

    cfg = TrainConfig(
        map="map2",
        method="dagger",
        dagger_envs=16,
        dagger_net_arch=(64, 64),
        dagger_iterations=2,
        dagger_steps=4_000,
        dagger_updates=400,
        eval_episodes=30,
    )
    out = tmp_path / "run"
    s1 = train(cfg, out, progress=False)
    # one progress record and one evaluation per iteration
    assert [h["iteration"] for h in s1["history"] if "iteration" in h] == [0, 1]
    assert [h["steps"] for h in s1["history"] if "eval" in h] == [4_000, 8_000]
    first = next(h for h in s1["history"] if "eval" in h)["eval"]["success_rate"]
    cfg3 = TrainConfig(**{**cfg.__dict__, "dagger_iterations": 3})
    s2 = train(cfg3, out, resume=True, progress=False)
    logs = [h for h in s2["history"] if "iteration" in h]
    assert [h["iteration"] for h in logs] == [0, 1, 2]  # resumed at iteration 2
    assert logs[2]["labelled_steps"] == 3 * 4_000 and s2["env_steps"] == 3 * 4_000
    best = s2["best_eval"]["success_rate"]
    assert best >= 0.6 and best >= first, s2["history"]
    pol = NumpyPolicy.load(out / "best_policy.npz")
    assert pol.memory and pol.beams == 24
    meta = json.loads((out / "train.json").read_text())["meta"]
    assert meta["observation"] == "memory"
    # the deployable navigator builds the same memory from the pose as the env does: the same episodes
    env_kwargs = {"map": "map2", "lidar": {"beams": 24}, "observation": {"memory": True}}
    want = _episodes(pol, env_kwargs, 12, 0)
    summary, records = evaluate(
        RunSpec.create(
            "dagger", "map2", 12, 0, workers=1, options={"policy": str(out / "best_policy.npz"), "detector": "exact"}
        ),
        progress=False,
    )
    assert np.mean([r.success for r in records]) == pytest.approx(want["success_rate"])


def test_the_randomized_delay_shows_old_observations_and_applies_old_actions() -> None:
    delay = {"max_sense_steps": 2, "max_act_steps": 1}
    late = NavVectorEnv(6, map="map2", delay=delay, task={"max_steps": 1000})
    now = NavVectorEnv(6, map="map2", task={"max_steps": 1000})
    lo, _ = late.reset(seed=3)
    no, _ = now.reset(seed=3)
    assert late.delay is not None and set(late.delay.lines.sense) | set(late.delay.lines.act) != {0}
    sense, act = late.delay.lines.sense.copy(), late.delay.lines.act.copy()
    rng = np.random.default_rng(4)
    chosen = [np.zeros((6, 2))] * 3
    seen = [no]
    for t in range(40):
        a = rng.uniform(-1, 1, (6, 2))
        chosen.append(a)
        lo, *_ = late.step(a)
        # the twin gets what reached the late env's wheels: the action chosen act periods ago (0 at first)
        applied = np.array([chosen[-1 - act[i]][i] if t >= act[i] else np.zeros(2) for i in range(6)])
        no, *_ = now.step(applied)
        seen.append(no)
        want = np.array([seen[max(0, len(seen) - 1 - sense[i])][i] for i in range(6)])
        np.testing.assert_allclose(lo, want, atol=1e-6)
