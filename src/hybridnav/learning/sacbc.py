"""SAC that keeps what behavior cloning taught it.

Plain "BC, then SAC" (the paper's SAC+BC) loses the cloned skill as soon as the actor follows a critic that
has not yet learned much (docs/learning.md). Two remedies, both optional and both measured there:

- a BC term in the actor loss (as TD3+BC, Fujimoto & Gu 2021): ``L = L_SAC + lam * mean|Q| * MSE(mode(pi(s_d)),
  a_d)`` on a demonstration minibatch, ``mean|Q|`` (no gradient) making ``lam`` independent of the reward scale;
  ``lam`` decays linearly to 0 over ``decay_updates`` actor updates, after which this is plain SAC;
- the demonstrations' transitions written into the replay buffer before training (:func:`seed_replay_buffer`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hybridnav.learning.demos import Demonstrations


def sac_with_bc(demos: Demonstrations, weight: float, decay_updates: int, batch_size: int = 256) -> Any:
    """An SBX ``SAC`` subclass whose actor loss adds the decaying BC term on ``demos`` (``weight`` = lam at 0)."""
    import jax
    import jax.numpy as jnp
    from sbx import SAC

    if weight < 0 or decay_updates < 1:
        raise ValueError(f"BC weight must be >= 0 and decay_updates >= 1, got {weight}, {decay_updates}")
    d_obs = jnp.asarray(demos.obs, dtype=jnp.float32)
    d_act = jnp.asarray(demos.act, dtype=jnp.float32)
    n = int(d_obs.shape[0])
    if n == 0:
        raise ValueError("no demonstration pairs to regularize towards")

    class SACBC(SAC):  # type: ignore[misc]
        @staticmethod
        @jax.jit
        def update_actor(
            actor_state: Any, qf_state: Any, ent_coef_state: Any, observations: Any, key: Any
        ) -> tuple[Any, ...]:
            key, dropout_key, noise_key, demo_key = jax.random.split(key, 4)
            idx = jax.random.randint(demo_key, (batch_size,), 0, n)
            o_d, a_d = d_obs[idx], d_act[idx]
            lam = weight * jnp.maximum(0.0, 1.0 - actor_state.step / decay_updates)

            def actor_loss(params: Any) -> tuple[Any, Any]:
                dist = actor_state.apply_fn(params, observations)
                actions = dist.sample(seed=noise_key)
                log_prob = dist.log_prob(actions).reshape(-1, 1)
                qf_pi = qf_state.apply_fn(qf_state.params, observations, actions, rngs={"dropout": dropout_key})
                min_qf_pi = jnp.min(qf_pi, axis=0)
                ent_coef = ent_coef_state.apply_fn({"params": ent_coef_state.params})
                sac_loss = (ent_coef * log_prob - min_qf_pi).mean()
                bc = jnp.mean((actor_state.apply_fn(params, o_d).mode() - a_d) ** 2)
                scale = jax.lax.stop_gradient(jnp.abs(min_qf_pi).mean())
                return sac_loss + lam * scale * bc, -log_prob.mean()

            (loss, entropy), grads = jax.value_and_grad(actor_loss, has_aux=True)(actor_state.params)
            actor_state = actor_state.apply_gradients(grads=grads)
            return actor_state, qf_state, loss, key, entropy

    return SACBC


def seed_replay_buffer(model: Any, demos: Demonstrations) -> int:
    """Write the demonstrations' transitions into ``model``'s replay buffer; returns how many were added.

    The buffer stores ``n_envs`` transitions per slot; the demonstrations are laid out in rows of ``n_envs``
    (the last row padded by repeating the first transitions)."""
    if not demos.has_transitions:
        raise ValueError("these demonstrations have no rewards / next observations (record them again)")
    rb = model.replay_buffer
    n_envs = rb.n_envs
    n = len(demos)
    rows = -(-n // n_envs)
    idx = np.arange(rows * n_envs) % n
    obs = demos.obs[idx].reshape(rows, n_envs, -1)
    nxt = demos.next_obs[idx].reshape(rows, n_envs, -1)  # type: ignore[index]
    act = demos.act[idx].reshape(rows, n_envs, -1)
    rew = demos.reward[idx].reshape(rows, n_envs)  # type: ignore[index]
    done = demos.terminated[idx].reshape(rows, n_envs).astype(np.float32)  # type: ignore[index]
    infos: list[dict[str, Any]] = [{} for _ in range(n_envs)]
    for r in range(rows):
        rb.add(obs[r], nxt[r], act[r], rew[r], done[r], infos)
    return int(rows * n_envs)
