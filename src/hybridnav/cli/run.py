"""Running the navigators: the demo, closed-loop evaluation, one A* plan, demonstrations."""

from __future__ import annotations

import sys
from typing import Annotated, Any, Literal

from hybridnav.cli.flags import arg
from hybridnav.cli.shared import (
    BackendFlag,
    Command,
    ConditionKnobs,
    ConditionsFlag,
    Coord,
    Count,
    DetectorFlag,
    Episodes,
    LiveView,
    LockstepFlag,
    OneMap,
    Output,
    PolicyRobot,
    PoseSource,
    RobotFlag,
    Seed,
    Seeded,
    Workers,
    backend_of,
    flag_needs,
    foxglove_view,
    frozen,
)
from hybridnav.config import NonNegative, Positive, Range


@frozen
class DemoCmd(Seeded, PolicyRobot, DetectorFlag, ConditionsFlag, LiveView, Output):
    """The hybrid navigator on map3 and map2: GIFs, trajectory PNGs, summary."""

    maps: tuple[str, ...] = ("map3", "map2")
    #: the navigator (`hybridnav evaluate --help` lists them)
    method: str = "hybrid"
    seed: Seed = 1
    out: str = "demo_out"


@frozen
class PlanCmd(OneMap):
    """Plan an A* path on a map's costmap; print its length, expansions and time."""

    #: start (x, y) in the map frame (m)
    start: tuple[Coord, Coord] = arg(metavar=("X", "Y"))
    #: goal (x, y) in the map frame (m)
    goal: tuple[Coord, Coord] = arg(metavar=("X", "Y"))
    #: draw the costmap and the path into this PNG
    png: str | None = None
    #: the robot's radius for the inscribed zone (m)
    radius: Annotated[float, Range(0.01, 10.0)] = 0.105
    #: the costmap's weight in the step cost
    cost_multiplier: NonNegative = 2.0
    #: goal tolerance (m)
    tolerance: NonNegative = 0.0


@frozen
class PolicyFlags:
    #: learned methods and the hybrid: a policy .npz or a paper map's name (default: the shipped policy of the map;
    #: on a map without one, map3's)
    policy: str | None = None


@frozen
class EvaluateCmd(
    Episodes,
    Workers,
    OneMap,
    PolicyFlags,
    DetectorFlag,
    ConditionKnobs,
    LiveView,
    BackendFlag,
    LockstepFlag,
    PolicyRobot,
):
    """Run seeded closed-loop episodes of a method; metrics with 95 % intervals."""

    #: the navigator (the methods are listed below)
    method: str = "navigation"
    #: learned methods: the tanh slope factor in (0, 1] (the paper's Fig. 22)
    slope: Annotated[float, Range(0.0, 1.0, lo_open=True)] = 1.0
    #: learned methods and the hybrid: the paper's obstacle override (Algorithm 1) below Z m
    avoid: Positive | None = arg(None, metavar="Z")
    #: Algorithm 1's c: sample directions (even)
    avoid_samples: Annotated[int, Range(2, 360)] = arg(24, metavar="C")
    #: the hybrid: the policy takes over only for a target seen within this distance of the goal (m; default 1.0);
    #: 0: for any target seen
    switch_gate: Annotated[float, Range(0.0, 1e3)] | None = arg(None, metavar="M")
    #: localization of the map-based methods: noisy (default), ground_truth, odometry (dead reckoning), amcl (a
    #: particle filter on the LiDAR scan, Nav2 AMCL's model and defaults)
    pose: PoseSource | None = None
    #: write the summary JSON here (and .md, _episodes.json, .png beside it)
    json: str | None = None

    def options(self) -> dict[str, Any]:
        """The navigator options the flags set (only those given, so a method is not handed an option it does not
        read; the pose source and the detector are the run spec's own arguments)."""
        options: dict[str, Any] = {}
        if self.policy:
            options["policy"] = self.policy
        if self.slope != 1.0:
            options["slope"] = self.slope
        if self.avoid is not None:
            options["avoid"] = {"threshold_m": self.avoid, "samples": self.avoid_samples}
        if self.switch_gate is not None:
            options["hybrid"] = {"switch_gate_m": self.switch_gate or None}
        return options


@frozen
class RecordCmd(Episodes, OneMap, RobotFlag, Output):
    """Record demonstrations from a scripted expert (.npz)."""

    map: str = "map1"
    #: LiDAR beams
    beams: Annotated[int, Range(1, 10_000)] = 24
    #: the expert
    expert: Literal["seeker", "navigator"] = "seeker"
    episodes: Count = 20
    seed: Seed = 10_000
    out: str = "demos.npz"


@frozen
class TeleopCmd(Episodes, OneMap, Output):
    """Drive with the arrow keys in this terminal and record demonstrations."""

    map: str = "map1"
    #: LiDAR beams
    beams: Annotated[int, Range(1, 10_000)] = 24
    episodes: Count = 20
    seed: Seed = 10_000
    out: str = "teleop_demos.npz"


