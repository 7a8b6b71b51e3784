"""The deployable numpy policy, demonstrations and behavior cloning (SBX)."""

from __future__ import annotations

import pathlib

import numpy as np
import pytest

from extras_skip import needs_extra
from hybridnav.envs.nav import NavEnv
from hybridnav.policy import NumpyPolicy, PolicyError, from_sbx_params


@pytest.fixture(scope="module")
def demos() -> object:
    from hybridnav.learning.demos import record_expert

    return record_expert(NavEnv(map="map1"), 12, seed=0)


def test_expert_demonstrations_round_trip(demos: object, tmp_path: pathlib.Path) -> None:
    from hybridnav.learning.demos import Demonstrations

    d = demos
    assert isinstance(d, Demonstrations)
    assert d.obs.shape[1] == 25 and d.act.shape == (len(d.obs), 2) and len(d.obs) > 300
    assert np.all(np.abs(d.act) <= 1.0) and d.meta["successful"] == len(np.unique(d.episode))
    d.save(tmp_path / "d.npz")
    e = Demonstrations.load(tmp_path / "d.npz")
    assert np.array_equal(e.obs, d.obs) and e.meta == d.meta


@needs_extra("learn")
def test_numpy_policy_matches_the_sbx_actor_and_bc_fits_held_out_demos(demos: object, tmp_path: pathlib.Path) -> None:
    from sbx import SAC

    from hybridnav.envs.sb3 import SB3VecEnv
    from hybridnav.learning.bc import behavior_clone

    model = SAC("MlpPolicy", SB3VecEnv(2, map="map1"), seed=0, policy_kwargs={"net_arch": [64, 64]})
    res = behavior_clone(model, demos, iterations=500, rng=np.random.default_rng(0))  # type: ignore[arg-type]
    assert res.val_mse < 0.1 * res.initial_val_mse and res.val_mse < 0.08
    pol = from_sbx_params(model.policy.actor_state.params, {"beams": 24})
    obs = demos.obs[:200]  # type: ignore[attr-defined]
    ours = pol.act(obs)
    theirs = np.asarray(model.policy.predict(obs, deterministic=True)[0])
    np.testing.assert_allclose(ours, theirs, atol=1e-5)
    pol.save(tmp_path / "p.npz")
    back = NumpyPolicy.load(tmp_path / "p.npz")
    np.testing.assert_allclose(back.act(obs), ours, atol=1e-6)
    assert back.meta["beams"] == 24 and "created" in back.meta
    # the paper's tanh slope damps the command
    assert np.all(np.abs(back.act(obs, slope=0.5)) <= np.abs(back.act(obs)) + 1e-7)


def test_policy_errors_are_clear(tmp_path: pathlib.Path) -> None:
    with pytest.raises(PolicyError, match="does not exist"):
        NumpyPolicy.load(tmp_path / "none.npz")
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(PolicyError, match="not a (readable|hybridnav) policy"):
        NumpyPolicy.load(tmp_path / "bad.npz")
    rng = np.random.default_rng(0)
    pol = NumpyPolicy([(rng.normal(size=(25, 8)), np.zeros(8)), (rng.normal(size=(8, 2)), np.zeros(2))], {"beams": 24})
    with pytest.raises(PolicyError, match="expects 25 observation entries"):
        pol.act(np.zeros(51))
    with pytest.raises(PolicyError, match="NaN"):
        pol.act(np.full(25, np.nan))
    with pytest.raises(PolicyError, match="slope"):
        pol.act(np.zeros(25), slope=1.5)


@needs_extra("learn")
def test_bc_from_the_observation_only_expert_drives_to_targets() -> None:
    from sbx import SAC

    from hybridnav.envs.sb3 import SB3VecEnv
    from hybridnav.learning.bc import behavior_clone
    from hybridnav.learning.demos import record_seeker
    from hybridnav.learning.evaluation import evaluate_policy

    demos = record_seeker(NavEnv(map="map1"), 12, seed=1000)
    assert demos.meta["successful"] >= 10
    # SAC's actor schedule is 0 here, as in sac_bc's critic warm-up: BC must train at its own rate anyway
    model = SAC(
        "MlpPolicy",
        SB3VecEnv(2, map="map1"),
        seed=0,
        learning_rate=lambda _: 0.0,
        qf_learning_rate=3e-4,
        policy_kwargs={"net_arch": [128, 128]},
    )
    untrained = evaluate_policy(from_sbx_params(model.policy.actor_state.params), {"map": "map1"}, 10, seed=7)
    behavior_clone(model, demos, iterations=500, rng=np.random.default_rng(0))
    trained = evaluate_policy(from_sbx_params(model.policy.actor_state.params), {"map": "map1"}, 10, seed=7)
    assert trained["success_rate"] >= 0.8 > untrained["success_rate"]
    assert trained["mean_reward"] > untrained["mean_reward"]


@needs_extra("learn")
def test_a_ppo_actor_runs_as_a_numpy_policy() -> None:
    """SBX PPO's deterministic action (the Gaussian's mean, clipped to the action box) equals the numpy policy's."""
    from sbx import PPO

    from hybridnav.envs.sb3 import SB3VecEnv
    from hybridnav.policy import from_sbx_ppo_params

    venv = SB3VecEnv(4, map="map1")
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, seed=0, policy_kwargs={"net_arch": [16, 16]})
    model.learn(256)
    obs = venv.reset()
    want, _ = model.predict(obs, deterministic=True)
    pol = from_sbx_ppo_params(model.policy.actor_state.params)
    np.testing.assert_allclose(pol.act(obs), np.clip(want, -1, 1), atol=1e-5)
    assert pol.meta["activation"] == "tanh" and pol.meta["output"] == "clip"
