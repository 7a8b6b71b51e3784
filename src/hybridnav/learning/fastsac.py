"""A lean SAC in JAX on the native vector env: ``hybridnav train --method sac|sac_bc`` with ``trainer: fast``.

The same algorithm as SBX's SAC (Eqs. 7-9: a tanh-squashed Gaussian actor, twin critics with Polyak-averaged
targets and the min of the two, a learned temperature towards target entropy -2, Adam on all three), written as
one jitted function that runs all the gradient steps of a vector step in a ``lax.scan``, with the two critics
evaluated as one batched ensemble, without the distribution library's and the train states' overhead
(docs/learning.md: where SBX's time goes). The replay buffer is plain numpy on the host; each vector step sends one
(gradient_steps, batch) sample to the update.

``sac_bc`` adds what :mod:`hybridnav.learning.sacbc` adds to SBX: behavior cloning of the actor's mean first, a
critic warm-up (actor and temperature frozen), the demonstrations' transitions in the buffer, and the decaying
TD3+BC term ``lam * mean|Q| * MSE(tanh(mean(s_d)), a_d)`` in the actor loss.
"""

from __future__ import annotations

import functools
import pathlib
from typing import Any, NamedTuple

import numpy as np

from hybridnav.learning.checkpoint import Checkpoint, CheckpointError
from hybridnav.learning.config import TrainConfig, ent_coef_of, env_config
from hybridnav.learning.demos import Demonstrations
from hybridnav.learning.loop import Advance, Part
from hybridnav.policy import NumpyPolicy

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0


class Batch(NamedTuple):
    obs: Any
    act: Any
    rew: Any
    next_obs: Any
    done: Any


class ReplayBuffer:
    """A circular buffer of transitions (float32), sampled uniformly with a numpy generator."""

    def __init__(self, size: int, obs_dim: int) -> None:
        self.size = size
        self.obs = np.zeros((size, obs_dim), dtype=np.float32)
        self.next_obs = np.zeros((size, obs_dim), dtype=np.float32)
        self.act = np.zeros((size, 2), dtype=np.float32)
        self.rew = np.zeros(size, dtype=np.float32)
        self.done = np.zeros(size, dtype=np.float32)
        self.pos = 0
        self.full = False

    def __len__(self) -> int:
        return self.size if self.full else self.pos

    def add(self, obs: np.ndarray, act: np.ndarray, rew: np.ndarray, next_obs: np.ndarray, done: np.ndarray) -> None:
        n = len(obs)
        idx = (self.pos + np.arange(n)) % self.size
        self.obs[idx], self.act[idx], self.rew[idx] = obs, act, rew
        self.next_obs[idx], self.done[idx] = next_obs, done
        self.full = self.full or self.pos + n >= self.size
        self.pos = int((self.pos + n) % self.size)

    def sample(self, rng: np.random.Generator, steps: int, batch: int) -> Batch:
        idx = rng.integers(0, len(self), size=(steps, batch))
        return Batch(self.obs[idx], self.act[idx], self.rew[idx], self.next_obs[idx], self.done[idx])

    def arrays(self) -> dict[str, np.ndarray]:
        """The filled part (for a checkpoint; :meth:`restore` reads it back)."""
        n = len(self)
        return {
            "rb_obs": self.obs[:n],
            "rb_next_obs": self.next_obs[:n],
            "rb_act": self.act[:n],
            "rb_rew": self.rew[:n],
            "rb_done": self.done[:n],
            "rb_pos": np.array([self.pos, int(self.full)]),
        }

    def restore(self, z: Any) -> None:
        """Refill from :meth:`arrays`' output; ``ValueError`` when it does not fit this buffer."""
        n = len(z["rb_obs"])
        pos, full = int(z["rb_pos"][0]), bool(z["rb_pos"][1])
        if n > self.size or (full and n != self.size) or (not full and pos != n):
            raise ValueError(f"a replay buffer of {n} transitions (position {pos}) does not fit one of {self.size}")
        self.obs[:n], self.next_obs[:n], self.act[:n] = z["rb_obs"], z["rb_next_obs"], z["rb_act"]
        self.rew[:n], self.done[:n] = z["rb_rew"], z["rb_done"]
        self.pos, self.full = pos, full


