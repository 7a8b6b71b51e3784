"""The ``hybridnav`` command line."""

from __future__ import annotations

import argparse
import json
import logging
import pathlib
import sys
from collections.abc import Callable, Sequence
from typing import Any

from hybridnav.io import atomic_write_text


def _cmd_demo(args: argparse.Namespace) -> int:
    from hybridnav.demo import run_demo

    conditions = _conditions(args)
    detector = args.detector or conditions.detector or "threshold"
    from hybridnav.world.registry import load_map

    view = _foxglove_view(args, load_map(args.maps[0]))
    for res in run_demo(
        maps=args.maps,
        seed=args.seed,
        out_dir=args.out,
        method=args.method,
        detector=detector,
        conditions=conditions,
        view=view,
        robot=args.robot,
        any_robot=args.any_robot,
    ):
        status = "reached the target" if res.reached else ("collided" if res.collided else "timed out")
        modes = ", ".join(f"{m} {100 * v:.0f}%" for m, v in res.modes.items())
        print(
            f"{args.method} on {res.map} (seed {args.seed}): {status} after {res.steps} steps = {res.time_s:.1f} s "
            f"simulated, path {res.path_length_m:.2f} m, {res.wall_s:.1f} s wall; steps by mode: {modes}\n"
            f"  wrote {res.gif} and {res.png}"
        )
    if view is not None:
        view.close()
    return 0


def _foxglove_view(args: argparse.Namespace, world: Any) -> Any:
    """A live Foxglove view (``--foxglove [PORT]``, ``--foxglove-host``) and/or MCAP file (``--mcap``), or None."""
    port, mcap = getattr(args, "foxglove", None), getattr(args, "mcap", None)
    if port is None and not mcap:
        return None
    try:
        from hybridnav.viz.foxglove import FoxgloveView
    except ImportError as e:
        raise ValueError(f"--foxglove / --mcap need foxglove-sdk: pip install 'hybridnav[viz]' ({e})") from e
    from hybridnav.robot import TURTLEBOT3_BURGER, robot_profile

    robot = robot_profile(args.robot) if getattr(args, "robot", None) else TURTLEBOT3_BURGER
    view = FoxgloveView(
        world,
        serve=port is not None,
        host=args.foxglove_host,
        port=port or 0,
        mcap=mcap,
        robot_radius_m=robot.radius_m,
        footprint=robot.body.polygon,
    )
    if view.port is not None:
        print(
            f"Foxglove: open ws://{args.foxglove_host}:{view.port} (layout: docs/foxglove_layout.json)", file=sys.stderr
        )
    return view


def _add_backend(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--backend", choices=["local", "ray"], default="local",
        help="where episodes run: local processes (default) or Ray (a local instance, or --ray-address)",
    )  # fmt: skip
    p.add_argument("--ray-address", default=None, help="a Ray cluster (e.g. auto, or ray://HEAD:10001)")


def _backend(args: argparse.Namespace) -> Any:
    """The command's ``--backend`` and ``--ray-address``."""
    from hybridnav.distributed import Backend

    return Backend(getattr(args, "backend", "local") or "local", getattr(args, "ray_address", None))


def _with_backend(args: argparse.Namespace, run: Callable[[], int]) -> int:
    """Run a command with its ``--backend``: Ray is started (or joined) once for the whole command."""
    from hybridnav.distributed import import_ray, ray_init

    backend = _backend(args)
    if backend.name != "ray":
        return run()
    started = ray_init(backend.address, getattr(args, "workers", None))
    try:
        return run()
    finally:
        if started:
            import_ray().shutdown()


ROBOT_HELP = "robot profile: turtlebot3_burger (default), limo, or a profile YAML file (see profiles/limo.yaml)"


def _add_robot(p: argparse.ArgumentParser, policies: bool = True) -> None:
    """``--robot NAME|FILE`` and, where a policy drives, ``--any-robot``."""
    p.add_argument("--robot", default=None, metavar="NAME|FILE", help=ROBOT_HELP)
    if policies:
        p.add_argument(
            "--any-robot", action="store_true", help="drive a policy trained for another robot profile (else refused)"
        )


def _robot_overrides(args: argparse.Namespace, more: dict[str, Any] | None = None) -> dict[str, Any] | None:
    """The env overrides of ``--robot`` (the method chooses the beam count) with ``more`` applied."""
    from hybridnav.envs.config import with_overrides
    from hybridnav.robot import profile_env_overrides

    out = with_overrides(profile_env_overrides(getattr(args, "robot", None)), more or {})
    return out or None


def _add_foxglove(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--foxglove", nargs="?", type=int, const=8765, default=None, metavar="PORT",
        help="serve a live view to the Foxglove app on this port (default 8765)",
    )  # fmt: skip
    p.add_argument("--foxglove-host", default="127.0.0.1", help="the view's address (default: this machine only)")
    p.add_argument("--mcap", default=None, help="also write the view's channels to this MCAP file")


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.what in ("astar", "dwa"):
        return _bench_planning(args)
    if args.what == "localization":
        from hybridnav.bench.localization import LOCALIZATION_MAPS, default_progress, run_localization_bench

        recs = run_localization_bench(
            tuple(args.maps or LOCALIZATION_MAPS), args.episodes, args.seed, args.quick, default_progress
        )
        print(file=sys.stderr)
        for r in recs:
            print(
                "  " + ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in r.items()),
                file=sys.stderr,
            )
        return _emit(recs, args)
    if args.what == "train":
        from hybridnav.learning.throughput import bench_train

        def show_train(r: dict[str, Any]) -> None:
            print(
                f"  SAC {r['map']} n_envs={r['n_envs']} gradient_steps={r['gradient_steps']}: ours "
                f"{r['ours_env_steps_per_s']:.0f} env steps/s ({r['ours_gradient_steps_per_s']:.0f} gradient steps/s), "
                f"SBX alone {r['sbx_env_steps_per_s']:.0f}; ours / SBX {r['ours_over_sbx']:.2f}",
                file=sys.stderr,
            )

        steps = 10_000 if args.quick else 40_000
        return _emit(
            bench_train(args.maps[0] if args.maps else "map2", steps, seed=args.seed, progress=show_train), args
        )
    if args.what == "detect":
        from hybridnav.bench.detect import bench_detect

        def show(r: dict[str, Any]) -> None:
            print(
                f"  {r['detector']:28s} {r.get('input', r['frame']):8s} median {r['median_ms']:8.3f} ms  "
                f"p95 {r['p95_ms']:8.3f} ms  ({r['fps']:.0f} frames/s)",
                file=sys.stderr,
            )

        if args.quick:
            return _emit(bench_detect(frames=20, repeats=2, full=False, progress=show), args)
        return _emit(bench_detect(progress=show), args)
    from hybridnav.bench.sim import run_sim_bench

    def progress(rec: Any) -> None:
        r = rec if isinstance(rec, dict) else rec.__dict__
        if "steps_per_s" in r:
            print(
                f"  {r['case']:6s} {r['map']:16s} n={r['n_envs']:<4d} beams={r['beams']:<3d} "
                f"frames={r['frames']!s:5s} {r.get('robot', ''):17s} {r['steps_per_s']:12.0f} steps/s",
                file=sys.stderr,
            )
        else:
            print(f"  memory n={r['n_envs']} peak RSS {r['peak_rss_mb']:.0f} MB", file=sys.stderr)

    recs = run_sim_bench(quick=args.quick, seed=args.seed, progress=progress)
    return _emit(recs, args)


