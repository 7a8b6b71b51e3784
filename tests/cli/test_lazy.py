"""The command line loads lazily: ``hybridnav --help`` imports the command table and nothing else of hybridnav's; a
command's module is imported when it runs or shows its help; a missing extra is one line with its install command."""

from __future__ import annotations

import json
import pathlib
import subprocess
import sys
import tomllib

import pytest

from hybridnav.cli import main
from hybridnav.cli.table import TABLE

ROOT = pathlib.Path(__file__).resolve().parents[2]

#: what ``hybridnav --help`` must not import
HEAVY = ("hybridnav.ros1", "hybridnav.ros2", "hybridnav.node", "torch", "jax", "gtsam", "onnxruntime", "cyclonedds")


def _imported_by(argv: list[str]) -> list[str]:
    """The modules a fresh interpreter has imported after ``hybridnav ARGV`` (which exits)."""
    code = (
        "import json, sys\nfrom hybridnav.cli import main\ntry:\n    main(sys.argv[1:])\nexcept SystemExit:\n    pass\n"
        "print('\\nMODULES ' + json.dumps(sorted(sys.modules)))"
    )
    out = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=120, check=True)
    line = next(s for s in out.stdout.splitlines() if s.startswith("MODULES "))
    return list(json.loads(line[len("MODULES ") :]))


def test_the_top_level_help_imports_the_table_alone() -> None:
    mods = _imported_by(["--help"])
    ours = sorted(m for m in mods if m.startswith("hybridnav"))
    assert ours == ["hybridnav", "hybridnav.cli", "hybridnav.cli.parser", "hybridnav.cli.table"], ours
    assert not [m for m in mods if m.startswith(HEAVY)]
    assert "numpy" not in mods


def test_a_command_imports_its_own_module_and_not_the_others() -> None:
    mods = _imported_by(["evaluate", "--help"])
    assert "hybridnav.cli.run" in mods and "hybridnav.navigation.factory" in mods  # its module, its methods' list
    assert not [m for m in mods if m.startswith(HEAVY)]
    assert not {"hybridnav.cli.ros", "hybridnav.cli.bench", "hybridnav.cli.mapping"} & set(mods)
    # a node's help lists its parameters without the transport
    mods = _imported_by(["ros2", "navigate", "--help"])
    assert "hybridnav.node.params" in mods and not [m for m in mods if m.startswith(("cyclonedds", "hybridnav.ros2"))]


def test_the_table_names_every_command_and_each_loads(capsys: pytest.CaptureFixture[str]) -> None:
    from hybridnav.cli.shared import Command

    for name, entry in TABLE.items():
        loaded = entry.load()
        commands = loaded.values() if isinstance(loaded, dict) else [loaded]
        assert commands and all(isinstance(c, Command) for c in commands), name
        assert entry.summary and entry.summary == entry.summary.strip() and "\n" not in entry.summary
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    out = capsys.readouterr().out
    assert e.value.code == 0 and all(f"    {name} " in out for name in TABLE)
    with pytest.raises(SystemExit) as e:
        main(["evaluat"])  # an unknown command: argparse's usage error with the choices
    assert e.value.code == 2 and "invalid choice: 'evaluat'" in capsys.readouterr().err


def test_the_extras_table_matches_the_project_file() -> None:
    from hybridnav.extras import EXTRAS, extra_of

    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    assert set(EXTRAS) == set(declared) - {"dev"}
    assert extra_of("cyclonedds.idl.annotations") == "ros2" and extra_of("gtsam") == "slam"
    assert extra_of("jax.numpy") == "learn" and extra_of("torch") == "learn" and extra_of("numpy") is None


# the commands (and flags) that need an extra, with the module whose absence they must name
NEEDS = [
    (["slam", "build", "--log", "drive.log"], "slam", "gtsam"),
    (["explore", "--map", "map1"], "slam", "gtsam"),
    (["ros2", "sim"], "ros2", "cyclonedds"),
    (["ros2", "navigate"], "ros2", "cyclonedds"),
    (["soak", "--minutes", "1"], "ros2", "cyclonedds"),
    (["bench", "load"], "ros2", "cyclonedds"),
    (["train", "--map", "map1"], "learn", "sbx"),
    (["sweep", "--config", "sweep.yaml"], "learn", "sbx"),
    (["detect", "train"], "detect", "torch"),
    (["evaluate", "--conditions", "paper", "--method", "hybrid"], "detect", "onnxruntime"),
    (["evaluate", "--detector", "onnx", "--method", "sac"], "detect", "onnxruntime"),
    (["benchmark", "--detector", "threshold", "onnx"], "detect", "onnxruntime"),
    (["evaluate", "--backend", "ray"], "ray", "ray"),
    (["evaluate", "--mcap", "view.mcap"], "viz", "foxglove"),
    (["bench", "astar"], "bench", "pyastar2d"),
]


@pytest.mark.parametrize(("argv", "extra", "module"), NEEDS, ids=[" ".join(a) for a, _, _ in NEEDS])
def test_a_missing_extra_is_one_line_with_its_install_command(
    argv: list[str], extra: str, module: str, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import hybridnav.extras as extras

    real = extras.installed
    monkeypatch.setattr(extras, "installed", lambda m: m != module and real(m))
    monkeypatch.chdir(pathlib.Path(__file__).parent)  # nothing may be written: the check comes first
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    said = err[0].partition(f"needs the {extra} extra (")[2]
    absent, _, rest = said.partition(" not installed): ")
    assert module in absent.split(", ") and rest == f"pip install 'hybridnav[{extra}]'", err


def test_the_paper_conditions_need_no_detector_for_a_method_without_a_camera(monkeypatch: pytest.MonkeyPatch) -> None:
    import hybridnav.extras as extras
    from hybridnav.cli.run import EvaluateCmd
    from hybridnav.cli.shared import flag_needs

    monkeypatch.setattr(extras, "installed", lambda m: False)
    assert flag_needs(EvaluateCmd(method="navigation", conditions="paper")) == []
    assert [n.extra for n in flag_needs(EvaluateCmd(method="hybrid", conditions="paper"))] == ["detect"]
    assert flag_needs(EvaluateCmd(method="hybrid", conditions="paper", detector="threshold")) == []


def test_an_extra_module_missing_where_no_need_was_declared_is_still_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: pathlib.Path
) -> None:
    from hybridnav.cli import info

    def broken(spec: object) -> int:
        raise ModuleNotFoundError("No module named 'cyclonedds'", name="cyclonedds.idl")

    monkeypatch.setattr(info, "MAPS", info.Command(info.MapsCmd, broken))
    assert main(["maps"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    want = "hybridnav maps: error: maps needs the ros2 extra (cyclonedds.idl not installed): "
    assert err == [want + "pip install 'hybridnav[ros2]'"]

    def bug(spec: object) -> int:  # a module of no extra's is a bug, reported as one
        raise ModuleNotFoundError("No module named 'hybridnav.nothing'", name="hybridnav.nothing")

    monkeypatch.setattr(info, "MAPS", info.Command(info.MapsCmd, bug))
    monkeypatch.setenv("HYBRIDNAV_LOG_DIR", str(tmp_path))
    assert main(["maps"]) == 1
    assert "a bug in hybridnav" in capsys.readouterr().err
