"""The one place that builds navigators: a robot, a map and typed options -> a :class:`Navigator`.

Every caller (``hybridnav evaluate`` / ``benchmark`` / ``demo``, the demonstration recorder, the ROS nodes) goes
through :func:`build_navigator`; a new navigator is one :class:`MethodSpec` in :data:`METHODS`. Nothing here needs
a simulator environment: a navigator reads a :class:`~hybridnav.types.NavObservation` and nothing else, so the
ROS node builds the same objects as the evaluation.

The methods (the paper's Table 1):

============  =====================================================================================
navigation    A* + DWA on the map with a pose source (Table 1's "Navigation")
sac           the SAC policy, end to end from [Target, scan] (Eq. 3)
sac_bc        the SAC policy started from behavior cloning
bc            the behavior-cloned policy alone
dagger        DAgger imitation of the memory expert, from [Target, scan, memory]
dagger_robust the same, trained under a latency drawn per episode and the TurtleBot3's acceleration limits
learned       the best learned policy shipped for the map, whatever its observation (now: dagger)
hybrid        A* + DWA when the target is not seen (or far), the best learned policy (``learned``) when it is:
              the paper's "Navigation with SAC" (Fig. 11)
============  =====================================================================================
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from hybridnav.config import ConfigError, from_mapping, unknown_name_message
from hybridnav.navigation.base import Navigator
from hybridnav.navigation.hybrid import HybridConfig
from hybridnav.policy import NumpyPolicy, PolicyError, load_policy, resolve_policy
from hybridnav.robot import DEFAULT_PROFILE, TURTLEBOT3_BURGER, RobotConfig, robot_differences
from hybridnav.world.maps import WorldMap

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class AvoidOptions:
    """The paper's obstacle override on top of a policy (Algorithm 1, Eqs. 10-11)."""

    #: z: the override drives when the nearest of the c samples is closer than this (m)
    threshold_m: float = 0.25
    #: c: ranges sampled evenly around the robot (even)
    samples: int = 24


@dataclass(frozen=True)
class NavigatorOptions:
    """Options of the methods; each method reads the fields its :class:`MethodSpec` names, and a value other than
    the default in a field it does not read is an error (so a misplaced flag never passes silently)."""

    #: how the map-based methods estimate the pose: "noisy" (the evaluation default), "ground_truth" (also what a
    #: robot's own localization gives), "odometry", "amcl" (a particle filter on the scan, as on the robot)
    pose: str = "noisy"
    #: learned methods and the hybrid: a policy file, or the name of a paper map for its shipped policy; None: the
    #: shipped policy of the map driven on, or map3's on a map without one (:mod:`hybridnav.policy.shipped`)
    policy: str | None = None
    #: the tanh slope factor in (0, 1] (section 4.3.2, Fig. 22)
    slope: float = 1.0
    #: Algorithm 1's obstacle override; None: off
    avoid: AvoidOptions | None = None
    #: how the target is found in the camera frame: threshold (the paper's), onnx, onnx:PATH, exact (no camera)
    detector: str = "threshold"
    #: onnxruntime's intra-op threads (None: its default, all cores)
    detector_threads: int | None = None
    #: the hybrid's switching rules and safety shield
    hybrid: HybridConfig = field(default_factory=HybridConfig)
    #: drive a policy trained for another robot profile (``--any-robot``); False: refuse it
    any_robot: bool = False


def parse_options(options: NavigatorOptions | Mapping[str, Any] | None) -> NavigatorOptions:
    """Options from a mapping (unknown keys are errors that name the close matches)."""
    if options is None:
        return NavigatorOptions()
    if isinstance(options, NavigatorOptions):
        return options
    return from_mapping(NavigatorOptions, options)


@dataclass(frozen=True)
class BuildContext:
    """What a builder gets: the method, the robot, the map (and its name as the user gave it), the options."""

    spec: MethodSpec
    robot: RobotConfig
    world: WorldMap
    map_name: str
    options: NavigatorOptions


