"""Keyboard teleoperation in the terminal, recording demonstrations as the paper did (20 episodes on map 1).

Keys (arrow keys, or w/a/s/d): up / down change the forward speed by ``v_step`` (m/s), left / right change the
turn rate by ``w_step`` (rad/s, left positive), space stops, ``n`` gives up on the episode, ``q`` quits. The
command holds between key presses, as with ``turtlebot3_teleop_key``. The simulation runs in real time (one
control step per ``dt_s``), and a small top-down ASCII view shows the robot (``@`` and its heading), the target
(``T``) and the walls, with the target's image column when the camera sees it.
"""

from __future__ import annotations

import functools
import math
import os
import select
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import IO, Any

import numpy as np

from hybridnav.envs.nav import NavEnv
from hybridnav.learning.demos import Demonstrations, record

#: what the key source returns each step: the keys pressed since the last step (already decoded)
KeySource = Callable[[], list[str]]

_ESCAPES = {"\x1b[A": "up", "\x1b[B": "down", "\x1b[C": "right", "\x1b[D": "left"}
_LETTERS = {"w": "up", "s": "down", "a": "left", "d": "right", " ": "stop", "n": "next", "q": "quit"}


def decode_keys(text: str) -> list[str]:
    """Key names (up, down, left, right, stop, next, quit) in a chunk of terminal input; others are ignored."""
    out: list[str] = []
    i = 0
    while i < len(text):
        seq = text[i : i + 3]
        if seq in _ESCAPES:
            out.append(_ESCAPES[seq])
            i += 3
            continue
        name = _LETTERS.get(text[i].lower())
        if name:
            out.append(name)
        i += 1
    return out


@dataclass
class TeleopState:
    """The operator's held command (m/s, rad/s) and what was asked for this step."""

    v: float = 0.0
    w: float = 0.0
    next_episode: bool = False
    quit: bool = False


def apply_keys(
    state: TeleopState, keys: list[str], v_step: float, w_step: float, v_lim: tuple[float, float], w_max: float
) -> TeleopState:
    """The command after ``keys`` (clamped to the robot's limits)."""
    for k in keys:
        if k == "up":
            state.v += v_step
        elif k == "down":
            state.v -= v_step
        elif k == "left":
            state.w += w_step
        elif k == "right":
            state.w -= w_step
        elif k == "stop":
            state.v = state.w = 0.0
        elif k == "next":
            state.next_episode = True
        elif k == "quit":
            state.quit = True
    state.v = float(np.clip(state.v, v_lim[0], v_lim[1]))
    state.w = float(np.clip(state.w, -w_max, w_max))
    return state


def ascii_view(env: NavEnv, info: dict[str, Any], cols: int = 48, rows: int = 24) -> str:
    """A top-down character picture of the map, the robot and the target."""
    from hybridnav.planning.costmap import Costmap, CostmapConfig

    world = env.sim.world
    x0, y0, x1, y1 = world.bounds
    occ = getattr(env, "_ascii_occ", None)
    if occ is None:
        res = max((x1 - x0) / cols, (y1 - y0) / rows)
        cm = Costmap.from_world(world, CostmapConfig(resolution_m=res, inflation_radius_m=0.0, inscribed_radius_m=0.0))
        occ = cm.static_lethal
        env._ascii_occ = occ  # type: ignore[attr-defined]
    grid = [[" "] * cols for _ in range(rows)]
    for r in range(rows):
        for c in range(cols):
            gx = int((c + 0.5) / cols * occ.shape[1])
            gy = int((1.0 - (r + 0.5) / rows) * occ.shape[0])
            if 0 <= gy < occ.shape[0] and 0 <= gx < occ.shape[1] and occ[gy, gx]:
                grid[r][c] = "#"

    def cell(x: float, y: float) -> tuple[int, int]:
        c = int(np.clip((x - x0) / (x1 - x0) * cols, 0, cols - 1))
        r = int(np.clip((y1 - y) / (y1 - y0) * rows, 0, rows - 1))
        return r, c

    gr, gc = cell(*info["goal"][:2])
    grid[gr][gc] = "T"
    x, y, th = info["pose"]
    hr, hc = cell(x + 0.3 * math.cos(th), y + 0.3 * math.sin(th))
    grid[hr][hc] = "."
    rr, rc = cell(x, y)
    grid[rr][rc] = "@"
    seen = f"target column {info['target_column']:+.2f}" if info["target_visible"] else "target not in view"
    lines = ["".join(row) for row in grid]
    return "\n".join(lines) + f"\n{seen}   d = {info['goal_distance']:.2f} m   t = {info['time_s']:.1f} s\n"


