"""``hybridnav bench train``: SAC training throughput, ours against plain SBX on the same vector env, same run.

For each (n_envs, gradient_steps) setting, both at the same update ratio (gradient steps per env step), it times
``model.learn`` of (a) ``hybridnav train`` (progress, periodic deterministic evaluation, checkpoints, TensorBoard
off) and (b) SBX's ``SAC`` alone on :class:`~hybridnav.envs.sb3.SB3VecEnv` with the same hyperparameters, and
reports env steps/s, gradient steps/s and our ratio to SBX. JIT compilation is inside both windows.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable, Sequence
from typing import Any

#: (n_envs, gradient steps per vector step): the default 8 x 2, and 4x both (the same 0.25 updates per env step)
TRAIN_SETTINGS = ((8, 2), (32, 8))


def _plain_sbx(map_name: str, steps: int, n_envs: int, gradient_steps: int, seed: int) -> float:
    from sbx import SAC

    from hybridnav.envs.sb3 import SB3VecEnv
    from hybridnav.learning.config import TrainConfig, env_config
    from hybridnav.learning.sbx_trainer import sb3_logger, sbx_sac_kwargs

    cfg = TrainConfig(map=map_name, n_envs=n_envs, gradient_steps=gradient_steps, seed=seed)
    venv = SB3VecEnv(n_envs, env_config(cfg))
    venv.seed(seed)
    model = SAC("MlpPolicy", venv, learning_rate=cfg.learning_rate, **sbx_sac_kwargs(cfg))
    model.set_logger(sb3_logger(None))
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    return time.perf_counter() - t0


def bench_train(
    map_name: str = "map2",
    steps: int = 40_000,
    settings: Sequence[tuple[int, int]] = TRAIN_SETTINGS,
    seed: int = 0,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """One record per setting: ours and plain SBX, env steps/s and gradient steps/s, and the ratio."""
    from hybridnav.learning.config import TrainConfig
    from hybridnav.learning.train import train
    from hybridnav.threads import single_blas_thread

    single_blas_thread()
    recs = []
    for n_envs, gs in settings:
        cfg = TrainConfig(
            map=map_name,
            method="sac",
            steps=steps,
            seed=seed,
            n_envs=n_envs,
            gradient_steps=gs,
            tensorboard=False,
            log_every=10**9,
            checkpoint_every=10**9,
        )
        with tempfile.TemporaryDirectory() as tmp:
            s = train(cfg, tmp, progress=False)
        ours = s["learn_env_steps_per_s"]
        plain = steps / _plain_sbx(map_name, steps, n_envs, gs, seed)
        ratio = gs / n_envs
        rec = {
            "case": "sac_train",
            "map": map_name,
            "n_envs": n_envs,
            "gradient_steps": gs,
            "updates_per_env_step": ratio,
            "steps": steps,
            "ours_env_steps_per_s": ours,
            "ours_gradient_steps_per_s": ours * ratio,
            "sbx_env_steps_per_s": plain,
            "sbx_gradient_steps_per_s": plain * ratio,
            "ours_over_sbx": ours / plain,
        }
        recs.append(rec)
        if progress:
            progress(rec)
    return recs
