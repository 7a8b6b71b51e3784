"""``hybridnav train``: SAC (SBX), optionally started from behavior cloning, on the native vector env.

Progress every ``log_every`` env steps (env steps/s, gradient steps/s, mean episode reward and success over the
last 100 episodes, ETA); deterministic evaluation of the numpy policy every ``eval_every`` steps; checkpoints
(model + replay buffer) written atomically; ``resume`` continues from the last checkpoint; the final
``policy.npz`` is the deployable numpy actor.
"""

from __future__ import annotations

import json
import os
import pathlib
import sys
import time
from collections import deque
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

import numpy as np

from hybridnav.learning.policy import NumpyPolicy, from_sbx_params


@dataclass(frozen=True)
class TrainConfig:
    """SAC hyperparameters (Eqs. 7-9: twin critics with targets, learned temperature, target entropy -2)."""

    map: str = "map1"
    beams: int = 24
    method: Literal["sac", "sac_bc", "bc"] = "sac"
    steps: int = 100_000
    seed: int = 0
    n_envs: int = 8
    net_arch: tuple[int, ...] = (256, 256)
    learning_rate: float = 3e-4
    batch_size: int = 256
    buffer_size: int = 300_000
    gamma: float = 0.99
    tau: float = 0.005
    learning_starts: int = 2_000
    #: gradient steps per vector-env step (each vector step is n_envs env steps)
    gradient_steps: int = 2
    target_entropy: float = -2.0
    demo_episodes: int = 20
    bc_iterations: int = 500
    #: sac_bc: update only the critics for this many env steps, so an untrained critic does not undo the BC actor
    critic_warmup_steps: int = 20_000
    #: SAC's temperature: "auto" learns it from 1.0; "auto_X" from X (sac_bc starts low so the entropy bonus does
    #: not swamp the cloned actor); a float fixes it
    ent_coef: str = "auto"
    log_every: int = 5_000
    eval_every: int = 20_000
    eval_episodes: int = 20
    checkpoint_every: int = 20_000
    env_overrides: dict[str, Any] = field(default_factory=dict)


def _env_kwargs(cfg: TrainConfig) -> dict[str, Any]:
    kw: dict[str, Any] = {"map": cfg.map, "lidar": {"beams": cfg.beams}}
    for k, v in cfg.env_overrides.items():
        kw[k] = {**kw[k], **v} if isinstance(v, dict) and isinstance(kw.get(k), dict) else v
    return kw


def evaluate_policy(
    policy: NumpyPolicy, env_kwargs: dict[str, Any], episodes: int, seed: int, slope: float = 1.0
) -> dict[str, float]:
    """Deterministic episodes of the numpy policy: success rate and mean reward."""
    from hybridnav.envs.nav import NavEnv

    env = NavEnv(**env_kwargs)
    succ, rew = 0, []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        total, done = 0.0, False
        while not done:
            obs, r, te, tr, info = env.step(policy.act(obs, slope))
            total += r
            done = te or tr
        succ += int(info["success"])
        rew.append(total)
    return {"success_rate": succ / episodes, "mean_reward": float(np.mean(rew))}


def _atomic_save(model: Any, path: pathlib.Path) -> None:
    """Save the model next to ``path`` and rename it over ``path``: a crash never leaves half a checkpoint."""
    tmp = path.with_name(path.stem + ".tmp.zip")
    model.save(tmp)
    os.replace(tmp, path)


