"""No input reaches a Python traceback through the command line; policies, detectors and maps that cannot be trusted
are refused where they are read; a map file edited in a running process is read again."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from extras_skip import needs_extra
from hybridnav.cli import main


@pytest.fixture
def bad_files(tmp_path: pathlib.Path) -> dict[str, pathlib.Path]:
    rng = np.random.default_rng(0)
    files = {
        "empty": tmp_path / "empty.npz",
        "truncated": tmp_path / "truncated.npz",
        "nan_policy": tmp_path / "nan_policy.npz",
        "garbage_yaml": tmp_path / "garbage.yaml",
        "bad_world": tmp_path / "world.yaml",
        "random": tmp_path / "random.bin",
        "onnx": tmp_path / "model.onnx",
    }
    files["empty"].write_bytes(b"")
    from hybridnav.policy import NumpyPolicy, shipped_policy_path

    good = shipped_policy_path("map2", "sac").read_bytes()
    files["truncated"].write_bytes(good[: len(good) // 3])
    pol = NumpyPolicy.load(shipped_policy_path("map2", "sac"))
    w = [(np.full_like(a, np.nan), b) for a, b in pol.weights]
    NumpyPolicy(w, pol.meta).save(files["nan_policy"])
    files["garbage_yaml"].write_bytes(b"\x80\x81: [unclosed")
    files["bad_world"].write_text("bounds: [0, 0, .nan, 4]\nboxes: [{center: [1, 1], size: [1, 1]}]\n")
    files["random"].write_bytes(rng.integers(0, 256, 4096, dtype=np.uint8).tobytes())
    files["onnx"].write_bytes(rng.integers(0, 256, 4096, dtype=np.uint8).tobytes())
    return files


CASES = [
    ("evaluate", ["--method", "sac", "--map", "map2", "--policy", "{empty}", "--episodes", "1"], "policy file"),
    ("evaluate", ["--method", "sac", "--map", "map2", "--policy", "{truncated}", "--episodes", "1"], "policy file"),
    ("evaluate", ["--method", "sac", "--map", "map2", "--policy", "{nan_policy}", "--episodes", "1"], "NaN/inf"),
    ("evaluate", ["--map", "{bad_world}", "--episodes", "1"], "finite number"),
    ("evaluate", ["--map", "{garbage_yaml}", "--episodes", "1"], "cannot read"),
    ("evaluate", ["--map", "mapp2", "--episodes", "1"], "did you mean 'map2'"),
    pytest.param(
        "evaluate",
        ["--method", "hybrid", "--map", "map2", "--episodes", "1", "--detector", "onnx:{onnx}"],
        "ONNX",
        marks=needs_extra("detect"),
    ),
    pytest.param(
        "train",
        ["--config", "{garbage_yaml}", "--out", "{tmp}/t"],
        "cannot read the training config",
        marks=needs_extra("learn"),
    ),
    pytest.param(
        "train", ["--config", "{bad_world}", "--out", "{tmp}/t"], "unknown key 'bounds'", marks=needs_extra("learn")
    ),
    pytest.param(
        "train",
        ["--demos", "{random}", "--method", "bc", "--steps", "10", "--out", "{tmp}/t2"],
        "demonstrations",
        marks=needs_extra("learn"),
    ),
    ("plan", ["--map", "map2", "--start", "nan", "0", "--goal", "1", "1"], "finite"),
    ("plan", ["--map", "map2", "--start", "-1.5", "-1.5", "--goal", "99", "99"], "goal"),
    ("record", ["--map", "map2", "--episodes", "1", "--out", "{random}/d.npz"], "not a folder"),
    ("benchmark", ["--methods", "hybridd", "--episodes", "1", "--out", "{tmp}/b"], "hybrid"),
    pytest.param("detect", ["eval", "--model", "{onnx}", "--data", "{tmp}"], "no images", marks=needs_extra("detect")),
    (
        "experiment",
        ["slope", "--map", "map2", "--policy", "{truncated}", "--episodes", "1", "--out", "{tmp}/s"],
        "policy",
    ),
]


@pytest.mark.parametrize(
    ("command", "args", "says"), CASES, ids=[f"{getattr(c, 'values', c)[0]}-{i}" for i, c in enumerate(CASES)]
)
def test_bad_input_is_one_line_error_naming_the_problem(
    command: str,
    args: list[str],
    says: str,
    bad_files: dict[str, pathlib.Path],
    tmp_path: pathlib.Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    filled = [a.format(tmp=tmp_path, **bad_files) for a in args]
    try:
        rc = main([command, *filled])
    except SystemExit as e:  # a flag's own check: argparse's usage error, the same one line and exit code
        rc = e.code
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2, err
    # "hybridnav COMMAND[ SUBCOMMAND]: error: ..."
    assert len(err) >= 1 and err[-1].startswith(f"hybridnav {command}") and ": error: " in err[-1], err
    assert says in err[-1], err[-1]
    assert not any("Traceback" in line for line in err)


def test_a_bug_prints_a_short_message_and_logs_its_traceback(
    tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import hybridnav.cli.run as cli_run

    def broken(args: object) -> int:
        raise TypeError("unsupported operand")

    monkeypatch.setenv("HYBRIDNAV_LOG_DIR", str(tmp_path))
    monkeypatch.setattr(cli_run, "PLAN", dataclasses.replace(cli_run.PLAN, run=broken))
    rc = main(["plan", "--map", "map2", "--start", "0", "0", "--goal", "1", "1"])
    err = capsys.readouterr().err.strip()
    assert rc == 1 and err.count("\n") == 0
    assert "unexpected TypeError: unsupported operand" in err and str(tmp_path) in err
    (log,) = tmp_path.glob("crash-*.log")
    assert "Traceback" in log.read_text() and "unsupported operand" in log.read_text()


def test_a_policy_with_nan_weights_or_a_broken_file_is_refused_where_it_is_read(
    bad_files: dict[str, pathlib.Path],
) -> None:
    from hybridnav.policy import NumpyPolicy, PolicyError

    for name, says in (("empty", "not a readable policy file"), ("truncated", "not a readable policy file")):
        with pytest.raises(PolicyError, match=says):
            NumpyPolicy.load(bad_files[name])
    with pytest.raises(PolicyError, match="NaN/inf weights"):
        NumpyPolicy.load(bad_files["nan_policy"])


@needs_extra("detect")
def test_a_detector_that_returns_nan_is_caught_and_said(
    caplog: pytest.LogCaptureFixture, tmp_path: pathlib.Path
) -> None:
    import onnx
    from onnx import numpy_helper

    from hybridnav.config import ConfigError
    from hybridnav.perception.detectors import TargetFinder, make_detector, shipped_model_path
    from hybridnav.perception.threshold import Detection
    from hybridnav.types import LaserScan, NavObservation, Pose2D

    class NanDetector:
        def detect(self, frame: np.ndarray) -> list[Detection]:
            return [Detection(0, 0, 10, 10, score=math.nan)]

    frame = np.zeros((48, 64, 3), np.uint8)
    obs = NavObservation(scan=LaserScan(np.ones(4), np.zeros(4), 0.1, 3.5), pose=Pose2D(0, 0, 0), frame=frame)
    finder = TargetFinder(NanDetector())  # type: ignore[arg-type]
    assert finder.column(obs) is None
    assert "NaN/inf detections" in caplog.text
    # a model whose weights are NaN is refused when it loads, instead of never reporting a detection
    model = onnx.load(str(shipped_model_path()))
    init = model.graph.initializer[0]
    init.CopyFrom(numpy_helper.from_array(np.full_like(numpy_helper.to_array(init), np.nan), init.name))
    onnx.save(model, str(tmp_path / "nan.onnx"))
    with pytest.raises(ConfigError, match="NaN/inf on a test frame"):
        make_detector(f"onnx:{tmp_path / 'nan.onnx'}")


def test_a_map_file_edited_in_a_running_process_is_read_again(tmp_path: pathlib.Path) -> None:
    from hybridnav.world.registry import load_map

    path = tmp_path / "w.yaml"
    path.write_text("bounds: [0, 0, 4, 4]\nboxes: [{center: [1, 1], size: [0.5, 0.5]}]\n")
    first = load_map(str(path))
    assert load_map(str(path)) is first  # cached while unchanged
    path.write_text(
        "bounds: [0, 0, 4, 4]\nboxes: [{center: [1, 1], size: [0.5, 0.5]}, {center: [3, 3], size: [1, 1]}]\n"
    )
    os.utime(path, ns=(first_ns := path.stat().st_mtime_ns + 10**9, first_ns))
    second = load_map(str(path))
    assert len(second.boxes) == 2 and len(first.boxes) == 1


def test_ros_navigate_without_a_master_says_so_and_lists_its_parameters() -> None:
    from hybridnav.ros1 import ros_available

    out = subprocess.run(
        [sys.executable, "-m", "hybridnav.cli", "ros", "navigate", "--help"], capture_output=True, text=True, check=True
    ).stdout
    for name, default in (("_timeout_s", "[0.5]"), ("_rate_hz", "[10.0]"), ("_reach_m", "[0.2]"), ("_method", "")):
        assert name in out and default in out, name
    assert "(s, node and wall clock)" in out and "(Hz)" in out
    if not ros_available() and os.environ.get("HYBRIDNAV_REQUIRE_ROS") != "1":
        pytest.skip("ROS 1 is not installed")
    env = {**os.environ, "ROS_MASTER_URI": "http://127.0.0.1:9"}  # nothing listens on the discard port
    r = subprocess.run(
        [sys.executable, "-m", "hybridnav.cli", "ros", "navigate"], capture_output=True, text=True, timeout=60, env=env
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "hybridnav ros navigate: error: no ROS master answers at http://127.0.0.1:9" in r.stderr


def test_resume_messages_are_json_serializable_and_name_the_checkpoint(tmp_path: pathlib.Path) -> None:
    """``meta.resumed_from`` goes into train.json: plain JSON, naming the manifest."""
    from hybridnav.learning.checkpoint import load_checkpoint, save_checkpoint
    from hybridnav.learning.loop import resumed_note

    save_checkpoint(tmp_path, "t", 5, {"x": (".bin", lambda p: p.write_bytes(b"abc"))}, {"history": [1]})
    ck = load_checkpoint(tmp_path, "t")
    note = resumed_note(ck, False, "")
    assert json.loads(json.dumps(note))["steps"] == 5 and note["checkpoint"].endswith("checkpoint.json")
