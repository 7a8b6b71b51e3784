"""The ``hybridnav`` command line."""

from __future__ import annotations

import argparse
import inspect
import json
import logging
import pathlib
import sys
from collections.abc import Callable, Sequence
from typing import Any

from hybridnav.io import atomic_write_text


def _cmd_demo(args: Any) -> int:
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


def _foxglove_view(args: Any, world: Any) -> Any:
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


def _backend(args: Any) -> Any:
    """The command's ``--backend`` and ``--ray-address``."""
    from hybridnav.distributed import Backend

    return Backend(
        getattr(args, "backend", "local") or "local",
        getattr(args, "ray_address", None),
        lockstep=getattr(args, "lockstep", 1) or 1,
    )


def _with_backend(args: Any, run: Callable[[], int]) -> int:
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


def _robot_overrides(args: Any, more: dict[str, Any] | None = None) -> dict[str, Any] | None:
    """The env overrides of ``--robot`` (the method chooses the beam count) with ``more`` applied."""
    from hybridnav.envs.config import with_overrides
    from hybridnav.robot import profile_env_overrides

    out = with_overrides(profile_env_overrides(getattr(args, "robot", None)), more or {})
    return out or None


def _slam_config(path: str | None, flags: dict[str, Any]) -> Any:
    """SlamConfig from ``--config`` YAML, then the flags given (unknown YAML keys name the close matches)."""
    from hybridnav.config import ConfigError, read_yaml
    from hybridnav.slam.build import slam_config

    extra: dict[str, Any] = {}
    if path:
        loaded = read_yaml(path, "SLAM config")
        if loaded is not None and not isinstance(loaded, dict):
            raise ConfigError(f"{path}: a SLAM config must be a mapping of SlamConfig fields")
        extra = dict(loaded or {})
    return slam_config({**extra, **{k: v for k, v in flags.items() if v is not None}})


def _cmd_slam_build(args: Any) -> int:
    from hybridnav.slam.build import print_progress, run_build
    from hybridnav.slam.graph import import_gtsam

    source = args.log or args.bag
    if not source:
        raise ValueError("give the drive: --log FILE (CARMEN) or --bag PATH (ROS 1 .bag or rosbag2 folder)")
    import_gtsam()
    cfg = _slam_config(args.config, {"resolution_m": args.resolution, "max_range_m": args.max_range})
    r = run_build(source, args.out, cfg, args.continue_, args.initial_pose, args.scan_topic, args.odom_topic,
                  print_progress, "log" if args.log else "bag")  # fmt: skip
    st = r.stats
    print(file=sys.stderr)
    print(
        f"hybridnav slam build: {st['scans_used']} scans, {st['keyframes']} keyframes, {st['loop_closures']} loop "
        f"closures, {st['wall_s']:.1f} s ({st['ms_per_scan']:.2f} ms/scan, {st['real_time_factor']:.0f}x real time)"
        + (" - interrupted: the map holds the scans read so far" if st["interrupted"] else "")
        + f"; wrote {args.out}/map.yaml",
        file=sys.stderr,
    )
    for w in st.get("doubt", {}).get("warnings", []):
        print(f"hybridnav slam build: warning: {w}", file=sys.stderr)
    return 130 if st["interrupted"] else 0


def _cmd_explore(args: Any) -> int:
    from hybridnav.eval.explore import ExploreConfig, explore, print_explore_progress, write_explore
    from hybridnav.slam.graph import import_gtsam

    import_gtsam()
    start = tuple(args.start) if args.start is not None else None
    res = explore(args.map, args.robot, args.seed, ExploreConfig(minutes=args.minutes), print_explore_progress,
                  start_pose=start)  # fmt: skip
    write_explore(res, args.out, session=not args.no_session)
    r = res.record
    print(file=sys.stderr)
    print(
        f"hybridnav explore: {r['ended']}; {100 * r['mapped_share']:.1f} % of the free area mapped in "
        f"{r['time_s']:.0f} s ({r['distance_m']:.1f} m driven), ATE {r['ate_m']:.3f} m, map match "
        f"{100 * r['map_match']['complete']:.1f} % / {100 * r['map_match']['precise']:.1f} %; "
        f"wrote {args.out}/map.yaml",
        file=sys.stderr,
    )
    return 0 if r["complete"] or r["ended"].startswith("time limit") else 1