@dataclass(frozen=True)
class MethodSpec:
    """One navigator kind in the registry."""

    name: str
    #: one line for ``--help``
    summary: str
    #: the builder
    build: Callable[[BuildContext], Navigator]
    #: the shipped policy kind it loads (sac, sac_bc, bc); None: no policy
    policy_kind: str | None
    #: the LiDAR beams it reads when that is not its policy's (navigation and the hybrid: the full 360-beam scan)
    scan_beams: int | None
    #: whether it finds the target with a detector on camera frames
    camera: bool
    #: the option fields it reads
    reads: frozenset[str]

    def beams(
        self, options: NavigatorOptions | Mapping[str, Any] | None = None, map_name: str = "", robot: str | None = None
    ) -> int:
        """The LiDAR beam count this method reads: its fixed scan, else its policy's."""
        if self.scan_beams is not None:
            return self.scan_beams
        return policy_for(self, parse_options(options), map_name, quiet=True, robot=robot).beams

    def uses_camera(self, options: NavigatorOptions | Mapping[str, Any] | None = None) -> bool:
        """Whether it needs rendered camera frames (a camera method with a detector other than ``exact``)."""
        return self.camera and parse_options(options).detector.partition(":")[0] != "exact"


def policy_for(
    spec: MethodSpec, options: NavigatorOptions, map_name: str, quiet: bool = False, robot: str | None = None
) -> NumpyPolicy:
    """The policy ``spec`` drives ``robot`` (a profile name; None: the default) with on ``map_name`` (see
    :func:`hybridnav.policy.resolve_policy`)."""
    assert spec.policy_kind is not None, spec.name
    which, fallback = resolve_policy(spec.policy_kind, options.policy, map_name, robot)
    if fallback and not quiet:
        log.info(
            "%s: map %r has no shipped policy; using the %s policy of %s (pass --policy FILE to choose)",
            spec.name,
            map_name,
            spec.policy_kind,
            which,
        )
    return load_policy(which, spec.policy_kind, robot)


def check_policy_robot(policy: NumpyPolicy, robot: RobotConfig, allow: bool = False) -> None:
    """Refuse a policy trained for another robot profile than ``robot`` (its file's ``meta["robot"]``; files from
    before profiles were all trained for the default, the TurtleBot3 Burger) unless ``allow``; warn when the
    profile's name agrees but fields a policy depends on differ."""
    trained = policy.meta.get("robot") if isinstance(policy.meta.get("robot"), Mapping) else None
    name = str(trained.get("name", DEFAULT_PROFILE)) if trained else DEFAULT_PROFILE
    if name != robot.name and not allow:
        where = f" on {policy.meta['map']}" if "map" in policy.meta else ""
        raise PolicyError(
            f"the policy was trained for robot {name!r}{where}, not {robot.name!r}: train one for it (hybridnav "
            f"train --robot {robot.name} ...) and pass --policy FILE, or pass --any-robot to drive it anyway"
        )
    diffs = robot_differences(trained, robot) if trained and "body" in trained else []
    if diffs:
        log.warning("the policy was trained for a robot that differs from this one: %s", "; ".join(diffs[:4]))


# ---------------------------------------------------------------------------------------------- builders


def _classical(ctx: BuildContext) -> Navigator:
    from hybridnav.navigation.classical import ClassicalNavigator
    from hybridnav.planning.localization import make_pose_source

    return ClassicalNavigator(ctx.world, pose_source=make_pose_source(ctx.options.pose, ctx.world), robot=ctx.robot)


def _detector(options: NavigatorOptions) -> Any:
    from hybridnav.perception.detectors import make_detector

    return make_detector(options.detector, threads=options.detector_threads)


def _policy_navigator(ctx: BuildContext, spec: MethodSpec, with_detector: bool) -> Any:
    from hybridnav.navigation.policy import ObstacleOverride, PolicyNavigator

    o = ctx.options
    override = None
    if o.avoid is not None:
        override = ObstacleOverride(
            samples=o.avoid.samples,
            threshold_m=o.avoid.threshold_m,
            v_mps=ctx.robot.body.max_v_mps,
            w_max_radps=ctx.robot.body.max_w_radps,
            body=ctx.robot.body,
        )
    policy = policy_for(spec, o, ctx.map_name, robot=ctx.robot.name)
    check_policy_robot(policy, ctx.robot, o.any_robot)
    return PolicyNavigator(
        policy,
        ctx.robot,
        slope=o.slope,
        override=override,
        detector=_detector(o) if with_detector else None,
    )


def _learned(ctx: BuildContext) -> Navigator:
    nav: Navigator = _policy_navigator(ctx, ctx.spec, with_detector=True)
    return nav


def _hybrid(ctx: BuildContext) -> Navigator:
    from hybridnav.navigation.hybrid import HybridNavigator

    # the hybrid runs the detector itself and hands its policy the column. Algorithm 1's override is off by
    # default (options.avoid turns it on): with the hybrid's own safety shield it measured no better
    return HybridNavigator(
        _policy_navigator(ctx, ctx.spec, with_detector=False),
        _classical(ctx),
        detector=_detector(ctx.options),
        config=ctx.options.hybrid,
        robot=ctx.robot,
    )


