"""Ray as a backend: the same seeded episodes as the local pool, method by method; an episode that fails on a Ray
worker reaches the caller as the project's own error, not a hang."""

from __future__ import annotations

import pathlib
import time
from collections.abc import Iterator

import pytest

from hybridnav.cli import main
from hybridnav.distributed import Backend
from hybridnav.eval.runner import evaluate
from hybridnav.eval.spec import RunSpec

RAY = Backend("ray")


@pytest.fixture(scope="module")
def ray_instance() -> Iterator[None]:
    """One local Ray instance (2 CPUs, no dashboard) for the module."""
    from hybridnav.distributed import import_ray, ray_init

    started = ray_init(None, 2)
    yield
    if started:
        import_ray().shutdown()


def _episodes(recs: list) -> list[tuple]:
    return [(r.index, r.success, r.collision, r.steps, round(r.reward, 9)) for r in sorted(recs, key=lambda r: r.index)]


@pytest.mark.parametrize(
    ("method", "options"),
    [("navigation", {"pose": "noisy"}), ("hybrid", {"detector": "threshold"}), ("sac", {}), ("dagger", {})],
)
def test_ray_and_the_local_pool_give_the_same_episodes(ray_instance: None, method: str, options: dict) -> None:
    _, local = evaluate(RunSpec.create(method, "map2", 3, 7, options=options, workers=1), progress=False)
    _, on_ray = evaluate(RunSpec.create(method, "map2", 3, 7, options=options, backend=RAY), progress=False)
    assert _episodes(on_ray) == _episodes(local)


def test_lockstep_on_ray_gives_the_same_episodes(ray_instance: None) -> None:
    run = RunSpec.create("hybrid", "map2", 4, 7, options={"detector": "threshold"}, workers=1)
    _, local = evaluate(run, progress=False)
    _, on_ray = evaluate(RunSpec.create("hybrid", "map2", 4, 7, options={"detector": "threshold"},
                                        backend=Backend("ray", lockstep=2)), progress=False)  # fmt: skip
    assert _episodes(on_ray) == _episodes(local)