def _cmd_slam_eval(args: Any) -> int:
    from hybridnav.slam.metrics import read_poses, read_relations, score_relations

    times, poses = read_poses(args.poses)
    s = score_relations(times, poses, read_relations(args.relations))
    print(
        f"  {s.relations} relations scored ({s.missing} missing): translation {s.trans_mean_m:.4f} +/- "
        f"{s.trans_std_m:.4f} m, rotation {s.rot_mean_deg:.3f} +/- {s.rot_std_deg:.3f} deg"
    )
    if args.json:
        atomic_write_text(args.json, json.dumps(s.as_dict(), indent=1))
    return 0


def _cmd_bench(args: Any) -> int:
    if args.what == "slam":
        from hybridnav.bench.slam import bench_slam

        if args.log:
            if not args.relations:
                raise ValueError("bench slam --log needs --relations FILE (the benchmark's reference relations)")
            rec = bench_slam(args.log, args.relations, args.map_out, baselines=not args.quick, peer=args.peer)
            return _emit([rec], args)
        from hybridnav.eval.mapping import bench_sim_slam

        def show_slam(r: dict[str, Any]) -> None:
            print(
                f"  {r['map']:17s} {r['robot']:18s} {r['scans']:5d} scans {r['path_m']:6.1f} m  ATE {r['ate_m']:.4f} m "
                f"(odometry {r['ate_odometry_m']:.3f})  surfaces matched {100 * r['surface_matched']:.1f} %  "
                f"built matched {100 * r['built_matched']:.1f} %  {r['wall_s']:.1f} s",
                file=sys.stderr,
            )

        return _emit(bench_sim_slam(seed=args.seed, progress=show_slam), args)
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
    if args.what == "evaluate":
        return _bench_evaluate(args)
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


def _bench_evaluate(args: Any) -> int:
    from hybridnav.eval.speed import bench_evaluate

    def show(r: dict[str, Any]) -> None:
        if r["what"] == "inference":
            print(f"  shipped YOLO, batch 1: median {r['median_ms']:.3f} ms per frame", file=sys.stderr)
        elif r["what"] == "evaluate":
            print(
                f"  {r['method']:10s} {r['map']:6s} {r['episodes']} episodes, {r['steps']} steps, {r['wall_s']:.1f} s "
                f"on {r['workers']} workers (lockstep {r['lockstep']}): {r['cpu_ms_per_step']:.2f} ms CPU per step "
                f"(measured {r['measured_cpu_ms_per_step']:.2f}) = {r['ratio_to_inference']:.2f} x one inference "
                f"({r['inference_ms']:.3f} ms: the mean of before and after, {r['inference_after_ms']:.3f})",
                file=sys.stderr,
            )
        else:
            parts = ", ".join(f"{k} {v:.3f}" for k, v in r["ms_per_step"].items())
            print(f"  profile {r['method']} ({r['steps']} steps, ms per step): {parts}", file=sys.stderr)

    recs = bench_evaluate(
        args.methods, tuple(args.maps or ("map2",)), args.episodes, args.seed, args.workers, args.lockstep,
        args.profile, progress=show,
    )  # fmt: skip
    return _emit(recs, args)


def _emit(recs: list[dict[str, Any]], args: Any) -> int:
    """Print the benchmark records as JSON with --json, write them with --out."""
    if args.json:
        print(json.dumps(recs, indent=1))
    if args.out:
        atomic_write_text(args.out, json.dumps(recs, indent=1))
    return 0


