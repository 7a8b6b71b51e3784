"""Moving AI benchmark maps and scenarios, fuzzed. See :mod:`fuzzing` for the property."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from fuzzing import CASES, _bytes_mutations, _expect_ours


@given(data=st.data())
def test_movingai_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    from hybridnav.world.maps import load_movingai_map

    CASES["Moving AI map"] += 1
    rows = ["".join(data.draw(st.sampled_from([".", "@", "T", "G"])) for _ in range(6)) for _ in range(5)]
    raw = ("type octile\nheight 5\nwidth 6\nmap\n" + "\n".join(rows) + "\n").encode()
    raw = _bytes_mutations(data, raw) if data.draw(st.booleans()) else raw
    path = tmp_path_factory.mktemp("mai") / "m.map"
    path.write_bytes(raw)
    res = data.draw(st.sampled_from([1.0, 0.5, 0.0, -1.0, math.nan, math.inf]))
    grid = _expect_ours(load_movingai_map, path, res)
    if grid is not None:
        assert grid.resolution > 0 and math.isfinite(grid.resolution)
