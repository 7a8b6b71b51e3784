"""The paper's LiDAR-beams experiment: its cells train as Ray tasks."""

from __future__ import annotations

import pathlib

import pytest

from hybridnav.distributed import Backend

RAY = Backend("ray")


@pytest.mark.slow  # ~20 s with its Ray
def test_the_beams_experiment_trains_its_cells_as_ray_tasks(ray_instance: None, tmp_path: pathlib.Path) -> None:
    from hybridnav.experiments.beams import beams_experiment
    from hybridnav.learning.config import TrainConfig

    base = TrainConfig(
        steps=1_600, n_envs=4, learning_starts=400, log_every=400, eval_every=10**9, eval_episodes=2,
        checkpoint_every=10**9, env_overrides={"task": {"max_steps": 150}}, tensorboard=False, net_arch=(32, 32),
    )  # fmt: skip
    kw = {"maps": ["map1"], "beams": [8], "methods": ["sac"], "seeds": [0, 1], "base": base, "progress": False}
    res = beams_experiment(tmp_path, backend=RAY, **kw)  # type: ignore[arg-type]
    assert sorted(r["seed"] for r in res["runs"]) == [0, 1] and all(r["env_steps"] == 1_600 for r in res["runs"])
    assert (tmp_path / "map1_beams.png").stat().st_size > 0
