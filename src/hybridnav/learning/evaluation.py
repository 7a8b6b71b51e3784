"""Deterministic evaluation of a policy in the vector env: the figure every trainer selects its best policy by."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from hybridnav.policy import NumpyPolicy
from hybridnav.sim.config import EnvConfig

#: the evaluation episodes' first seed (disjoint from ``hybridnav evaluate``'s, which start at 0)
EVAL_SEED = 50_000


def robot_record(env: EnvConfig) -> dict[str, Any]:
    """The robot ``env`` simulates, as policy files and results record it."""
    from hybridnav.robot import robot_summary

    return robot_summary(env.robot_config())


def evaluate_vector(policy: Any, env: EnvConfig | Mapping[str, Any], episodes: int, seed: int) -> dict[str, float]:
    """Deterministic episodes ``seed .. seed + episodes - 1`` of ``policy`` (``act(obs (N, D)) -> (N, 2)``), all at
    once in one vector env (env i seeded ``seed + i``, which reproduces a single env with that seed step for step):
    success, collision and timeout rates and the mean reward of the first episode of each."""
    from hybridnav.envs.nav import NavVectorEnv

    venv = NavVectorEnv(episodes, env)
    obs, _ = venv.reset(seed=seed)
    total = np.zeros(episodes)
    done = np.zeros(episodes, dtype=bool)
    outcome = np.full(episodes, 2)  # 0 success, 1 collision, 2 timeout
    while not done.all():
        obs, r, te, tr, info = venv.step(np.asarray(policy.act(obs), dtype=np.float64))
        total += np.where(done, 0.0, r)
        end = (te | tr) & ~done
        if end.any():
            fi = info["final_info"]
            outcome[end] = np.where(fi["success"][end], 0, np.where(fi["collision"][end], 1, 2))
            done |= end
    return {
        "success_rate": float(np.mean(outcome == 0)),
        "collision_rate": float(np.mean(outcome == 1)),
        "timeout_rate": float(np.mean(outcome == 2)),
        "mean_reward": float(total.mean()),
    }


class _Sloped:
    def __init__(self, policy: NumpyPolicy, slope: float) -> None:
        self.policy, self.slope = policy, slope

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.policy.act(obs, self.slope)


def evaluate_policy(
    policy: NumpyPolicy, env: EnvConfig | Mapping[str, Any], episodes: int, seed: int, slope: float = 1.0
) -> dict[str, float]:
    """Deterministic episodes of the numpy policy (seeds ``seed``..): success rate and mean reward (and collision
    and timeout rates), all episodes stepped together (:func:`evaluate_vector`)."""
    return evaluate_vector(_Sloped(policy, slope), env, episodes, seed)
