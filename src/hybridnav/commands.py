"""What each ``hybridnav`` command takes, as frozen dataclasses: the command line is generated from them
(:mod:`hybridnav.flags`), so a flag is declared once, here, with one help text and its range. The flags several
commands share live in the small bases below; a command may give a shared flag another default.

Units: metres, seconds, radians unless a name says otherwise (``_deg``, ``_ms``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, ClassVar, Literal

from hybridnav.config import NonNegative, Positive, Range
from hybridnav.flags import arg
from hybridnav.learning.config import TrainConfig

#: counts (episodes, workers, steps, beams, ...)
Count = Annotated[int, Range(1, 10**9)]
#: episodes stepped side by side in one worker
Slots = Annotated[int, Range(1, 1024)]
#: control periods (0.1 s each) of latency
Periods = Annotated[int, Range(0, 1000)]
#: a random seed
Seed = Annotated[int, Range(0, 2**32 - 1)]
#: a TCP port
Port = Annotated[int, Range(1, 65535)]
#: a coordinate in the map frame (m)
Coord = Annotated[float, Range(-1e5, 1e5)]

PoseSource = Literal["ground_truth", "noisy", "odometry", "amcl"]
ConditionsName = Literal["ideal", "paper"]
frozen = dataclass(frozen=True, kw_only=True)


# ------------------------------------------------------------------------------------------------ shared flags


@frozen
class Seeded:
    #: the seed; episode i of a run resets the env with seed + i, so the same seed gives the same episodes
    seed: Seed = 0


@frozen
class OneMap:
    #: a built-in map's name (`hybridnav maps`), a world YAML or a ROS map_server map YAML
    map: str = "map2"


@frozen
class ManyMaps:
    #: maps: built-in names (`hybridnav maps`), world YAMLs or ROS map_server map YAMLs
    maps: tuple[str, ...] = ("map1", "map2", "map3")


@frozen
class RobotFlag:
    #: robot profile: turtlebot3_burger (default), limo, or a profile YAML file (`hybridnav robots`)
    robot: str | None = arg(None, metavar="NAME|FILE")


@frozen
class PolicyRobot(RobotFlag):
    #: drive a policy trained for another robot profile (else refused)
    any_robot: bool = False


@frozen
class Episodes(Seeded):
    #: seeded episodes
    episodes: Count = 50


@frozen
class Workers:
    #: worker processes (default: all cores, at most 8)
    workers: Count | None = None


@frozen
class DetectorFlag:
    #: target detector: threshold (the paper's), onnx (the shipped YOLO-v7-tiny), onnx:PATH, exact (no camera);
    #: default: the conditions', else threshold
    detector: str | None = None


@frozen
class ConditionsFlag:
    #: a named set of conditions: ideal (the target's exact position, the noisy pose source, no latency) or paper
    #: (the real robot's: the target marked by hand with 0.15 m error, AMCL, 1+1 periods of latency with jitter, the
    #: TurtleBot3's acceleration limits, the shipped YOLO detector); the flags below change single parts
    conditions: ConditionsName = "ideal"
    #: the map the map-based halves (costmap, A*, AMCL) use: truth (the simulator's) or built (the map `hybridnav
    #: explore` builds of the world with the robot from the seed's start, made once and cached), or built:DIR (a
    #: folder explore wrote); the simulator runs the true world either way
    map_source: str = "truth"


@frozen
class ConditionKnobs(ConditionsFlag):
    #: the map-based methods get the target's position with a Gaussian error of SIGMA m per axis, drawn per
    #: episode, as when a person marks it on the map (default: the conditions'; 0: exact)
    target_error: NonNegative | None = arg(None, metavar="SIGMA")
    #: the navigator acts on observations SENSE control periods old and its commands reach the wheels ACT periods
    #: later (default: the conditions')
    latency: tuple[Periods, Periods] | None = arg(None, metavar=("SENSE", "ACT"))
    #: episode limit in control steps (default: the map's: 500 on map1-3; elsewhere from each episode's shortest
    #: path: ceil((2 L / v_max + 30 s) / dt))
    max_steps: Count | None = None


@frozen
class RayAddress:
    #: a Ray cluster (e.g. auto, or ray://HEAD:10001; default: a local instance)
    ray_address: str | None = None


@frozen
class BackendFlag(RayAddress):
    #: where episodes and trainings run: local processes, or Ray (a local instance, or --ray-address)
    backend: Literal["local", "ray"] = "local"


@frozen
class LockstepFlag:
    #: episodes each worker steps side by side, their camera frames detected in one batch (1: one at a time;
    #: the records are the same either way)
    lockstep: Slots = 1


@frozen
class LiveView:
    #: serve a live view to the Foxglove app on this port (the bare flag: 8765)
    foxglove: Port | None = arg(None, nargs="?", const=8765, metavar="PORT")
    #: the live view's address (default: this machine only)
    foxglove_host: str = "127.0.0.1"
    #: also write the view's channels to this MCAP file
    mcap: str | None = None


@frozen
class Output:
    #: where the command writes its results
    out: str = "runs/out"


@frozen
class JsonOut:
    #: also write the figures as JSON to this file
    json: str | None = None


# ------------------------------------------------------------------------------------------------ commands


@frozen
class DemoCmd(Seeded, PolicyRobot, DetectorFlag, ConditionsFlag, LiveView, Output):
    """The hybrid navigator on map3 and map2: GIFs, trajectory PNGs, summary."""

    maps: tuple[str, ...] = ("map3", "map2")
    #: the navigator (`hybridnav evaluate --help` lists them)
    method: str = "hybrid"
    seed: Seed = 1
    out: str = "demo_out"


BenchWhat = Literal["sim", "astar", "dwa", "detect", "localization", "train", "slam", "evaluate"]


@frozen
class BenchCmd(Episodes, ManyMaps, Workers, LockstepFlag):
    """Speed benchmarks: sim (robot-steps/s, memory), astar (against peers), dwa (against its reference), detect
    (latency), localization (AMCL accuracy and update time), train (SAC env steps/s, ours against SBX), evaluate
    (CPU time per control step under --conditions paper with YOLO, against one batch-1 inference measured in the
    same run).

    --maps: localization's maps (default: map1 map2 map3 turtlebot3_world aws_small_house); train's the first
    (default: map2); evaluate's (default: map2); --episodes: localization's, per map; evaluate's, per method."""

    #: what to time
    what: BenchWhat = arg(positional=True)
    maps: tuple[str, ...] | None = None  # type: ignore[assignment]
    #: astar: the Moving AI folder (default: tests/data/movingai of a source checkout)
    data: str | None = None
    #: astar: queries per map
    queries: Count = 200
    #: print the records as JSON on stdout
    json: bool = False
    #: also write the JSON records to this file
    out: str | None = None
    #: shorter timing windows (noisier); detect: the shipped model only
    quick: bool = False
    #: slam: the drive (a CARMEN log, a ROS bag or rosbag2 folder; default: simulated drives on map2,
    #: turtlebot3_world and aws_small_house with the Burger and the Limo, scored against the truth)
    log: str | None = None
    #: slam: the benchmark's relations file (t1 t2 x y z roll pitch yaw per line)
    relations: str | None = None
    #: slam: where the built map goes (default: a temporary folder)
    map_out: str | None = None
    #: slam --log: also run this peer on the same log in the same run, scored by the same evaluator (karto:
    #: yag-slam, OpenKarto's matcher + SPA, in its own environment: make peer-karto)
    peer: Literal["karto"] | None = None
    #: evaluate: the methods
    methods: tuple[str, ...] = ("sac_bc", "hybrid")
    #: evaluate: also profile this many episodes per method in one process (ms per step of each part)
    profile: Annotated[int, Range(0, 10**6)] = 0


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
    #: localization of the map-based methods: noisy (default), ground_truth, odometry (dead reckoning), amcl (a
    #: particle filter on the LiDAR scan, Nav2 AMCL's model and defaults)
    pose: PoseSource | None = None
    #: write the summary JSON here (and .md, _episodes.json, .png beside it)
    json: str | None = None