def _dense_init(key: Any, n_in: int, n_out: int) -> tuple[Any, Any]:
    """flax's default Dense initialization (LeCun normal kernel, truncated at 2 sigma; zero bias), as SBX's."""
    import jax
    import jax.numpy as jnp

    # a standard normal truncated to [-2, 2] has std 0.8796; rescale so the kernel's std is sqrt(1 / n_in)
    w = jax.random.truncated_normal(key, -2.0, 2.0, (n_in, n_out)) * (np.sqrt(1.0 / n_in) / 0.87962566)
    return (w, jnp.zeros(n_out))


def init_params(key: Any, obs_dim: int, hidden: tuple[int, ...]) -> dict[str, Any]:
    """Actor (trunk, mean and log-std heads) and the twin critics (stacked, leading axis 2)."""
    import jax
    import jax.numpy as jnp

    keys = iter(jax.random.split(key, 4 * (len(hidden) + 2) + 4))
    sizes = [obs_dim, *hidden]
    trunk = [_dense_init(next(keys), a, b) for a, b in zip(sizes[:-1], sizes[1:], strict=True)]
    actor = {
        "trunk": trunk,
        "mean": _dense_init(next(keys), hidden[-1], 2),
        "log_std": _dense_init(next(keys), hidden[-1], 2),
    }
    csizes = [obs_dim + 2, *hidden, 1]

    def one_critic() -> list[tuple[Any, Any]]:
        return [_dense_init(next(keys), a, b) for a, b in zip(csizes[:-1], csizes[1:], strict=True)]

    c1, c2 = one_critic(), one_critic()
    critic = jax.tree.map(lambda a, b: jnp.stack([a, b]), c1, c2)
    return {"actor": actor, "critic": critic}


def actor_forward(actor: dict[str, Any], obs: Any) -> tuple[Any, Any]:
    """(mean, log_std) of the pre-tanh Gaussian."""
    import jax.numpy as jnp

    x = obs
    for w, b in actor["trunk"]:
        x = jnp.maximum(x @ w + b, 0.0)
    mean = x @ actor["mean"][0] + actor["mean"][1]
    log_std = jnp.clip(x @ actor["log_std"][0] + actor["log_std"][1], LOG_STD_MIN, LOG_STD_MAX)
    return mean, log_std


def sample_action(actor: dict[str, Any], obs: Any, key: Any) -> tuple[Any, Any]:
    """A squashed sample ``tanh(u)`` and its log-probability (with the tanh correction)."""
    import jax
    import jax.numpy as jnp

    mean, log_std = actor_forward(actor, obs)
    std = jnp.exp(log_std)
    eps = jax.random.normal(key, mean.shape)
    u = mean + std * eps
    logp_u = jnp.sum(-0.5 * eps**2 - log_std - 0.5 * np.log(2 * np.pi), axis=-1)
    # log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)), stable for large |u|
    corr = jnp.sum(2.0 * (np.log(2.0) - u - jax.nn.softplus(-2.0 * u)), axis=-1)
    return jnp.tanh(u), logp_u - corr


def critic_forward(critic: Any, obs: Any, act: Any) -> Any:
    """Both critics' Q (2, batch)."""
    import jax
    import jax.numpy as jnp

    x = jnp.concatenate([obs, act], axis=-1)

    def one(layers: Any) -> Any:
        h = x
        for i, (w, b) in enumerate(layers):
            h = h @ w + b
            if i < len(layers) - 1:
                h = jnp.maximum(h, 0.0)
        return h[..., 0]

    return jax.vmap(one)(critic)


