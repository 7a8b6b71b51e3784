"""An installed hybridnav as a new user meets it: run with the Python of the environment to check, from a checkout.

    python -m venv env && env/bin/pip install '.[learn,detect]'
    env/bin/python tests/smoke_install.py --extras learn,detect --work /tmp/smoke

Checks, each a line (``ok``, or ``FAIL`` with what it printed):

- the package came from a wheel (not an editable install of this checkout) and holds its data: the built-in maps,
  the robot profiles, every shipped policy, the YOLO model;
- ``hybridnav --help`` answers in under a second and imports no ROS, node, transport, torch, jax, gtsam,
  onnxruntime or cyclonedds module; every command's ``--help`` works;
- the jobs that need no extra run: maps, robots, plan, evaluate and the demo (navigation, hybrid; ideal
  conditions), BARN runs, Table 1 on the methods that need nothing;
- a command whose extra is missing (each extra not in ``--extras``) exits 1 or 2 with one line naming the extra and
  its install command, never a traceback;
- each extra in ``--extras`` does its job (training, the paper's conditions with YOLO, DDS, SLAM, MCAP, Ray, ...).

Exit status 0 when every check passed. Used by ``make smoke`` (the base install, in ``make test``) and ``make
smoke-extras`` (each README install line).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import shutil
import subprocess
import sys
import time
from collections.abc import Callable

TESTS = pathlib.Path(__file__).resolve().parent
ROOT = TESTS.parent
BIN = pathlib.Path(sys.executable).parent
HYBRIDNAV = str(BIN / "hybridnav")

#: what ``hybridnav --help`` must not import
HEAVY = ("hybridnav.ros1", "hybridnav.ros2", "hybridnav.node", "torch", "jax", "gtsam", "onnxruntime", "cyclonedds")
#: extra -> a command that needs it (without it: one line naming the extra)
NEEDS_EXTRA: dict[str, list[str]] = {
    "learn": ["train", "--map", "map1", "--steps", "1000", "--out", "{work}/train_refused"],
    "detect": ["evaluate", "--conditions", "paper", "--method", "hybrid", "--episodes", "1"],
    "bench": ["bench", "astar", "--queries", "2"],
    "ros2": ["ros2", "sim"],
    "viz": ["evaluate", "--episodes", "1", "--mcap", "{work}/refused.mcap"],
    "slam": ["slam", "build", "--log", str(TESTS / "data/slam/fr079_excerpt.log.xz"), "--out", "{work}/map_refused"],
    "ray": ["evaluate", "--episodes", "1", "--backend", "ray"],
}


class Smoke:
    def __init__(self, work: pathlib.Path) -> None:
        self.work = work
        self.passed = 0
        self.failed: list[str] = []

    def check(self, name: str, fn: Callable[[], str | None]) -> None:
        """Run one check: it returns a note (or None) or raises AssertionError with what was wrong."""
        t0 = time.perf_counter()
        try:
            note = fn()
        except (AssertionError, subprocess.SubprocessError, OSError) as e:
            self.failed.append(name)
            print(f"FAIL {name} ({time.perf_counter() - t0:.1f} s): {e}", flush=True)
            return
        self.passed += 1
        print(f"ok   {name} ({time.perf_counter() - t0:.1f} s){': ' + note if note else ''}", flush=True)

    def run(self, argv: list[str], timeout: float = 600) -> subprocess.CompletedProcess[str]:
        args = [a.format(work=self.work) for a in argv]
        return subprocess.run([HYBRIDNAV, *args], capture_output=True, text=True, timeout=timeout, cwd=self.work)

    def job(self, argv: list[str], expect: str | None = None, timeout: float = 600) -> Callable[[], str | None]:
        """A command that must exit 0 (and print ``expect``, where given)."""

        def go() -> str | None:
            r = self.run(argv, timeout)
            out = r.stdout + r.stderr
            assert r.returncode == 0, f"exit {r.returncode}: {out[-1500:]}"
            assert "Traceback" not in out, out[-1500:]
            assert expect is None or expect in out, f"{expect!r} not in: {out[-1500:]}"
            return (r.stdout.strip().splitlines() or [""])[-1][:110]

        return go

    def refused(self, extra: str) -> Callable[[], str | None]:
        """The command of ``extra`` without it: exit 1 or 2, one line with the install command."""

        def go() -> str | None:
            r = self.run(NEEDS_EXTRA[extra], 120)
            lines = [s for s in r.stderr.splitlines() if s.strip()]
            assert r.returncode in (1, 2), f"exit {r.returncode}: {r.stderr[-1500:]}"
            assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr[-1500:]
            assert f"pip install 'hybridnav[{extra}]'" in lines[0], lines[0]
            return lines[0]

        return go


def python(code: str, timeout: float = 300) -> str:
    """Run ``code`` in this environment's interpreter, outside the checkout (so the checkout's src is not seen)."""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout, cwd="/")
    assert r.returncode == 0, r.stderr[-2000:]
    return r.stdout


def installed_from_a_wheel() -> str:
    where = python("import hybridnav, pathlib; print(pathlib.Path(hybridnav.__file__).resolve())").strip()
    assert not where.startswith(str(ROOT / "src")), f"hybridnav is imported from the checkout: {where}"
    assert "site-packages" in where, where
    return where


def package_data() -> str:
    code = """
