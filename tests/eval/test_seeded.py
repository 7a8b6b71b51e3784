"""Seeded episodes of every method reproduce the figures recorded before the package was restructured.

``tests/data/seeded_episodes_reference.json`` holds, per (method, map, detector), four episodes (seeds 7-10) as
``hybridnav evaluate`` ran them: outcome, steps, reward, path length, final pose and the share of steps per mode.
A change that alters any navigator, the simulator or the evaluation loop shows up here; a deliberate change of
behaviour must say so and record the file again.
"""

from __future__ import annotations

import json
import pathlib
from collections import defaultdict

import pytest

from hybridnav.eval.runner import evaluate
from hybridnav.eval.spec import RunSpec
from hybridnav.navigation.factory import options_for

REFERENCE = pathlib.Path(__file__).resolve().parents[1] / "data" / "seeded_episodes_reference.json"


def _cases() -> dict[tuple[str, str, str], list[dict]]:
    cases: dict[tuple[str, str, str], list[dict]] = defaultdict(list)
    for rec in json.loads(REFERENCE.read_text()):
        cases[(rec["method"], rec["map"], rec["detector"])].append(rec)
    return cases


CASES = _cases()


@pytest.mark.parametrize("case", sorted(CASES), ids=lambda c: "-".join(c))
def test_seeded_episodes_reproduce(case: tuple[str, str, str]) -> None:
    method, map_name, detector = case
    want = CASES[case]
    first = min(r["seed"] for r in want)
    _, records = evaluate(
        RunSpec.create(
            method,
            map_name,
            len(want),
            first,
            workers=1,
            options=options_for(method, {"detector": detector}),
            keep_trajectories=len(want),
        ),
        progress=False,
    )
    for rec, ref in zip(records, want, strict=True):
        assert rec.seed == ref["seed"]
        got = (rec.success, rec.collision, rec.steps)
        assert got == (ref["success"], ref["collision"], ref["steps"]), (case, rec.seed)
        assert rec.reward == pytest.approx(ref["reward"], rel=1e-9, abs=1e-9), (case, rec.seed)
        assert rec.path_length_m == pytest.approx(ref["path_length_m"], rel=1e-9, abs=1e-12)
        assert rec.trajectory[-1] == pytest.approx(ref["final_pose"], abs=1e-9)
        assert rec.modes == pytest.approx(ref["modes"])
