"""The one latency model against the plain reference of what a latency does: observations out ``sense`` periods
late (+1 when late), commands ``act`` periods late (zero before the first); for the evaluation's navigator (fixed
lags, objects) and the vector env's robots (drawn lags, arrays)."""

from __future__ import annotations

from collections import deque

import numpy as np

from hybridnav.closed_loop import DelayLine
from hybridnav.conditions import Latency
from hybridnav.latency import LagLines
from hybridnav.types import Twist


class _Reference:
    """A latency by queues: the reference ``LagLines`` is held to."""

    def __init__(self, sense: int, act: int) -> None:
        self.sense = sense
        self.seen: deque[object] = deque(maxlen=sense + 2)
        self.commands: deque[tuple[float, float]] = deque([(0.0, 0.0)] * act)

    def sensed(self, obs: object, late: bool) -> object:
        self.seen.append(obs)
        return self.seen[max(0, len(self.seen) - 1 - (self.sense + int(late)))]

    def actuated(self, cmd: tuple[float, float]) -> tuple[float, float]:
        self.commands.append(cmd)
        return self.commands.popleft()


def test_the_navigators_delay_line_is_the_reference() -> None:
    rng = np.random.default_rng(0)
    for sense, act, jitter in [(0, 0, 0.0), (2, 1, 0.0), (1, 0, 0.5), (0, 3, 1.0), (3, 2, 0.2)]:
        lat = Latency(sense_steps=sense, act_steps=act, jitter_prob=jitter)
        line, draws = DelayLine(lat, np.random.default_rng(7)), np.random.default_rng(7)
        ref = _Reference(sense, act)
        for t in range(30):
            obs = {"t": t}  # any object: the line hands back the very one it was given
            late = jitter > 0 and draws.random() < jitter
            assert line.sensed(obs) is ref.sensed(obs, late)  # type: ignore[arg-type]
            cmd = (float(rng.normal()), float(rng.normal()))
            assert line.actuated(Twist(*cmd)) == Twist(*ref.actuated(cmd))


def test_the_vector_lines_are_the_reference_stream_by_stream() -> None:
    rng = np.random.default_rng(1)
    n, dim = 5, 3
    lines = LagLines(n, 2, 1, dim)
    for _ in range(3):
        sense, act = rng.integers(0, 3, n), rng.integers(0, 2, n)
        first = rng.normal(size=(n, dim)).astype(np.float32)
        lines.restart(np.ones(n, dtype=np.bool_), first, sense, act)
        refs = [_Reference(int(sense[i]), int(act[i])) for i in range(n)]
        for i in range(n):
            refs[i].seen.append(first[i])
        for _ in range(12):
            obs = rng.normal(size=(n, dim)).astype(np.float32)
            late = rng.random(n) < 0.3
            got = lines.sensed(obs, late)
            for i in range(n):
                np.testing.assert_array_equal(got[i], refs[i].sensed(obs[i], bool(late[i])))
            cmds = rng.normal(size=(n, 2))
            out = lines.actuated(cmds)
            for i in range(n):
                assert tuple(out[i]) == refs[i].actuated((float(cmds[i, 0]), float(cmds[i, 1])))