def run_demo(spec: DemoCmd) -> int:
    from hybridnav.demo import run_demo as demo_episodes
    from hybridnav.world.registry import load_map

    conditions = spec.run_conditions(detector=spec.detector)
    detector = spec.detector or conditions.detector or "threshold"
    view = foxglove_view(spec, load_map(spec.maps[0]), spec.robot)
    for res in demo_episodes(
        maps=spec.maps,
        seed=spec.seed,
        out_dir=spec.out,
        method=spec.method,
        detector=detector,
        conditions=conditions,
        view=view,
        robot=spec.robot,
        any_robot=spec.any_robot,
    ):
        status = "reached the target" if res.reached else ("collided" if res.collided else "timed out")
        modes = ", ".join(f"{m} {100 * v:.0f}%" for m, v in res.modes.items())
        print(
            f"{spec.method} on {res.map} (seed {spec.seed}): {status} after {res.steps} steps = {res.time_s:.1f} s "
            f"simulated, path {res.path_length_m:.2f} m, {res.wall_s:.1f} s wall; steps by mode: {modes}\n"
            f"  wrote {res.gif} and {res.png}"
        )
    if view is not None:
        view.close()
    return 0


def run_plan(spec: PlanCmd) -> int:
    import time

    from hybridnav.planning.astar import AStarPlanner
    from hybridnav.planning.costmap import Costmap, CostmapConfig
    from hybridnav.world.registry import load_map

    world = load_map(spec.map)
    cm = Costmap.from_world(world, CostmapConfig(inscribed_radius_m=spec.radius))
    planner = AStarPlanner(cost_multiplier=spec.cost_multiplier, goal_tolerance_m=spec.tolerance)
    # a PlanningError (start or goal off the map, not finite) is main's one-line error
    planner.plan(cm, (spec.start[0], spec.start[1]), (spec.goal[0], spec.goal[1]))  # loads the compiled code
    t0 = time.perf_counter()
    res = planner.plan(cm, (spec.start[0], spec.start[1]), (spec.goal[0], spec.goal[1]))
    dt = time.perf_counter() - t0
    if res.path is None:
        print(f"no path: {res.reason} ({res.expansions} expansions, {1e3 * dt:.1f} ms)")
        return 1
    print(
        f"path on {world.name}: length {res.path.length_m:.3f} m, {len(res.path.points)} points, "
        f"{res.expansions} expansions, {1e3 * dt:.2f} ms"
    )
    if spec.png:
        from hybridnav.eval.plots import plot_plan

        plot_plan(world, cm, res.path.points, spec.png)
        print(f"wrote {spec.png}")
    return 0


def run_evaluate(spec: EvaluateCmd) -> int:
    from hybridnav.eval.report import EpisodeSink, markdown_table, write_outputs
    from hybridnav.eval.runner import evaluate
    from hybridnav.eval.spec import RunSpec
    from hybridnav.explore.cache import with_built_map
    from hybridnav.world.registry import load_map

    conditions = spec.run_conditions(pose=spec.pose, detector=spec.detector)
    run = RunSpec.create(
        spec.method,
        spec.map,
        spec.episodes,
        spec.seed,
        robot=spec.robot,
        options=spec.options(),
        pose=spec.pose,
        detector=spec.detector,
        any_robot=spec.any_robot,
        conditions=with_built_map(conditions, spec.map, spec.robot, spec.seed),
        max_steps=spec.max_steps,
        backend=backend_of(spec),
        workers=spec.workers,
    )
    sink = EpisodeSink(spec.json) if spec.json else None
    view = foxglove_view(spec, load_map(spec.map), spec.robot)
    hook = None
    if view is not None:
        from hybridnav.viz.foxglove import episode_hook

        hook = episode_hook(view)
    summary, records = evaluate(run, on_episode=sink.write if sink else None, on_step=hook)
    if view is not None:
        view.close()
    print(markdown_table([summary]), end="")
    if spec.json and sink:
        for p in write_outputs(summary, records, spec.json, load_map(spec.map)):
            print(f"wrote {p}")
        sink.done()
    return 0


def run_record(spec: RecordCmd) -> int:
    from hybridnav.envs.config import robot_env_config
    from hybridnav.envs.nav import NavEnv
    from hybridnav.learning.demos import record_expert, record_seeker

    env = NavEnv(config=robot_env_config(spec.map, spec.robot, spec.beams))
    rec = record_seeker if spec.expert == "seeker" else record_expert
    d = rec(env, spec.episodes, seed=spec.seed)
    d.save(spec.out)
    print(
        f"{d.meta['successful']}/{spec.episodes} successful episodes, {len(d)} pairs "
        f"from {d.meta['source']}; wrote {spec.out}"
    )
    return 0


def run_teleop(spec: TeleopCmd) -> int:
    from hybridnav.envs.nav import NavEnv
    from hybridnav.learning import teleop as tp

    env = NavEnv(map=spec.map, lidar={"beams": spec.beams})
    print(tp.__doc__)

    def show(text: str) -> None:
        sys.stdout.write("\x1b[H\x1b[2J" + text)
        sys.stdout.flush()

    with tp.Terminal() as term:
        d = tp.teleop(env, spec.episodes, seed=spec.seed, keys=term.keys, show=show)
    d.save(spec.out)
    print(f"{d.meta['successful']}/{spec.episodes} successful episodes, {len(d)} pairs; wrote {spec.out}")
    return 0


def methods_epilog() -> str:
    """The methods' list under a command's flags."""
    from hybridnav.navigation.factory import methods_help

    return "methods: " + methods_help()


DEMO = Command(DemoCmd, run_demo, flag_needs, methods_epilog)
EVALUATE = Command(EvaluateCmd, run_evaluate, flag_needs, methods_epilog)
PLAN = Command(PlanCmd, run_plan)
RECORD = Command(RecordCmd, run_record)
TELEOP = Command(TeleopCmd, run_teleop)
