"""``hybridnav bench WHAT``: the speed benchmarks, one typed spec and one handler each (:data:`COMMANDS`).

Every benchmark prints its progress on stderr, its records as JSON on stdout with ``--json``, and writes them to
``--out`` when given.
"""

from __future__ import annotations

import pathlib
import sys
from collections.abc import Callable
from typing import Annotated, Any, Literal

from hybridnav.cli.flags import arg
from hybridnav.cli.shared import (
    Command,
    Count,
    Episodes,
    LockstepFlag,
    ManyMaps,
    OneMap,
    Seeded,
    Workers,
    emit,
    frozen,
    needing,
)
from hybridnav.config import Range
from hybridnav.extras import Need, need


@frozen
class BenchOut:
    #: print the records as JSON on stdout
    json: bool = False
    #: also write the JSON records to this file
    out: str | None = None


@frozen
class Quick:
    #: shorter timing windows (noisier)
    quick: bool = False


@frozen
class BenchSimCmd(Seeded, Quick, BenchOut):
    """Robot-steps per second of the vector simulator (N robots, beams, camera frames) and its memory."""


@frozen
class BenchAstarCmd(BenchOut):
    """A* on the Moving AI benchmark maps against pyastar2d (C++) and pathfinding (pure Python), each query timed
    alone; our lengths checked against the scenarios' optima."""

    #: the Moving AI folder (default: tests/data/movingai of a source checkout)
    data: str | None = None
    #: queries per map
    queries: Count = 200


@frozen
class BenchDwaCmd(BenchOut):
    """One DWA cycle against its plain-Python reference, on the same window."""


@frozen
class BenchDetectCmd(Quick, BenchOut):
    """Per-frame latency of the target detectors on the same rendered frames: the paper's threshold detector, the
    shipped YOLO-v7-tiny (ONNX), and with PyTorch the published-width network at two input sizes; --quick: the
    shipped model only."""


@frozen
class BenchLocalizationCmd(Episodes, ManyMaps, Quick, BenchOut):
    """AMCL's accuracy while the navigator drives on it (beside odometry alone and the noisy source) and its update
    time against the plain-Python reference; --maps default: map1 map2 map3 turtlebot3_world aws_small_house;
    --episodes: per map."""

    maps: tuple[str, ...] = ("map1", "map2", "map3", "turtlebot3_world", "aws_small_house")


@frozen
class BenchTrainCmd(Seeded, OneMap, Quick, BenchOut):
    """SAC env steps per second, ours against SBX alone on the same env."""


@frozen
class BenchSlamCmd(Seeded, Quick, BenchOut):
    """SLAM accuracy and speed: a benchmark log scored by its relations (with baselines and a peer), or simulated
    drives scored against the simulator's truth."""

    #: the drive (a CARMEN log, a ROS bag or rosbag2 folder; default: simulated drives on map2, turtlebot3_world and
    #: aws_small_house with the Burger and the Limo, scored against the truth)
    log: str | None = None
    #: the benchmark's relations file (t1 t2 x y z roll pitch yaw per line)
    relations: str | None = None
    #: where the built map goes (default: a temporary folder)
    map_out: str | None = None
    #: --log: also run this peer on the same log in the same run, scored by the same evaluator (karto: yag-slam,
    #: OpenKarto's matcher + SPA, in its own environment: make peer-karto)
    peer: Literal["karto"] | None = None


@frozen
class BenchEvaluateCmd(Episodes, Workers, ManyMaps, LockstepFlag, BenchOut):
    """The marginal CPU time per control step under --conditions paper with YOLO (the run of --episodes less the run
    of its first quarter), against one single-thread batch-1 inference measured in the same run."""

    #: the methods
    methods: tuple[str, ...] = ("sac_bc", "hybrid")
    maps: tuple[str, ...] = ("map2",)
    #: also profile this many episodes per method in one process (ms per step of each part)
    profile: Annotated[int, Range(0, 10**6)] = 0