@frozen
class TrainCmd(Seeded, OneMap, RobotFlag):
    """Train a policy: SAC, SAC from behavior cloning, BC alone, DAgger or PPO. The flags are TrainConfig's fields
    (docs/learning.md); they override --config, and the ones not given keep TrainConfig's defaults."""

    defaults_from: ClassVar[type] = TrainConfig

    map: str | None = None  # type: ignore[assignment]
    beams: Annotated[int, Range(1, 10_000)] | None = None
    method: Literal["sac", "sac_bc", "bc", "dagger", "ppo"] | None = None
    steps: Annotated[int, Range(0, 10**11)] | None = None
    seed: Seed | None = None  # type: ignore[assignment]
    n_envs: Annotated[int, Range(1, 4096)] | None = None
    demos: str | None = None
    robust: bool | None = None
    #: YAML of TrainConfig fields (the flags override it)
    config: str | None = None
    #: output folder (policy.npz, best_policy.npz, checkpoint.json and its parts, train.json)
    out: str = "runs/train"
    #: continue from the (verified) checkpoint in --out
    resume: bool = arg(False, exclusive="once")
    #: start again in an --out that holds a training checkpoint
    overwrite: bool = arg(False, exclusive="once")


@frozen
class DatasetCmd(Seeded, ManyMaps):
    """Render a seeded train / val set with YOLO txt labels."""

    maps: tuple[str, ...] = ("map1", "map2", "map3", "turtlebot3_world", "aws_small_house")
    #: training frames
    train: Count = 2000
    #: validation frames
    val: Count = 400
    #: the data set folder
    out: str = "runs/detect_dataset"