def test_an_episode_that_fails_on_ray_is_a_clear_error_not_a_hang(
    ray_instance: None, tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from hybridnav.sim.engine import SpawnError

    # a world whose free space is too small to place the robot: building it works, resetting an episode fails
    world = tmp_path / "full.yaml"
    world.write_text("bounds: [0, 0, 1, 1]\nboxes: [{center: [0.5, 0.5], size: [0.98, 0.98]}]\n")
    t0 = time.monotonic()
    with pytest.raises(SpawnError):
        evaluate(RunSpec.create("navigation", str(world), 4, backend=RAY, pose="ground_truth"), progress=False)
    assert time.monotonic() - t0 < 120
    rc = main(["evaluate", "--map", str(world), "--episodes", "2", "--backend", "ray"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and err[-1].startswith("hybridnav evaluate: error: ") and "Traceback" not in "\n".join(err)


def test_without_ray_the_backend_says_how_to_install_it(monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    from hybridnav.config import ConfigError
    from hybridnav.distributed import import_ray

    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(ConfigError, match=r"pip install 'hybridnav\[ray\]'"):
        import_ray()


SWEEP = """
base:
  map: map1
  method: sac
  steps: 2400
  n_envs: 8
  net_arch: [32, 32]
  learning_starts: 400
  eval_every: 800
  eval_episodes: 3
  log_every: 800
  checkpoint_every: 1200
  tensorboard: false
  env_overrides: {task: {max_steps: 150}}
space:
  learning_rate: {loguniform: [1.0e-4, 1.0e-3]}
  batch_size: {choice: [64, 128]}
trials: 3
minutes: 30
grace_evals: 1
"""


def test_a_tiny_sweep_runs_writes_its_results_and_resumes(ray_instance: None, tmp_path: pathlib.Path) -> None:
    import json

    from hybridnav.learning.sweep import load_sweep, run_sweep

    cfg = tmp_path / "sweep.yaml"
    cfg.write_text(SWEEP)
    sweep = load_sweep(cfg)
    out = tmp_path / "out"
    first = run_sweep(sweep, out, progress=False)
    assert len(first["trials"]) == 3 and not first["resumed"]
    for name in ("best_config.yaml", "best_policy.npz", "results.md", "results.json", "results.png"):
        assert (out / name).stat().st_size > 0, name
    best = first["best"]
    assert best["success_rate"] == max(t["success_rate"] for t in first["trials"])
    assert all(1e-4 <= t["config"]["learning_rate"] <= 1e-3 and t["config"]["batch_size"] in (64, 128)
               for t in first["trials"])  # fmt: skip
    # the best config is a training config: hybridnav train --config best_config.yaml
    assert (
        main(["train", "--config", str(out / "best_config.yaml"), "--steps", "800", "--out", str(tmp_path / "t")]) == 0
    )
    # running it again resumes the finished sweep: nothing trains again, the same results
    stamps = {p: p.stat().st_mtime_ns for p in (out / "trials").glob("*/train.json")}
    t0 = time.monotonic()
    again = run_sweep(sweep, out, progress=False)
    assert again["resumed"] and len(again["trials"]) == 3 and again["best"]["config"] == best["config"]
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps
    assert time.monotonic() - t0 < 60
    assert json.loads((out / "results.json").read_text())["complete"]


def test_unknown_sweep_fields_name_the_close_matches(tmp_path: pathlib.Path) -> None:
    from hybridnav.config import ConfigError
    from hybridnav.learning.sweep import load_sweep

    for text, says in (
        ("space: {learning_rat: {uniform: [0.1, 0.2]}}", "did you mean 'learning_rate'"),
        ("base: {mapp: map1}\nspace: {tau: 0.01}", "did you mean 'map'"),
        ("space: {tau: {gauss: [0, 1]}}", "choice | uniform | loguniform | randint"),
        ("space: {tau: {uniform: [0.2, 0.1]}}", "low < high"),
        ("space: {batch_size: {choice: [64, big]}}", "batch_size: expected an integer"),
        ("trails: 3\nspace: {tau: 0.01}", "did you mean 'trials'"),
    ):
        f = tmp_path / "s.yaml"
        f.write_text(text)
        with pytest.raises(ConfigError, match=says):
            load_sweep(f)


def test_the_beams_experiment_trains_its_cells_as_ray_tasks(ray_instance: None, tmp_path: pathlib.Path) -> None:
    from hybridnav.learning.config import TrainConfig
    from hybridnav.learning.experiment import beams_experiment

    base = TrainConfig(
        steps=1_600, n_envs=4, learning_starts=400, log_every=400, eval_every=10**9, eval_episodes=2,
        checkpoint_every=10**9, env_overrides={"task": {"max_steps": 150}}, tensorboard=False, net_arch=(32, 32),
    )  # fmt: skip
    kw = {"maps": ["map1"], "beams": [8], "methods": ["sac"], "seeds": [0, 1], "base": base, "progress": False}
    res = beams_experiment(tmp_path, backend=RAY, **kw)  # type: ignore[arg-type]
    assert sorted(r["seed"] for r in res["runs"]) == [0, 1] and all(r["env_steps"] == 1_600 for r in res["runs"])
    assert (tmp_path / "map1_beams.png").stat().st_size > 0


@pytest.mark.slow
def test_an_interrupted_sweep_resumes_its_unfinished_trials(tmp_path: pathlib.Path) -> None:
    import json
    import signal
    import subprocess
    import sys

    cfg = tmp_path / "sweep.yaml"
    cfg.write_text(SWEEP.replace("trials: 3", "trials: 4"))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "hybridnav.cli", "sweep", "--config", str(cfg), "--out", str(out)]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 180
    while not (out / "results.json").exists():  # the first trial has finished
        assert time.monotonic() < deadline and p.poll() is None
        time.sleep(0.5)
    p.send_signal(signal.SIGINT)
    text = p.communicate(timeout=120)[0]
    first = json.loads((out / "results.json").read_text())
    assert not first["complete"] and "run the same command again" in text, text[-2000:]
    assert main(["sweep", "--config", str(cfg), "--out", str(out)]) == 0
    done = json.loads((out / "results.json").read_text())
    assert done["complete"] and done["resumed"] and len(done["trials"]) == 4
    assert all(t["success_rate"] is not None for t in done["trials"])
