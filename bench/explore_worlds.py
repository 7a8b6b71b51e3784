"""Explore a list of worlds with a list of robots, one after another, and keep the figures: ``summary.json`` (a
record per run: mapped share, ATE, map match, goals, wall time), ``summary.md`` (the same as a table) and, per
run, ``<world>_<robot>/`` with explore.json, explore.png, map.png and slam.json (the GIF, the map files and the
session bag are left out to keep results/ small).

    python bench/explore_worlds.py                       # the six built-in runs: map2, turtlebot3_world,
                                                         # aws_small_house x Burger, Limo -> results/explore
    python bench/explore_worlds.py --public --minutes 60 # public building maps from ../shared/data/maps
                                                         # (Nav2's depot and warehouse, Willow Garage)
                                                         # -> results/explore/public

Each run is ``hybridnav explore --map W --robot R --seed 0`` with its defaults (30 simulated minutes, or
``--minutes``). The public maps are read where they lie (``../shared``, beside the checkout): benchmarks may;
the package and its tests do not.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import tempfile

BUILT_IN = ["map2", "turtlebot3_world", "aws_small_house"]
ROBOTS = ["turtlebot3_burger", "limo"]
SHARED = pathlib.Path(__file__).resolve().parents[2] / "shared" / "data" / "maps"
PUBLIC = {
    "nav2_depot": SHARED / "nav2_depot" / "depot.yaml",
    "nav2_warehouse": SHARED / "nav2_warehouse" / "warehouse.yaml",
    "willow_garage": SHARED / "willow_garage" / "willow-full-0.05.yaml",
}
KEEP = ("explore.json", "explore.png", "map.png", "slam.json")
FIELDS = ("map", "robot", "ended", "time_s", "mapped_share", "distance_m", "ate_m", "ate_aligned_m", "map_match",
          "goals", "goals_given_up", "wall_s")  # fmt: skip


def run_one(world: str, label: str, robot: str, minutes: float, out: pathlib.Path) -> dict[str, object]:
    from hybridnav.explore.config import ExploreConfig
    from hybridnav.explore.explorer import explore
    from hybridnav.explore.outputs import print_explore_progress, write_explore

    print(f"{label} / {robot}:", file=sys.stderr)
    res = explore(world, robot, 0, ExploreConfig(minutes=minutes), progress=print_explore_progress)
    print(file=sys.stderr)
    rec = {k: res.record[k] for k in FIELDS} | {"map": label}
    rec["loops"] = {
        "kept": sum(1 for r in res.slam.loop_records if r.status == "kept"),
        "left_out": sum(1 for r in res.slam.loop_records if r.status != "kept"),
        "ridges": sum(1 for r in res.slam.loop_records if r.spread[0] >= res.slam.config.loop_window_m / 2),
    }
    folder = out / f"{label}_{robot}"
    with tempfile.TemporaryDirectory() as tmp:
        write_explore(res, tmp, session=False)
        folder.mkdir(parents=True, exist_ok=True)
        for name in KEEP:
            data = (pathlib.Path(tmp) / name).read_bytes()
            if name.endswith(".json"):  # the world's name, not where its file lies on this machine
                data = data.replace(json.dumps(world).encode(), json.dumps(label).encode())
            (folder / name).write_bytes(data)
    return rec


def table(records: list[dict[str, object]]) -> str:
    rows = ["| world | robot | ended | explored in | mapped | ATE | ATE aligned | built matched | loops kept / left "
            "out / ridges | goals (given up) | wall |", "|" + "---|" * 11]  # fmt: skip
    for r in records:
        mm = r["map_match"]
        lp = r["loops"]
        assert isinstance(mm, dict) and isinstance(lp, dict)
        rows.append(
            f"| {r['map']} | {r['robot']} | {r['ended']} | {float(r['time_s']):.0f} s | "  # type: ignore[arg-type]
            f"{100 * float(r['mapped_share']):.1f} % | {float(r['ate_m']):.4f} m | "  # type: ignore[arg-type]
            f"{float(r['ate_aligned_m']):.4f} m | {100 * float(mm['precise']):.1f} % | "  # type: ignore[arg-type]
            f"{lp['kept']} / {lp['left_out']} / {lp['ridges']} | {r['goals']} ({r['goals_given_up']}) | "
            f"{float(r['wall_s']):.0f} s |"  # type: ignore[arg-type]
        )
    return "\n".join(rows) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=None, help="default: results/explore (--public: results/explore/public)")
    ap.add_argument("--public", action="store_true", help="the public building maps instead of the built-in worlds")
    ap.add_argument("--worlds", nargs="+", help="these worlds instead (names, or map YAMLs)")
    ap.add_argument("--robots", nargs="+", default=None, help=f"default: {' '.join(ROBOTS)}")
    ap.add_argument("--minutes", type=float, default=30.0)
    args = ap.parse_args()
    if args.public:
        missing = [str(p) for p in PUBLIC.values() if not p.exists()]
        if missing:
            print(f"explore_worlds: {missing[0]} not found: --public needs ../shared beside the checkout",
                  file=sys.stderr)  # fmt: skip
            return 2
        worlds = [(str(p), name) for name, p in PUBLIC.items()]
        robots = args.robots or ROBOTS
        name = "summary_public"
    else:
        worlds = [(w, pathlib.Path(w).stem if w.endswith(".yaml") else w) for w in (args.worlds or BUILT_IN)]
        robots = args.robots or ROBOTS
        name = "summary"
    out = pathlib.Path(args.out or ("results/explore/public" if args.public else "results/explore"))
    out.mkdir(parents=True, exist_ok=True)
    records = [run_one(w, label, r, args.minutes, out) for r in robots for w, label in worlds]
    from hybridnav.io import atomic_write_text

    atomic_write_text(out / f"{name}.json", json.dumps(records, indent=1))
    atomic_write_text(out / f"{name}.md", table(records))
    print(table(records))
    return 0


if __name__ == "__main__":
    sys.exit(main())