@frozen
class DetectTrainCmd(Seeded):
    """Train YOLO-v7-tiny on a data set; mAP@0.5 (COCOeval) every epoch."""

    #: a `hybridnav detect dataset` folder
    data: str = "runs/detect_dataset"
    #: output folder (detector.pt, detector.onnx, train.json)
    out: str = "runs/detector"
    epochs: Count = 30
    batch_size: Count = 32
    #: channel width multiplier (1.0 = the published size)
    width: Annotated[float, Range(0.05, 4.0)] = 0.25
    #: peak learning rate (one-cycle schedule, AdamW)
    lr: Annotated[float, Range(0.0, 1.0, lo_open=True)] = 2e-3
    #: k-means anchors from the data, or YOLOv7's
    anchors: Literal["fit", "coco"] = "fit"
    #: keep the raw weights, not their moving average
    no_ema: bool = False
    #: continue from --out/last.pt (same flags)
    resume: bool = False


@frozen
class DetectEvalCmd(JsonOut):
    """mAP@0.5 (COCOeval) and centre error of an ONNX model on a data set split."""

    #: an ONNX model (default: the shipped one)
    model: str | None = None
    #: a `hybridnav detect dataset` folder
    data: str = "runs/detect_dataset"
    #: the split
    split: Literal["train", "val"] = "val"


@frozen
class BenchmarkCmd(Episodes, Workers, ManyMaps, ConditionKnobs, BackendFlag, LockstepFlag, PolicyRobot, Output):
    """The paper's Table 1: every method on every map, the same seeded episodes."""

    #: the methods (default: Table 1's five and dagger)
    methods: tuple[str, ...] = ("sac", "navigation", "sac_bc", "bc", "hybrid", "dagger")
    episodes: Count = 200
    #: target detector(s) (threshold, onnx, onnx:PATH, exact): the first for every method; each further one adds a
    #: `hybrid [name]` column, e.g. --detector threshold onnx
    detector: tuple[str, ...] | None = None
    out: str = "results/table1"