def _emit(recs: list[dict[str, Any]], args: argparse.Namespace) -> int:
    """Print the benchmark records as JSON with --json, write them with --out."""
    if args.json:
        print(json.dumps(recs, indent=1))
    if args.out:
        atomic_write_text(args.out, json.dumps(recs, indent=1))
    return 0


def _bench_planning(args: argparse.Namespace) -> int:
    from hybridnav.bench.planning import bench_astar, bench_dwa

    recs: list[dict[str, Any]]
    if args.what == "dwa":
        recs = [bench_dwa()]
        r = recs[0]
        print(
            f"  dwa: {r['median_ms']:.3f} ms per cycle ({r['samples']} samples), reference "
            f"{r['reference_median_ms']:.1f} ms: {r['speedup']:.0f}x",
            file=sys.stderr,
        )
    else:
        import pathlib

        def progress(r: dict[str, Any]) -> None:
            print(
                f"  {r['planner']:12s} {r['map']:12s} {r['queries']:4d} queries  median {r['median_ms']:9.3f} ms",
                file=sys.stderr,
            )

        recs = bench_astar(pathlib.Path(args.data) if args.data else None, queries=args.queries, progress=progress)
    return _emit(recs, args)


def _cmd_plan(args: argparse.Namespace) -> int:
    import time

    from hybridnav.planning.astar import AStarPlanner
    from hybridnav.planning.costmap import Costmap, CostmapConfig
    from hybridnav.world.registry import load_map

    world = load_map(args.map)
    cm = Costmap.from_world(world, CostmapConfig(inscribed_radius_m=args.radius))
    planner = AStarPlanner(cost_multiplier=args.cost_multiplier, goal_tolerance_m=args.tolerance)
    # a PlanningError (start or goal off the map, not finite) is main's one-line error
    planner.plan(cm, (args.start[0], args.start[1]), (args.goal[0], args.goal[1]))  # loads the compiled code
    t0 = time.perf_counter()
    res = planner.plan(cm, (args.start[0], args.start[1]), (args.goal[0], args.goal[1]))
    dt = time.perf_counter() - t0
    if res.path is None:
        print(f"no path: {res.reason} ({res.expansions} expansions, {1e3 * dt:.1f} ms)")
        return 1
    print(
        f"path on {world.name}: length {res.path.length_m:.3f} m, {len(res.path.points)} points, "
        f"{res.expansions} expansions, {1e3 * dt:.2f} ms"
    )
    if args.png:
        _plot_plan(world, cm, res.path.points, args.png)
        print(f"wrote {args.png}")
    return 0


def _plot_plan(world: Any, cm: Any, pts: Any, path: str) -> None:
    import numpy as np

    from hybridnav.eval.plots import map_axes, save_figure

    fig, ax = map_axes(world, title=f"{world.name}: costmap and path")
    h, w = cm.shape
    x0, y0 = cm.origin
    ext = (x0, x0 + w * cm.resolution, y0, y0 + h * cm.resolution)
    shown = np.where(cm.cost == 0, np.nan, cm.cost.astype(float))  # the inflation over the map, free cells clear
    ax.imshow(shown, origin="lower", extent=ext, cmap="Greys", vmin=0, vmax=254, alpha=0.6)
    ax.plot(pts[:, 0], pts[:, 1], "-", color="tab:blue", lw=2, label="A* path")
    ax.plot(pts[0, 0], pts[0, 1], "o", color="tab:green", label="start")
    ax.plot(pts[-1, 0], pts[-1, 1], "*", color="tab:red", ms=12, label="goal")
    ax.legend(fontsize=8)
    save_figure(fig, path)


def _nav_options(args: argparse.Namespace) -> dict[str, Any]:
    """The navigator options the evaluate flags set (only those given, so a method is not handed an option it does
    not read; the pose source and the detector are the run spec's own arguments)."""
    options: dict[str, Any] = {}
    if args.policy:
        options["policy"] = args.policy
    if args.slope != 1.0:
        options["slope"] = args.slope
    if args.avoid is not None:
        options["avoid"] = {"threshold_m": args.avoid, "samples": args.avoid_samples}
    return options


def _conditions(args: argparse.Namespace, knobs: bool = True) -> Any:
    """The evaluation conditions: the named set of ``--conditions``, with ``--target-error SIGMA`` (Gaussian, m per
    axis), ``--latency SENSE ACT``, ``--pose`` and ``--detector`` where they are given (and ``knobs``)."""
    from hybridnav.conditions import make_conditions, named_conditions

    base = named_conditions(args.conditions)
    if not knobs:
        return base
    te = getattr(args, "target_error", None)
    if te is not None and te < 0:
        raise ValueError(f"--target-error must be >= 0 m, got {te}")
    lat = getattr(args, "latency", None)
    det = getattr(args, "detector", None)
    return make_conditions(
        te,
        tuple(lat) if lat is not None else None,
        base,
        pose=getattr(args, "pose", None),
        detector=det if isinstance(det, str) else None,
    )


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from hybridnav.eval.report import markdown_table, write_outputs
    from hybridnav.eval.runner import evaluate
    from hybridnav.eval.spec import RunSpec
    from hybridnav.world.registry import load_map

    run = RunSpec.create(
        args.method,
        args.map,
        args.episodes,
        args.seed,
        robot=args.robot,
        options=_nav_options(args),
        pose=args.pose,
        detector=args.detector,
        any_robot=args.any_robot,
        conditions=_conditions(args),
        max_steps=args.max_steps,
        backend=_backend(args),
        workers=args.workers,
    )
    sink = EpisodeSink(args.json) if args.json else None
    view = _foxglove_view(args, load_map(args.map))
    hook = None
    if view is not None:
        from hybridnav.viz.foxglove import episode_hook

        hook = episode_hook(view)
    summary, records = evaluate(run, on_episode=sink.write if sink else None, on_step=hook)
    if view is not None:
        view.close()
    print(markdown_table([summary]), end="")
    if args.json and sink:
        for p in write_outputs(summary, records, args.json, load_map(args.map)):
            print(f"wrote {p}")
        sink.done()
    return 0


