"""The one latency model: N streams between the world and what acts on it, in whole control periods.

Each stream's observations come out ``sense`` periods after they were taken (one period more where a period is
``late``: a late scan), and its commands reach the wheels ``act`` periods after they were made (zero before the
first one arrives). The evaluation's :class:`~hybridnav.conditions.Latency` (fixed lags, one navigator) and the
training's :class:`~hybridnav.sim.config.DelayConfig` (lags drawn anew each episode, N robots) are both this model;
the lags and the late periods are their callers' draws, so this holds no randomness of its own.

Observations are rows of an array (the vector env's ``(N, D)`` float32 observations) or any objects (the
navigator's :class:`~hybridnav.types.NavObservation`); commands are ``(N, 2)`` arrays.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class LagLines:
    """``n`` streams whose observation lag is at most ``max_sense`` (+1 when late) and command lag at most
    ``max_act`` periods. ``obs_dim``: each observation's length, or None to hold any objects."""

    def __init__(self, n: int, max_sense: int, max_act: int, obs_dim: int | None = None) -> None:
        self.h = max_sense + 2
        self.max_act = max_act
        self.obs: np.ndarray = (
            np.empty((n, self.h), dtype=object) if obs_dim is None else np.zeros((n, self.h, obs_dim), np.float32)
        )
        #: observations held per stream (the history before the first ones is the oldest one held)
        self.count = np.zeros(n, dtype=np.int64)
        self.actions = np.zeros((n, max_act + 1, 2))
        #: each stream's lags (periods)
        self.sense = np.zeros(n, dtype=np.int64)
        self.act = np.zeros(n, dtype=np.int64)

    def restart(self, mask: np.ndarray, first_obs: np.ndarray, sense: np.ndarray, act: np.ndarray) -> None:
        """New episodes where ``mask``: the lags ``sense`` and ``act`` (per stream, used where ``mask``), the
        history holding only ``first_obs`` (rows where ``mask``), no command on its way."""
        idx = np.flatnonzero(mask)
        self.sense[idx] = np.asarray(sense)[idx]
        self.act[idx] = np.asarray(act)[idx]
        for i in idx:
            self.obs[i, :] = first_obs[i] if self.obs.dtype != object else [first_obs[i]] * self.h
        self.count[idx] = 1
        self.actions[idx] = 0.0

    def sensed(self, obs: Any, late: np.ndarray | None = None) -> np.ndarray:
        """What each stream gets now (N rows), given the observations just taken (N rows) and which of them are
        one period later still (``late``, bool (N,); None: none)."""
        self.obs[:, :-1] = self.obs[:, 1:]
        if self.obs.dtype == object:
            for i in range(self.obs.shape[0]):  # element by element: an object is not unpacked as a sequence
                self.obs[i, -1] = obs[i]
        else:
            self.obs[:, -1] = obs
        self.count = np.minimum(self.count + 1, self.h)
        lag = self.sense.copy()
        if late is not None:
            lag += np.asarray(late, dtype=np.int64)
        lag = np.minimum(lag, self.count - 1)
        out: np.ndarray = self.obs[np.arange(self.obs.shape[0]), self.h - 1 - lag].copy()
        return out

    def actuated(self, actions: np.ndarray) -> np.ndarray:
        """The commands that reach the wheels now (N, 2), given the ones just made (N, 2)."""
        self.actions[:, :-1] = self.actions[:, 1:]
        self.actions[:, -1] = actions
        out: np.ndarray = self.actions[np.arange(len(actions)), self.max_act - self.act]
        return out
