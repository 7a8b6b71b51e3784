"""Fault injection: trainings killed (SIGKILL) at random moments and during their checkpoint writes resume from the
last complete checkpoint with their history and replay buffer; two runs on one folder; damaged checkpoints."""

from __future__ import annotations

import json
import os
import pathlib
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from extras_skip import needs_extra
from hybridnav.cli import main

#: how many SIGKILLs the tests below delivered (reported by the README's reliability figures)
KILLS: list[str] = []


def _config(tmp: pathlib.Path, trainer: str, steps: int) -> pathlib.Path:
    cfg = {
        "map": "map1",
        "method": "sac",
        "trainer": trainer,
        "steps": steps,
        "n_envs": 8,
        "net_arch": [32, 32],
        "learning_starts": 200,
        "log_every": 400,
        "eval_every": 10**9,
        "eval_episodes": 2,
        "checkpoint_every": 800,
        "buffer_size": 200_000,
        "tensorboard": False,
    }
    path = tmp / f"{trainer}.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def _start(cfg: pathlib.Path, out: pathlib.Path, *flags: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "hybridnav.cli", "train", "--config", str(cfg), "--out", str(out), *flags],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def _writing(out: pathlib.Path) -> bool:
    """Whether a checkpoint part or manifest is being written now (its temporary file exists)."""
    return any(n.startswith((".ckpt", ".checkpoint")) and ".tmp" in n for n in os.listdir(out))


def _kill_during_checkpoint_write(proc: subprocess.Popen[str], out: pathlib.Path, timeout: float = 120.0) -> bool:
    """SIGKILL ``proc`` as soon as a checkpoint write is seen in progress (after a first complete checkpoint);
    returns whether it was caught mid-write (else it was killed at the deadline or had ended)."""
    deadline = time.monotonic() + timeout
    while not (out / "checkpoint.json").exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            raise AssertionError(proc.communicate()[0][-3000:])
        time.sleep(0.01)
    while time.monotonic() < deadline and proc.poll() is None:
        if out.exists() and _writing(out):
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            KILLS.append("checkpoint write")
            return True
        time.sleep(0.0005)
    proc.kill()
    proc.wait()
    return False


def _verify_checkpoint(out: pathlib.Path) -> tuple[int, int, list[int]]:
    """The complete checkpoint left behind: (env steps, transitions in its buffer, the history's log steps)."""
    m = json.loads((out / "checkpoint.json").read_text())
    assert not _leftover_parts(out, m), "parts of other generations are only temporary files"
    part = out / m["parts"]["state" if "state" in m["parts"] else "buffer"]["file"]
    assert part.stat().st_size == m["parts"]["state" if "state" in m["parts"] else "buffer"]["bytes"]
    if part.suffix == ".npz":
        with np.load(part, allow_pickle=False) as z:
            held = len(z["rb_obs"])
            assert int(z["steps"][0]) == m["steps"]
    else:
        held = -1  # an SB3 pickle: checked through the resumed run's own report
    logs = [h["steps"] for h in m["state"]["history"] if "mean_reward" in h]
    return int(m["steps"]), held, logs


def _leftover_parts(out: pathlib.Path, m: dict) -> list[str]:
    named = {p["file"] for p in m["parts"].values()}
    return [f.name for f in out.glob("ckpt*") if f.name not in named]


@pytest.mark.parametrize("trainer", ["fast", pytest.param("sbx", marks=pytest.mark.slow)])  # sbx: ~35-60 s
@needs_extra("learn")
def test_a_training_killed_during_its_checkpoint_write_resumes_from_the_last_complete_one(
    tmp_path: pathlib.Path, trainer: str
) -> None:
    cfg = _config(tmp_path, trainer, steps=6_400)
    out = tmp_path / "run"
    proc = _start(cfg, out)
    caught = _kill_during_checkpoint_write(proc, out)
    assert caught, "the kill should land inside a checkpoint write"
    steps, held, logs = _verify_checkpoint(out)
    assert steps > 0 and steps % 800 == 0
    # every transition so far (no demonstrations), none lost (SB3's pickle: checked by the resumed run's report)
    assert held == steps if trainer == "fast" else held == -1
    assert logs == list(range(400, steps + 1, 400))  # the history up to the checkpoint
    # resuming says what it resumed from, and continues from there to the end
    proc = _start(cfg, out, "--resume")
    text = proc.communicate(timeout=600)[0]
    assert proc.returncode == 0, text[-3000:]
    said = re.search(r"checkpoint\.json \(generation \d+, (\d+) env steps\): .*? (\d+) transitions in the replay", text)
    assert said, text[-2000:]
    assert int(said.group(1)) == steps
    assert int(said.group(2)) == steps  # the buffer came back whole
    summary = json.loads((out / "train.json").read_text())
    assert summary["status"] == "finished" and summary["env_steps"] == 6_400
    final_logs = [h["steps"] for h in summary["history"] if "mean_reward" in h]
    assert final_logs[: len(logs)] == logs and final_logs == sorted(set(final_logs))  # kept, nothing twice
    assert summary["meta"]["resumed_from"]["steps"] == steps


