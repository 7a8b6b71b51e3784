"""``hybridnav demo``: the project's main job. The hybrid navigator (the paper's "Navigation with SAC") drives
one episode on map 3 and one on map 2 with the shipped policy, the noisy pose and the threshold detector looking
at the rendered camera frames; each is written as a GIF (top-down view with LiDAR rays, trail, mode, camera
frame), a trajectory PNG coloured by mode, and a JSON summary.
"""

from __future__ import annotations

import json
import logging
import pathlib
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hybridnav.conditions import IDEAL, Conditions
from hybridnav.io import atomic_path, atomic_write_text
from hybridnav.robot import robot_summary

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DemoResult:
    map: str
    reached: bool
    collided: bool
    steps: int
    time_s: float
    path_length_m: float
    #: share of control steps in each mode (classical:..., policy, policy:avoid)
    modes: dict[str, float]
    wall_s: float
    gif: str
    png: str
    #: the robot driven (:func:`hybridnav.robot.robot_summary`)
    robot: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def run_demo(
    maps: Sequence[str] = ("map3", "map2"),
    seed: int = 1,
    out_dir: str | pathlib.Path = "demo_out",
    gif_every: int = 2,
    method: str = "hybrid",
    detector: str = "threshold",
    conditions: Conditions = IDEAL,
    view: Any = None,
    robot: str | None = None,
    any_robot: bool = False,
) -> list[DemoResult]:
    """One episode per map; the first map's files are ``demo.gif`` / ``demo.png``, the others ``demo_<map>.*``.
    ``detector``: a ``--detector`` name (:mod:`hybridnav.perception.detectors`); ``conditions``: what the
    navigator is told and how late it sees and acts (:mod:`hybridnav.conditions`), recorded in demo.json;
    ``view``: a live :class:`~hybridnav.viz.foxglove.FoxgloveView` that is shown every step; ``robot``: a robot
    profile name or file (None: the default, TurtleBot3 Burger); ``any_robot``: drive a policy trained for
    another robot."""
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results = []
    for k, m in enumerate(maps):
        stem = "demo" if k == 0 else f"demo_{m}"
        results.append(_episode(m, seed, out, stem, gif_every, method, detector, conditions, view, robot, any_robot))
    from hybridnav.config import to_dict

    payload = [{**r.as_dict(), "conditions": to_dict(conditions)} for r in results]
    atomic_write_text(out / "demo.json", json.dumps(payload, indent=2))
    return results


def _episode(
    map_name: str,
    seed: int,
    out: pathlib.Path,
    stem: str,
    gif_every: int,
    method: str,
    detector: str,
    conditions: Conditions,
    view: Any = None,
    robot: str | None = None,
    any_robot: bool = False,
) -> DemoResult:
    import imageio.v2 as imageio

    from hybridnav.closed_loop import DelayLine, closed_loop_step, start_episode
    from hybridnav.eval.plots import plot_modes
    from hybridnav.eval.runner import make_env_and_navigator
    from hybridnav.eval.spec import RunSpec
    from hybridnav.explore.cache import with_built_map
    from hybridnav.navigation.factory import options_for

    t0 = time.perf_counter()
    run = RunSpec.create(
        method,
        map_name,
        1,
        seed,
        robot=robot,
        options=options_for(method, {"detector": detector, "any_robot": any_robot}),
        conditions=with_built_map(conditions, map_name, robot, seed),
    )
    conditions = run.conditions
    shown = replace(run.env, frames=True)  # the GIF shows the camera
    env, nav = make_env_and_navigator(method, shown, run.options, conditions.map_dir, render_mode="rgb_array")
    info = start_episode(
        env, nav, seed, np.random.default_rng(seed), conditions.target_error, np.random.default_rng([seed, 1])
    )
    lat = conditions.latency
    delay = DelayLine(lat, np.random.default_rng([seed, 2])) if lat.active else None
    hook = None
    if view is not None:
        from hybridnav.viz.foxglove import episode_hook

        view.set_world(env.sim.world)
        hook = episode_hook(view)
    frames = [_annotate(env.render(), "start")]
    poses = [info["pose"].copy()]
    modes: list[str] = []
    terminated = truncated = False
    while not (terminated or truncated):
        st = closed_loop_step(env, nav, info, delay)
        info, terminated, truncated = st.info, st.terminated, st.truncated
        if hook is not None:
            hook(env, nav, info, st)
        modes.append(st.mode)
        poses.append(info["pose"].copy())
        if len(poses) % gif_every == 0 or terminated or truncated:
            frames.append(_annotate(env.render(), nav.mode))
    gif = out / f"{stem}.gif"
    with atomic_path(gif) as tmp:
        imageio.mimsave(tmp, [f for f in frames if f is not None], duration=0.1 * gif_every, loop=0)
    traj = np.array(poses)
    png = out / f"{stem}.png"
    plot_modes(env.sim.world, traj, info["goal"], png, modes=modes, title=f"{map_name}: {method}")
    length = float(np.sum(np.hypot(*np.diff(traj[:, :2], axis=0).T)))
    share = {mo: modes.count(mo) / len(modes) for mo in sorted(set(modes))}
    return DemoResult(
        map=map_name,
        reached=bool(info["success"]),
        collided=bool(info["collision"]),
        steps=int(info["episode_step"]),
        time_s=float(info["time_s"]),
        path_length_m=length,
        modes=share,
        wall_s=time.perf_counter() - t0,
        gif=str(gif),
        png=str(png),
        robot=robot_summary(env.config.robot_config()),
    )


def _annotate(frame: np.ndarray | None, mode: str) -> np.ndarray | None:
    """Write the navigator's mode into the top-left corner of a rendered frame."""
    if frame is None:
        return None
    from PIL import Image, ImageDraw

    img = Image.fromarray(frame)
    d = ImageDraw.Draw(img)
    y = img.height - 18  # bottom left: the renderer writes its own status at the top
    d.rectangle((0, y, 8 + 7 * (len(mode) + 6), y + 16), fill=(255, 255, 255))
    d.text((4, y + 3), f"mode: {mode}", fill=(0, 0, 0))
    return np.asarray(img)