def train(cfg: TrainConfig, out: str | pathlib.Path, resume: bool = False, progress: bool = True) -> dict[str, Any]:
    """Train and write ``out``/policy.npz, checkpoint.zip (+ replay buffer), train.json; returns the summary."""
    from sbx import SAC
    from stable_baselines3.common.callbacks import BaseCallback

    from hybridnav.envs.sb3 import SB3VecEnv

    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    env_kwargs = _env_kwargs(cfg)
    venv = SB3VecEnv(cfg.n_envs, **env_kwargs)
    venv.seed(cfg.seed)
    ckpt = out / "checkpoint.zip"
    buf = out / "replay_buffer.pkl"
    meta = {
        "map": cfg.map,
        "beams": cfg.beams,
        "method": cfg.method,
        "seed": cfg.seed,
        "command": f"hybridnav train --map {cfg.map} --beams {cfg.beams} --method {cfg.method} "
        f"--steps {cfg.steps} --seed {cfg.seed} --out {out}",
    }
    history: list[dict[str, Any]] = []
    t_start = time.perf_counter()
    if resume and ckpt.exists():
        model = SAC.load(ckpt, env=venv)
        if buf.exists():
            model.load_replay_buffer(buf)
        hist_path = out / "train.json"
        if hist_path.exists():
            history = json.loads(hist_path.read_text()).get("history", [])
    else:
        lr: Any = cfg.learning_rate
        if cfg.method == "sac_bc" and cfg.critic_warmup_steps > 0:
            warm = min(1.0, cfg.critic_warmup_steps / max(cfg.steps, 1))

            def lr(progress_remaining: float) -> float:
                # the actor keeps its BC weights (rate 0) until the critics have learned something
                return 0.0 if 1.0 - progress_remaining < warm else cfg.learning_rate

        model = SAC(
            "MlpPolicy",
            venv,
            learning_rate=lr,
            qf_learning_rate=cfg.learning_rate,
            ent_coef=cfg.ent_coef,
            buffer_size=cfg.buffer_size,
            batch_size=cfg.batch_size,
            gamma=cfg.gamma,
            tau=cfg.tau,
            learning_starts=cfg.learning_starts,
            gradient_steps=cfg.gradient_steps,
            target_entropy=cfg.target_entropy,
            seed=cfg.seed,
            policy_kwargs={"net_arch": list(cfg.net_arch)},
            verbose=0,
        )
        if cfg.method in ("sac_bc", "bc"):
            from hybridnav.envs.nav import NavEnv
            from hybridnav.learning.bc import behavior_clone
            from hybridnav.learning.demos import record_seeker

            # the observation-only expert: its actions are a function of what the policy sees
            demos = record_seeker(NavEnv(**env_kwargs), cfg.demo_episodes, seed=10_000 + cfg.seed)
            demos.save(out / "demos.npz")
            bc = behavior_clone(model, demos, iterations=cfg.bc_iterations, rng=np.random.default_rng(cfg.seed))
            meta["bc"] = asdict(bc) | {"pairs": int(len(demos.obs))}

            if progress:
                print(
                    f"BC on {len(demos.obs)} pairs: held-out MSE {bc.initial_val_mse:.3f} -> {bc.val_mse:.4f}",
                    file=sys.stderr,
                )

    def policy_now() -> NumpyPolicy:
        return from_sbx_params(model.policy.actor_state.params, {**meta, "steps": int(model.num_timesteps)})

    class Progress(BaseCallback):  # type: ignore[misc]
        def __init__(self) -> None:
            super().__init__()
            self.returns: deque[float] = deque(maxlen=100)
            self.success: deque[float] = deque(maxlen=100)
            self.acc = np.zeros(cfg.n_envs)
            self.t0 = time.perf_counter()
            self.s0 = model.num_timesteps
            self.next_log = model.num_timesteps + cfg.log_every
            self.next_eval = model.num_timesteps + cfg.eval_every
            self.next_ckpt = model.num_timesteps + cfg.checkpoint_every

        def _on_step(self) -> bool:
            self.acc += self.locals["rewards"]
            for i, d in enumerate(self.locals["dones"]):
                if d:
                    self.returns.append(float(self.acc[i]))
                    self.success.append(float(self.locals["infos"][i].get("is_success", False)))
                    self.acc[i] = 0.0
            n = self.num_timesteps
            if n >= self.next_log:
                self.next_log += cfg.log_every
                el = time.perf_counter() - self.t0
                sps = (n - self.s0) / max(el, 1e-9)
                eta = (cfg.steps - n) / max(sps, 1e-9)
                grad = model._n_updates if hasattr(model, "_n_updates") else 0
                rec = {
                    "steps": n,
                    "env_steps_per_s": sps,
                    "gradient_steps": int(grad),
                    "mean_reward": float(np.mean(self.returns)) if self.returns else None,
                    "success_rate": float(np.mean(self.success)) if self.success else None,
                    "wall_s": time.perf_counter() - t_start,
                }
                history.append(rec)
                if progress:
                    print(
                        f"{n:>8d} steps  {sps:7.0f} env steps/s  {grad:>7d} grad steps  reward "
                        f"{rec['mean_reward'] if rec['mean_reward'] is not None else float('nan'):8.1f}  success "
                        f"{rec['success_rate'] if rec['success_rate'] is not None else float('nan'):.2f}  "
                        f"ETA {eta / 60:5.1f} min",
                        file=sys.stderr,
                    )
            if n >= self.next_eval:
                self.next_eval += cfg.eval_every
                ev = evaluate_policy(policy_now(), env_kwargs, cfg.eval_episodes, seed=50_000)
                history.append({"steps": n, "eval": ev})
                if progress:
                    print(
                        f"{n:>8d} steps  eval: success {ev['success_rate']:.2f}, reward {ev['mean_reward']:.1f}",
                        file=sys.stderr,
                    )
            if n >= self.next_ckpt:
                self.next_ckpt += cfg.checkpoint_every
                _atomic_save(model, ckpt)
                model.save_replay_buffer(buf)
            return True

    remaining = max(0, cfg.steps - int(model.num_timesteps))
    if cfg.method != "bc" and remaining > 0:
        model.learn(total_timesteps=remaining, callback=Progress(), reset_num_timesteps=False)
        _atomic_save(model, ckpt)
        model.save_replay_buffer(buf)
    policy = policy_now()
    policy.save(out / "policy.npz")
    final = evaluate_policy(policy, env_kwargs, cfg.eval_episodes, seed=50_000)
    summary = {
        "config": asdict(cfg),
        "meta": meta,
        "final_eval": final,
        "history": history,
        "env_steps": int(model.num_timesteps),
        "wall_s": time.perf_counter() - t_start,
    }
    tmp = out / "train.json.tmp"
    tmp.write_text(json.dumps(summary, indent=1))
    os.replace(tmp, out / "train.json")
    return summary
