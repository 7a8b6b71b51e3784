"""An exploration's record keeps its size: the GIF's frames are thinned to at most MAX_FRAMES over the whole run
(a long exploration of a large building would hold a map per frame), the curves stay at their periods."""

from __future__ import annotations

import numpy as np

from hybridnav.explore.recording import COST_EVERY_S, MAX_FRAMES, Recording
from hybridnav.slam.live_render import GridMap


def test_frames_are_thinned_evenly_and_the_curves_keep_their_periods() -> None:
    area = np.ones((40, 40), bool)
    rec = Recording(5.0, area, (0.0, 0.0))
    grid = GridMap(np.full((40, 40), 0.2), (0.0, 0.0), 0.05)
    free, unknown = np.ones((40, 40), bool), np.zeros((40, 40), bool)
    trajectory = [np.zeros(3)]
    t = 0.0
    while t <= 5.0 * 3 * MAX_FRAMES:  # three times as many frame periods as frames kept
        rec.frame(t, grid, (free, unknown), np.zeros(3), [], trajectory, None)
        rec.cost(t, int(t), t / 20.0)
        t += 0.5
    assert MAX_FRAMES // 2 <= len(rec.frames) <= MAX_FRAMES
    times = np.array([f.t for f in rec.frames])
    assert times[0] == 0.0 and times[-1] >= t - 2 * rec.gif_every  # from the start to near the end
    gaps = np.diff(times)
    assert gaps.max() <= 2 * gaps.min()  # evenly spread (one period or two, never a hole)
    assert len(rec.curve) == 3 * MAX_FRAMES + 1  # the mapped-share curve at its own period
    assert rec.share == 1.0
    steps = np.diff([c[0] for c in rec.cost_curve])
    assert np.all(steps >= COST_EVERY_S) and np.all(steps < COST_EVERY_S + 0.5 + 1e-9)