_POLICY_READS = frozenset({"policy", "slope", "avoid", "detector", "detector_threads", "any_robot"})

#: every navigator kind, by name (the order is Table 1's)
METHODS: dict[str, MethodSpec] = {
    s.name: s
    for s in (
        MethodSpec("sac", "the SAC policy from [Target, scan]", _learned, "sac", None, True, _POLICY_READS),
        MethodSpec("navigation", "A* + DWA on the map", _classical, None, 360, False, frozenset({"pose"})),
        MethodSpec("sac_bc", "SAC started from behavior cloning", _learned, "sac_bc", None, True, _POLICY_READS),
        MethodSpec("bc", "behavior cloning alone", _learned, "bc", None, True, _POLICY_READS),
        MethodSpec(
            "dagger",
            "DAgger on the memory expert, [Target, scan, memory]",
            _learned,
            "dagger",
            None,
            True,
            _POLICY_READS,
        ),
        MethodSpec(
            "dagger_robust",
            "dagger trained under a randomized latency (train --robust)",
            _learned,
            "dagger_robust",
            None,
            True,
            _POLICY_READS,
        ),
        MethodSpec(
            "learned", "the best learned policy shipped for the map", _learned, "learned", None, True, _POLICY_READS
        ),
        MethodSpec(
            "hybrid",
            "A* + DWA, the best learned policy when the target is seen near (the paper's)",
            _hybrid,
            "learned",
            360,
            True,
            _POLICY_READS | {"pose", "hybrid"},
        ),
    )
}
#: the methods that drive with a learned policy alone
POLICY_METHODS = tuple(n for n, s in METHODS.items() if s.policy_kind is not None and n != "hybrid")


def method_spec(method: str) -> MethodSpec:
    """The registry entry of ``method`` (an unknown name lists the valid ones)."""
    if method not in METHODS:
        raise ConfigError(unknown_name_message("method", method, METHODS))
    return METHODS[method]


def methods_help() -> str:
    """``name (summary)`` for every method, for command-line help."""
    return "; ".join(f"{n} ({s.summary})" for n, s in METHODS.items())


def check_options(spec: MethodSpec, options: NavigatorOptions) -> None:
    """Reject options that ``spec`` does not read but were set to something other than their default."""
    default = NavigatorOptions()
    unused = [
        f.name
        for f in fields(options)
        if f.name not in spec.reads and getattr(options, f.name) != getattr(default, f.name)
    ]
    if unused:
        raise ConfigError(
            f"method {spec.name!r} does not use the option(s) {', '.join(unused)} "
            f"(it reads: {', '.join(sorted(spec.reads))})"
        )


def robot_option(method: str, any_robot: bool) -> dict[str, Any]:
    """``{"any_robot": True}`` for a method that drives a policy when ``any_robot``, else {} (for the others it
    means nothing)."""
    return {"any_robot": True} if any_robot and "any_robot" in method_spec(method).reads else {}


def options_for(method: str, options: NavigatorOptions | Mapping[str, Any] | None) -> NavigatorOptions:
    """``options`` with the fields ``method`` does not read reset to their defaults (for running several methods
    with one set of options, as ``benchmark`` does)."""
    spec = method_spec(method)
    o = parse_options(options)
    default = NavigatorOptions()
    keep = {f.name: getattr(o if f.name in spec.reads else default, f.name) for f in fields(o)}
    return NavigatorOptions(**keep)


def build_navigator(
    method: str,
    world: WorldMap,
    robot: RobotConfig = TURTLEBOT3_BURGER,
    options: NavigatorOptions | Mapping[str, Any] | None = None,
    map_name: str | None = None,
) -> Navigator:
    """The ``method`` navigator for ``robot`` on ``world``.

    ``map_name``: the map as the user named it (a built-in name or a file), which picks the shipped policy of a
    learned method (default: ``world.name``). Errors (an unknown method or option, a missing policy) are
    :class:`~hybridnav.config.ConfigError` / :class:`~hybridnav.policy.PolicyError` with a one-line message.
    """
    spec = method_spec(method)
    opts = parse_options(options)
    check_options(spec, opts)
    return spec.build(BuildContext(spec, robot, world, map_name if map_name is not None else world.name, opts))