@pytest.mark.slow
def test_a_training_killed_again_and_again_at_random_moments_finishes_with_its_whole_history(
    tmp_path: pathlib.Path,
) -> None:
    cfg = _config(tmp_path, "fast", steps=12_000)
    out = tmp_path / "run"
    rng = np.random.default_rng(0)
    flags: tuple[str, ...] = ()
    for _ in range(6):
        proc = _start(cfg, out, *flags)
        time.sleep(float(rng.uniform(4.0, 14.0)))  # start-up (imports, compilation) takes about 5 s
        if proc.poll() is not None:
            break
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        KILLS.append("random")
        if (out / "checkpoint.json").exists():
            steps, held, logs = _verify_checkpoint(out)
            assert held == steps and logs == list(range(400, steps + 1, 400))
            flags = ("--resume",)
    proc = _start(cfg, out, *flags, *(() if flags else ("--overwrite",)))
    text = proc.communicate(timeout=900)[0]
    assert proc.returncode == 0, text[-3000:]
    summary = json.loads((out / "train.json").read_text())
    assert [h["steps"] for h in summary["history"] if "mean_reward" in h] == list(range(400, 12_001, 400))


@needs_extra("learn")
def test_a_second_run_into_the_same_folder_refuses_at_once(
    tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = _config(tmp_path, "fast", steps=200_000)
    out = tmp_path / "run"
    first = _start(cfg, out)
    try:
        deadline = time.monotonic() + 60
        while not ((out / ".lock").exists() and (out / ".lock").read_text()):
            assert time.monotonic() < deadline and first.poll() is None
            time.sleep(0.05)
        t0 = time.monotonic()
        assert main(["train", "--config", str(cfg), "--out", str(out), "--overwrite"]) == 2
        assert time.monotonic() - t0 < 10
        err = capsys.readouterr().err
        assert "is being written by another hybridnav train" in err
        assert f"pid {first.pid}" in err
    finally:
        first.kill()
        first.wait()
    KILLS.append("second run")


@needs_extra("learn")
def test_damaged_or_missing_checkpoints_are_refused_with_what_to_do(
    tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = _config(tmp_path, "fast", steps=1_600)
    out = tmp_path / "run"

    def run(*flags: str) -> tuple[int, str]:
        rc = main(["train", "--config", str(cfg), "--out", str(out), *flags])
        return rc, capsys.readouterr().err

    rc, err = run("--resume")
    assert rc == 2 and "no checkpoint to resume" in err
    assert run()[0] == 0
    rc, err = run()  # a finished training is not overwritten by accident
    assert rc == 2 and "--resume to continue it, --overwrite" in err
    m = json.loads((out / "checkpoint.json").read_text())
    part = out / m["parts"]["state"]["file"]
    data = part.read_bytes()
    part.write_bytes(data[: len(data) // 2])  # truncated, as by a full disk
    rc, err = run("--resume")
    assert rc == 2 and part.name in err and "do not match the checkpoint manifest" in err
    part.write_bytes(data)
    (out / "checkpoint.json").write_text("{not json")
    rc, err = run("--resume")
    assert rc == 2 and "cannot read the checkpoint manifest" in err
    assert run("--overwrite")[0] == 0  # starts again in its place
    legacy = tmp_path / "old"
    legacy.mkdir()
    (legacy / "replay_buffer.pkl").write_bytes(b"\x80\x04K\x01.")
    rc = main(["train", "--config", str(cfg), "--out", str(legacy), "--resume"])
    assert rc == 2 and "cannot be checked" in capsys.readouterr().err


def test_an_unwritable_output_is_refused_before_any_episode_runs(
    tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    t0 = time.monotonic()
    rc = main(
        ["evaluate", "--method", "navigation", "--map", "map2", "--episodes", "50", "--json", f"{blocker}/r.json"]
    )
    err = capsys.readouterr().err
    assert rc == 2 and "is a file, not a folder" in err and err.count("\n") == 1
    assert time.monotonic() - t0 < 5  # refused before the 50 episodes (about a minute of work)
    # a folder that cannot be written (a read-only file system, where permissions say nothing to root)
    assert main(["benchmark", "--maps", "map2", "--episodes", "5", "--out", "/proc/hybridnav/table"]) == 2
    assert "cannot be written" in capsys.readouterr().err


def test_finished_episodes_are_kept_when_the_final_outputs_fail(
    tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import hybridnav.eval.report as report

    def disk_full(*a: object, **k: object) -> list[str]:
        raise OSError(28, "No space left on device", str(tmp_path / "r.json"))

    monkeypatch.setattr(report, "write_outputs", disk_full)
    args = ["evaluate", "--method", "navigation", "--map", "map1", "--episodes", "4", "--workers", "1"]
    rc = main([*args, "--pose", "ground_truth", "--json", str(tmp_path / "r.json")])
    assert rc == 2 and "No space left on device" in capsys.readouterr().err
    lines = (tmp_path / "r_episodes.partial.jsonl").read_text().splitlines()
    assert sorted(json.loads(x)["index"] for x in lines) == [0, 1, 2, 3]
