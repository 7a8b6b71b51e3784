"""``hybridnav demo``: one simulated episode with a scripted controller, written as a GIF and a PNG.

Until the learned and hybrid navigators exist this is the project's main job: it shows the simulator,
its LiDAR and camera, on map 2 by default.
"""

from __future__ import annotations

import json
import logging
import pathlib
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from hybridnav.envs.nav import NavEnv
from hybridnav.navigation.scripted import GoToGoalController

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DemoResult:
    reached: bool
    collided: bool
    steps: int
    time_s: float
    path_length_m: float
    wall_s: float
    gif: str
    png: str

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def run_demo(
    map_name: str = "map2", seed: int = 0, out_dir: str | pathlib.Path = "demo_out", gif_every: int = 2
) -> DemoResult:
    """Run one episode on ``map_name`` with :class:`GoToGoalController`; write ``demo.gif``, ``demo.png`` and
    ``demo.json`` into ``out_dir``."""
    import imageio.v2 as imageio

    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    env = NavEnv(map=map_name, render_mode="rgb_array", lidar={"beams": 36})
    ctrl = GoToGoalController()
    _, info = env.reset(seed=seed)
    frames = [env.render()]
    poses = [info["pose"].copy()]
    terminated = truncated = False
    info_last = info
    while not (terminated or truncated):
        a = ctrl.act(info_last["pose"], info_last["goal"], env.sim.scans[0], env.sim.angles)
        _, _, terminated, truncated, info_last = env.step(a)
        poses.append(info_last["pose"].copy())
        if len(poses) % gif_every == 0 or terminated or truncated:
            frames.append(env.render())
    gif = out / "demo.gif"
    imageio.mimsave(gif, [f for f in frames if f is not None], duration=0.1 * gif_every, loop=0)
    traj = np.array(poses)
    png = out / "demo.png"
    plot_trajectory(env, traj, info_last["goal"], png)
    length = float(np.sum(np.hypot(*np.diff(traj[:, :2], axis=0).T)))
    res = DemoResult(
        reached=bool(info_last["success"]),
        collided=bool(info_last["collision"]),
        steps=int(info_last["episode_step"]),
        time_s=float(info_last["time_s"]),
        path_length_m=length,
        wall_s=time.perf_counter() - t0,
        gif=str(gif),
        png=str(png),
    )
    (out / "demo.json").write_text(json.dumps(res.as_dict(), indent=2))
    return res


def plot_trajectory(env: NavEnv, traj: np.ndarray, goal: np.ndarray, path: pathlib.Path) -> None:
    """A top-down trajectory plot (map frame, metres) as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hybridnav.envs.render import TopDownRenderer

    r = TopDownRenderer(env.sim)
    x0, _, _, y1 = env.sim.world.bounds
    fig, ax = plt.subplots(figsize=(5, 5), dpi=110)
    ax.imshow(np.asarray(r.background), extent=(x0, x0 + r.w / r.scale, y1 - r.h / r.scale, y1))
    ax.plot(traj[:, 0], traj[:, 1], "-", color="tab:orange", lw=2, label="robot")
    ax.plot(traj[0, 0], traj[0, 1], "o", color="k", label="start")
    ax.plot(goal[0], goal[1], "s", color="tab:red", ms=8, label="target")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{env.sim.world.name}: scripted go-to-goal")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
