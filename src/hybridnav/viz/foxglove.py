"""A live view in the Foxglove app (``foxglove-sdk``): a WebSocket server on 127.0.0.1 (unless told otherwise) and,
optionally, the same channels written to an MCAP file.

Channels (map frame ``map``, robot frame ``base_link``; SI units):

- ``/map`` (foxglove.Grid): the static occupancy grid, once, and again to each new client
- ``/tf`` (FrameTransforms): ``map -> base_link``, the robot's pose
- ``/scan`` (LaserScan, ``base_link``)
- ``/camera`` (RawImage, rgb8)
- ``/scene`` (SceneUpdate): the robot's footprint, the target, the moving obstacles, the global path and the
  arc of the command being driven (DWA's rollout model: constant v, w over ``arc_s``)
- ``/mode`` (Log): what the navigator is doing, when it changes

``docs/foxglove_layout.json`` opens these panels in one step (Foxglove: Layouts -> Import from file).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hybridnav.geometry import transform
from hybridnav.world.maps import WorldMap

#: colours (RGBA 0..1)
ROBOT = (0.12, 0.47, 0.71, 0.9)
TARGET = (0.85, 0.15, 0.15, 0.95)
OBSTACLE = (0.5, 0.5, 0.5, 0.9)
PATH = (0.17, 0.63, 0.17, 1.0)
ARC = (1.0, 0.5, 0.05, 1.0)


def arc_points(x: float, y: float, theta: float, v: float, w: float, arc_s: float = 1.5, n: int = 16) -> np.ndarray:
    """The arc of (v, w) from (x, y, theta) over ``arc_s`` seconds, as DWA rolls a sample out: (n + 1, 2) metres."""
    t = np.linspace(0.0, arc_s, n + 1)
    if abs(w) < 1e-6:
        return np.stack([x + v * t * math.cos(theta), y + v * t * math.sin(theta)], axis=1)
    r = v / w
    th = theta + w * t
    return np.stack([x + r * (np.sin(th) - math.sin(theta)), y - r * (np.cos(th) - math.cos(theta))], axis=1)


class FoxgloveView:
    """Publish a world and, step by step, a robot in it. ``port`` 0 picks a free port (``self.port`` says which);
    ``mcap``: also write every message to this MCAP file."""

    def __init__(
        self,
        world: WorldMap,
        *,
        serve: bool = True,
        host: str = "127.0.0.1",
        port: int = 8765,
        mcap: str | None = None,
        robot_radius_m: float = 0.105,
        footprint: np.ndarray | None = None,
    ) -> None:
        """``footprint``: the robot's polygon (n, 2, robot frame, m), drawn as its outline; None: a disc of
        ``robot_radius_m``."""
        import foxglove
        import foxglove.channels as C

        self.ctx = foxglove.Context()
        self.server = foxglove.start_server(name="hybridnav", host=host, port=port, context=self.ctx) if serve else None
        self.port = self.server.port if self.server is not None else None
        self.mcap = foxglove.open_mcap(mcap, allow_overwrite=True, context=self.ctx) if mcap else None
        self.world = world
        self.radius = robot_radius_m
        self.footprint = None if footprint is None or len(footprint) == 0 else np.asarray(footprint, dtype=float)
        self.ch: dict[str, Any] = {
            "map": C.GridChannel("/map", context=self.ctx),
            "tf": C.FrameTransformsChannel("/tf", context=self.ctx),
            "scan": C.LaserScanChannel("/scan", context=self.ctx),
            "camera": C.RawImageChannel("/camera", context=self.ctx),
            "scene": C.SceneUpdateChannel("/scene", context=self.ctx),
            "mode": C.LogChannel("/mode", context=self.ctx),
        }
        self._mode = ""
        self._grid = self._grid_message()
        self.publish_map(0.0)

    # ---- messages
    @staticmethod
    def _ts(t_s: float) -> Any:
        from foxglove.messages import Timestamp

        ns = max(0, round(t_s * 1e9))
        return Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)

    @staticmethod
    def _pose(x: float, y: float, yaw: float = 0.0, z: float = 0.0) -> Any:
        from foxglove.messages import Pose, Quaternion, Vector3

        return Pose(position=Vector3(x=x, y=y, z=z), orientation=Quaternion(z=math.sin(yaw / 2), w=math.cos(yaw / 2)))

    @staticmethod
    def _color(c: tuple[float, float, float, float]) -> Any:
        from foxglove.messages import Color

        return Color(r=c[0], g=c[1], b=c[2], a=c[3])

    def _grid_message(self) -> Any:
        from foxglove.messages import Grid, PackedElementField, PackedElementFieldNumericType, Vector2

        from hybridnav.planning.costmap import Costmap, CostmapConfig

        cm = Costmap.from_world(self.world, CostmapConfig(inflation_radius_m=0.0, inscribed_radius_m=0.0))
        _, w = cm.shape
        occ = np.where(cm.static_lethal, 100, 0).astype(np.uint8)
        return Grid(
            frame_id="map",
            pose=self._pose(float(cm.origin[0]), float(cm.origin[1])),
            column_count=int(w),
            cell_size=Vector2(x=cm.resolution, y=cm.resolution),
            row_stride=int(w),
            cell_stride=1,
            fields=[PackedElementField(name="occupancy", offset=0, type=PackedElementFieldNumericType.Uint8)],
            data=occ.tobytes(),
        )

    def set_world(self, world: WorldMap, t_s: float = 0.0) -> None:
        """Show another world (the next map of a demo)."""
        self.world = world
        self._grid = self._grid_message()
        self.publish_map(t_s)

    def publish_map(self, t_s: float) -> None:
        self.ch["map"].log(self._grid, log_time=self._ns(t_s))

    @staticmethod
    def _ns(t_s: float) -> int:
        return max(0, round(t_s * 1e9))

    def step(
        self,
        t_s: float,
        pose: tuple[float, float, float],
        ranges: np.ndarray | list[float] | None = None,
        angles: np.ndarray | None = None,
        frame: np.ndarray | None = None,
        target: tuple[float, float] | None = None,
        moving: np.ndarray | None = None,
        path: np.ndarray | None = None,
        command: tuple[float, float] | None = None,
        mode: str | None = None,
    ) -> None:
        """One step: ``pose`` (x, y m, theta rad, map frame), the scan (m, at ``angles`` rad, robot frame), the
        camera frame, the target (m), moving obstacles (K, 3: x, y, radius m), the global path (P, 2), the command
        (v m/s, w rad/s) and the mode."""
        from foxglove.messages import (
            FrameTransform,
            FrameTransforms,
            LaserScan,
            Log,
            LogLevel,
            Quaternion,
            RawImage,
            SceneUpdate,
            Vector3,
        )

        ts, ns = self._ts(t_s), self._ns(t_s)
        x, y, th = (float(v) for v in pose)
        q = Quaternion(z=math.sin(th / 2), w=math.cos(th / 2))
        tf = FrameTransform(timestamp=ts, parent_frame_id="map", child_frame_id="base_link",
                            translation=Vector3(x=x, y=y, z=0.0), rotation=q)  # fmt: skip
        self.ch["tf"].log(FrameTransforms(transforms=[tf]), log_time=ns)
        if ranges is not None and angles is not None and len(angles) > 1:
            r = [float(v) if math.isfinite(v) else 0.0 for v in ranges]
            self.ch["scan"].log(
                LaserScan(timestamp=ts, frame_id="base_link", pose=self._pose(0.0, 0.0), start_angle=float(angles[0]),
                          end_angle=float(angles[-1]), ranges=r, intensities=[]),
                log_time=ns,
            )  # fmt: skip
        if frame is not None:
            f = np.ascontiguousarray(frame, dtype=np.uint8)
            self.ch["camera"].log(
                RawImage(timestamp=ts, frame_id="camera", width=int(f.shape[1]), height=int(f.shape[0]),
                         encoding="rgb8", step=int(f.shape[1]) * 3, data=f.tobytes()),
                log_time=ns,
            )  # fmt: skip

        def disc(name: str, cx: float, cy: float, radius: float, color: Any, height: float = 0.2) -> Any:
            return self._disc(ts, name, cx, cy, radius, color, height)

        def line(name: str, pts: np.ndarray, color: Any) -> Any:
            return self._line(ts, name, pts, color)

        if self.footprint is None:
            entities = [disc("robot", x, y, self.radius, ROBOT, 0.15)]
        else:
            ring = transform(self.footprint, np.array([x, y, th]))
            entities = [line("robot", np.vstack([ring, ring[:1]]), ROBOT)]
        if target is not None:
            entities.append(disc("target", float(target[0]), float(target[1]), 0.1, TARGET, 0.3))
        for k, ob in enumerate(moving if moving is not None else []):
            entities.append(disc(f"moving_{k}", float(ob[0]), float(ob[1]), float(ob[2]), OBSTACLE, 0.25))
        if path is not None and len(path) > 1:
            entities.append(line("path", np.asarray(path), PATH))
        if command is not None:
            entities.append(line("arc", arc_points(x, y, th, float(command[0]), float(command[1])), ARC))
        self.ch["scene"].log(SceneUpdate(deletions=[], entities=entities), log_time=ns)
        if mode is not None and mode != self._mode:
            self._mode = mode
            self.ch["mode"].log(Log(timestamp=ts, level=LogLevel.Info, message=mode, name="navigator"), log_time=ns)

    def _disc(self, ts: Any, name: str, cx: float, cy: float, radius: float, color: Any, height: float) -> Any:
        """A cylinder of ``radius`` and ``height`` (m) standing at (cx, cy) in the map frame."""
        from foxglove.messages import CylinderPrimitive, SceneEntity, Vector3

        cyl = CylinderPrimitive(pose=self._pose(cx, cy, 0.0, height / 2), size=Vector3(x=2 * radius, y=2 * radius,
                                z=height), bottom_scale=1.0, top_scale=1.0, color=self._color(color))  # fmt: skip
        return SceneEntity(timestamp=ts, frame_id="map", id=name, cylinders=[cyl])

    def _line(self, ts: Any, name: str, pts: np.ndarray, color: Any) -> Any:
        """A line strip through ``pts`` (n, 2; map frame, m)."""
        from foxglove.messages import LinePrimitive, LinePrimitiveLineType, Point3, SceneEntity

        lp = LinePrimitive(type=LinePrimitiveLineType.LineStrip, pose=self._pose(0.0, 0.0), thickness=0.03,
                           scale_invariant=False, points=[Point3(x=float(a), y=float(b), z=0.02) for a, b in pts],
                           color=self._color(color))  # fmt: skip
        return SceneEntity(timestamp=ts, frame_id="map", id=name, lines=[lp])

    def close(self) -> None:
        if self.mcap is not None:
            self.mcap.close()
            self.mcap = None
        if self.server is not None:
            self.server.stop()
            self.server = None


def global_path(nav: Any) -> np.ndarray | None:
    """A navigator's current global path (P, 2), map frame: the map-based half's, if it has one."""
    inner = getattr(nav, "classical", nav)
    path = getattr(inner, "path", None)
    return None if path is None else np.asarray(path)


def moving_obstacles(env: Any) -> np.ndarray:
    """The moving cylinders of env 0 of a simulator: (K, 3) x, y, radius (m)."""
    return np.asarray(env.sim.dcircles[0][:, :3])


def episode_hook(view: FoxgloveView) -> Any:
    """An ``on_step(env, nav, info, step)`` for :func:`hybridnav.eval.runner.run_episode`: each step to ``view``."""

    def on_step(env: Any, nav: Any, info: dict[str, Any], st: Any) -> None:
        view.step(
            float(info["time_s"]),
            tuple(float(v) for v in info["pose"]),  # type: ignore[arg-type]
            ranges=env.sim.scans[0],
            angles=env.sim.angles,
            frame=info.get("frame"),
            target=(float(info["goal"][0]), float(info["goal"][1])),
            moving=moving_obstacles(env),
            path=global_path(nav),
            command=(float(st.command.v), float(st.command.w)),
            mode=st.mode,
        )

    return on_step