@frozen
class BeamsCmd(ManyMaps, BackendFlag, Output):
    """Reward curves for each map x beams x method x seed (PNG + CSV)."""

    #: LiDAR beam counts
    beams: tuple[Annotated[int, Range(1, 10_000)], ...] = (24, 50, 100)
    #: the methods
    methods: tuple[Literal["sac", "sac_bc"], ...] = ("sac", "sac_bc")
    #: training seeds
    seeds: tuple[Seed, ...] = (0, 1, 2)
    #: env steps per run (default: TrainConfig's)
    steps: Count | None = None
    #: robots in each run's vector env (default: TrainConfig's)
    n_envs: Annotated[int, Range(1, 4096)] | None = None
    #: YAML of TrainConfig fields shared by every run
    config: str | None = None
    out: str = "runs/experiment_beams"


@frozen
class TargetErrorCmd(Episodes, Workers, ManyMaps, DetectorFlag, ConditionsFlag, BackendFlag, LockstepFlag, Output):
    """Success and reward of navigation, hybrid and sac_bc against the target position's error."""

    maps: tuple[str, ...] = ("map2", "map3")
    #: the target errors: sigma per axis (m)
    errors: tuple[NonNegative, ...] = (0.0, 0.1, 0.2, 0.3, 0.5)
    #: the methods
    methods: tuple[str, ...] = ("navigation", "hybrid", "sac_bc")
    episodes: Count = 100
    out: str = "results/target_error"


@frozen
class SlopeCmd(Episodes, Workers, OneMap, PolicyFlags, DetectorFlag, ConditionsFlag, BackendFlag, LockstepFlag, Output):
    """The paper's tanh slope factor against oscillation, with and without latency."""

    map: str = "map1"
    #: the learned method
    method: Literal["sac", "sac_bc", "bc"] = "sac_bc"
    #: slope factors in (0, 1]
    slopes: tuple[Annotated[float, Range(0.0, 1.0, lo_open=True)], ...] = (1.0, 0.75, 0.5, 0.25)
    #: the latency case in control periods, sensing and acting (0 0: none)
    latency: tuple[Periods, Periods] = arg((2, 1), metavar=("SENSE", "ACT"))
    episodes: Count = 100
    out: str = "results/slope"


@frozen
class RosArgs:
    #: ROS remappings and private parameters (name:=value, _param:=value), from the command line's rest
    ros_args: tuple[str, ...] = arg((), cli=False)


@frozen
class RosNavigateCmd(RosArgs):
    """The navigator as a ROS 1 node: /scan, /odom, /tf, camera, /map and the goal in; /cmd_vel out."""


@frozen
class SimFlags(Seeded, OneMap, RobotFlag, LiveView):
    #: times real time (the sim clock only)
    speed: Annotated[float, Range(0.01, 100.0)] = 1.0
    #: no /clock: step and stamp on the wall clock
    wall_clock: bool = False
    #: LiDAR beams
    beams: Annotated[int, Range(1, 10_000)] = 360
    #: zero velocity after this long without /cmd_vel (s)
    cmd_timeout_s: Annotated[float, Range(0.0, 60.0, lo_open=True)] = 0.5
    #: exit when the episode ends
    exit_when_done: bool = False
    #: /odom drifts: the velocity integrated with this fractional std on v and w per step (0: the exact pose);
    #: map -> odom on /tf keeps the exact localization
    odometry_slip: Annotated[float, Range(0.0, 1.0)] = 0.0
    #: Gaussian noise on every LiDAR range (m)
    lidar_noise: Annotated[float, Range(0.0, 1.0)] = 0.0


@frozen
class RosSimCmd(SimFlags, RosArgs):
    """The simulator as a ROS 1 robot (/cmd_vel in; /scan, /odom, /tf, ... out)."""