class EpisodeSink:
    """Each finished episode appended (one JSON line, flushed) to ``<json stem>_episodes.partial.jsonl`` as it
    arrives, so that a run that dies (a worker, the machine, an output that fails at the end) keeps them; the file
    goes once the final outputs are written."""

    def __init__(self, json_path: str) -> None:
        from hybridnav.io import check_writable

        check_writable(json_path, "--json")
        p = pathlib.Path(json_path)
        self.path = p.with_name(p.stem + "_episodes.partial.jsonl")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "w")  # noqa: SIM115 - closed in done()

    def write(self, rec: Any) -> None:
        from dataclasses import asdict

        self._f.write(json.dumps(asdict(rec)) + "\n")
        self._f.flush()

    def done(self) -> None:
        self._f.close()
        self.path.unlink(missing_ok=True)


def _cmd_train(args: argparse.Namespace) -> int:
    from hybridnav.learning.train import train

    cli = {"map": args.map, "beams": args.beams, "method": args.method, "steps": args.steps, "seed": args.seed}
    cli |= {"n_envs": args.n_envs, "demos": args.demos, "robust": args.robust, "robot": args.robot}
    cfg = _train_config(args, cli)
    summary = train(cfg, args.out, resume=args.resume, overwrite=args.overwrite)
    ev = summary["final_eval"]
    print(
        f"trained {cfg.method} on {cfg.map} ({cfg.beams} beams{', robot ' + cfg.robot if cfg.robot else ''}) for "
        f"{summary['env_steps']} env steps in "
        f"{summary['wall_s'] / 60:.1f} min: deterministic success {ev['success_rate']:.2f}, reward "
        f"{ev['mean_reward']:.1f}; wrote {args.out}/policy.npz"
    )
    return 0


def _train_config(args: argparse.Namespace, cli: dict[str, Any]) -> Any:
    """A TrainConfig from ``--config`` YAML, then the flags given (unknown YAML keys name the close matches)."""
    from hybridnav.config import ConfigError, from_mapping, read_yaml
    from hybridnav.learning.config import TrainConfig

    extra: dict[str, Any] = {}
    if args.config:
        loaded = read_yaml(args.config, "training config")
        if loaded is not None and not isinstance(loaded, dict):
            raise ConfigError(f"{args.config}: a training config must be a mapping of TrainConfig fields")
        extra = dict(loaded or {})
    return from_mapping(TrainConfig, {**extra, **{k: v for k, v in cli.items() if v is not None}})


def _experiment_conditions(args: argparse.Namespace) -> tuple[Any, str]:
    """The experiment's base conditions (``--conditions``) and detector (``--detector``, else the conditions')."""
    from dataclasses import replace

    cond = _conditions(args, knobs=False)
    if args.detector is not None and cond.detector is not None:
        cond = replace(cond, detector=args.detector)
    return cond, args.detector or cond.detector or "threshold"


def _cmd_experiment(args: argparse.Namespace) -> int:
    if args.experiment in ("target-error", "slope"):
        cond, detector = _experiment_conditions(args)
    if args.experiment == "target-error":
        from hybridnav.eval.target_error import target_error_experiment

        target_error_experiment(
            args.out,
            args.maps,
            args.errors,
            args.methods,
            args.episodes,
            seed=args.seed,
            workers=args.workers,
            detector=detector,
            conditions=cond,
            backend=_backend(args),
        )
        print((pathlib.Path(args.out) / "summary.md").read_text(), end="")
        print(f"wrote {args.out}/results.csv, results.json, summary.md and one PNG per map")
        return 0
    if args.experiment == "slope":
        from hybridnav.eval.slope import slope_experiment

        slope_experiment(
            args.out,
            args.map,
            args.slopes,
            tuple(args.latency),
            args.method,
            args.episodes,
            seed=args.seed,
            workers=args.workers,
            detector=detector,
            policy=args.policy,
            conditions=cond,
            backend=_backend(args),
        )
        print((pathlib.Path(args.out) / "summary.md").read_text(), end="")
        print(f"wrote {args.out}/results.csv, results.json, summary.md, trajectories*.png, oscillation.png")
        return 0
    from hybridnav.learning.experiment import beams_experiment

    base = _train_config(args, {"steps": args.steps, "n_envs": args.n_envs})
    res = beams_experiment(args.out, args.maps, args.beams, args.methods, args.seeds, base, backend=_backend(args))
    print((pathlib.Path(args.out) / "summary.md").read_text(), end="")
    print(f"wrote {args.out}/curves.csv, summary.md, summary.json and {len(res['maps'])} maps' PNGs")
    return 0


def _cmd_record(args: argparse.Namespace) -> int:
    from hybridnav.envs.config import with_overrides
    from hybridnav.envs.nav import NavEnv
    from hybridnav.learning.demos import record_expert, record_seeker

    env = NavEnv(**with_overrides(_robot_overrides(args) or {}, {"map": args.map, "lidar": {"beams": args.beams}}))
    rec = record_seeker if args.expert == "seeker" else record_expert
    d = rec(env, args.episodes, seed=args.seed)
    d.save(args.out)
    print(
        f"{d.meta['successful']}/{args.episodes} successful episodes, {len(d)} pairs "
        f"from {d.meta['source']}; wrote {args.out}"
    )
    return 0


def _cmd_teleop(args: argparse.Namespace) -> int:
    from hybridnav.envs.nav import NavEnv
    from hybridnav.learning import teleop as tp

    env = NavEnv(map=args.map, lidar={"beams": args.beams})
    print(tp.__doc__)

    def show(text: str) -> None:
        sys.stdout.write("\x1b[H\x1b[2J" + text)
        sys.stdout.flush()

    with tp.Terminal() as term:
        d = tp.teleop(env, args.episodes, seed=args.seed, keys=term.keys, show=show)
    d.save(args.out)
    print(f"{d.meta['successful']}/{args.episodes} successful episodes, {len(d)} pairs; wrote {args.out}")
    return 0


