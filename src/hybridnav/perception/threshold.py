"""The paper's simulation detector (section 3.1.2, Fig. 2, Eq. 2): binarize the frame by colour, take the
leftmost and rightmost target columns, and their midpoint as the target's centre column."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybridnav.sim.frames import binarize_columns


@dataclass(frozen=True)
class Detection:
    """A target seen in an image: pixel box (inclusive, image coordinates: x right, y down) and its centre
    column by Eq. 2, ``(right - left) / 2 + left``."""

    left: int
    top: int
    right: int
    bottom: int
    score: float = 1.0
    label: str = "target"

    @property
    def center_column(self) -> float:
        return (self.right - self.left) / 2.0 + self.left

    def normalized_center(self, width: int) -> float:
        """The centre column mapped to [-1, 1] (-1 = left edge), as in the observation."""
        return 2.0 * self.center_column / (width - 1) - 1.0


@dataclass(frozen=True)
class ThresholdDetector:
    """A pixel is target when ``R >= min_red`` and ``R >= ratio * G`` and ``R >= ratio * B`` (RGB frames);
    at least ``min_pixels`` such pixels make a detection. Defaults fit the simulator's red box."""

    min_red: float = 50.0
    ratio: float = 2.0
    min_pixels: int = 1

    def mask(self, frame: np.ndarray) -> np.ndarray:
        """The binarized frame (H, W) bool."""
        f = self._check(frame).astype(np.float64)
        r, g, b = f[..., 0], f[..., 1], f[..., 2]
        out: np.ndarray = (r >= self.min_red) & (r >= self.ratio * g) & (r >= self.ratio * b)
        return out

    def detect(self, frame: np.ndarray) -> list[Detection]:
        """[] when the target is absent, else one :class:`Detection` spanning every target pixel."""
        frame = self._check(frame)
        if self.min_pixels <= 1:
            cols = np.zeros((1, 2), dtype=np.int64)
            binarize_columns(frame[None], np.zeros(1, dtype=np.int64), self.min_red, self.ratio, cols)
            if cols[0, 0] < 0:
                return []
            m = self.mask(frame[:, cols[0, 0] : cols[0, 1] + 1])
            rows = np.flatnonzero(m.any(axis=1))
            return [Detection(int(cols[0, 0]), int(rows[0]), int(cols[0, 1]), int(rows[-1]))]
        m = self.mask(frame)
        if int(m.sum()) < self.min_pixels:
            return []
        rr = np.flatnonzero(m.any(axis=1))
        cc = np.flatnonzero(m.any(axis=0))
        return [Detection(int(cc[0]), int(rr[0]), int(cc[-1]), int(rr[-1]))]

    @staticmethod
    def _check(frame: np.ndarray) -> np.ndarray:
        a = np.asarray(frame)
        if a.ndim != 3 or a.shape[2] != 3 or a.shape[0] == 0 or a.shape[1] == 0:
            raise ValueError(f"expected an RGB frame of shape (H, W, 3), got {a.shape}")
        if a.dtype != np.uint8:
            raise ValueError(f"expected a uint8 RGB frame, got dtype {a.dtype}")
        return np.ascontiguousarray(a)
