"""What an exploration keeps for its record and pictures while it runs: the mapped-share curve, the GIF's frames
(at most :data:`MAX_FRAMES`: a long exploration of a large building would otherwise hold gigabytes of maps), the
cost curve (wall seconds against keyframes) and the wall time by part of the loop."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hybridnav.explore.config import Frame
from hybridnav.explore.frontiers import Frontier
from hybridnav.explore.score import mapped_share

#: the cost curve's period (simulated s)
COST_EVERY_S = 10.0
#: the GIF keeps this many frames at most: past it, every other one, at twice the period
MAX_FRAMES = 240


class Recording:
    """The curves and frames of one exploration; times are simulated seconds, ``wall`` seconds of the machine."""

    def __init__(self, frame_every_s: float, area: np.ndarray, area_origin: tuple[float, float]) -> None:
        """``area``: the world's free area (0.05 m cells from ``area_origin``) the mapped share is measured on."""
        self.frame_every_s, self.gif_every = frame_every_s, frame_every_s
        self.area, self.area_origin = area, area_origin
        self.frames: list[Frame] = []
        #: (simulated s, share of the world's free area mapped)
        self.curve: list[tuple[float, float]] = []
        #: (simulated s, keyframes, wall s since the start) every COST_EVERY_S
        self.cost_curve: list[tuple[float, int, float]] = [(0.0, 0, 0.0)]
        #: wall seconds in each part of the loop
        self.timing = {"sense_s": 0.0, "refresh_s": 0.0, "drive_s": 0.0, "render_s": 0.0, "costmap_s": 0.0}
        self.share = 0.0
        self.last_frame = self.last_gif = -math.inf

    def cost(self, t: float, keyframes: int, wall_s: float) -> None:
        if t >= self.cost_curve[-1][0] + COST_EVERY_S:
            self.cost_curve.append((t, keyframes, wall_s))

    def frame(
        self,
        t: float,
        grid: Any,
        classes: tuple[np.ndarray, np.ndarray],
        start: np.ndarray,
        frontiers: list[Frontier],
        trajectory: list[np.ndarray],
        goal: tuple[float, float] | None,
    ) -> None:
        """Every ``frame_every_s``: the share mapped of the live ``grid`` (its ``classes`` (free, unknown); the map
        frame at ``start`` in the world) and, every ``gif_every``, a frame of the GIF."""
        if t - self.last_frame < self.frame_every_s:
            return
        self.last_frame = t
        free, unknown = classes
        res = grid.resolution
        self.share = mapped_share(self.area, self.area_origin, 0.05, free, grid.origin, res, start)
        self.curve.append((t, self.share))
        if t - self.last_gif < self.gif_every:
            return
        self.last_gif = t
        fxy = np.concatenate([f.cells for f in frontiers]) if frontiers else np.zeros((0, 2), int)
        fxy_m = np.column_stack((grid.origin[0] + (fxy[:, 1] + 0.5) * res, grid.origin[1] + (fxy[:, 0] + 0.5) * res))
        cls = np.where(free, 0, np.where(unknown, 2, 1)).astype(np.uint8)
        self.frames.append(Frame(cls, grid.origin, np.asarray(trajectory)[:, :2].copy(), fxy_m, goal, t))
        if len(self.frames) > MAX_FRAMES:
            self.frames, self.gif_every = self.frames[::2], 2 * self.gif_every
