"""The ``hybridnav`` command line."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Sequence
from typing import Any


def _cmd_demo(args: argparse.Namespace) -> int:
    from hybridnav.demo import run_demo

    res = run_demo(map_name=args.map, seed=args.seed, out_dir=args.out)
    status = "reached the target" if res.reached else ("collided" if res.collided else "timed out")
    print(
        f"demo on {args.map} (seed {args.seed}): {status} after {res.steps} steps = {res.time_s:.1f} s simulated, "
        f"path {res.path_length_m:.2f} m, {res.wall_s:.1f} s wall\nwrote {res.gif} and {res.png}"
    )
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.what != "sim":
        print(f"unknown benchmark {args.what!r}; available: sim", file=sys.stderr)
        return 2
    from hybridnav.bench.sim import run_sim_bench

    def progress(rec: Any) -> None:
        r = rec if isinstance(rec, dict) else rec.__dict__
        if "steps_per_s" in r:
            print(
                f"  {r['case']:6s} {r['map']:12s} n={r['n_envs']:<4d} beams={r['beams']:<3d} "
                f"frames={r['frames']!s:5s} {r['steps_per_s']:12.0f} steps/s",
                file=sys.stderr,
            )
        else:
            print(f"  memory n={r['n_envs']} peak RSS {r['peak_rss_mb']:.0f} MB", file=sys.stderr)

    recs = run_sim_bench(quick=args.quick, seed=args.seed, progress=progress)
    if args.json:
        print(json.dumps(recs, indent=1))
    if args.out:
        with open(args.out, "w") as f:
            json.dump(recs, f, indent=1)
    return 0


def _cmd_maps(args: argparse.Namespace) -> int:
    from hybridnav.world.registry import available_maps, load_map

    for name in available_maps():
        m = load_map(name)
        x0, y0, x1, y1 = m.bounds
        kind = "grid" if m.grid is not None else "primitives"
        print(
            f"{name:18s} {kind:10s} {x1 - x0:5.1f} x {y1 - y0:5.1f} m  moving={len(m.moving)}  "
            f"{m.description.splitlines()[0] if m.description else ''}"
        )
    if args.png:
        import pathlib

        from PIL import Image

        from hybridnav.envs.nav import NavEnv

        out = pathlib.Path(args.png)
        out.mkdir(parents=True, exist_ok=True)
        for name in available_maps():
            env = NavEnv(map=name, render_mode="rgb_array")
            env.reset(seed=0)
            img = env.render()
            assert img is not None
            Image.fromarray(img).save(out / f"{name}.png")
        print(f"wrote {len(available_maps())} PNGs to {out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="hybridnav",
        description=(
            "hybridnav: indoor mobile-robot navigation to a target object with a 2D LiDAR and a camera. "
            "A fast vectorized simulator (the paper's maps 1-3 and real ROS maps) with Gymnasium environments "
            "hybridnav/Map1-v0, Map2-v0, Map3-v0 and Nav-v0."
        ),
        epilog="Examples: hybridnav demo | hybridnav maps --png out/ | hybridnav bench sim --json",
    )
    p.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    d = sub.add_parser("demo", help="run one simulated episode and write demo.gif + demo.png")
    d.add_argument("--map", default="map2", help="map name or file (default: map2)")
    d.add_argument("--seed", type=int, default=0, help="episode seed (default: 0)")
    d.add_argument("--out", default="demo_out", help="output folder (default: demo_out)")
    d.set_defaults(func=_cmd_demo)

    b = sub.add_parser("bench", help="benchmarks: 'sim' times the simulator (robot-steps/s, memory)")
    b.add_argument("what", choices=["sim"], help="what to time")
    b.add_argument("--json", action="store_true", help="print the records as JSON on stdout")
    b.add_argument("--out", help="also write the JSON records to this file")
    b.add_argument("--quick", action="store_true", help="shorter timing windows (noisier)")
    b.add_argument("--seed", type=int, default=0)
    b.set_defaults(func=_cmd_bench)

    m = sub.add_parser("maps", help="list the built-in maps (and draw them with --png DIR)")
    m.add_argument("--png", metavar="DIR", help="write a top-down PNG of each map into DIR")
    m.set_defaults(func=_cmd_maps)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(message)s")
    if not getattr(args, "command", None):
        parser.print_help()
        return 0
    rc: int = args.func(args)
    return rc


if __name__ == "__main__":
    sys.exit(main())
