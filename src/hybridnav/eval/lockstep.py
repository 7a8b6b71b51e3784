"""Episodes in lockstep: one process steps several episodes side by side and runs their detector on the batch.

Each of ``slots`` slots holds its own env and navigator (as one pool worker does) and runs episodes from a list,
one after another; each control step every running episode is *sensed* (:meth:`EpisodeRun.sense`), the camera
frames of those whose navigator runs an ONNX detector go through the network as one batch
(:meth:`OnnxDetector.detect_batch`, one session shared by the slots), and then every episode *advances* on its
own observation (:meth:`EpisodeRun.advance`). Everything else (the simulator, AMCL, the costmap, DWA, the policy)
steps per episode exactly as in the one-at-a-time runner, with the episode's own seeded streams, so the records are
the same: identical with the exact and threshold detectors, and with ONNX up to the last float bits of the
batched arithmetic (``tests/eval/test_lockstep.py`` checks both).
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from hybridnav.conditions import Conditions
from hybridnav.envs.nav import NavEnv
from hybridnav.eval.episode import EpisodeRecord, EpisodeRun
from hybridnav.navigation.base import Navigator
from hybridnav.perception.detectors import TargetFinder
from hybridnav.perception.threshold import Detection

log = logging.getLogger(__name__)


class PrimedDetector:
    """A detector whose answer for one frame was worked out ahead, in a batch: ``detect`` of that very frame
    (the same array object) returns it; any other frame goes to ``inner``."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self._frame: np.ndarray | None = None
        self._found: list[Detection] = []

    def prime(self, frame: np.ndarray, found: list[Detection]) -> None:
        self._frame, self._found = frame, found

    def detect(self, frame: np.ndarray) -> list[Detection]:
        if frame is self._frame:
            self._frame = None
            return self._found
        found: list[Detection] = self.inner.detect(frame)
        return found


def _finder(nav: Navigator) -> TargetFinder | None:
    """The navigator's target finder, where it has one with a detector that takes batches."""
    finder = getattr(nav, "finder", None)  # a MapFrameNavigator passes the attribute on to the navigator inside
    if isinstance(finder, TargetFinder) and hasattr(finder.detector, "detect_batch"):
        return finder
    return None


class Lockstep:
    """Up to ``slots`` episodes at a time in this process; ``make()`` builds one slot's env and navigator (called
    as slots are first needed)."""

    def __init__(self, make: Callable[[], tuple[NavEnv, Navigator]], conditions: Conditions, slots: int) -> None:
        if slots < 1:
            raise ValueError(f"lockstep needs at least one slot, got {slots}")
        self.make, self.conditions, self.slots = make, conditions, slots
        self.pairs: list[tuple[NavEnv, Navigator, PrimedDetector | None]] = []
        self.batch_detector: Any = None
        #: frames detected in batches, and the batches
        self.frames = 0
        self.batches = 0

    def _slot(self, k: int) -> tuple[NavEnv, Navigator, PrimedDetector | None]:
        while len(self.pairs) <= k:
            env, nav = self.make()
            finder = _finder(nav)
            primed = None
            if finder is not None:
                if self.batch_detector is None:
                    self.batch_detector = finder.detector  # one network for every slot
                primed = PrimedDetector(self.batch_detector)
                finder.detector = primed
            self.pairs.append((env, nav, primed))
        return self.pairs[k]

    def run(self, jobs: Sequence[tuple[int, int, bool]], report: Callable[[EpisodeRecord], None]) -> None:
        """Run the episodes ``jobs`` ((index, seed, keep trajectory) each), calling ``report`` as each ends."""
        todo = deque(jobs)
        running: dict[int, EpisodeRun] = {}

        def fill(k: int) -> None:
            if todo:
                index, seed, keep = todo.popleft()
                env, nav, _ = self._slot(k)
                running[k] = EpisodeRun(env, nav, index, seed, keep, self.conditions)

        for k in range(min(self.slots, len(todo))):
            fill(k)
        while running:
            slots = list(running)
            sensed = [running[k].sense() for k in slots]
            self._prime(slots, sensed)
            for k, obs in zip(slots, sensed, strict=True):
                run = running[k]
                run.advance(obs)
                if run.done:
                    del running[k]
                    report(run.record())
                    fill(k)

    def _prime(self, slots: list[int], sensed: list[Any]) -> None:
        """Detect the frames of this step's observations in one batch and hand each slot's finder its answer."""
        items = [(self.pairs[k][2], o.frame) for k, o in zip(slots, sensed, strict=True)]
        items = [(p, f) for p, f in items if p is not None and f is not None]
        if len(items) < 2:
            return  # one frame: the finder runs it itself, as it would alone
        try:
            found = self.batch_detector.detect_batch([f for _, f in items])
        except Exception as e:  # each finder then runs its frame itself and handles the error as it always does
            log.debug("batched detection failed (%s); the frames run one by one", e)
            return
        for (p, f), d in zip(items, found, strict=True):
            assert p is not None
            p.prime(f, d)
        self.frames += len(items)
        self.batches += 1
