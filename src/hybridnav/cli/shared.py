"""The flags several commands share, as small frozen bases the commands' specs inherit (a flag is declared once,
with one help text and its range; a command may give a shared flag another default), and the helpers that turn
them into run settings: the backend, the conditions, the live view, the JSON records.

Units: metres, seconds, radians unless a name says otherwise (``_deg``, ``_ms``).
"""

from __future__ import annotations

import contextlib
import json
import sys
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Annotated, Any, Generic, Literal, TypeVar

from hybridnav.cli.flags import arg
from hybridnav.config import NonNegative, Range
from hybridnav.extras import Need, need
from hybridnav.io import atomic_write_text

if TYPE_CHECKING:
    from hybridnav.conditions import Conditions
    from hybridnav.distributed import Backend
    from hybridnav.world.maps import WorldMap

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

    def run_conditions(self, pose: str | None = None, detector: str | None = None) -> Conditions:
        """The named set with ``--map-source`` and, where given, the pose source and the detector."""
        return self._conditions(None, None, pose, detector)

    def _conditions(
        self, target_error: float | None, latency: tuple[int, int] | None, pose: str | None, detector: str | None
    ) -> Conditions:
        from hybridnav.conditions import make_conditions, named_conditions

        source = self.map_source if self.map_source != "truth" else None
        return make_conditions(target_error, latency, named_conditions(self.conditions), pose, detector, source)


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

    def run_conditions(self, pose: str | None = None, detector: str | None = None) -> Conditions:
        """The named set with every knob that was given."""
        return self._conditions(self.target_error, self.latency, pose, detector)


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


# ------------------------------------------------------------------------------------------------ helpers

S = TypeVar("S")


def _needs_nothing(spec: Any) -> Sequence[Need]:
    return ()


@dataclass(frozen=True)
class Command(Generic[S]):
    """A command: its spec (the flags, parsed and checked), the handler that runs it (an exit status), the extras
    it needs for a spec (checked before it runs, beside those its shared flags ask for: :func:`flag_needs`), and
    what its help says after the flags."""

    spec: type[S]
    run: Callable[[S], int]
    needs: Callable[[S], Sequence[Need]] = _needs_nothing
    epilog: Callable[[], str | None] | None = None


def needing(*needs: Need) -> Callable[[Any], Sequence[Need]]:
    """A command's ``needs`` that is the same for every spec."""
    return lambda spec: needs


def _drives_by_camera(spec: object) -> bool:
    """Whether the spec's ``method`` (or one of its ``methods``) finds the target on camera frames (True where it
    names none, or one not known: that error is the run's)."""
    method = getattr(spec, "method", None)
    names = [method] if isinstance(method, str) else list(getattr(spec, "methods", None) or ())
    if not names:
        return True
    from hybridnav.navigation.factory import METHODS

    return any(METHODS[n].camera if n in METHODS else True for n in names)


def flag_needs(spec: object) -> list[Need]:
    """The extras the shared flags ask for: ``--backend ray``, the live view, an ONNX detector (``--detector
    onnx`` or the paper's conditions), a map built by exploring (``--map-source built``)."""
    out: list[Need] = []
    if isinstance(spec, BackendFlag) and spec.backend == "ray":
        out.append(need("ray"))
    if isinstance(spec, LiveView) and (spec.foxglove is not None or spec.mcap):
        out.append(need("viz"))
    detectors: list[str] = []
    if isinstance(spec, DetectorFlag) and spec.detector:
        detectors.append(spec.detector)
    elif isinstance(spec, ConditionsFlag):
        from hybridnav.conditions import named_conditions

        detectors.append(named_conditions(spec.conditions).detector or "")
    if any(d.startswith("onnx") for d in detectors) and _drives_by_camera(spec):
        out.append(need("detect", "onnxruntime"))
    if isinstance(spec, ConditionsFlag) and spec.map_source == "built":
        out.append(need("slam", "gtsam"))
    return out


def backend_of(spec: object) -> Backend:
    """The command's ``--backend``, ``--ray-address`` and ``--lockstep`` (local, one at a time where it has none)."""
    from hybridnav.distributed import Backend

    return Backend(
        spec.backend if isinstance(spec, BackendFlag) else "local",
        spec.ray_address if isinstance(spec, RayAddress) else None,
        lockstep=spec.lockstep if isinstance(spec, LockstepFlag) else 1,
    )


def with_backend(spec: object, run: Callable[[], int]) -> int:
    """Run a command with its ``--backend``: Ray is started (or joined) once for the whole command."""
    from hybridnav.distributed import import_ray, ray_init
    from hybridnav.procs import terminate_as_interrupt

    backend = backend_of(spec)
    if backend.name != "ray":
        return run()
    started = ray_init(backend.address, spec.workers if isinstance(spec, Workers) else None)
    try:
        with terminate_as_interrupt():  # ray.init put its own SIGTERM handler in place of the command line's
            return run()
    finally:
        if started:
            import_ray().shutdown()


def foxglove_view(spec: LiveView, world: WorldMap, robot: str | None) -> Any:
    """A live Foxglove view (``--foxglove [PORT]``, ``--foxglove-host``) and/or MCAP file (``--mcap``) of ``world``
    with ``robot``'s body (a profile name; None: the TurtleBot3 Burger), or None when neither is asked for."""
    if spec.foxglove is None and not spec.mcap:
        return None
    try:
        from hybridnav.viz.foxglove import FoxgloveView
    except ImportError as e:
        raise ValueError(f"--foxglove / --mcap need foxglove-sdk: pip install 'hybridnav[viz]' ({e})") from e
    from hybridnav.robot import TURTLEBOT3_BURGER, robot_profile

    body = robot_profile(robot) if robot else TURTLEBOT3_BURGER
    view = FoxgloveView(
        world,
        serve=spec.foxglove is not None,
        host=spec.foxglove_host,
        port=spec.foxglove or 0,
        mcap=spec.mcap,
        robot_radius_m=body.radius_m,
        footprint=body.body.polygon,
    )
    if view.port is not None:
        print(
            f"Foxglove: open ws://{spec.foxglove_host}:{view.port} (layout: docs/foxglove_layout.json)", file=sys.stderr
        )
    return view


@contextlib.contextmanager
def live_view(spec: LiveView, world: WorldMap, robot: str | None) -> Iterator[Any]:
    """:func:`foxglove_view` for the length of a ``with`` block, closed however the block ends."""
    view = foxglove_view(spec, world, robot)
    try:
        yield view
    finally:
        if view is not None:
            view.close()


def emit(recs: list[dict[str, Any]], to_stdout: bool, out: str | None) -> int:
    """Print the records as JSON (``to_stdout``), write them to ``out`` (when given)."""
    if to_stdout:
        print(json.dumps(recs, indent=1))
    if out:
        atomic_write_text(out, json.dumps(recs, indent=1))
    return 0
