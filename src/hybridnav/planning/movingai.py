"""Moving AI benchmark scenarios (``.scen``) and their maps in file orientation, for planner checks."""

from __future__ import annotations

import pathlib
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Scenario:
    """One query: start and goal as (x = column, y = row) in the map file's orientation, and the optimal length."""

    bucket: int
    map_name: str
    width: int
    height: int
    start: tuple[int, int]
    goal: tuple[int, int]
    optimal: float


def read_passable(path: str | pathlib.Path) -> np.ndarray:
    """(H, W) bool, row 0 = the file's first map row; '.', 'G', 'S' passable."""
    lines = pathlib.Path(path).read_text().splitlines()
    k = next(i for i, line in enumerate(lines) if line.strip() == "map")
    h = int(next(line.split()[1] for line in lines[:k] if line.startswith("height")))
    w = int(next(line.split()[1] for line in lines[:k] if line.startswith("width")))
    rows = lines[k + 1 : k + 1 + h]
    return np.array([[c in ".GS" for c in r[:w]] for r in rows], dtype=np.bool_)


def read_scenarios(path: str | pathlib.Path) -> list[Scenario]:
    """The records of a ``.scen`` file (version 1)."""
    out = []
    for line in pathlib.Path(path).read_text().splitlines()[1:]:
        f = line.split("\t")
        if len(f) < 9:
            continue
        out.append(
            Scenario(int(f[0]), f[1], int(f[2]), int(f[3]), (int(f[4]), int(f[5])), (int(f[6]), int(f[7])), float(f[8]))
        )
    return out
