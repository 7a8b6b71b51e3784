"""Map construction: SLAM from a recorded drive, its score, exploration in the simulator."""

from __future__ import annotations

import json
import sys
from typing import Annotated, Any

from hybridnav.cli.flags import arg
from hybridnav.cli.shared import Command, Coord, JsonOut, OneMap, RobotFlag, Seeded, frozen, needing
from hybridnav.config import Positive, Range, load_config
from hybridnav.extras import need
from hybridnav.io import atomic_write_text


@frozen
class SlamTopics:
    #: a bag's LaserScan topic
    scan_topic: str = "/scan"
    #: a bag's nav_msgs/Odometry topic (without it, /tf odom -> base)
    odom_topic: str = "/odom"


@frozen
class SlamBuildCmd(SlamTopics):
    """Build an occupancy-grid map from a recorded drive (graph SLAM: scan matching, loop closure, gtsam): map.yaml +
    map.pgm (ROS map_server), poses.txt (every scan: t x y yaw), map.png, slam.json and the graph files that
    --continue reads. docs/mapping.md explains the method and its settings."""

    #: a CARMEN log (.log, .clf; may be .gz, .xz, .bz2 or one log in a .tar.*)
    log: str | None = arg(None, exclusive="input")
    #: a ROS 1 .bag or a rosbag2 folder (/scan and /odom, or /tf odom -> base)
    bag: str | None = arg(None, exclusive="input")
    #: the output folder
    out: str = "runs/map"
    #: continue the map in this folder (written by slam build) with this drive
    continue_: str | None = arg(None, flag="--continue", metavar="DIR")
    #: the drive's first pose on the map (m, m, rad; default: a new map's origin, or where the first scan fits a
    #: continued map)
    initial_pose: tuple[Coord, Coord, Coord] | None = arg(None, metavar=("X", "Y", "YAW"))
    #: the map's cell size (m; default: the config's, 0.05)
    resolution: Annotated[float, Range(0.005, 1.0)] | None = None
    #: returns beyond this are not used (m; default: the config's, 20)
    max_range: Annotated[float, Range(0.5, 200.0)] | None = None
    #: YAML of SlamConfig fields (the flags above override it)
    config: str | None = None


@frozen
class ExploreCmd(Seeded, RobotFlag, OneMap):
    """Explore a world in the simulator, frontier by frontier, mapping it live with the SLAM of slam build (A* + DWA
    on the map being built, from the pose SLAM estimates): the map (map.yaml, as slam build writes it), the recorded
    session (rosbag2), explore.gif, explore.png (the built map beside the world) and explore.json (mapped share and
    its curve, distance, ATE, the map's match to the world). docs/mapping.md explains it."""

    #: the output folder
    out: str = "runs/explore"
    #: the time limit (simulated minutes)
    minutes: Positive = 30.0
    #: where the robot is put down (x, y in m, yaw in rad; the world's frame); default: the seeded episode's start
    start: tuple[Coord, Coord, Coord] | None = arg(None, metavar=("X", "Y", "YAW"))
    #: do not write the session bag
    no_session: bool = False


@frozen
class SlamEvalCmd(JsonOut):
    """Score a trajectory with the relation metric of Kuemmerle et al. 2009: mean and standard deviation of the
    translational (m) and rotational (deg) error of each relation's relative pose."""

    #: poses.txt (t x y yaw per line), as slam build writes it
    poses: str = arg()
    #: the relations (t1 t2 x y z roll pitch yaw per line)
    relations: str = arg()


def run_slam_build(spec: SlamBuildCmd) -> int:
    from hybridnav.slam.build import print_progress, run_build
    from hybridnav.slam.config import SlamConfig
    from hybridnav.slam.graph import import_gtsam

    source = spec.log or spec.bag
    if not source:
        raise ValueError("give the drive: --log FILE (CARMEN) or --bag PATH (ROS 1 .bag or rosbag2 folder)")
    import_gtsam()
    flags = {"resolution_m": spec.resolution, "max_range_m": spec.max_range}
    cfg = load_config(SlamConfig, spec.config, flags, "SLAM config", "slam config")
    r = run_build(source, spec.out, cfg, spec.continue_, spec.initial_pose, spec.scan_topic, spec.odom_topic,
                  print_progress, "log" if spec.log else "bag")  # fmt: skip
    st = r.stats
    print(file=sys.stderr)
    print(
        f"hybridnav slam build: {st['scans_used']} scans, {st['keyframes']} keyframes, {st['loop_closures']} loop "
        f"closures, {st['wall_s']:.1f} s ({st['ms_per_scan']:.2f} ms/scan, {st['real_time_factor']:.0f}x real time)"
        + (" - interrupted: the map holds the scans read so far" if st["interrupted"] else "")
        + f"; wrote {spec.out}/map.yaml",
        file=sys.stderr,
    )
    for w in st.get("doubt", {}).get("warnings", []):
        print(f"hybridnav slam build: warning: {w}", file=sys.stderr)
    return 130 if st["interrupted"] else 0


def run_explore(spec: ExploreCmd) -> int:
    from hybridnav.explore.config import ExploreConfig
    from hybridnav.explore.explorer import explore
    from hybridnav.explore.outputs import print_explore_progress, write_explore
    from hybridnav.slam.graph import import_gtsam

    import_gtsam()
    res = explore(spec.map, spec.robot, spec.seed, ExploreConfig(minutes=spec.minutes), print_explore_progress,
                  start_pose=spec.start)  # fmt: skip
    write_explore(res, spec.out, session=not spec.no_session)
    r = res.record
    print(file=sys.stderr)
    print(
        f"hybridnav explore: {r['ended']}; {100 * r['mapped_share']:.1f} % of the free area mapped in "
        f"{r['time_s']:.0f} s ({r['distance_m']:.1f} m driven), ATE {r['ate_m']:.3f} m, map match "
        f"{100 * r['map_match']['complete']:.1f} % / {100 * r['map_match']['precise']:.1f} %; "
        f"wrote {spec.out}/map.yaml",
        file=sys.stderr,
    )
    if r["interrupted"]:
        return 130
    return 0 if r["complete"] or r["ended"].startswith("time limit") else 1


def run_slam_eval(spec: SlamEvalCmd) -> int:
    from hybridnav.slam.metrics import read_poses, read_relations, score_relations

    times, poses = read_poses(spec.poses)
    s = score_relations(times, poses, read_relations(spec.relations))
    print(
        f"  {s.relations} relations scored ({s.missing} missing): translation {s.trans_mean_m:.4f} +/- "
        f"{s.trans_std_m:.4f} m, rotation {s.rot_mean_deg:.3f} +/- {s.rot_std_deg:.3f} deg"
    )
    if spec.json:
        atomic_write_text(spec.json, json.dumps(s.as_dict(), indent=1))
    return 0


#: ``hybridnav slam WHAT``
SLAM: dict[str, Command[Any]] = {
    "build": Command(SlamBuildCmd, run_slam_build, needing(need("slam"))),
    "eval": Command(SlamEvalCmd, run_slam_eval),
}

EXPLORE = Command(ExploreCmd, run_explore, needing(need("slam")))
