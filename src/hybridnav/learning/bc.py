"""Behavior cloning (paper 3.2, 4.2.1): least-squares regression of the actor's deterministic action
``tanh(mean)`` on demonstrated actions, 500 iterations at lr 3e-4 by default; SAC then continues from it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hybridnav.learning.demos import Demonstrations


@dataclass(frozen=True)
class BCResult:
    train_mse: float
    val_mse: float
    initial_val_mse: float
    iterations: int


def behavior_clone(
    model: Any,
    demos: Demonstrations,
    iterations: int = 500,
    batch_size: int = 256,
    val_fraction: float = 0.2,
    rng: np.random.Generator | None = None,
    learning_rate: float = 3e-4,
) -> BCResult:
    """Fit ``model``'s actor (an SBX SAC) to ``demos`` in place; the validation split is whole episodes.

    The actor's optimizer runs at ``learning_rate`` here whatever SAC's schedule says (SAC sets its own rate
    again at its next update)."""
    import jax
    import jax.numpy as jnp

    rng = rng or np.random.default_rng(0)
    eps = np.unique(demos.episode)
    val_eps = rng.choice(eps, size=max(1, int(len(eps) * val_fraction)), replace=False) if len(eps) > 1 else eps[:0]
    val = np.isin(demos.episode, val_eps)
    tr_o, tr_a = demos.obs[~val], demos.act[~val]
    va_o, va_a = (demos.obs[val], demos.act[val]) if val.any() else (tr_o, tr_a)
    state = model.policy.actor_state
    state.opt_state.hyperparams["learning_rate"] = learning_rate
    actor = model.policy.actor

    def loss_fn(params: Any, o: Any, a: Any) -> Any:
        mean_action = actor.apply(params, o).mode()
        return jnp.mean((mean_action - a) ** 2)

    @jax.jit
    def step(st: Any, o: Any, a: Any) -> tuple[Any, Any]:
        loss, grads = jax.value_and_grad(loss_fn)(st.params, o, a)
        return st.apply_gradients(grads=grads), loss

    initial = float(loss_fn(state.params, va_o, va_a))
    for _ in range(iterations):
        idx = rng.integers(0, len(tr_o), size=min(batch_size, len(tr_o)))
        state, _ = step(state, tr_o[idx], tr_a[idx])
    model.policy.actor_state = state
    return BCResult(
        float(loss_fn(state.params, tr_o, tr_a)), float(loss_fn(state.params, va_o, va_a)), initial, iterations
    )
