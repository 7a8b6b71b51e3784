"""Hyperparameter sweeps on Ray Tune: a tiny sweep writes its results and resumes; unknown fields name the close
matches; an interrupted sweep resumes its unfinished trials."""

from __future__ import annotations

import pathlib
import time

import pytest

from hybridnav.cli import main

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


@pytest.mark.slow  # ~45 s with its Ray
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
