"""What an evaluation run is, resolved once: :class:`RunSpec`.

Every setting of a run has one place where it is decided, :meth:`RunSpec.create`, with one order of precedence:

- the pose source and the detector: the ones given (``pose=``, ``detector=``), else the conditions', else the
  options', else the method's default; a method that does not read one refuses it (``--pose`` for a policy that
  drives from its sensors is a mistake, not a no-op), and options that name another one than ``pose=`` are an
  error;
- the env (:mod:`hybridnav.envs.config`'s steps): the map's, the robot profile, what the method needs (its LiDAR
  beams, camera frames for a detector), the conditions' acceleration limits (``paper`` applies the TurtleBot3's to
  every robot), ``max_steps``, then the env settings given (a mapping, merged at every depth; not the map).

The runner (:func:`hybridnav.eval.runner.evaluate`), the benchmark and the experiments take the spec as it is.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from hybridnav.conditions import IDEAL, Conditions
from hybridnav.config import ConfigError, to_dict
from hybridnav.distributed import Backend
from hybridnav.navigation.factory import NavigatorOptions, method_spec, parse_options
from hybridnav.sim.config import EnvConfig


@dataclass(frozen=True)
class RunSpec:
    """One evaluation: ``episodes`` seeded episodes (episode i resets with ``seed + i``) of ``method`` on ``map``.
    Build it with :meth:`create`; its fields are the resolved settings."""

    method: str
    map: str
    episodes: int
    seed: int
    #: the method's options, pose source and detector resolved
    options: NavigatorOptions
    #: the conditions, recording the pose source and detector used
    conditions: Conditions
    #: the robot profile (name or file); None: the map's robot
    robot: str | None
    #: the run's env, every setting resolved (``NavEnv(config=env)``)
    env: EnvConfig = field(default_factory=EnvConfig)
    backend: Backend = field(default_factory=Backend)
    #: processes (None: all cores, at most 8)
    workers: int | None = None
    #: the first this many episodes keep their trajectories (for the plots)
    keep_trajectories: int = 9

    @classmethod
    def create(
        cls,
        method: str,
        map: str,
        episodes: int = 50,
        seed: int = 0,
        *,
        robot: str | None = None,
        options: NavigatorOptions | Mapping[str, Any] | None = None,
        pose: str | None = None,
        detector: str | None = None,
        any_robot: bool = False,
        conditions: Conditions = IDEAL,
        max_steps: int | None = None,
        env: Mapping[str, Any] | None = None,
        backend: Backend | None = None,
        workers: int | None = None,
        keep_trajectories: int = 9,
    ) -> RunSpec:
        """Resolve a run (see the module docstring for the precedence); a :class:`ConfigError` names the setting
        that is wrong or the two that disagree; a built map is built by the caller first (it takes an
        exploration)."""
        if episodes < 1:
            raise ConfigError(f"episodes must be >= 1, got {episodes}")
        if workers is not None and workers < 1:
            raise ConfigError(f"workers must be >= 1, got {workers}")
        if max_steps is not None and max_steps < 1:
            raise ConfigError(f"max_steps must be >= 1, got {max_steps}")
        spec = method_spec(method)
        opts, conditions = _resolve_options(method, spec, options, pose, detector, any_robot, conditions)
        if conditions.map_source == "built" and conditions.map_dir is None:
            raise ConfigError(
                f"conditions {conditions.name!r} ask for a built map of {map!r} but name no folder: build it first "
                f"(hybridnav.explore.cache.with_built_map, or `hybridnav explore --map {map} --out DIR` and "
                "--map-source built:DIR)"
            )
        run_env = _run_env(spec, opts, map, robot, conditions, max_steps, env)
        return cls(
            method=method,
            map=map,
            episodes=episodes,
            seed=seed,
            options=opts,
            conditions=conditions,
            robot=robot,
            env=run_env,
            backend=backend or Backend(),
            workers=workers,
            keep_trajectories=keep_trajectories,
        )


def _resolve_options(
    method: str, spec: Any, options: NavigatorOptions | Mapping[str, Any] | None, pose: str | None,
    detector: str | None, any_robot: bool, conditions: Conditions,
) -> tuple[NavigatorOptions, Conditions]:  # fmt: skip
    """The method's options with the pose source and the detector chosen (see the module docstring), and the
    conditions recording them where they name one."""
    opts = parse_options(options)
    given = to_dict(opts) if options is not None else {}
    for name, value, what in (
        ("pose", pose, "does not use a pose estimate (it drives from the sensors)"),
        ("detector", detector, "does not look for the target with a camera"),
    ):
        if value is None:
            continue
        if name not in spec.reads:
            raise ConfigError(f"--{name}: method {method!r} {what}")
        if name in given and given[name] != getattr(NavigatorOptions(), name) and given[name] != value:
            raise ConfigError(f"the {name} {value!r} and the options' {name} {given[name]!r} disagree; give one")
    if any_robot and "any_robot" not in spec.reads:
        raise ConfigError(f"--any-robot: method {method!r} drives no policy")
    if any_robot:
        opts = replace(opts, any_robot=True)
    chosen_pose = pose or conditions.pose
    if chosen_pose is not None and "pose" in spec.reads:
        opts = replace(opts, pose=chosen_pose)
    chosen_detector = detector or conditions.detector
    if chosen_detector is not None and "detector" in spec.reads:
        opts = replace(opts, detector=chosen_detector)
    if conditions.pose is not None and "pose" in spec.reads:
        conditions = replace(conditions, pose=opts.pose)
    if conditions.detector is not None and "detector" in spec.reads:
        conditions = replace(conditions, detector=opts.detector)
    return opts, conditions


def _run_env(
    spec: Any, opts: NavigatorOptions, map: str, robot: str | None, conditions: Conditions, max_steps: int | None,
    env: Mapping[str, Any] | None,
) -> EnvConfig:  # fmt: skip
    """The run's env, in the module docstring's order: the map's, the robot profile, what the method needs (its
    beams, camera frames for a detector), the conditions, ``max_steps``, then the settings ``env`` gives."""
    from hybridnav.envs.config import (
        map_env_config,
        with_acceleration,
        with_beams,
        with_max_steps,
        with_profile,
        with_settings,
    )

    out = with_profile(map_env_config(map), robot)
    robot_name = out.robot.name if robot else None  # its shipped policies' prefix
    out = with_beams(out, spec.beams(opts, map, robot_name))
    if spec.uses_camera(opts):
        out = replace(out, frames=True)  # the detector reads the rendered camera frames
    out = with_max_steps(with_acceleration(out, conditions.acceleration), max_steps)
    return with_settings(out, env, "the run's env settings")
