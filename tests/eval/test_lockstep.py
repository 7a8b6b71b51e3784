"""Episodes in lockstep give the one-at-a-time runner's records: identical, seed for seed, with the exact and the
threshold detectors (under the paper's conditions: AMCL, the marked target, latency with jitter); with the ONNX
detector the batch's detections agree with one frame at a time to 1e-3 px."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from extras_skip import needs_extra
from hybridnav.conditions import paper_conditions
from hybridnav.config import ConfigError
from hybridnav.distributed import Backend
from hybridnav.eval.runner import evaluate
from hybridnav.eval.spec import RunSpec


def _records(method: str, detector: str, lockstep: int, workers: int = 1, episodes: int = 5) -> list[dict]:
    run = RunSpec.create(
        method,
        "map2",
        episodes,
        3,
        detector=detector,
        conditions=paper_conditions(),
        max_steps=120,
        backend=Backend(lockstep=lockstep),
        workers=workers,
        keep_trajectories=episodes,
    )
    _, records = evaluate(run, progress=False)
    return [dataclasses.asdict(r) for r in records]


@pytest.mark.parametrize(("method", "detector"), [("hybrid", "threshold"), ("sac_bc", "exact")])
def test_lockstep_records_equal_one_at_a_time(method: str, detector: str) -> None:
    alone = _records(method, detector, lockstep=1)
    together = _records(method, detector, lockstep=3)  # 5 episodes in 3 slots: slots are reused
    assert together == alone
    assert len({r["steps"] for r in alone}) > 1  # episodes of different lengths ran side by side


def test_lockstep_on_worker_processes_gives_the_same_records() -> None:
    assert _records("hybrid", "threshold", lockstep=2, workers=2, episodes=4) == _records(
        "hybrid", "threshold", lockstep=1, episodes=4
    )


@needs_extra("detect")
def test_batched_onnx_detections_agree_with_one_frame_at_a_time() -> None:
    from hybridnav.bench.detect import bench_frames
    from hybridnav.perception.detectors import shipped_model_path
    from hybridnav.perception.onnx_detector import OnnxDetector

    det = OnnxDetector(shipped_model_path(), threads=1)
    frames = bench_frames(24, seed=5)
    single = [det.raw_detections(f) for f in frames]
    batch = det.raw_detections_batch(frames)
    assert det.batch_session() is not None and det.batch_session() is not det.session
    assert sum(len(d) for d in single) >= 12  # the target is in most frames
    for a, b in zip(single, batch, strict=True):
        assert a.shape == b.shape
        np.testing.assert_allclose(a[:, :4], b[:, :4], atol=1e-3)  # boxes, px
        np.testing.assert_allclose(a[:, 4], b[:, 4], atol=1e-4)  # scores


@needs_extra("detect")
def test_lockstep_with_onnx_batches_the_frames() -> None:
    from hybridnav.eval.lockstep import Lockstep
    from hybridnav.eval.runner import EpisodeRecord, make_env_and_navigator

    run = RunSpec.create("hybrid", "map2", 3, 0, detector="onnx", conditions=paper_conditions(), max_steps=40)
    ls = Lockstep(lambda: make_env_and_navigator("hybrid", run.env, run.options), run.conditions, 3)
    got: list[EpisodeRecord] = []
    ls.run([(i, 0, False) for i in range(3)], got.append)
    assert sorted(r.index for r in got) == [0, 1, 2] and ls.batches >= 40 and ls.frames >= 3 * 40 - 3
    _, alone = evaluate(dataclasses.replace(run, workers=1), progress=False)
    assert [r.steps for r in sorted(got, key=lambda r: r.index)] == [r.steps for r in alone]


def test_lockstep_must_be_a_positive_count() -> None:
    for bad in (0, -1, 2000):
        with pytest.raises(ConfigError, match="lockstep"):
            Backend(lockstep=bad)


def test_a_pool_kept_across_evaluations_gives_each_its_own_records() -> None:
    from hybridnav.eval.runner import EpisodePool

    def run(method: str) -> RunSpec:
        return RunSpec.create(method, "map2", 3, 1, detector="threshold" if method != "navigation" else None,
                              max_steps=80, workers=2, keep_trajectories=3)  # fmt: skip

    with EpisodePool(2) as pool:
        executor = pool._executor()
        shared = [evaluate(run(m), progress=False, pool=pool)[1] for m in ("hybrid", "navigation", "hybrid")]
        assert pool._pool is executor  # the same worker processes for all three
    alone = [evaluate(run(m), progress=False)[1] for m in ("hybrid", "navigation")]
    as_dicts = [[dataclasses.asdict(r) for r in recs] for recs in shared]
    assert as_dicts[0] == as_dicts[2] == [dataclasses.asdict(r) for r in alone[0]]
    assert as_dicts[1] == [dataclasses.asdict(r) for r in alone[1]]