def _cmd_benchmark(args: argparse.Namespace) -> int:
    from hybridnav.eval.benchmark import benchmark

    benchmark(
        args.out,
        args.maps,
        args.methods,
        args.episodes,
        seed=args.seed,
        workers=args.workers,
        detectors=args.detector,
        max_steps=args.max_steps,
        conditions=_conditions(args),
        robot=args.robot,
        any_robot=args.any_robot,
        backend=_backend(args),
    )
    print((pathlib.Path(args.out) / "table1.md").read_text(), end="")
    print(f"wrote {args.out}/table1.md, results.json, results.csv, bars.png, trajectories_<map>.png")
    return 0


def _cmd_detect(args: argparse.Namespace) -> int:
    from hybridnav.perception.dataset import make_dataset

    if args.detect == "train":
        from hybridnav.perception.train_detector import DetectTrainConfig, train_detector

        cfg = DetectTrainConfig(
            epochs=args.epochs,
            batch_size=args.batch_size,
            width=args.width,
            seed=args.seed,
            learning_rate=args.lr,
            anchors=args.anchors,
            ema=not args.no_ema,
        )
        s = train_detector(args.data, args.out, cfg, resume=args.resume)
        print(f"best mAP@0.5 {s['best_map50']:.3f}; wrote {args.out}/detector.pt, detector.onnx and train.json")
        return 0
    if args.detect == "eval":
        from hybridnav.perception.detectors import shipped_model_path
        from hybridnav.perception.train_detector import evaluate_onnx

        args.model = args.model or str(shipped_model_path())
        r = evaluate_onnx(args.model, args.data, args.split)
        print(
            f"{args.model} on {args.data} ({args.split}, {r['frames']:.0f} frames): mAP@0.5 {r['map50']:.3f}, "
            f"median centre error {r['center_error_px_median']:.2f} px, targets found {r['found']:.3f}"
        )
        if args.json:
            atomic_write_text(args.json, json.dumps({"model": str(args.model), "data": str(args.data), **r}))
        return 0
    meta = make_dataset(args.out, n_train=args.train, n_val=args.val, seed=args.seed, maps=args.maps)
    print(f"wrote {args.out}: {json.dumps(meta['counts'])}")
    return 0


def _cmd_ros(args: argparse.Namespace) -> int:
    """The ROS 1 commands (a missing ROS is a RosUnavailableError: main's one-line error)."""
    ros_argv = ["hybridnav", *args.ros_args]
    if args.ros == "navigate":
        from hybridnav.ros.rospy_node import run_node

        return run_node(ros_argv)
    if args.ros == "sim":
        from hybridnav.ros.sim_bridge import run_sim
        from hybridnav.world.registry import load_map

        view = _foxglove_view(args, load_map(args.map))
        try:
            return run_sim(
                args.map,
                seed=args.seed,
                speed=args.speed,
                sim_clock=not args.wall_clock,
                argv=ros_argv,
                view=view,
                robot=args.robot,
            )
        finally:
            if view is not None:
                view.close()
    from hybridnav.ros.record import DEFAULT_TOPICS, metrics, record

    if args.ros == "record":
        n = record(args.out, args.topics or DEFAULT_TOPICS, args.duration)
        print(f"wrote {n} messages to {args.out}")
        return 0
    if args.ros == "convert":
        from hybridnav.ros.record import convert_bag

        convert_bag(args.src, args.dst, args.storage)
        print(f"wrote {args.dst}")
        return 0
    m = metrics(args.bag, args.reach)
    print(json.dumps(m, indent=1))
    if args.json:
        atomic_write_text(args.json, json.dumps(m, indent=1))
    return 0


def _cmd_ros2(args: argparse.Namespace) -> int:
    try:
        import cyclonedds  # noqa: F401
    except ImportError as e:
        raise ValueError(f"ROS 2 needs cyclonedds: pip install 'hybridnav[ros2]' ({e})") from e
    if args.ros2 == "navigate":
        from hybridnav.ros2.navigate import parse_params, run_node2

        params, sim_time = parse_params(args.params_file, args.param)
        return run_node2(params, sim_time)
    if args.ros2 == "record":
        from hybridnav.ros2.record import record2

        n = record2(args.out, args.topics, args.duration, args.storage)
        print(f"wrote {n} messages to {args.out} ({args.storage})")
        return 0
    from hybridnav.ros2.sim import run_sim2

    if not (args.speed > 0 and args.cmd_timeout > 0):
        raise ValueError("--speed and --cmd-timeout must be positive")
    from hybridnav.world.registry import load_map

    view = _foxglove_view(args, load_map(args.map))
    try:
        return run_sim2(
            args.map,
            seed=args.seed,
            speed=args.speed,
            wall_clock=args.wall_clock,
            beams=args.beams,
            cmd_timeout_s=args.cmd_timeout,
            exit_when_done=args.exit_when_done,
            view=view,
            robot=args.robot,
        )
    finally:
        if view is not None:
            view.close()


def _cmd_sweep(args: argparse.Namespace) -> int:
    from hybridnav.learning.sweep import load_sweep, run_sweep

    sweep = load_sweep(args.config)
    summary = run_sweep(sweep, args.out, address=args.ray_address)
    best = summary["best"]
    if not summary["complete"]:
        left = sum(1 for t in summary["trials"] if t[summary["metric"]] is None or t["error"])
        print(f"sweep: interrupted with {left} trial(s) unfinished; run the same command again to resume them")
    print(
        f"sweep: {len(summary['trials'])} trials; best {summary['metric']} {best[summary['metric']]:.3f} with "
        f"{best['config']}; wrote {args.out}/best_config.yaml, best_policy.npz, results.md, results.json, results.png"
    )
    return 0


def _cmd_robots(args: argparse.Namespace) -> int:
    from hybridnav.robot import profile_names, robot_profile

    robots = [robot_profile(name) for name in [*profile_names(), *args.files]]  # all checked before any is listed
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