def host_actor(actor: dict[str, Any]) -> list[np.ndarray]:
    """The actor's weights as numpy arrays (trunk layers, then the mean and log-std heads), for acting on the host."""
    out = [np.asarray(x, dtype=np.float32) for w_b in actor["trunk"] for x in w_b]
    return out + [np.asarray(x, dtype=np.float32) for x in (*actor["mean"], *actor["log_std"])]


def sample_numpy(weights: list[np.ndarray], obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A squashed Gaussian sample ``tanh(mean + std * eps)`` (N, 2) from :func:`host_actor` weights."""
    x = np.asarray(obs, dtype=np.float32)
    for i in range(0, len(weights) - 4, 2):
        x = np.maximum(x @ weights[i] + weights[i + 1], 0.0)
    mean = x @ weights[-4] + weights[-3]
    log_std = np.clip(x @ weights[-2] + weights[-1], LOG_STD_MIN, LOG_STD_MAX)
    out: np.ndarray = np.tanh(mean + np.exp(log_std) * rng.standard_normal(mean.shape, dtype=np.float32))
    return out.astype(np.float32)


def to_numpy_policy(actor: dict[str, Any], meta: dict[str, Any]) -> NumpyPolicy:
    """The deployable actor: the trunk's layers and the mean head, ``tanh(mean)``."""
    layers = [(np.asarray(w, dtype=np.float64), np.asarray(b, dtype=np.float64)) for w, b in actor["trunk"]]
    layers.append((np.asarray(actor["mean"][0], dtype=np.float64), np.asarray(actor["mean"][1], dtype=np.float64)))
    return NumpyPolicy(layers, dict(meta))


def _init_state(opt: Any, params: dict[str, Any], init_alpha: float) -> dict[str, Any]:
    """The update's state at the start: the networks ``params``, the critics' targets (a copy), the temperature,
    the optimizer ``opt``'s states, no actor update yet."""
    import jax
    import jax.numpy as jnp

    log_alpha = jnp.asarray(np.log(init_alpha), dtype=jnp.float32)
    return {
        "params": params,
        "target": jax.tree.map(lambda x: x, params["critic"]),
        "log_alpha": log_alpha,
        "opt": {
            "actor": opt.init(params["actor"]),
            "critic": opt.init(params["critic"]),
            "alpha": opt.init(log_alpha),
        },
        "actor_updates": jnp.asarray(0.0, dtype=jnp.float32),
    }


def make_update(cfg: Any, fixed_alpha: float | None, demos: tuple[Any, Any] | None) -> Any:
    """The jitted ``update(state, batch (steps, B, ...), key, actor_on) -> (state, metrics)``."""
    import jax
    import jax.numpy as jnp
    import optax

    opt = optax.adam(cfg.learning_rate)
    gamma, tau, target_entropy = cfg.gamma, cfg.tau, cfg.target_entropy
    bc_weight = cfg.bc_weight if demos is not None else 0.0
    decay = max(1, cfg.bc_decay_updates)
    d_obs, d_act = demos if demos is not None else (jnp.zeros((1, 1)), jnp.zeros((1, 2)))
    n_demo = int(d_obs.shape[0])
    bsz = cfg.batch_size

    def one(carry: Any, xs: Any) -> tuple[Any, Any]:
        state, key, actor_on = carry
        batch = xs
        key, k1, k2, k3 = jax.random.split(key, 4)
        p = state["params"]
        alpha = jnp.exp(state["log_alpha"]) if fixed_alpha is None else jnp.asarray(fixed_alpha)
        # critics
        a_next, logp_next = sample_action(p["actor"], batch.next_obs, k1)
        q_next = jnp.min(critic_forward(state["target"], batch.next_obs, a_next), axis=0)
        y = batch.rew + gamma * (1.0 - batch.done) * (q_next - alpha * logp_next)
        y = jax.lax.stop_gradient(y)

        def critic_loss(c: Any) -> Any:
            q = critic_forward(c, batch.obs, batch.act)
            return 0.5 * jnp.sum(jnp.mean((q - y[None, :]) ** 2, axis=1))

        lc, gc = jax.value_and_grad(critic_loss)(p["critic"])
        upd, c_opt = opt.update(gc, state["opt"]["critic"], p["critic"])
        critic = optax.apply_updates(p["critic"], upd)

        # actor (+ the decaying BC term), with the updated critics
        idx = jax.random.randint(k3, (bsz,), 0, n_demo)
        lam = bc_weight * jnp.maximum(0.0, 1.0 - state["actor_updates"] / decay)

        def actor_loss(a_params: Any) -> tuple[Any, Any]:
            act, logp = sample_action(a_params, batch.obs, k2)
            q = jnp.min(critic_forward(critic, batch.obs, act), axis=0)
            loss = jnp.mean(alpha * logp - q)
            if bc_weight > 0:
                mean, _ = actor_forward(a_params, d_obs[idx])
                bc = jnp.mean((jnp.tanh(mean) - d_act[idx]) ** 2)
                loss = loss + lam * jax.lax.stop_gradient(jnp.mean(jnp.abs(q))) * bc
            return loss, logp

        (la, logp), ga = jax.value_and_grad(actor_loss, has_aux=True)(p["actor"])
        upd, a_opt_new = opt.update(ga, state["opt"]["actor"], p["actor"])
        actor_new = optax.apply_updates(p["actor"], upd)
        actor = jax.tree.map(lambda n, o: jnp.where(actor_on, n, o), actor_new, p["actor"])
        a_opt = jax.tree.map(lambda n, o: jnp.where(actor_on, n, o), a_opt_new, state["opt"]["actor"])

        # temperature
        log_alpha, al_opt = state["log_alpha"], state["opt"]["alpha"]
        if fixed_alpha is None:
            target = jax.lax.stop_gradient(-logp - target_entropy)
            g_alpha = jax.grad(lambda la_: jnp.mean(la_ * target))(log_alpha)
            upd, al_new = opt.update(g_alpha, al_opt, log_alpha)
            log_alpha = jnp.where(actor_on, optax.apply_updates(log_alpha, upd), log_alpha)
            al_opt = jax.tree.map(lambda n, o: jnp.where(actor_on, n, o), al_new, al_opt)
        target_c = jax.tree.map(lambda t, c: (1.0 - tau) * t + tau * c, state["target"], critic)
        new_state = {
            "params": {"actor": actor, "critic": critic},
            "target": target_c,
            "log_alpha": log_alpha,
            "opt": {"actor": a_opt, "critic": c_opt, "alpha": al_opt},
            "actor_updates": state["actor_updates"] + actor_on.astype(jnp.float32),
        }
        return (new_state, key, actor_on), jnp.stack([lc, la, alpha])

    @jax.jit
    def update(state: Any, batch: Batch, key: Any, actor_on: Any) -> tuple[Any, Any, Any]:
        (state, key, _), metrics = jax.lax.scan(one, (state, key, actor_on), batch)
        return state, key, metrics.mean(axis=0)

    update.init_state = functools.partial(_init_state, opt)  # type: ignore[attr-defined]
    return update


def _save_state(path: pathlib.Path, state: Any, extra: dict[str, Any]) -> None:
    """The update's state (its pytree's leaves in order) and ``extra`` arrays to ``path`` (a plain ``.npz``)."""
    import jax

    arrays: dict[str, Any] = {f"leaf{i}": np.asarray(x) for i, x in enumerate(jax.tree.leaves(state))}
    np.savez(path, **arrays, **extra)


def _load_state(path: pathlib.Path, like: Any) -> tuple[Any, Any]:
    import jax
    import jax.numpy as jnp

    z = np.load(path, allow_pickle=False)
    treedef = jax.tree.structure(like)
    n = len(jax.tree.leaves(like))
    return jax.tree.unflatten(treedef, [jnp.asarray(z[f"leaf{i}"]) for i in range(n)]), z


def bc_fit(actor: dict[str, Any], obs: np.ndarray, act: np.ndarray, iterations: int, lr: float, seed: int) -> Any:
    """Behavior cloning of the actor's ``tanh(mean)`` on (obs, act), Adam, batches of 256."""
    import jax
    import jax.numpy as jnp
    import optax

    opt = optax.adam(lr)
    st = opt.init(actor)

    @jax.jit
    def step(a: Any, s: Any, o: Any, t: Any) -> tuple[Any, Any, Any]:
        loss, g = jax.value_and_grad(lambda p: jnp.mean((jnp.tanh(actor_forward(p, o)[0]) - t) ** 2))(a)
        u, s = opt.update(g, s, a)
        return optax.apply_updates(a, u), s, loss

    rng = np.random.default_rng(seed)
    for _ in range(iterations):
        idx = rng.integers(0, len(obs), size=min(256, len(obs)))
        actor, st, _ = step(actor, st, obs[idx], act[idx])
    return actor


class FastSAC:
    """SAC (sac) or SAC from behavior cloning (sac_bc) with the jitted update of :func:`make_update`, as a
    :class:`~hybridnav.learning.loop.Trainer`: one advance is one vector-env step and (once learning has started)
    one update of ``gradient_steps`` gradient steps. ``demos``: sac_bc's demonstrations."""

    per_advance = False

    def __init__(self, cfg: TrainConfig, demos: Demonstrations | None = None) -> None:
        import jax
        import jax.numpy as jnp

        from hybridnav.envs.nav import NavVectorEnv

        self.cfg, self.demos = cfg, demos
        self.kind = f"fast-{cfg.method}"
        self.env_config = env_config(cfg)
        self.venv = NavVectorEnv(cfg.n_envs, self.env_config)
        # one core for the simulator, the other for the update running beside it (numba's two threads would fight it)
        self.venv.sim.parallel = False
        self.obs_dim = int(np.prod(self.venv.single_observation_space.shape or (0,)))
        self.bc = cfg.method == "sac_bc"
        fixed = None
        ent = ent_coef_of(cfg)
        self.init_alpha = 1.0
        if ent.startswith("auto_"):
            self.init_alpha = float(ent[5:])
        elif ent != "auto":
            fixed = float(ent)
        use_demos = self.bc and demos is not None and cfg.bc_weight > 0
        d = (jnp.asarray(demos.obs), jnp.asarray(demos.act)) if use_demos and demos is not None else None
        self.update = make_update(cfg, fixed, d)
        key = jax.random.PRNGKey(cfg.seed)
        self.key, k_init = jax.random.split(key)
        self.params = init_params(k_init, self.obs_dim, tuple(cfg.net_arch))
        self.rb = ReplayBuffer(cfg.buffer_size, self.obs_dim)
        self.rng = np.random.default_rng(cfg.seed)
        self._steps = 0
        self._updates = 0
        self.state: Any = None
        self.obs: np.ndarray | None = None
        self.acc = np.zeros(cfg.n_envs)
        self.metrics: Any = np.zeros(3)
        self.acting: list[np.ndarray] = []
        self.pending: Any = None

    @property
    def steps(self) -> int:
        return self._steps

    @property
    def planned(self) -> int:
        return self.cfg.steps

    @property
    def updates(self) -> int:
        return self._updates

    def meta(self) -> dict[str, Any]:
        return {"trainer": "fast"}

    def start(self, meta: dict[str, Any], say: Any) -> None:
        cfg, demos = self.cfg, self.demos
        if self.bc and demos is not None:
            self.params["actor"] = bc_fit(
                self.params["actor"], demos.obs, demos.act, cfg.bc_iterations, cfg.learning_rate, cfg.seed
            )
            meta["bc"] = {"pairs": int(len(demos.obs)), "iterations": cfg.bc_iterations}
            if (
                cfg.demo_replay
                and demos.reward is not None
                and demos.next_obs is not None
                and demos.terminated is not None
            ):
                self.rb.add(demos.obs, demos.act, demos.reward, demos.next_obs, demos.terminated.astype(np.float32))
                meta["demo_transitions_in_buffer"] = int(len(demos.obs))
        self.state = self.update.init_state(self.params, self.init_alpha)

    def restore(self, ck: Checkpoint) -> str:
        import jax

        cfg = self.cfg
        like = self.update.init_state(self.params, self.init_alpha)
        try:
            self.state, z = _load_state(ck.parts["state"], like)
            self.rb.restore(z)
        except (KeyError, ValueError) as e:
            raise CheckpointError(
                f"{ck.parts['state']}: does not fit this run ({e}); resume with the config the run was started "
                "with (net_arch, buffer_size, beams), or start again with --overwrite"
            ) from e
        self._steps = int(z["steps"][0])
        self.rng = np.random.default_rng([cfg.seed, self._steps])
        self.key = jax.random.PRNGKey(cfg.seed + self._steps)
        return f"{self._steps} env steps, {len(self.rb)} transitions in the replay buffer"

    def finished(self) -> bool:
        return self._steps >= self.cfg.steps

    def advance(self, until: int, stop: Any) -> Advance:
        import jax.numpy as jnp

        cfg, n = self.cfg, self.cfg.n_envs
        if self.obs is None:
            self.obs, _ = self.venv.reset(seed=cfg.seed + self._steps)
            # JAX dispatches the update asynchronously and runs it on its own thread: the robots act with a numpy
            # copy of the actor taken before the update in flight, so the simulator steps on one core while the
            # update runs on the other (the actions lag the newest weights by one update)
            self.acting = host_actor(self.state["params"]["actor"])
        obs = self.obs
        if self._steps < cfg.learning_starts and not self.bc:
            action = self.rng.uniform(-1.0, 1.0, (n, 2)).astype(np.float32)
        else:
            action = sample_numpy(self.acting, obs, self.rng)
        nxt, r, te, tr, info = self.venv.step(action.astype(np.float64))
        done = te | tr
        real_next = nxt
        adv = Advance()
        if done.any():
            real_next = nxt.copy()
            real_next[done] = info["final_obs"][done]
            fi = info["final_info"]
            for i in np.flatnonzero(done):
                adv.returns.append(float(self.acc[i] + r[i]))
                adv.successes.append(bool(fi["success"][i]))
        self.acc = np.where(done, 0.0, self.acc + r)
        self.rb.add(obs, action, r.astype(np.float32), real_next, te.astype(np.float32))
        self.obs = nxt
        self._steps += n
        if self._steps >= cfg.learning_starts and len(self.rb) >= cfg.batch_size:
            batch = self.rb.sample(self.rng, cfg.gradient_steps, cfg.batch_size)
            if self.pending is not None:
                self.acting = host_actor(self.pending)  # the previous update's actor (done by now, or nearly)
            warm = cfg.critic_warmup_steps if self.bc else 0
            self.state, self.key, self.metrics = self.update(
                self.state, batch, self.key, jnp.asarray(self._steps > warm)
            )
            self.pending = self.state["params"]["actor"]
            self._updates += cfg.gradient_steps
        return adv

    def figures(self) -> dict[str, Any]:
        m = self.metrics  # (waits for the update in flight)
        return {"critic_loss": float(m[0]), "actor_loss": float(m[1]), "ent_coef": float(m[2])}

    def policy(self, meta: dict[str, Any]) -> NumpyPolicy:
        return to_numpy_policy(self.state["params"]["actor"], meta)

    def parts(self) -> dict[str, Part]:
        arrays = {**self.rb.arrays(), "steps": np.array([self._steps])}
        state = self.state
        return {"state": (".npz", lambda p: _save_state(p, state, arrays))}

    def close(self) -> None:
        """Nothing to release."""
