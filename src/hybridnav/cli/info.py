"""What is built in: the maps and the robot profiles."""

from __future__ import annotations

from hybridnav.cli.flags import arg
from hybridnav.cli.shared import Command, frozen


@frozen
class MapsCmd:
    """List the built-in maps (and draw them with --png DIR)."""

    #: write a top-down PNG of each map into DIR
    png: str | None = arg(None, metavar="DIR")


@frozen
class RobotsCmd:
    """List the robot profiles (--robot NAME) and their footprints, limits, sensors."""

    #: also check and show these profile YAML files
    files: tuple[str, ...] = arg((), positional=True, nargs="*")


def run_maps(spec: MapsCmd) -> int:
    from hybridnav.world.registry import available_maps, load_map

    for name in available_maps():
        m = load_map(name)
        x0, y0, x1, y1 = m.bounds
        kind = "grid" if m.grid is not None else "primitives"
        print(
            f"{name:18s} {kind:10s} {x1 - x0:5.1f} x {y1 - y0:5.1f} m  moving={len(m.moving)}  "
            f"{m.description.splitlines()[0] if m.description else ''}"
        )
    if spec.png:
        import pathlib

        from PIL import Image

        from hybridnav.envs.nav import NavEnv

        out = pathlib.Path(spec.png)
        out.mkdir(parents=True, exist_ok=True)
        for name in available_maps():
            env = NavEnv(map=name, render_mode="rgb_array")
            env.reset(seed=0)
            img = env.render()
            assert img is not None
            Image.fromarray(img).save(out / f"{name}.png")
        print(f"wrote {len(available_maps())} PNGs to {out}")
    return 0


def run_robots(spec: RobotsCmd) -> int:
    from hybridnav.robot import profile_names, robot_profile

    robots = [robot_profile(name) for name in [*profile_names(), *spec.files]]  # all checked before any is listed
    for r in robots:
        b, lc, cam = r.body, r.lidar, r.camera
        shape = "circle" if b.footprint is None else f"{len(b.footprint)}-gon"
        print(
            f"{r.name:18s} {shape:7s} r_in {b.inscribed_radius_m:.3f} r_out {b.circumscribed_radius_m:.3f} m  "
            f"v {b.min_v_mps:g}..{b.max_v_mps:g} m/s  w {b.max_w_radps:g} rad/s  LiDAR {lc.min_range_m:g}-"
            f"{lc.max_range_m:g} m at ({lc.mount_x_m:g}, {lc.mount_y_m:g})  camera {cam.hfov_deg:g} deg at "
            f"{cam.mount_x_m:g} m"
        )
    from hybridnav.robot import profile_dir

    print(f"profiles (copy one to describe your robot, then --robot FILE): {profile_dir()}")
    return 0


MAPS = Command(MapsCmd, run_maps)
ROBOTS = Command(RobotsCmd, run_robots)