@frozen
class RosRecordCmd:
    """Record a session's topics to a ROS 1 bag."""

    #: the bag to write
    out: str = "session.bag"
    #: the topics (default: scan, odom, cmd_vel, goal, mode, path)
    topics: tuple[str, ...] | None = None
    #: seconds (0: until Ctrl-C)
    duration: Annotated[float, Range(0.0, 10**7)] = 0.0


@frozen
class RosConvertCmd:
    """Convert a bag: ROS 1 .bag <-> ROS 2 rosbag2 folder (rosbags)."""

    #: a ROS 1 .bag or a rosbag2 folder
    src: str = arg(positional=True)
    #: the bag to write (a .bag for ROS 1, a folder for ROS 2)
    dst: str = arg(positional=True)
    #: ROS 2 storage
    storage: Literal["mcap", "sqlite3"] = "mcap"


@frozen
class RosMetricsCmd(JsonOut):
    """Evaluate-style figures of a recorded session (ROS 1 or ROS 2 bag)."""

    #: the bag
    bag: str = arg(positional=True)
    #: success radius around the goal (m)
    reach: Positive = 0.3


@frozen
class Ros2NavigateCmd:
    """The navigator as a ROS 2 node (the ROS 1 node's parameters, without the '_')."""

    #: ROS 2 parameters YAML (NODE: {ros__parameters: {...}})
    params_file: str | None = None
    #: a parameter
    param: tuple[str, ...] = arg((), short="-p", append=True, metavar="NAME:=VALUE")


@frozen
class Ros2GotoCmd:
    """Send a nav2_msgs/action/NavigateToPose goal, print its feedback, exit with its result (0: succeeded; 1:
    aborted, canceled or rejected; 2: no server; Ctrl-C cancels the goal)."""

    #: goal x in the map frame (m)
    x: Annotated[float, Range(-1e6, 1e6)] = arg(positional=True, metavar="X")
    #: goal y in the map frame (m)
    y: Annotated[float, Range(-1e6, 1e6)] = arg(positional=True, metavar="Y")
    #: goal heading in the map frame (rad; hybridnav drives to the position)
    yaw: Annotated[float, Range(-10.0, 10.0)] = arg(0.0, positional=True, metavar="YAW")
    #: the goal's frame
    frame: str = "map"
    #: the action server
    action: str = "/navigate_to_pose"
    #: give up (and cancel the goal) after this long (s; 0: never)
    timeout_s: Annotated[float, Range(0.0, 1e6)] = 0.0


@frozen
class RosSlamCmd(RosArgs):
    """Live mapping as a ROS 1 node: /scan and /odom (or /tf) in; /map and map -> odom on /tf out; the map and
    graph written to --out DIR (or _out:=DIR) every _save_every_s and on shutdown."""

    #: the folder the map and graph are written to (the parameter out)
    out: str | None = None


@frozen
class Ros2SlamCmd(Ros2NavigateCmd):
    """Live mapping as a ROS 2 node: /scan and /odom (or /tf) in; /map (transient local) and map -> odom on /tf
    out; the map and graph written to --out DIR (or -p out:=DIR) every save_every_s and on shutdown."""

    #: the folder the map and graph are written to (the parameter out)
    out: str | None = None


@frozen
class Ros2SimCmd(SimFlags):
    """The simulator as a ROS 2 robot (/cmd_vel in; /scan, /odom, /tf, ... out)."""


@frozen
class Ros2RecordCmd(RosRecordCmd):
    """Record ROS 2 topics to a rosbag2 bag (MCAP; sqlite3 for Humble)."""

    #: the bag folder to create
    out: str = arg(metavar="FOLDER")
    #: the storage
    storage: Literal["mcap", "sqlite3"] = "mcap"


@frozen
class SweepCmd(RayAddress, Output):
    """A hyperparameter search over TrainConfig fields with Ray Tune (ASHA)."""

    #: the sweep YAML (base, space, trials, minutes, metric, ...)
    config: str = arg()
    out: str = "runs/sweep"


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
