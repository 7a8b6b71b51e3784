"""``hybridnav train --method dagger``: imitation with DAgger (Ross et al. 2011) of the memory expert.

The policy sees [Target, scan, memory] (:class:`~hybridnav.policy.memory.TargetMemory`); the expert
(:class:`~hybridnav.learning.demos.MemorySeeker`) acts on exactly that input, so its actions can be imitated.
With a randomized latency (``env_overrides.delay``) the expert labels each step from the observation just taken
while the policy sees the late one, so the policy learns to act on late data (``dagger_live_labels``).
Iteration 0 records the expert (with a little action noise, so the data shows it recovering); each later
iteration drives the vector env with the current policy (the expert in a shrinking share ``beta`` of the
episodes), labels every visited observation with the expert's action, adds them to the data set and fits the
actor again (MSE on ``tanh(mean)``, Adam, JAX). A deterministic evaluation on seeds 50 000+ after each iteration
selects the best policy. Everything the run needs to continue is written after each iteration (``dagger.npz``:
the data set and the weights, atomically); ``--resume`` continues from it.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np

from hybridnav.learning.checkpoint import Checkpoint, CheckpointError
from hybridnav.learning.config import TrainConfig, env_config
from hybridnav.learning.loop import Advance, Part
from hybridnav.policy import NumpyPolicy
from hybridnav.sim.config import EnvConfig


def with_memory(env: EnvConfig) -> EnvConfig:
    """``env`` with the memory observation switched on."""
    return replace(env, observation=replace(env.observation, memory=True))


def _init(key: Any, sizes: list[int]) -> list[tuple[Any, Any]]:
    import jax
    import jax.numpy as jnp

    params = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        key, sub = jax.random.split(key)
        scale = 0.01 if i == len(sizes) - 2 else np.sqrt(2.0 / a)
        params.append((jax.random.normal(sub, (a, b)) * scale, jnp.zeros(b)))
    return params


def _forward(params: list[tuple[Any, Any]], x: Any) -> Any:
    import jax.numpy as jnp

    for i, (w, b) in enumerate(params):
        x = x @ w + b
        if i < len(params) - 1:
            x = jnp.maximum(x, 0.0)
    return jnp.tanh(x)


def _to_policy(params: list[tuple[Any, Any]], meta: dict[str, Any]) -> NumpyPolicy:
    return NumpyPolicy([(np.asarray(w, dtype=np.float64), np.asarray(b, dtype=np.float64)) for w, b in params], meta)


class ActorFit:
    """An MLP actor (``sizes``: input, hidden..., 2; ReLU, tanh out) fitted to expert actions in [-1, 1] by MSE on
    its output, Adam (JAX): what DAgger fits after each iteration."""

    def __init__(self, sizes: list[int], learning_rate: float, seed: int) -> None:
        import jax
        import jax.numpy as jnp
        import optax

        self.sizes = sizes
        self.opt = optax.adam(learning_rate)
        self.params = _init(jax.random.PRNGKey(seed), sizes)
        self.opt_state = self.opt.init(self.params)
        opt = self.opt

        @jax.jit
        def update(p: Any, s: Any, o: Any, a: Any) -> tuple[Any, Any, Any]:
            loss, g = jax.value_and_grad(lambda q: jnp.mean((_forward(q, o) - a) ** 2))(p)
            upd, s = opt.update(g, s, p)
            return optax.apply_updates(p, upd), s, loss

        self._update = update

    def set_params(self, params: list[tuple[Any, Any]]) -> None:
        """Start from ``params`` (a checkpoint's), with a fresh optimizer state."""
        self.params = params
        self.opt_state = self.opt.init(params)

    def fit(self, obs: np.ndarray, act: np.ndarray, updates: int, batch_size: int, rng: np.random.Generator) -> float:
        """``updates`` Adam steps on minibatches of (``obs``, ``act``) drawn by ``rng``; the mean loss of the last
        100."""
        losses = []
        for _ in range(updates):
            idx = rng.integers(0, len(obs), size=min(batch_size, len(obs)))
            self.params, self.opt_state, loss = self._update(self.params, self.opt_state, obs[idx], act[idx])
            losses.append(float(loss))
        return float(np.mean(losses[-100:])) if losses else float("nan")

    def policy(self, meta: dict[str, Any]) -> NumpyPolicy:
        """The actor now, as a :class:`~hybridnav.policy.NumpyPolicy` with ``meta``."""
        return _to_policy(self.params, meta)

    def arrays(self) -> dict[str, np.ndarray]:
        """The weights as ``W{i}``, ``b{i}`` arrays (a checkpoint's part)."""
        out = {f"W{i}": np.asarray(w) for i, (w, _) in enumerate(self.params)}
        return out | {f"b{i}": np.asarray(b) for i, (_, b) in enumerate(self.params)}


class DAgger:
    """DAgger as a :class:`~hybridnav.learning.loop.Trainer`: one advance is one iteration (a rollout of
    ``dagger_steps`` env steps labelled by the expert, then ``dagger_updates`` fitting updates); its step count is
    the labelled steps. The checkpoint holds the data set and the weights."""

    kind = "dagger"
    per_advance = True

    def __init__(self, cfg: TrainConfig) -> None:
        from hybridnav.envs.nav import NavVectorEnv
        from hybridnav.learning.demos import MemorySeeker

        self.cfg = cfg
        self.env_config = with_memory(env_config(cfg))
        self.venv = NavVectorEnv(cfg.dagger_envs, self.env_config)
        self.expert = MemorySeeker(self.venv.config, self.venv.sim.angles)
        self.obs_dim = int(np.prod(self.venv.single_observation_space.shape or (0,)))
        self.sizes = [self.obs_dim, *cfg.dagger_net_arch, 2]
        self.actor = ActorFit(self.sizes, cfg.dagger_learning_rate, cfg.seed)
        self.data_o = np.zeros((0, self.obs_dim), dtype=np.float32)
        self.data_a = np.zeros((0, 2), dtype=np.float32)
        self.iteration = 0
        self.rng = np.random.default_rng(cfg.seed)
        self._updates = 0
        self.last: dict[str, Any] = {}
        self.per_iteration = max(1, cfg.dagger_steps // cfg.dagger_envs) * cfg.dagger_envs

    @property
    def steps(self) -> int:
        return int(len(self.data_o))

    @property
    def planned(self) -> int:
        return self.cfg.dagger_iterations * self.per_iteration

    @property
    def updates(self) -> int:
        return self._updates

    def meta(self) -> dict[str, Any]:
        return {"method": "dagger_robust" if self.cfg.robust else "dagger", "observation": "memory"}

    def start(self, meta: dict[str, Any], say: Any) -> None:
        """Nothing to set up: iteration 0 records the expert."""

    def restore(self, ck: Checkpoint) -> str:
        import jax.numpy as jnp

        sizes = self.sizes
        try:
            with np.load(ck.parts["state"], allow_pickle=False) as z:
                data_o, data_a = z["obs"], z["act"]
                params = [(jnp.asarray(z[f"W{i}"]), jnp.asarray(z[f"b{i}"])) for i in range(len(sizes) - 1)]
                start_it = int(z["iteration"]) + 1
            if data_o.shape[1:] != (self.obs_dim,) or any(
                w.shape != (a, b) for (w, _), a, b in zip(params, sizes[:-1], sizes[1:], strict=True)
            ):
                raise ValueError(f"observations {data_o.shape[1:]}, weights {[w.shape for w, _ in params]}")
        except (KeyError, ValueError) as e:
            raise CheckpointError(
                f"{ck.parts['state']}: does not fit this run ({e}); resume with the config the run was started "
                "with (dagger_net_arch, beams, observation), or start again with --overwrite"
            ) from e
        self.data_o, self.data_a, self.iteration = data_o, data_a, start_it
        self.actor.set_params(params)
        return f"{len(data_o)} labelled steps, iteration {start_it}"

    def finished(self) -> bool:
        return self.iteration >= self.cfg.dagger_iterations

    def advance(self, until: int, stop: Any) -> Advance:
        cfg, n, it, rng = self.cfg, self.cfg.dagger_envs, self.iteration, self.rng
        venv = self.venv
        t0 = time.perf_counter()
        beta = 1.0 if it == 0 else cfg.dagger_beta**it
        policy = self.actor.policy({})
        obs, _ = venv.reset(seed=cfg.seed * 100_003 + 1_000 * it)
        use_expert = rng.random(n) < beta
        steps = self.per_iteration // n
        new_o = np.empty((steps * n, self.obs_dim), dtype=np.float32)
        new_a = np.empty((steps * n, 2), dtype=np.float32)
        adv = Advance()
        acc = np.zeros(n)
        for s in range(steps):
            # with a randomized latency, the expert labels what the robot should do now, from the observation
            # just taken (not yet delayed); the policy learns it from the late one (and its memory)
            live = venv.delay.lines.obs[:, -1] if venv.delay is not None and cfg.dagger_live_labels else obs
            a_exp = self.expert.act(live)
            new_o[s * n : (s + 1) * n] = obs
            new_a[s * n : (s + 1) * n] = a_exp
            noisy = np.clip(a_exp + rng.normal(0.0, cfg.dagger_noise, a_exp.shape), -1.0, 1.0)
            act = np.where(use_expert[:, None], noisy, policy.act(obs)) if it else noisy
            obs, r, te, tr, info = venv.step(act.astype(np.float64))
            acc += r
            ended = te | tr
            if ended.any():
                for i in np.flatnonzero(ended):
                    adv.returns.append(float(acc[i]))
                    adv.successes.append(bool(info["final_info"]["success"][i]))
                acc[ended] = 0.0
                use_expert[ended] = rng.random(int(ended.sum())) < beta
        self.data_o = np.concatenate([self.data_o, new_o])
        self.data_a = np.concatenate([self.data_a, new_a])
        t_roll = time.perf_counter() - t0
        loss = self.actor.fit(self.data_o, self.data_a, cfg.dagger_updates, cfg.dagger_batch_size, rng)
        self._updates += cfg.dagger_updates
        self.last = {
            "iteration": it,
            "beta": beta,
            "labelled_steps": self.steps,
            "loss": loss,
            "rollout_s": t_roll,
            "rollout_env_steps_per_s": steps * n / max(t_roll, 1e-9),
        }
        self.iteration += 1
        return adv

    def figures(self) -> dict[str, Any]:
        return dict(self.last)

    def policy(self, meta: dict[str, Any]) -> NumpyPolicy:
        return self.actor.policy({**meta, "iteration": self.iteration - 1, "labelled_steps": self.steps})

    def parts(self) -> dict[str, Part]:
        arrays: dict[str, Any] = {"obs": self.data_o, "act": self.data_a, "iteration": np.array(self.iteration - 1)}
        arrays |= self.actor.arrays()
        return {"state": (".npz", lambda p: np.savez(p, **arrays))}

    def close(self) -> None:
        """Nothing to release."""
