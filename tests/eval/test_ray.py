"""Ray as a backend: the same seeded episodes as the local pool, method by method; an episode that fails on a Ray
worker reaches the caller as the project's own error, not a hang."""

from __future__ import annotations

import pathlib
import time

import pytest

from extras_skip import needs_extra
from hybridnav.cli import main
from hybridnav.distributed import Backend
from hybridnav.eval.runner import evaluate
from hybridnav.eval.spec import RunSpec

RAY = Backend("ray")


def _episodes(recs: list) -> list[tuple]:
    return [(r.index, r.success, r.collision, r.steps, round(r.reward, 9)) for r in sorted(recs, key=lambda r: r.index)]


@pytest.mark.parametrize(
    ("method", "options"),
    [("navigation", {"pose": "noisy"}), ("hybrid", {"detector": "threshold"}), ("sac", {}), ("dagger", {})],
)
@needs_extra("ray")
def test_ray_and_the_local_pool_give_the_same_episodes(ray_instance: None, method: str, options: dict) -> None:
    _, local = evaluate(RunSpec.create(method, "map2", 3, 7, options=options, workers=1), progress=False)
    _, on_ray = evaluate(RunSpec.create(method, "map2", 3, 7, options=options, backend=RAY), progress=False)
    assert _episodes(on_ray) == _episodes(local)


@needs_extra("ray")
def test_lockstep_on_ray_gives_the_same_episodes(ray_instance: None) -> None:
    run = RunSpec.create("hybrid", "map2", 4, 7, options={"detector": "threshold"}, workers=1)
    _, local = evaluate(run, progress=False)
    _, on_ray = evaluate(RunSpec.create("hybrid", "map2", 4, 7, options={"detector": "threshold"},
                                        backend=Backend("ray", lockstep=2)), progress=False)  # fmt: skip
    assert _episodes(on_ray) == _episodes(local)


@needs_extra("ray")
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


@needs_extra("ray")
def test_sigterm_mid_evaluation_on_a_local_ray_leaves_no_ray_process(tmp_path: pathlib.Path) -> None:
    """The local Ray instance an evaluation starts (its GCS, raylet and workers) ends with the command."""
    import os

    from orphans import assert_no_orphans, signal_mid_run

    args = ["evaluate", "--backend", "ray", "--workers", "2", "--episodes", "400", "--map", "map2"]
    o = signal_mid_run(args, dict(os.environ), tmp_path / "ray.log", children=4, after_s=6.0, settle_s=20.0)
    assert_no_orphans(o)
    assert o.started >= 4