import json, pathlib
import hybridnav
from hybridnav.world.registry import available_maps, load_map
from hybridnav.robot import profile_names
from hybridnav.policy import load_policy
from hybridnav.perception.detectors import shipped_model_path
maps = [load_map(m).name for m in available_maps()]
robots = profile_names()
root = pathlib.Path(hybridnav.__file__).parent
policies = sorted(p.name for p in (root / "policy" / "pretrained").glob("*.npz"))
for p in policies:
    load_policy(str(root / "policy" / "pretrained" / p))
model = pathlib.Path(shipped_model_path())
print(json.dumps({"maps": maps, "robots": robots, "policies": policies, "model_bytes": model.stat().st_size}))
"""
    d = json.loads(python(code))
    assert {"map1", "map2", "map3", "aws_small_house", "turtlebot3_world"} <= set(d["maps"]), d["maps"]
    assert {"turtlebot3_burger", "limo", "jackal"} <= set(d["robots"]), d["robots"]
    shipped = sorted(p.name for p in (ROOT / "src/hybridnav/policy/pretrained").glob("*.npz"))
    assert d["policies"] == shipped, (d["policies"], shipped)
    assert d["model_bytes"] > 1_000_000, d
    return f"{len(d['maps'])} maps, {len(d['robots'])} robots, {len(d['policies'])} policies, YOLO {d['model_bytes']} B"


def top_help() -> str:
    code = (
        "import json, sys, time\nt0 = time.perf_counter()\nfrom hybridnav.cli import main\ntry:\n    main(['--help'])\n"
        "except SystemExit:\n    pass\nprint('\\nSMOKE ' + json.dumps([time.perf_counter() - t0, sorted(sys.modules)]))"
    )
    line = next(s for s in python(code).splitlines() if s.startswith("SMOKE "))
    seconds, mods = json.loads(line[len("SMOKE ") :])
    heavy = [m for m in mods if m.startswith(HEAVY)]
    ours = [m for m in mods if m.startswith("hybridnav")]
    assert not heavy, heavy
    t0 = time.perf_counter()
    r = subprocess.run([HYBRIDNAV, "--help"], capture_output=True, text=True, timeout=60)
    wall = time.perf_counter() - t0
    assert r.returncode == 0 and "COMMAND" in r.stdout, r.stderr
    assert wall < 1.0, f"hybridnav --help took {wall:.2f} s"
    return f"{wall * 1e3:.0f} ms wall ({seconds * 1e3:.0f} ms in Python), {len(ours)} hybridnav modules: {ours}"


def every_help() -> str:
    """Each command's help, rendered by the installed command line (in one interpreter: 43 starts cost 15 s)."""
    code = """
import contextlib, io, json
from hybridnav.cli import main
from hybridnav.cli.parser import commands
bad, n = [], 0
for name, entry in commands().items():
    for sub in (entry if isinstance(entry, dict) else [""]):
        path = f"{name} {sub}".strip()
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                main([*path.split(), "--help"])
                code = None
            except SystemExit as e:
                code = e.code
        n += 1
        if code != 0 or f"usage: hybridnav {path}" not in out.getvalue():
            bad.append(f"{path}: exit {code} {err.getvalue()[-300:]}")
print(json.dumps([n, bad]))
"""
    n, bad = json.loads(python(code).strip().splitlines()[-1])
    assert not bad, bad
    r = subprocess.run([HYBRIDNAV, "ros2", "navigate", "--help"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "reach_m" in r.stdout, r.stderr  # one from the installed script, with its epilog
    return f"{n} commands"


def sb3_job() -> str:
    code = """
from stable_baselines3 import PPO
from stable_baselines3.common.logger import Logger
from hybridnav.envs.config import EnvConfig
from hybridnav.envs.sb3 import SB3VecEnv
venv = SB3VecEnv(2, EnvConfig())
model = PPO("MlpPolicy", venv, n_steps=32, batch_size=32, n_epochs=1, verbose=0)
model.set_logger(Logger(None, []))  # SB3's default leaves an SB3-<date> folder in the system's temporary folder
model.learn(64)
print("ppo ok")
"""
    return python(code).strip()


def docs_job() -> str:
    """The documentation site, built strictly from this checkout with this environment's MkDocs."""
    site = pathlib.Path(os.environ["HYBRIDNAV_LOG_DIR"]).parent / "site"
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    cmd = [str(BIN / "mkdocs"), "build", "--strict", "--quiet", "-d", str(site)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=ROOT, env=env)
    assert r.returncode == 0 and (site / "index.html").is_file(), r.stderr[-1500:]
    return f"{len(list(site.rglob('*.html')))} pages"


def ros2_job(s: Smoke) -> Callable[[], str | None]:
    def go() -> str | None:  # a goal sent over DDS with nobody to take it: exit 2, 'no server'
        r = s.run(["ros2", "goto", "1", "0", "--timeout-s", "3"], 60)
        assert r.returncode == 2, f"exit {r.returncode}: {r.stdout[-800:]} {r.stderr[-800:]}"
        assert "Traceback" not in r.stderr, r.stderr[-1500:]
        return (r.stderr.strip().splitlines() or [""])[-1][:110]

    return go


def base_jobs(s: Smoke, barn: pathlib.Path) -> None:
    """The jobs the extras table says need nothing."""
    s.check("maps", s.job(["maps"], "map3"))
    s.check("robots", s.job(["robots"], "turtlebot3_burger"))
    s.check("plan", s.job(["plan", "--map", "map2", "--start", "0.5", "0.5", "--goal", "2", "2"], "path on map2"))
    for method in ("navigation", "hybrid"):
        argv = ["evaluate", "--method", method, "--map", "map2", "--episodes", "2", "--workers", "1"]
        s.check(f"evaluate --method {method}", s.job(argv, f"| {method} | map2 | 2 |"))
    s.check("demo --maps map2", s.job(["demo", "--maps", "map2", "--out", "{work}/demo"], "wrote"))
    for method in ("navigation", "hybrid"):
        argv = ["barn", "run", "--worlds", str(barn), "--select", "0", "--runs", "1", "--workers", "1"]
        s.check(f"barn run --method {method}", s.job([*argv, "--method", method, "--out", f"{{work}}/barn_{method}"]))
    table1 = ["benchmark", "--maps", "map1", "--episodes", "2", "--workers", "1", "--out", "{work}/table1"]
    s.check("benchmark (every Table 1 method, ideal)", s.job(table1, "table1.md"))


def extra_jobs(s: Smoke) -> dict[str, tuple[str, Callable[[], str | None]]]:
    """extra -> (what, the check of a job that needs it)."""
    paper = ["evaluate", "--conditions", "paper", "--method", "hybrid", "--map", "map2", "--episodes", "2"]
    train = ["train", "--map", "map1", "--method", "dagger", "--steps", "3000", "--out", "{work}/train"]
    slam = [*NEEDS_EXTRA["slam"][:4], "--out", "{work}/map"]
    mcap = ["evaluate", "--episodes", "1", "--mcap", "{work}/e.mcap"]
    ray = ["evaluate", "--episodes", "2", "--workers", "1", "--backend", "ray"]
    return {
        "learn": ("train (dagger, a short run)", s.job(train, "policy.npz")),
        "detect": ("evaluate --conditions paper --method hybrid (YOLO)", s.job([*paper, "--workers", "1"], "| hybrid")),
        "ros2": ("ros2 goto over DDS with no server", ros2_job(s)),
        "slam": ("slam build on the Freiburg 079 excerpt", s.job(slam, "keyframes")),
        "viz": ("evaluate --mcap", s.job(mcap, "| navigation")),
        "ray": ("evaluate --backend ray", s.job(ray, "| navigation")),
        "bench": ("bench astar against the peers", s.job(["bench", "astar", "--queries", "3"], "pyastar2d")),
        "sb3": ("PPO of Stable-Baselines3 on the vector env", sb3_job),
        "docs": ("the documentation site (mkdocs build --strict)", docs_job),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--extras", default="", help="the extras this environment was installed with (comma-separated)")
    ap.add_argument("--work", default="build/smoke-work", help="a folder for the jobs' outputs (emptied first)")
    a = ap.parse_args()
    extras = {e for e in a.extras.split(",") if e}
    work = pathlib.Path(a.work).resolve()
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    os.environ["HYBRIDNAV_LOG_DIR"] = str(work / "logs")
    sys.path.insert(0, str(TESTS))
    from barn_world import small_barn_folder

    s = Smoke(work)
    print(f"install smoke: {sys.executable}, extras: {', '.join(sorted(extras)) or '(none)'}", flush=True)
    s.check("installed from a wheel, not editable", installed_from_a_wheel)
    s.check("package data: maps, robots, policies, YOLO model", package_data)
    s.check("hybridnav --help: fast, imports no heavy module", top_help)
    s.check("every command's --help", every_help)
    if not extras:  # an install with extras runs the same base: its jobs are checked once, on the base install
        base_jobs(s, small_barn_folder(work / "barn"))
    for extra in sorted(set(NEEDS_EXTRA) - extras):
        s.check(f"without {extra}: one line", s.refused(extra))
    jobs = extra_jobs(s)
    for extra in sorted(extras & set(jobs)):
        name, fn = jobs[extra]
        s.check(f"[{extra}] {name}", fn)
    failed = f": {', '.join(s.failed)}" if s.failed else ""
    print(f"install smoke: {s.passed} checks passed, {len(s.failed)} failed{failed}")
    if not s.failed:
        shutil.rmtree(work, ignore_errors=True)
    return 1 if s.failed else 0


if __name__ == "__main__":
    sys.exit(main())