@frozen
class BenchLoadCmd(Seeded, OneMap):
    """The ROS 2 navigator under a heavy robot's sensors (a fast, dense LiDAR and a large camera, from the
    simulator in a process of its own), measured from outside per window: the topics' rates, scan -> command
    latency, the scans' age on arrival, the stale messages dropped, CPU; with a burst of scans every
    --burst-every s and the scan rate halved through the middle third (the scans reach the navigator through this
    process, which plays the network's faults). load.json, load.md, load.png and a one-line summary in --out."""

    #: seconds of wall clock
    seconds: Annotated[float, Range(5.0, 1e6)] = 60.0
    #: the LiDAR's rate (Hz)
    scan_hz: Annotated[float, Range(1.0, 200.0)] = 40.0
    #: the LiDAR's beams
    beams: Annotated[int, Range(8, 10_000)] = 1440
    #: the camera's rate (Hz)
    camera_hz: Annotated[float, Range(0.0, 200.0)] = 30.0
    #: the camera's frames, WIDTHxHEIGHT
    camera_size: str = "640x480"
    #: the navigator's method
    method: str = "hybrid"
    #: seconds per measured window
    window: Annotated[float, Range(1.0, 1e6)] = 10.0
    #: seconds between bursts of scans (0: none)
    burst_every: Annotated[float, Range(0.0, 1e6)] = 10.0
    #: how long the relay holds the scans back before a burst (s)
    burst_hold: Annotated[float, Range(0.0, 60.0)] = 0.5
    #: do not halve the scan rate through the middle third of the run
    no_halve: bool = False
    #: the output folder
    out: str = "runs/load"


@frozen
class BenchSlamReplayCmd:
    """The live SLAM node (a process of its own) fed a recorded drive at its recorded rate over ROS 2 (DDS) or ROS 1
    (a roscore of its own): scans sent against scans taken, each map's render time, the node's memory against its
    keyframes and scans. replay.json, replay.md, replay.png and the map in --out."""

    #: the drive: a CARMEN log or a ROS 1 / ROS 2 bag
    log: str = arg(positional=True)
    #: times the recorded rate
    rate: Annotated[float, Range(0.01, 100.0)] = 1.0
    #: replay at most this much of the recording (s; 0: all)
    seconds: Annotated[float, Range(0.0, 1e7)] = 0.0
    #: the node renders and publishes the map every (s)
    map_update_interval: Annotated[float, Range(0.1, 600.0)] = 5.0
    #: the ROS version (2: ros2 slam over DDS; 1: ros slam on a roscore of the replay's own)
    ros: Annotated[int, Range(1, 2)] = 2
    #: the output folder
    out: str = "runs/slam-replay"


def _stderr(text: str) -> None:
    print(text, file=sys.stderr)


def run_sim(spec: BenchSimCmd) -> int:
    from hybridnav.bench.sim import run_sim_bench

    def progress(rec: Any) -> None:
        r = rec if isinstance(rec, dict) else rec.__dict__
        if "steps_per_s" in r:
            _stderr(
                f"  {r['case']:6s} {r['map']:16s} n={r['n_envs']:<4d} beams={r['beams']:<3d} "
                f"frames={r['frames']!s:5s} {r.get('robot', ''):17s} {r['steps_per_s']:12.0f} steps/s"
            )
        else:
            _stderr(f"  memory n={r['n_envs']} peak RSS {r['peak_rss_mb']:.0f} MB")

    return emit(run_sim_bench(quick=spec.quick, seed=spec.seed, progress=progress), spec.json, spec.out)


def run_astar(spec: BenchAstarCmd) -> int:
    from hybridnav.bench.planning import bench_astar

    def progress(r: dict[str, Any]) -> None:
        _stderr(f"  {r['planner']:12s} {r['map']:12s} {r['queries']:4d} queries  median {r['median_ms']:9.3f} ms")

    data = pathlib.Path(spec.data) if spec.data else None
    return emit(bench_astar(data, queries=spec.queries, progress=progress), spec.json, spec.out)


