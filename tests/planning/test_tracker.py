"""The moving-obstacle tracker's clustering against its plain reference."""

from __future__ import annotations

import numpy as np
import pytest

from hybridnav.planning.reference import runs_reference
from hybridnav.planning.tracker import runs


@pytest.mark.parametrize("seed", range(5))
def test_runs_are_the_reference_groups(seed: int) -> None:
    """Scan points around a few posts and walls, some beams dropped: the same groups, index for index."""
    rng = np.random.default_rng(seed)
    n = 360
    a = np.linspace(-np.pi, np.pi, n, endpoint=False)
    r = np.where(rng.random(n) < 0.5, 1.0 + 0.3 * np.sin(3 * a), rng.uniform(0.5, 3.0, n))
    pts = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    keep = rng.random(n) < 0.8
    idx = np.flatnonzero(keep)
    for gap in (0.02, 0.15, 0.5):
        cuts = runs(pts, idx.astype(np.int64), gap)
        got = [idx[cuts[k] : cuts[k + 1]].tolist() for k in range(len(cuts) - 1)]
        assert got == runs_reference(pts, idx, gap)
    assert runs(pts, np.zeros(0, dtype=np.int64), 0.15).tolist() == [0]  # no points: no runs