CONDITIONS_HELP = (
    "a named set of conditions: ideal (default: the target's exact position, the noisy pose source, no latency) or "
    "paper (the real robot's: the target marked by hand with 0.15 m error, AMCL, 1+1 periods of latency with "
    "jitter, the TurtleBot3's acceleration limits, the shipped YOLO detector); the flags below change single parts"
)
TARGET_ERROR_HELP = (
    "the map-based methods get the target's position with a Gaussian error of SIGMA m per axis, drawn per episode, "
    "as when a person marks it on the map (default: the conditions'; 0: exact; 0.15 is the documented estimate)"
)
LATENCY_HELP = (
    "the navigator acts on observations SENSE control periods old and its commands reach the wheels ACT periods "
    "later (default: the conditions'; 0 0 under ideal)"
)
MAX_STEPS_HELP = (
    "episode limit in control steps (default: the map's: 500 on map1-3; elsewhere from each episode's shortest path: "
    "ceil((2 L / v_max + 30 s) / dt))"
)


def _int_at_least(lo: int, what: str) -> Callable[[str], int]:
    """An argparse type: a whole number >= ``lo`` (a bad one is a one-line usage error naming the flag)."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a whole number >= {lo} ({what}), got {text!r}") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"must be a whole number >= {lo} ({what}), got {v}")
        return v

    return parse


#: counts (episodes, workers, steps, beams, ...) and control periods of latency
positive_int = _int_at_least(1, "a count")
nonnegative_int = _int_at_least(0, "control periods")


def build_parser() -> argparse.ArgumentParser:
    from hybridnav.eval.benchmark import DEFAULT_METHODS
    from hybridnav.navigation.factory import methods_help
    from hybridnav.planning.localization import POSE_SOURCES
    from hybridnav.robot import TURTLEBOT3_BURGER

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

    d = sub.add_parser("demo", help="the hybrid navigator on map3 and map2: GIFs, trajectory PNGs, summary")
    d.add_argument("--maps", nargs="+", default=["map3", "map2"], help="maps, one episode each (default: map3 map2)")
    d.add_argument("--method", default="hybrid", help="navigator (default: hybrid; any `evaluate` method)")
    d.add_argument(
        "--detector",
        default=None,
        help="target detector: threshold (the paper's, default), onnx (the shipped YOLO-v7-tiny), onnx:PATH, exact",
    )
    d.add_argument("--seed", type=int, default=1, help="episode seed (default: 1)")
    d.add_argument("--out", default="demo_out", help="output folder (default: demo_out)")
    _add_foxglove(d)
    _add_robot(d)
    d.add_argument("--conditions", default="ideal", choices=["ideal", "paper"], help=CONDITIONS_HELP)
    d.set_defaults(func=_cmd_demo)

    b = sub.add_parser(
        "bench",
        help="benchmarks: sim (robot-steps/s, memory), astar (vs peers), dwa (vs reference), detect (latency), "
        "localization (AMCL accuracy and update time), train (SAC env steps/s, ours vs SBX)",
    )
    b.add_argument(
        "what",
        choices=["sim", "astar", "dwa", "detect", "localization", "train"],
        help="what to time (localization: AMCL; train: SAC training throughput against plain SBX)",
    )
    b.add_argument("--episodes", type=positive_int, default=50, help="localization: episodes per map (default 50)")
    b.add_argument(
        "--maps", nargs="+", help="localization: maps (default: map1 map2 map3 turtlebot3_world aws_small_house)"
    )
    b.add_argument("--data", help="astar: the Moving AI folder (default: tests/data/movingai of a source checkout)")
    b.add_argument("--queries", type=positive_int, default=200, help="astar: queries per map (default 200)")
    b.add_argument("--json", action="store_true", help="print the records as JSON on stdout")
    b.add_argument("--out", help="also write the JSON records to this file")
    b.add_argument("--quick", action="store_true", help="shorter timing windows (noisier); detect: shipped only")
    b.add_argument("--seed", type=int, default=0)
    b.set_defaults(func=_cmd_bench)

    pl = sub.add_parser("plan", help="plan an A* path on a map's costmap and print length, expansions, time")
    pl.add_argument("--map", default="map2", help="map name or file")
    pl.add_argument("--start", type=float, nargs=2, required=True, metavar=("X", "Y"), help="start (m, map frame)")
    pl.add_argument("--goal", type=float, nargs=2, required=True, metavar=("X", "Y"), help="goal (m, map frame)")
    pl.add_argument("--png", help="draw the costmap and the path into this PNG")
    pl.add_argument(
        "--radius", type=float, default=TURTLEBOT3_BURGER.radius_m, help="robot radius for the inscribed zone (m)"
    )
    pl.add_argument("--cost-multiplier", type=float, default=2.0, help="costmap weight of the step cost")
    pl.add_argument("--tolerance", type=float, default=0.0, help="goal tolerance (m)")
    pl.set_defaults(func=_cmd_plan)

    ev = sub.add_parser("evaluate", help="run seeded closed-loop episodes of a method; metrics with 95%% CIs")
    ev.add_argument("--method", default="navigation", help=f"navigator (default: navigation): {methods_help()}")
    ev.add_argument(
        "--policy",
        help="learned methods and hybrid: a policy .npz or a paper map's name (default: the shipped policy of --map; "
        "on a map without one, map3's)",
    )
    ev.add_argument("--slope", type=float, default=1.0, help="learned methods: tanh slope factor in (0, 1] (Fig. 22)")
    ev.add_argument(
        "--avoid",
        type=float,
        default=None,
        metavar="Z",
        help="learned methods and hybrid: the paper's obstacle override (Algorithm 1) below Z m",
    )
    ev.add_argument("--avoid-samples", type=int, default=24, metavar="C", help="Algorithm 1's c (even)")
    ev.add_argument("--map", default="map2", help="map name or file")
    ev.add_argument(
        "--detector",
        default=None,
        help="target detector: threshold (the paper's, default), onnx (the shipped YOLO-v7-tiny), onnx:PATH, exact",
    )
    ev.add_argument("--episodes", type=positive_int, default=50)
    ev.add_argument("--seed", type=int, default=0, help="episode i resets the env with seed + i")
    ev.add_argument("--workers", type=positive_int, default=None, help="processes (default: all cores)")
    ev.add_argument(
        "--pose",
        default=None,
        choices=list(POSE_SOURCES),
        help="localization for map-based methods: noisy (default), ground_truth, odometry (dead reckoning), "
        "amcl (a particle filter on the LiDAR scan, Nav2 AMCL's model and defaults)",
    )
    ev.add_argument("--max-steps", type=positive_int, default=None, help=MAX_STEPS_HELP)
    ev.add_argument("--conditions", default="ideal", choices=["ideal", "paper"], help=CONDITIONS_HELP)
    ev.add_argument("--target-error", type=float, default=None, metavar="SIGMA", help=TARGET_ERROR_HELP)
    ev.add_argument(
        "--latency", type=nonnegative_int, nargs=2, default=None, metavar=("SENSE", "ACT"), help=LATENCY_HELP
    )
    ev.add_argument("--json", help="write the summary JSON here (and .md, _episodes.json, .png beside it)")
    _add_foxglove(ev)
    _add_backend(ev)
    _add_robot(ev)
    ev.set_defaults(func=_cmd_evaluate)

    tr = sub.add_parser("train", help="train a policy (SAC, SAC from behavior cloning, or BC alone) with SBX")
    tr.add_argument("--map", default=None, help="map (default map1)")
    tr.add_argument("--beams", type=positive_int, default=None, help="LiDAR beams (default 24)")
    tr.add_argument("--method", default=None, choices=["sac", "sac_bc", "bc", "dagger", "ppo"], help="default sac")
    tr.add_argument("--steps", type=positive_int, default=None, help="env steps, all envs together (default 100000)")
    tr.add_argument("--seed", type=int, default=None, help="default 0")
    tr.add_argument("--n-envs", type=positive_int, default=None, help="robots in the vector env (default 32)")
    tr.add_argument("--demos", default=None, help="sac_bc / bc: demonstrations .npz (default: record the seeker)")
    tr.add_argument(
        "--robust",
        action="store_true",
        default=None,
        help="train under a randomized latency (sensing 0-2 periods late, commands 0-1) and the TurtleBot3's "
        "acceleration limits",
    )
    _add_robot(tr, policies=False)
    tr.add_argument("--config", default=None, help="YAML of TrainConfig fields (the flags above override it)")
    tr.add_argument(
        "--out", default="runs/train", help="output folder (policy.npz, checkpoint.json + parts, train.json)"
    )
    once = tr.add_mutually_exclusive_group()
    once.add_argument("--resume", action="store_true", help="continue from the (verified) checkpoint in --out")
    once.add_argument(
        "--overwrite", action="store_true", help="start again in an --out that holds a training checkpoint"
    )
    tr.set_defaults(func=_cmd_train)

    dt = sub.add_parser("detect", help="target detection: synthetic data sets (YOLO format) from the simulator")
    dts = dt.add_subparsers(dest="detect", metavar="WHAT")
    dd = dts.add_parser("dataset", help="render a seeded train/val set with YOLO txt labels")
    dd.add_argument("--out", default="runs/detect_dataset")
    dd.add_argument("--train", type=positive_int, default=2000, help="training frames")
    dd.add_argument("--val", type=positive_int, default=400, help="validation frames")
    dd.add_argument("--seed", type=int, default=0)
    dd.add_argument("--maps", nargs="+", default=["map1", "map2", "map3", "turtlebot3_world", "aws_small_house"])
    dd.set_defaults(func=_cmd_detect)
    dtr = dts.add_parser("train", help="train YOLO-v7-tiny on a data set; mAP@0.5 (COCOeval) every epoch")
    dtr.add_argument("--data", default="runs/detect_dataset", help="a `hybridnav detect dataset` folder")
    dtr.add_argument("--out", default="runs/detector")
    dtr.add_argument("--epochs", type=positive_int, default=30)
    dtr.add_argument("--batch-size", type=positive_int, default=32)
    dtr.add_argument("--width", type=float, default=0.25, help="channel width multiplier (1.0 = published size)")
    dtr.add_argument("--seed", type=int, default=0)
    dtr.add_argument("--lr", type=float, default=2e-3, help="peak learning rate (one-cycle schedule, AdamW)")
    dtr.add_argument(
        "--anchors", default="fit", choices=["fit", "coco"], help="k-means anchors from the data, or YOLOv7's"
    )
    dtr.add_argument("--no-ema", action="store_true", help="keep the raw weights, not their moving average")
    dtr.add_argument("--resume", action="store_true", help="continue from --out/last.pt (same flags)")
    dtr.set_defaults(func=_cmd_detect)
    dte = dts.add_parser("eval", help="mAP@0.5 (COCOeval) and centre error of an ONNX model on a data set split")
    dte.add_argument("--model", default=None, help="an ONNX model (default: the shipped one)")
    dte.add_argument("--data", default="runs/detect_dataset", help="a `hybridnav detect dataset` folder")
    dte.add_argument("--split", default="val", choices=["train", "val"])
    dte.add_argument("--json", default=None, help="also write the figures as JSON here")
    dte.set_defaults(func=_cmd_detect)

    bm = sub.add_parser("benchmark", help="the paper's Table 1: every method on every map, same seeded episodes")
    bm.add_argument("--maps", nargs="+", default=["map1", "map2", "map3"])
    bm.add_argument(
        "--methods",
        nargs="+",
        default=list(DEFAULT_METHODS),
        help=f"default: Table 1's five and dagger; any of: {methods_help()}",
    )
    bm.add_argument("--episodes", type=positive_int, default=200)
    bm.add_argument("--seed", type=int, default=0)
    bm.add_argument("--workers", type=positive_int, default=None, help="processes (default: all cores)")
    bm.add_argument(
        "--detector",
        nargs="+",
        default=None,
        help="target detector(s) (threshold, onnx, onnx:PATH, exact): the first for every method; each further one "
        "adds a `hybrid [name]` column, e.g. --detector threshold onnx",
    )
    bm.add_argument("--max-steps", type=positive_int, default=None, help=MAX_STEPS_HELP)
    bm.add_argument("--conditions", default="ideal", choices=["ideal", "paper"], help=CONDITIONS_HELP)
    bm.add_argument("--target-error", type=float, default=None, metavar="SIGMA", help=TARGET_ERROR_HELP)
    bm.add_argument(
        "--latency", type=nonnegative_int, nargs=2, default=None, metavar=("SENSE", "ACT"), help=LATENCY_HELP
    )
    bm.add_argument("--out", default="results/table1")
    _add_backend(bm)
    _add_robot(bm)
    bm.set_defaults(func=_cmd_benchmark)

    ex = sub.add_parser(
        "experiment", help="the paper's experiments: LiDAR beams and SAC vs SAC+BC; the target position's error"
    )
    exs = ex.add_subparsers(dest="experiment", metavar="EXPERIMENT", required=True)
    eb = exs.add_parser("beams", help="reward curves for each map x beams x method x seed (PNG + CSV)")
    eb.add_argument("--maps", nargs="+", default=["map1", "map2", "map3"])
    eb.add_argument("--beams", nargs="+", type=positive_int, default=[24, 50, 100])
    eb.add_argument("--methods", nargs="+", default=["sac", "sac_bc"], choices=["sac", "sac_bc"])
    eb.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    eb.add_argument("--steps", type=positive_int, default=None, help="env steps per run (default: TrainConfig's)")
    eb.add_argument("--n-envs", type=positive_int, default=None)
    eb.add_argument("--config", default=None, help="YAML of TrainConfig fields shared by every run")
    eb.add_argument("--out", default="runs/experiment_beams")
    _add_backend(eb)
    eb.set_defaults(func=_cmd_experiment)
    et = exs.add_parser(
        "target-error", help="success and reward of navigation, hybrid and sac_bc against the target position's error"
    )
    et.add_argument("--maps", nargs="+", default=["map2", "map3"])
    et.add_argument("--errors", nargs="+", type=float, default=[0.0, 0.1, 0.2, 0.3, 0.5], help="sigma per axis (m)")
    et.add_argument("--methods", nargs="+", default=["navigation", "hybrid", "sac_bc"])
    et.add_argument("--episodes", type=positive_int, default=100)
    et.add_argument("--seed", type=int, default=0)
    et.add_argument("--workers", type=positive_int, default=None)
    et.add_argument("--detector", default=None, help="threshold (default), onnx, onnx:PATH, exact")
    et.add_argument("--conditions", default="ideal", choices=["ideal", "paper"], help=CONDITIONS_HELP)
    et.add_argument("--out", default="results/target_error")
    _add_backend(et)
    et.set_defaults(func=_cmd_experiment)
    es = exs.add_parser("slope", help="the paper's tanh slope factor against oscillation, with and without latency")
    es.add_argument("--map", default="map1")
    es.add_argument("--method", default="sac_bc", choices=["sac", "sac_bc", "bc"])
    es.add_argument("--policy", default=None, help="a policy .npz (default: the shipped one of --map)")
    es.add_argument("--slopes", nargs="+", type=float, default=[1.0, 0.75, 0.5, 0.25])
    es.add_argument(
        "--latency",
        type=nonnegative_int,
        nargs=2,
        default=[2, 1],
        metavar=("SENSE", "ACT"),
        help="the latency case (0 0: none)",
    )
    es.add_argument("--episodes", type=positive_int, default=100)
    es.add_argument("--seed", type=int, default=0)
    es.add_argument("--workers", type=positive_int, default=None)
    es.add_argument("--detector", default=None, help="threshold (default), onnx, onnx:PATH, exact")
    es.add_argument("--conditions", default="ideal", choices=["ideal", "paper"], help=CONDITIONS_HELP)
    es.add_argument("--out", default="results/slope")
    _add_backend(es)
    es.set_defaults(func=_cmd_experiment)

    ros = sub.add_parser(
        "ros",
        help="ROS 1: the navigator as a node, the simulator as a robot, session bags",
        epilog="ROS private parameters and remappings follow the options, e.g. _method:=hybrid scan:=/base_scan",
    )
    rss = ros.add_subparsers(dest="ros", metavar="WHAT", required=True)
    from hybridnav.ros.node import param_help

    rn = rss.add_parser(
        "navigate",
        help="run the navigator node (parameters: see its --help)",
        description="The navigator as a ROS 1 node: /scan, /odom, /tf, camera, /map and the goal in; /cmd_vel out.",
        epilog=param_help(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    rn.set_defaults(func=_cmd_ros)
    rsim = rss.add_parser(
        "sim",
        help="run the simulator as a ROS robot (/cmd_vel in; /scan, /odom, /tf, ... out)",
        epilog="parameters (_name:=value): _beams [360] LiDAR beams; _cmd_timeout_s [0.5] stop the robot when "
        "/cmd_vel is older than this (s); _publish_goal [True] latch the target on /move_base_simple/goal; "
        "_exit_when_done [False] exit when the episode ends",
    )
    rsim.add_argument("--map", default="map2")
    rsim.add_argument("--seed", type=int, default=0, help="episode seed: the start pose and the target")
    rsim.add_argument("--speed", type=float, default=1.0, help="times real time (sim clock only)")
    rsim.add_argument("--wall-clock", action="store_true", help="no /clock: step on the wall clock")
    _add_robot(rsim, policies=False)
    _add_foxglove(rsim)
    rsim.set_defaults(func=_cmd_ros)
    rrec = rss.add_parser("record", help="record a session's topics to a rosbag")
    rrec.add_argument("--out", default="session.bag")
    rrec.add_argument("--topics", nargs="+", default=None, help="default: scan, odom, cmd_vel, goal, mode, path")
    rrec.add_argument("--duration", type=float, default=0.0, help="seconds (0: until Ctrl-C)")
    rrec.set_defaults(func=_cmd_ros)
    rconv = rss.add_parser("convert", help="convert a bag: ROS 1 .bag <-> ROS 2 rosbag2 folder (rosbags)")
    rconv.add_argument("src", help="a ROS 1 .bag or a rosbag2 folder")
    rconv.add_argument("dst", help="the bag to write (a .bag for ROS 1, a folder for ROS 2)")
    rconv.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap", help="ROS 2 storage")
    rconv.set_defaults(func=_cmd_ros)
    rmet = rss.add_parser("metrics", help="evaluate-style figures of a recorded session (ROS 1 or ROS 2 bag)")
    rmet.add_argument("bag")
    rmet.add_argument("--reach", type=float, default=0.3, help="success radius around the goal (m)")
    rmet.add_argument("--json", default=None)
    rmet.set_defaults(func=_cmd_ros)

    r2 = sub.add_parser("ros2", help="ROS 2 over DDS (no rclpy): the navigator as a node, the simulator as a robot")
    r2s = r2.add_subparsers(dest="ros2", metavar="WHAT", required=True)
    from hybridnav.ros.node import param_help

    r2n = r2s.add_parser(
        "navigate",
        help="run the navigator as a ROS 2 node (the ROS 1 node's parameters, without the '_')",
        epilog=param_help().replace("_name:=value", "-p name:=value").replace("  _", "  ")
        + "\n  use_sim_time [False]: the node's clock is /clock",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    r2n.add_argument("--params-file", default=None, help="ROS 2 parameters YAML (NODE: {ros__parameters: {...}})")
    r2n.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE", help="a parameter")
    r2n.set_defaults(func=_cmd_ros2)
    r2sim = r2s.add_parser("sim", help="run the simulator as a ROS 2 robot (/cmd_vel in; /scan, /odom, /tf, ... out)")
    r2sim.add_argument("--map", default="map2")
    r2sim.add_argument("--seed", type=int, default=0, help="episode seed: the start pose and the target")
    r2sim.add_argument("--speed", type=float, default=1.0, help="times real time")
    r2sim.add_argument("--wall-clock", action="store_true", help="no /clock: stamps on the wall clock")
    r2sim.add_argument("--beams", type=positive_int, default=360, help="LiDAR beams")
    r2sim.add_argument("--cmd-timeout", type=float, default=0.5, help="zero velocity after this without /cmd_vel (s)")
    r2sim.add_argument("--exit-when-done", action="store_true", help="exit when the episode ends")
    _add_robot(r2sim, policies=False)
    _add_foxglove(r2sim)
    r2sim.set_defaults(func=_cmd_ros2)
    r2rec = r2s.add_parser("record", help="record ROS 2 topics to a rosbag2 bag (MCAP; sqlite3 for Humble)")
    r2rec.add_argument("--out", required=True, help="the bag folder to create")
    r2rec.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap")
    r2rec.add_argument("--topics", nargs="+", default=None, help="default: scan, odom, cmd_vel, tf, goal, mode, ...")
    r2rec.add_argument("--duration", type=float, default=0.0, help="seconds (0: until Ctrl-C)")
    r2rec.set_defaults(func=_cmd_ros2)

    sw = sub.add_parser("sweep", help="a hyperparameter search over TrainConfig fields with Ray Tune (ASHA)")
    sw.add_argument("--config", required=True, help="the sweep YAML (base, space, trials, minutes, metric, ...)")
    sw.add_argument("--out", default="runs/sweep", help="results, best config and policy; running again resumes")
    sw.add_argument("--ray-address", default=None, help="a Ray cluster (default: a local instance)")
    sw.set_defaults(func=_cmd_sweep)

    rc = sub.add_parser("record", help="record demonstrations from a scripted expert (.npz)")
    rc.add_argument("--map", default="map1")
    rc.add_argument("--beams", type=positive_int, default=24)
    rc.add_argument("--expert", default="seeker", choices=["seeker", "navigator"])
    rc.add_argument("--episodes", type=positive_int, default=20)
    rc.add_argument("--seed", type=int, default=10_000)
    rc.add_argument("--out", default="demos.npz")
    _add_robot(rc, policies=False)
    rc.set_defaults(func=_cmd_record)

    tp = sub.add_parser("teleop", help="drive with the arrow keys in this terminal and record demonstrations")
    tp.add_argument("--map", default="map1")
    tp.add_argument("--beams", type=positive_int, default=24)
    tp.add_argument("--episodes", type=positive_int, default=20)
    tp.add_argument("--seed", type=int, default=10_000)
    tp.add_argument("--out", default="teleop_demos.npz")
    tp.set_defaults(func=_cmd_teleop)

    m = sub.add_parser("maps", help="list the built-in maps (and draw them with --png DIR)")
    m.add_argument("--png", metavar="DIR", help="write a top-down PNG of each map into DIR")
    m.set_defaults(func=_cmd_maps)
    rb = sub.add_parser("robots", help="list the robot profiles (--robot NAME) and their footprints, limits, sensors")
    rb.add_argument("files", nargs="*", help="also check and show these profile YAML files")
    rb.set_defaults(func=_cmd_robots)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra and getattr(args, "command", None) != "ros":
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    args.ros_args = extra  # ROS remappings and private parameters (name:=value, _param:=value)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(message)s")
    logging.getLogger("jax._src.xla_bridge").setLevel(logging.WARNING)  # "no TPU" notices on every CPU machine
    if not getattr(args, "command", None):
        parser.print_help()
        return 0
    from hybridnav.errors import HybridnavError
    from hybridnav.threads import single_blas_thread, single_thread_xla

    single_blas_thread()
    if (
        args.command == "train"
        or getattr(args, "what", None) == "train"
        or getattr(args, "experiment", None) == "beams"
    ):
        single_thread_xla()
    try:
        _check_outputs(args)
        rc: int = _with_backend(args, lambda: int(args.func(args)))
    except KeyboardInterrupt:
        print(f"hybridnav {args.command}: interrupted", file=sys.stderr)
        return 130
    except (HybridnavError, ValueError, OSError) as e:  # ConfigError, PolicyError, bad files, outputs: say what
        if args.verbose:
            raise
        print(f"hybridnav {args.command}: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except Exception as e:  # a bug: a short message, and the traceback where it can be read and reported
        if args.verbose:
            raise
        where = _log_traceback(args.command)
        print(
            f"hybridnav {args.command}: error: unexpected {type(e).__name__}: {_one_line(e)} (a bug in hybridnav; "
            f"the traceback is in {where}; run with -v to see it here)",
            file=sys.stderr,
        )
        return 1
    return rc


#: arguments that name a file or folder a command writes (checked before any work)
OUTPUT_ARGS = ("out", "json", "png", "mcap")


def _check_outputs(args: argparse.Namespace) -> None:
    """Every output named on the command line must be writable before the work that fills it starts."""
    from hybridnav.io import check_writable

    for name in OUTPUT_ARGS:
        value = getattr(args, name, None)
        if isinstance(value, str) and value:
            check_writable(value, f"--{name}")


def _one_line(e: BaseException) -> str:
    """An exception's message on one line (``OSError``s as 'what: file')."""
    if isinstance(e, OSError) and e.strerror and e.filename is not None and not str(e).startswith(str(e.filename)):
        text = f"{e.filename}: {e.strerror}"
    else:
        text = str(e) or type(e).__name__
    return " ".join(text.split())


def _log_traceback(command: str) -> str:
    """Write the current exception's traceback to a log file (``$HYBRIDNAV_LOG_DIR``, else the user cache
    folder, else the temporary folder); returns its path."""
    import os
    import tempfile
    import time
    import traceback

    text = f"hybridnav {' '.join(sys.argv[1:]) or command}\n{traceback.format_exc()}"
    name = f"crash-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.log"
    homes = [os.environ.get("HYBRIDNAV_LOG_DIR"), os.path.join(os.path.expanduser("~"), ".cache", "hybridnav")]
    for folder in [h for h in homes if h] + [tempfile.gettempdir()]:
        try:
            return str(atomic_write_text(pathlib.Path(folder) / name, text))
        except OSError:
            continue
    return "(nowhere: no writable log folder)"


if __name__ == "__main__":
    sys.exit(main())