def run_dwa(spec: BenchDwaCmd) -> int:
    from hybridnav.bench.planning import bench_dwa

    r = bench_dwa()
    _stderr(
        f"  dwa: {r['median_ms']:.3f} ms per cycle ({r['samples']} samples), reference "
        f"{r['reference_median_ms']:.1f} ms: {r['speedup']:.0f}x"
    )
    return emit([r], spec.json, spec.out)


def run_detect(spec: BenchDetectCmd) -> int:
    from hybridnav.bench.detect import bench_detect

    def show(r: dict[str, Any]) -> None:
        _stderr(
            f"  {r['detector']:28s} {r.get('input', r['frame']):8s} median {r['median_ms']:8.3f} ms  "
            f"p95 {r['p95_ms']:8.3f} ms  ({r['fps']:.0f} frames/s)"
        )

    kw: dict[str, Any] = {"frames": 20, "repeats": 2, "full": False} if spec.quick else {}
    return emit(bench_detect(progress=show, **kw), spec.json, spec.out)


def run_localization(spec: BenchLocalizationCmd) -> int:
    from hybridnav.bench.localization import default_progress, run_localization_bench

    recs = run_localization_bench(spec.maps, spec.episodes, spec.seed, spec.quick, default_progress)
    _stderr("")
    for r in recs:
        _stderr("  " + ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in r.items()))
    return emit(recs, spec.json, spec.out)


def run_train(spec: BenchTrainCmd) -> int:
    from hybridnav.bench.train import bench_train

    def show(r: dict[str, Any]) -> None:
        _stderr(
            f"  SAC {r['map']} n_envs={r['n_envs']} gradient_steps={r['gradient_steps']}: ours "
            f"{r['ours_env_steps_per_s']:.0f} env steps/s ({r['ours_gradient_steps_per_s']:.0f} gradient steps/s), "
            f"SBX alone {r['sbx_env_steps_per_s']:.0f}; ours / SBX {r['ours_over_sbx']:.2f}"
        )

    steps = 10_000 if spec.quick else 40_000
    return emit(bench_train(spec.map, steps, seed=spec.seed, progress=show), spec.json, spec.out)


def run_slam(spec: BenchSlamCmd) -> int:
    if spec.log:
        from hybridnav.bench.slam import bench_slam

        if not spec.relations:
            raise ValueError("bench slam --log needs --relations FILE (the benchmark's reference relations)")
        rec = bench_slam(spec.log, spec.relations, spec.map_out, baselines=not spec.quick, peer=spec.peer)
        return emit([rec], spec.json, spec.out)
    from hybridnav.bench.sim_slam import bench_sim_slam

    def show(r: dict[str, Any]) -> None:
        _stderr(
            f"  {r['map']:17s} {r['robot']:18s} {r['scans']:5d} scans {r['path_m']:6.1f} m  ATE {r['ate_m']:.4f} m "
            f"(odometry {r['ate_odometry_m']:.3f})  surfaces matched {100 * r['surface_matched']:.1f} %  "
            f"built matched {100 * r['built_matched']:.1f} %  {r['wall_s']:.1f} s"
        )

    return emit(bench_sim_slam(seed=spec.seed, progress=show), spec.json, spec.out)


def run_evaluate(spec: BenchEvaluateCmd) -> int:
    from hybridnav.bench.evaluate import bench_evaluate

    def show(r: dict[str, Any]) -> None:
        if r["what"] == "inference":
            _stderr(
                f"  shipped YOLO, batch 1, one thread: 10th percentile {r['p10_ms']:.3f} ms, median "
                f"{r['median_ms']:.3f} ms per frame"
            )
        elif r["what"] == "evaluate":
            _stderr(
                f"  {r['method']:10s} {r['map']:6s} {r['episodes']} - {r['short_episodes']} episodes, "
                f"{r['marginal_steps']} steps, on {r['workers']} workers (lockstep {r['lockstep']}): "
                f"{r['cpu_ms_per_step']:.2f} ms CPU per step (wall x cores {r['wall_cores_ms_per_step']:.2f}) = "
                f"{r['ratio_to_inference']:.2f} x one inference ({r['inference_ms']:.3f} ms: the mean of before and "
                f"after, {r['inference_after_ms']:.3f}); start-up {r['start_up_cpu_s']:.1f} s CPU"
            )
        else:
            parts = ", ".join(f"{k} {v:.3f}" for k, v in r["ms_per_step"].items())
            _stderr(f"  profile {r['method']} ({r['steps']} steps, ms per step): {parts}")

    recs = bench_evaluate(
        spec.methods, spec.maps, spec.episodes, spec.seed, spec.workers, spec.lockstep, spec.profile, progress=show
    )
    return emit(recs, spec.json, spec.out)