def _bench_planning(args: Any) -> int:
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


def _cmd_plan(args: Any) -> int:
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


def _nav_options(args: Any) -> dict[str, Any]:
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


def _conditions(args: Any, knobs: bool = True) -> Any:
    """The evaluation conditions: the named set of ``--conditions``, with ``--target-error SIGMA`` (Gaussian, m per
    axis), ``--latency SENSE ACT``, ``--pose`` and ``--detector`` where they are given (and ``knobs``)."""
    from hybridnav.conditions import make_conditions, named_conditions

    base = named_conditions(args.conditions)
    source = getattr(args, "map_source", "truth")
    if not knobs:
        return make_conditions(base=base, map_source=source) if source != "truth" else base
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
        map_source=source if source != "truth" else None,
    )


def _cmd_evaluate(args: Any) -> int:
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


def _cmd_train(args: Any) -> int:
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


def _train_config(args: Any, cli: dict[str, Any]) -> Any:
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


def _experiment_conditions(args: Any) -> tuple[Any, str]:
    """The experiment's base conditions (``--conditions``) and detector (``--detector``, else the conditions')."""
    from dataclasses import replace

    cond = _conditions(args, knobs=False)
    if args.detector is not None and cond.detector is not None:
        cond = replace(cond, detector=args.detector)
    return cond, args.detector or cond.detector or "threshold"


