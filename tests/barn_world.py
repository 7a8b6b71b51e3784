"""A small BARN-like world on disk, for the BARN tests and the install smoke check (no pytest needed)."""

from __future__ import annotations

import pathlib

import numpy as np


def _cylinder(i: int, x: float, y: float) -> str:
    return (
        f"<model name='unit_cylinder_{i}'><static>1</static><pose frame=''>{x:.6f} {y:.6f} 0 0 0 0</pose>"
        "<link name='link'><collision name='collision'><geometry><cylinder><radius>0.075</radius><length>1</length>"
        "</cylinder></geometry></collision></link></model>"
    )


def small_barn_folder(root: pathlib.Path, indices: tuple[int, ...] = (0,)) -> pathlib.Path:
    """A BARN-like world (as world 0, or each index of ``indices``): the pen and the field's side walls as BARN
    builds them (cylinders on the 0.15 m grid), and a wall across the field with a 0.9 m gap 1.5 m off the straight
    line; its path through the gap."""
    pts: list[tuple[float, float]] = []
    for k in range(64):  # the pen's and the field's sides, y 0.075 .. 9.525
        pts += [(-4.425, 0.075 + 0.15 * k), (-0.075, 0.075 + 0.15 * k)]
    pts += [(-4.425 + 0.15 * k, 0.075) for k in range(1, 29)]  # behind the start
    for r in range(1, 29):  # a wall across at y 7.2, open at x -4.2 .. -3.3
        x = -4.425 + 0.15 * r
        if not -4.2 <= x <= -3.3:
            pts.append((x, 7.2))
    body = "".join(_cylinder(i, x, y) for i, (x, y) in enumerate(pts))
    (root / "worlds").mkdir(parents=True)
    (root / "paths").mkdir()
    cells = [(15, 0), (5, 14), (5, 16), (15, 29)]
    for i in indices:
        (root / "worlds" / f"world_{i}.world").write_text(
            f"<sdf version='1.6'><world name='default'>{body}</world></sdf>"
        )
        np.save(root / "paths" / f"path_{i}.npy", np.array(cells, dtype=np.int64))
    return root
