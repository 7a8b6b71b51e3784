"""The live map's incremental render against the full render: the same probabilities cell for cell while keyframes
are only added, a full re-render when a loop closure moves the poses, and a grid that grows keeping its cells."""

from __future__ import annotations

import numpy as np

from hybridnav.slam.config import SlamConfig
from hybridnav.slam.live_render import LiveRender
from hybridnav.slam.output import GridMap, render


def _drive(rng: np.random.Generator, n: int) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """``n`` keyframes along a winding path, each seeing walls around it (base frame), some rays without a return."""
    t = np.arange(n) * 0.4
    poses = np.column_stack((t, 2.0 * np.sin(0.3 * t), 0.3 * np.cos(0.3 * t)))
    points, free = [], []
    for _ in range(n):
        a = rng.uniform(-np.pi, np.pi, 120)
        r = rng.uniform(1.0, 4.0, 120)
        points.append(np.column_stack((r * np.cos(a), r * np.sin(a))))
        b = rng.uniform(-np.pi, np.pi, 8)
        free.append(np.column_stack((3.0 * np.cos(b), 3.0 * np.sin(b))))
    return poses, points, free


def _agree(part: GridMap, full: GridMap) -> float:
    """The share of ``full``'s cells where ``part`` (a larger grid on the same cells) differs."""
    res = full.resolution
    i0 = round((full.origin[0] - part.origin[0]) / res)
    j0 = round((full.origin[1] - part.origin[1]) / res)
    h, w = full.probability.shape
    sub = part.probability[j0 : j0 + h, i0 : i0 + w]
    assert sub.shape == full.probability.shape
    outside = np.ones(part.probability.shape, bool)
    outside[j0 : j0 + h, i0 : i0 + w] = False
    assert np.isnan(part.probability[outside]).all()  # nothing seen beyond the full render's extent
    a, b = np.nan_to_num(sub, nan=-1.0), np.nan_to_num(full.probability, nan=-1.0)
    return float(np.mean(~np.isclose(a, b, atol=1e-9)))


def test_the_incremental_render_is_the_full_render_while_keyframes_are_added_and_after_a_loop_closure() -> None:
    cfg = SlamConfig()
    poses, points, free = _drive(np.random.default_rng(0), 40)
    live = LiveRender(cfg, grow_m=2.0)
    for n in (1, 2, 5, 6, 13, 25, 40):  # a few keyframes at a time, the grid growing as the path goes on
        got = live.render(poses[:n], points[:n], free[:n])
        want = render(list(poses[:n]), points[:n], cfg, free[:n])
        assert _agree(got, want) < 1e-3, n
    assert live.full == 1 and live.cast == 40  # each keyframe cast once
    moved = poses.copy()
    moved[10:, :2] += 0.07  # a loop closure: the graph moves every later keyframe
    got = live.render(moved, points, free)
    assert live.full == 2 and live.cast == 80
    assert _agree(got, render(list(moved), points, cfg, free)) < 1e-3
    # fewer keyframes than were cast (a new session) is a full render too
    live.render(poses[:3], points[:3], free[:3])
    assert live.full == 3


def test_a_correction_smaller_than_a_cell_keeps_the_grid_and_corrections_add_up() -> None:
    cfg = SlamConfig()
    poses, points, free = _drive(np.random.default_rng(1), 20)
    live = LiveRender(cfg)
    live.render(poses, points, free)
    nudged = poses.copy()
    nudged[:, 0] += 0.6 * cfg.resolution_m  # under one cell: the map stays as cast
    live.render(nudged, points, free)
    assert live.full == 1 and live.cast == 20
    nudged[:, 0] += 0.6 * cfg.resolution_m  # again: 1.2 cells from where they were cast, a full render
    got = live.render(nudged, points, free)
    assert live.full == 2 and _agree(got, render(list(nudged), points, cfg, free)) < 1e-3
    turned = nudged.copy()
    turned[5, 2] += 2 * cfg.resolution_m / 10.0  # one keyframe turned by two cells at 10 m
    live.render(turned, points, free)
    assert live.full == 3


def test_a_reversible_render_recasts_only_the_keyframes_a_loop_closure_moved() -> None:
    cfg = SlamConfig()
    poses, points, free = _drive(np.random.default_rng(2), 40)
    live = LiveRender(cfg, grow_m=2.0, reversible=True)
    for n in (3, 17, 40):
        got = live.render(poses[:n], points[:n], free[:n])
        assert _agree(got, render(list(poses[:n]), points[:n], cfg, free[:n])) < 1e-3, n
    moved = poses.copy()
    moved[25:, :2] += 0.08  # a loop closure moves the last 15 keyframes: those, and only those, are cast again
    moved[25:, 2] += 0.01
    got = live.render(moved, points, free)
    assert live.full == 1 and live.recast == 15 and live.cast == 55
    assert _agree(got, render(list(moved), points, cfg, free)) < 1e-3
    # taken out and put back: the sums of what is cast now, whatever was cast and taken out before
    back = live.render(poses, points, free)
    assert live.recast == 30 and _agree(back, render(list(poses), points, cfg, free)) < 1e-3


def test_a_bounded_reversible_render_catches_up_over_calls_farthest_moved_first() -> None:
    cfg = SlamConfig()
    poses, points, free = _drive(np.random.default_rng(3), 30)
    live = LiveRender(cfg, reversible=True, max_recast=4)
    live.render(poses, points, free)
    moved = poses.copy()
    moved[:, 0] += np.linspace(0.0, 0.3, 30)  # the later a keyframe, the farther it moved
    live.render(moved, points, free)
    assert live.recast == 4 and np.allclose(live.poses[-4:], moved[-4:]) and np.allclose(live.poses[:-4], poses[:-4])
    far = int(np.sum(np.linspace(0.0, 0.3, 30) > cfg.resolution_m))  # moved more than a cell: 25
    calls = 1
    while live.render(moved, points, free) is not None and calls < 20:
        calls += 1
        if live.recast >= far:
            break
    assert calls == -(-far // 4) and live.recast == far and live.full == 1
    live.render(moved, points, free)
    assert live.recast == far  # nothing left to catch up
    # the grid is the keyframes cast from where it holds them: the new poses, or within a cell of them
    assert np.abs(live.poses[:, :2] - moved[:, :2]).max() <= cfg.resolution_m
    got = live.render(moved, points, free)
    assert _agree(got, render(list(live.poses), points, cfg, free)) < 1e-3
    # every cell as a reversible grid cast once from those poses: the probabilities read where casts touched the
    # grid, no cell left stale elsewhere
    once = LiveRender(cfg, reversible=True).render(live.poses, points, free)
    assert _agree(got, once) == 0.0