def _cmd_target_error(args: Any) -> int:
    from hybridnav.eval.target_error import target_error_experiment

    cond, detector = _experiment_conditions(args)
    target_error_experiment(
        args.out,
        list(args.maps),
        list(args.errors),
        list(args.methods),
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


def _cmd_slope(args: Any) -> int:
    from hybridnav.eval.slope import slope_experiment

    cond, detector = _experiment_conditions(args)
    slope_experiment(
        args.out,
        args.map,
        list(args.slopes),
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


def _cmd_beams(args: Any) -> int:
    from hybridnav.learning.experiment import beams_experiment

    base = _train_config(args, {"steps": args.steps, "n_envs": args.n_envs})
    res = beams_experiment(
        args.out, list(args.maps), list(args.beams), list(args.methods), list(args.seeds), base, backend=_backend(args)
    )
    print((pathlib.Path(args.out) / "summary.md").read_text(), end="")
    print(f"wrote {args.out}/curves.csv, summary.md, summary.json and {len(res['maps'])} maps' PNGs")
    return 0


def _cmd_record(args: Any) -> int:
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


def _cmd_teleop(args: Any) -> int:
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


def _cmd_benchmark(args: Any) -> int:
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


def _cmd_dataset(args: Any) -> int:
    from hybridnav.perception.dataset import make_dataset

    meta = make_dataset(args.out, n_train=args.train, n_val=args.val, seed=args.seed, maps=list(args.maps))
    print(f"wrote {args.out}: {json.dumps(meta['counts'])}")
    return 0


def _cmd_detect_train(args: Any) -> int:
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


def _cmd_detect_eval(args: Any) -> int:
    from hybridnav.perception.detectors import shipped_model_path
    from hybridnav.perception.train_detector import evaluate_onnx

    model = args.model or str(shipped_model_path())
    r = evaluate_onnx(model, args.data, args.split)
    print(
        f"{model} on {args.data} ({args.split}, {r['frames']:.0f} frames): mAP@0.5 {r['map50']:.3f}, "
        f"median centre error {r['center_error_px_median']:.2f} px, targets found {r['found']:.3f}"
    )
    if args.json:
        atomic_write_text(args.json, json.dumps({"model": str(model), "data": str(args.data), **r}))
    return 0


def _cmd_ros_navigate(args: Any) -> int:
    """The ROS 1 node (a missing ROS is a RosUnavailableError: main's one-line error)."""
    from hybridnav.ros.rospy_node import run_node

    return run_node(["hybridnav", *args.ros_args])


def _cmd_ros_sim(args: Any) -> int:
    from hybridnav.ros.sim_bridge import run_sim
    from hybridnav.world.registry import load_map

    view = _foxglove_view(args, load_map(args.map))
    try:
        return run_sim(
            args.map,
            seed=args.seed,
            speed=args.speed,
            sim_clock=not args.wall_clock,
            argv=["hybridnav", *args.ros_args],
            view=view,
            robot=args.robot,
            beams=args.beams,
            cmd_timeout_s=args.cmd_timeout_s,
            exit_when_done=args.exit_when_done,
            odometry_slip=args.odometry_slip,
            lidar_noise_m=args.lidar_noise,
        )
    finally:
        if view is not None:
            view.close()


def _cmd_ros_record(args: Any) -> int:
    from hybridnav.ros.record import DEFAULT_TOPICS, record

    n = record(args.out, args.topics or DEFAULT_TOPICS, args.duration)
    print(f"wrote {n} messages to {args.out}")
    return 0


def _cmd_ros_convert(args: Any) -> int:
    from hybridnav.ros.record import convert_bag

    convert_bag(args.src, args.dst, args.storage)
    print(f"wrote {args.dst}")
    return 0


def _cmd_ros_metrics(args: Any) -> int:
    from hybridnav.ros.record import metrics

    m = metrics(args.bag, args.reach)
    print(json.dumps(m, indent=1))
    if args.json:
        atomic_write_text(args.json, json.dumps(m, indent=1))
    return 0


def _need_cyclonedds() -> None:
    try:
        import cyclonedds  # noqa: F401
    except ImportError as e:
        raise ValueError(f"ROS 2 needs cyclonedds: pip install 'hybridnav[ros2]' ({e})") from e


def _cmd_ros2_goto(args: Any) -> int:
    from hybridnav.ros2.goto import run_goto

    return run_goto(args.x, args.y, args.yaw, frame=args.frame, action=args.action, timeout_s=args.timeout_s)


def _cmd_ros2_navigate(args: Any) -> int:
    _need_cyclonedds()
    from hybridnav.ros2.navigate import parse_params, run_node2

    params, sim_time = parse_params(args.params_file, list(args.param))
    return run_node2(params, sim_time)


def _cmd_ros2_slam(args: Any) -> int:
    _need_cyclonedds()
    from hybridnav.ros.slam_node import SlamNodeParams
    from hybridnav.ros2.navigate import parse_params
    from hybridnav.ros2.slam import NODE_NAME, run_slam2
    from hybridnav.slam.graph import import_gtsam

    import_gtsam()
    given = list(args.param) + ([f"out:={args.out}"] if args.out else [])
    params, _ = parse_params(args.params_file, given, NODE_NAME, SlamNodeParams)
    return run_slam2(params)


def _cmd_ros_slam(args: Any) -> int:
    from hybridnav.ros.rospy_node import run_slam_node
    from hybridnav.slam.graph import import_gtsam

    import_gtsam()
    return run_slam_node(["hybridnav", *args.ros_args, *([f"_out:={args.out}"] if args.out else [])])


def _cmd_ros2_record(args: Any) -> int:
    _need_cyclonedds()
    from hybridnav.ros2.record import record2

    n = record2(args.out, args.topics, args.duration, args.storage)
    print(f"wrote {n} messages to {args.out} ({args.storage})")
    return 0


def _cmd_ros2_sim(args: Any) -> int:
    _need_cyclonedds()
    from hybridnav.ros2.sim import run_sim2
    from hybridnav.world.registry import load_map

    view = _foxglove_view(args, load_map(args.map))
    try:
        return run_sim2(
            args.map,
            seed=args.seed,
            speed=args.speed,
            wall_clock=args.wall_clock,
            beams=args.beams,
            cmd_timeout_s=args.cmd_timeout_s,
            exit_when_done=args.exit_when_done,
            odometry_slip=args.odometry_slip,
            lidar_noise_m=args.lidar_noise,
            view=view,
            robot=args.robot,
        )
    finally:
        if view is not None:
            view.close()


def _cmd_sweep(args: Any) -> int:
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


def _cmd_robots(args: Any) -> int:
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


def _cmd_maps(args: Any) -> int:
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


#: the commands: name -> (its spec, its handler), or a group of them
Command = tuple[type, Callable[[Any], int]]
GROUPS: dict[str, str] = {
    "detect": "target detection: synthetic data sets, YOLO-v7-tiny training and evaluation",
    "experiment": "the paper's experiments: LiDAR beams and SAC vs SAC+BC; the target position's error; the slope",
    "ros": "ROS 1: the navigator as a node, the simulator as a robot, session bags",
    "ros2": "ROS 2 over DDS (no rclpy): the navigator as a node, the simulator as a robot, bags",
    "slam": "map construction: an occupancy-grid map from a recorded drive (LiDAR + odometry), and its accuracy",
}


def commands() -> dict[str, Command | dict[str, Command]]:
    from hybridnav import commands as C

    return {
        "demo": (C.DemoCmd, _cmd_demo),
        "bench": (C.BenchCmd, _cmd_bench),
        "plan": (C.PlanCmd, _cmd_plan),
        "evaluate": (C.EvaluateCmd, _cmd_evaluate),
        "train": (C.TrainCmd, _cmd_train),
        "detect": {
            "dataset": (C.DatasetCmd, _cmd_dataset),
            "train": (C.DetectTrainCmd, _cmd_detect_train),
            "eval": (C.DetectEvalCmd, _cmd_detect_eval),
        },
        "benchmark": (C.BenchmarkCmd, _cmd_benchmark),
        "experiment": {
            "beams": (C.BeamsCmd, _cmd_beams),
            "target-error": (C.TargetErrorCmd, _cmd_target_error),
            "slope": (C.SlopeCmd, _cmd_slope),
        },
        "ros": {
            "navigate": (C.RosNavigateCmd, _cmd_ros_navigate),
            "slam": (C.RosSlamCmd, _cmd_ros_slam),
            "sim": (C.RosSimCmd, _cmd_ros_sim),
            "record": (C.RosRecordCmd, _cmd_ros_record),
            "convert": (C.RosConvertCmd, _cmd_ros_convert),
            "metrics": (C.RosMetricsCmd, _cmd_ros_metrics),
        },
        "ros2": {
            "navigate": (C.Ros2NavigateCmd, _cmd_ros2_navigate),
            "goto": (C.Ros2GotoCmd, _cmd_ros2_goto),
            "slam": (C.Ros2SlamCmd, _cmd_ros2_slam),
            "sim": (C.Ros2SimCmd, _cmd_ros2_sim),
            "record": (C.Ros2RecordCmd, _cmd_ros2_record),
        },
        "sweep": (C.SweepCmd, _cmd_sweep),
        "record": (C.RecordCmd, _cmd_record),
        "teleop": (C.TeleopCmd, _cmd_teleop),
        "slam": {
            "build": (C.SlamBuildCmd, _cmd_slam_build),
            "eval": (C.SlamEvalCmd, _cmd_slam_eval),
        },
        "explore": (C.ExploreCmd, _cmd_explore),
        "maps": (C.MapsCmd, _cmd_maps),
        "robots": (C.RobotsCmd, _cmd_robots),
    }


def _epilog(path: str) -> str | None:
    """What a command's flags cannot say: the methods, the nodes' parameters."""
    from hybridnav.navigation.factory import methods_help

    if path in ("evaluate", "demo", "benchmark", "experiment target-error"):
        return "methods: " + methods_help()
    if path in ("ros navigate", "ros2 navigate"):
        from hybridnav.ros.node import param_help

        if path == "ros2 navigate":
            from hybridnav.ros2.nav2 import Nav2Params

            text = param_help(Nav2Params)
            text = text.replace("_name:=value", "-p name:=value").replace("  _", "  ")
            text += "\n  use_sim_time [False]: the node's clock is /clock"
        else:
            text = param_help()
        return text
    if path in ("ros slam", "ros2 slam"):
        from hybridnav.ros.slam_node import slam_param_help

        text = slam_param_help()
        return text.replace("  ", "  _") if path == "ros slam" else text
    if path == "ros sim":
        return "ROS parameters of the same names (_beams:=360, ...) override the flags; _publish_goal [True]"
    return None


def _add_command(sub: Any, name: str, path: str, cls: type, handler: Callable[[Any], int]) -> None:
    from hybridnav.flags import add_flags

    doc = inspect.cleandoc(cls.__doc__ or "")
    p = sub.add_parser(
        name,
        help=doc.split("\n\n")[0].replace("\n", " ").replace("%", "%%"),
        description=doc,
        epilog=_epilog(path),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_flags(p, cls)
    p.set_defaults(spec=cls, func=handler)


def build_parser() -> argparse.ArgumentParser:
    """The ``hybridnav`` parser, generated from the command specs (:mod:`hybridnav.commands`)."""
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
    for name, entry in commands().items():
        if isinstance(entry, dict):
            g = sub.add_parser(name, help=GROUPS[name], description=GROUPS[name])
            gsub = g.add_subparsers(dest="subcommand", metavar="WHAT", required=True)
            for sname, (cls, handler) in entry.items():
                _add_command(gsub, sname, f"{name} {sname}", cls, handler)
        else:
            _add_command(sub, name, name, *entry)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Parse the command line into the command's spec (:mod:`hybridnav.commands`) and run its handler; an input
    error is one line on stderr (exit 2), a bug one line and a logged traceback (exit 1)."""
    parser = build_parser()
    ns, extra = parser.parse_known_args(argv)
    command = " ".join(c for c in (getattr(ns, "command", None), getattr(ns, "subcommand", None)) if c)
    if extra and getattr(ns, "command", None) != "ros":
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    ns.ros_args = extra  # ROS remappings and private parameters (name:=value, _param:=value)
    logging.basicConfig(level=logging.DEBUG if ns.verbose else logging.INFO, format="%(levelname)s %(message)s")
    logging.getLogger("jax._src.xla_bridge").setLevel(logging.WARNING)  # "no TPU" notices on every CPU machine
    if not command:
        parser.print_help()
        return 0
    from hybridnav.errors import HybridnavError
    from hybridnav.flags import spec_from
    from hybridnav.threads import single_blas_thread, single_thread_xla

    single_blas_thread()
    if command in ("train", "experiment beams") or (command == "bench" and ns.what == "train"):
        single_thread_xla()
    try:
        args = spec_from(ns, ns.spec)
        _check_outputs(args)
        rc: int = _with_backend(args, lambda: int(ns.func(args)))
    except KeyboardInterrupt:
        print(f"hybridnav {command}: interrupted", file=sys.stderr)
        return 130
    except (HybridnavError, ValueError, OSError) as e:  # ConfigError, PolicyError, bad files, outputs: say what
        if ns.verbose:
            raise
        print(f"hybridnav {command}: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except Exception as e:  # a bug: a short message, and the traceback where it can be read and reported
        if ns.verbose:
            raise
        where = _log_traceback(command)
        print(
            f"hybridnav {command}: error: unexpected {type(e).__name__}: {_one_line(e)} (a bug in hybridnav; "
            f"the traceback is in {where}; run with -v to see it here)",
            file=sys.stderr,
        )
        return 1
    return rc


#: arguments that name a file or folder a command writes (checked before any work)
OUTPUT_ARGS = ("out", "json", "png", "mcap")


def _check_outputs(args: Any) -> None:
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