class Terminal:
    """The terminal in cbreak mode (keys arrive without Enter and are not echoed); restored on exit."""

    def __init__(self, stream: IO[str] | None = None) -> None:
        self.stream = stream or sys.stdin
        self._saved: Any = None

    def __enter__(self) -> Terminal:
        if not self.stream.isatty():
            raise RuntimeError("teleop needs an interactive terminal (stdin is not a TTY)")
        import termios
        import tty

        self._saved = termios.tcgetattr(self.stream.fileno())
        tty.setcbreak(self.stream.fileno())
        return self

    def __exit__(self, *exc: object) -> None:
        import termios

        if self._saved is not None:
            termios.tcsetattr(self.stream.fileno(), termios.TCSADRAIN, self._saved)

    def keys(self) -> list[str]:
        fd = self.stream.fileno()
        chunks = []
        while select.select([fd], [], [], 0.0)[0]:
            data = os.read(fd, 64)
            if not data:
                break
            chunks.append(data.decode(errors="ignore"))
        return decode_keys("".join(chunks))


def teleop(
    env: NavEnv,
    episodes: int,
    seed: int,
    keys: KeySource,
    v_step: float = 0.05,
    w_step: float = 0.4,
    realtime: bool = True,
    show: Callable[[str], None] | None = None,
) -> Demonstrations:
    """Record ``episodes`` episodes driven from ``keys`` (successful ones are kept, as with the scripted experts)."""
    rc = env.config.robot
    state = TeleopState()
    current = [-1]
    deadline = [time.monotonic()]

    def expert(i: int, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        if current[0] != i:
            current[0] = i
            state.v = state.w = 0.0
            state.next_episode = False
        if state.quit or state.next_episode:
            # the operator skipped (n) or quit (q): drop this episode
            raise _EndEpisodeError
        apply_keys(state, keys(), v_step, w_step, (rc.min_v_mps, rc.max_v_mps), rc.max_w_radps)
        if show is not None:
            show(ascii_view(env, info) + f"v = {state.v:+.2f} m/s   w = {state.w:+.2f} rad/s   episode {i + 1}\n")
        if realtime:
            deadline[0] += env.config.dt_s
            time.sleep(max(0.0, deadline[0] - time.monotonic()))
        vmin, vmax = rc.min_v_mps, rc.max_v_mps
        return np.array([2.0 * (state.v - vmin) / (vmax - vmin) - 1.0, state.w / rc.max_w_radps], dtype=np.float32)

    parts: list[Demonstrations] = []
    for i in range(episodes):
        if state.quit:
            break
        deadline[0] = time.monotonic()
        try:
            d = record(env, functools.partial(_drop_index, expert, i), 1, seed + i, "keyboard teleop (human)")
        except _EndEpisodeError:
            continue
        if len(d):
            d.episode[:] = i
            parts.append(d)
    if not parts:
        raise RuntimeError("no successful teleop episode was recorded")
    out = parts[0]
    for p in parts[1:]:
        out = out.concat(p)
    out.episode = np.concatenate([p.episode for p in parts])
    out.meta = {**parts[0].meta, "seeds": [seed, seed + episodes - 1], "episodes": episodes, "successful": len(parts)}
    out.meta.pop("sources", None)
    return out


def _drop_index(
    expert: Callable[[int, np.ndarray, dict[str, Any]], np.ndarray],
    i: int,
    _j: int,
    obs: np.ndarray,
    info: dict[str, Any],
) -> np.ndarray:
    return expert(i, obs, info)


class _EndEpisodeError(Exception):
    """The operator skipped or quit the episode."""