def run_load(spec: BenchLoadCmd) -> int:
    from hybridnav.cli.ros import _size
    from hybridnav.ros2.load import LoadSpec, run_load, summary_line

    size = _size(spec.camera_size)
    assert size is not None
    rec = run_load(
        LoadSpec(seconds=spec.seconds, map=spec.map, seed=spec.seed, scan_hz=spec.scan_hz, beams=spec.beams,
                 camera_hz=spec.camera_hz, camera_size=size, method=spec.method, window_s=spec.window,
                 burst_every_s=spec.burst_every, burst_hold_s=spec.burst_hold, halve=not spec.no_halve,
                 out=spec.out),
        progress=_stderr,
    )  # fmt: skip
    print(summary_line(rec["summary"]))
    return 0


def run_slam_replay(spec: BenchSlamReplayCmd) -> int:
    from hybridnav.node.replay import Player, ReplaySpec, run_replay, summary_line

    make_player: Callable[[pathlib.Path], Player]
    if spec.ros == 1:
        from hybridnav.ros1 import import_rospy
        from hybridnav.ros1.replay import Ros1Player

        import_rospy()
        make_player = Ros1Player
    else:
        from hybridnav.ros2.replay import Ros2Player

        make_player = Ros2Player
    rec = run_replay(
        ReplaySpec(log=spec.log, rate=spec.rate, seconds=spec.seconds, map_update_interval=spec.map_update_interval,
                   out=spec.out, ros=spec.ros),
        make_player,
        progress=_stderr,
    )  # fmt: skip
    print(summary_line(rec["summary"]))
    return 0


def _detect_needs(spec: BenchDetectCmd) -> list[Need]:
    """onnxruntime for the shipped model; with the published-width network (not --quick), PyTorch too."""
    return [need("detect", "onnxruntime")] + ([] if spec.quick else [need("detect", "torch")])


def _replay_needs(spec: BenchSlamReplayCmd) -> list[Need]:
    """The SLAM node's gtsam, a bag reader, and on ROS 2 the DDS binding (ROS 1's rospy is checked when it runs)."""
    dds = [need("ros2", "cyclonedds")] if spec.ros == 2 else []
    return [need("slam", "gtsam", "rosbags"), *dds]


#: ``hybridnav bench WHAT``: each benchmark's spec and handler
COMMANDS: dict[str, Command[Any]] = {
    "sim": Command(BenchSimCmd, run_sim),
    "astar": Command(BenchAstarCmd, run_astar, needing(need("bench"))),
    "dwa": Command(BenchDwaCmd, run_dwa),
    "detect": Command(BenchDetectCmd, run_detect, _detect_needs),
    "localization": Command(BenchLocalizationCmd, run_localization),
    "train": Command(BenchTrainCmd, run_train, needing(need("learn"))),
    "slam": Command(BenchSlamCmd, run_slam, needing(need("slam", "gtsam"))),
    "evaluate": Command(BenchEvaluateCmd, run_evaluate, needing(need("detect", "onnxruntime"))),
    "load": Command(BenchLoadCmd, run_load, needing(need("ros2", "cyclonedds"))),
    "slam-replay": Command(BenchSlamReplayCmd, run_slam_replay, _replay_needs),
}
