"""The batched simulation engine: N independent robots, each in its own copy of one world.

:class:`BatchSim` owns the state arrays (batch-first: poses (N, 3) as [x, y, theta] in the map frame, m/rad)
and calls the compiled kernels in :mod:`hybridnav.sim.batch`. The Gymnasium environments wrap it; the ROS
bridge and the planners can drive it directly.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from hybridnav.config import ConfigError
from hybridnav.errors import HybridnavError
from hybridnav.geometry import wrap_angle
from hybridnav.sim import batch as B
from hybridnav.sim import clearance as C
from hybridnav.sim import frames as F
from hybridnav.sim.arrays import EnvState, Outcome, Sensed
from hybridnav.sim.config import REWARD_SCHEMES, EnvConfig, RewardConfig
from hybridnav.sim.scene import PALETTE, Scene, build_scene
from hybridnav.world.maps import WorldMap
from hybridnav.world.registry import load_map

#: below this many envs the serial kernels beat the thread pool
PARALLEL_MIN_ENVS = 32


class ActionError(HybridnavError, ValueError):
    """An action the simulator cannot apply (wrong shape, NaN or inf): nothing moves."""


class SpawnError(HybridnavError, RuntimeError):
    """No collision-free start and target could be drawn (the map is too cluttered for the robot)."""


def lidar_angles(beams: int, fov_deg: float) -> np.ndarray:
    """Beam angles (rad) in the robot frame: full circle from 0 counter-clockwise, else -fov/2..fov/2."""
    if fov_deg >= 360.0:
        return np.arange(beams, dtype=np.float64) * (2.0 * math.pi / beams)
    half = math.radians(fov_deg) / 2.0
    if beams == 1:
        return np.zeros(1)
    return np.linspace(-half, half, beams, dtype=np.float64)


def camera_focal_px(width: int, hfov_deg: float) -> float:
    """Pinhole focal length (px) for an image ``width`` px wide with horizontal field of view ``hfov_deg``."""
    return (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)


def default_step_limit(config: EnvConfig, world: WorldMap) -> int:
    """``task.max_steps`` if set; otherwise the rule of :meth:`~hybridnav.sim.config.TaskConfig.step_limit` with
    the map's bounding-box half-perimeter as the path length (what a batch simulator without a planner can know;
    the envs replace it with each episode's shortest path)."""
    if config.task.max_steps is not None:
        return config.task.max_steps
    x0, y0, x1, y1 = world.bounds
    return config.task.step_limit((x1 - x0) + (y1 - y0), config.robot.max_v_mps, config.dt_s)


def kernel_params(
    config: EnvConfig, scene: Scene, focal_px: float, bounds: tuple[float, float, float, float]
) -> np.ndarray:
    """The kernels' float64 parameter vector (indexed by :mod:`hybridnav.sim.batch`'s ``P_*``) of ``config``, the
    built ``scene``, the camera's focal length (px) and the world's bounds (m, map frame)."""
    body = config.robot
    cam = config.camera
    x0, y0, x1, y1 = bounds
    params = np.zeros(B.P_SIZE)
    params[B.P_DT] = config.dt_s
    params[B.P_RADIUS] = body.circumscribed_radius_m
    params[B.P_RIN] = body.inscribed_radius_m
    params[B.P_LIDAR_X] = config.lidar.mount_x_m
    params[B.P_LIDAR_Y] = config.lidar.mount_y_m
    params[B.P_CAM_X] = cam.mount_x_m
    params[B.P_VMIN] = config.robot.min_v_mps
    params[B.P_VMAX] = config.robot.max_v_mps
    params[B.P_WMAX] = config.robot.max_w_radps
    params[B.P_ACC_V] = config.robot.acc_lim_v_mps2
    params[B.P_ACC_W] = config.robot.acc_lim_w_radps2
    params[B.P_MIN_R] = config.lidar.min_range_m
    params[B.P_MAX_R] = config.lidar.max_range_m
    params[B.P_NOISE] = config.lidar.noise_std_m
    params[B.P_DROPOUT] = config.lidar.dropout_prob
    params[B.P_NO_RETURN] = math.inf if config.lidar.no_return == "inf" else 0.0
    params[B.P_CAM_F] = focal_px
    params[B.P_CAM_H] = cam.height_m
    params[B.P_CAM_W] = cam.width
    params[B.P_CAM_HPX] = cam.height
    params[B.P_WALL_H] = cam.wall_height_m
    params[B.P_REACH] = config.task.reach_radius_m
    params[B.P_ABSENT] = config.observation.target_absent_value
    params[B.P_OBS_FLAG] = float(config.observation.target_flag)
    params[B.P_OBS_GOAL] = float(config.observation.goal)
    params[B.P_OBS_LAST] = float(config.observation.last_action)
    params[B.P_DIAG] = math.hypot(x1 - x0, y1 - y0)
    params[B.P_SPAWN_MARGIN] = config.task.spawn_margin_m
    params[B.P_MIN_GOAL] = config.task.min_goal_distance_m
    params[B.P_MAX_GOAL] = min(config.task.max_goal_distance_m, 1e12)
    params[B.P_TARGET_NEED] = scene.t_footprint_r + config.task.spawn_margin_m
    return params


class BatchSim:
    """N robots in N copies of ``config.map``; see the module docstring for frames and units."""

    def __init__(self, num_envs: int, config: EnvConfig, world: WorldMap | None = None) -> None:
        if num_envs < 1:
            raise ConfigError(f"num_envs must be >= 1, got {num_envs}")
        self.num_envs = num_envs
        self.config = config
        world = world if world is not None else load_map(config.map)
        if config.obstacle_motion == "wander":
            world = world.with_wandering_obstacles()
        self.world = world
        body = config.robot
        #: the footprint polygon (n, 2), robot frame (m); (0, 2) for a circle
        self.footprint = np.ascontiguousarray(body.polygon)
        # spawning keeps the circumscribed radius clear, so a polygon is free at any heading
        r_spawn = body.circumscribed_radius_m
        self.scene: Scene = build_scene(
            world, r_spawn, config.target, config.task.spawn_margin_m, config.lidar.height_m
        )
        if self.scene.spawn_cells.shape[0] == 0:
            raise SpawnError(
                f"map {world.name!r} has no free space where robot {body.name!r} (circumscribed radius "
                f"{r_spawn:.3f} m) fits with {config.task.spawn_margin_m} m margin; use a smaller robot or check "
                "the map"
            )
        self.reward_config = config.reward or REWARD_SCHEMES[world.reward_scheme]
        n = num_envs
        k = config.lidar.beams
        self.angles = lidar_angles(k, config.lidar.fov_deg)
        self.beam_cs = np.ascontiguousarray(np.stack([np.cos(self.angles), np.sin(self.angles)]))
        self.obs_dim = (
            1
            + k
            + int(config.observation.target_flag)
            + 2 * int(config.observation.goal)
            + 2 * int(config.observation.last_action)
        )
        cam = config.camera
        self.focal_px = camera_focal_px(cam.width, cam.hfov_deg)
        self.params = kernel_params(config, self.scene, self.focal_px, world.bounds)
        self.weights = reward_weights(self.reward_config)
        sc = self.scene
        self.static, self.moving, self.target_shape = sc.static(), sc.moving(), sc.target()
        # the per-step kernels take the bundles as plain tuples (numba receives those from Python fastest)
        self._s, self._m, self._t = tuple(self.static), tuple(self.moving), tuple(self.target_shape)
        km = sc.m_kind.shape[0]
        # state
        self.poses = np.zeros((n, 3))
        self.vels = np.zeros((n, 2))
        self.times = np.zeros(n)
        self.steps = np.zeros(n, dtype=np.int64)
        self.episodes = np.zeros(n, dtype=np.int64)
        self.keys = np.zeros(n, dtype=np.uint64)
        self.obst = np.zeros((n, km, 3))
        self.dboxes = np.zeros((n, sc.n_dbox, 7))
        self.dcircles = np.zeros((n, sc.n_dcircle, 4))
        self.tgt = np.zeros((n, 4))
        self.tgt[:, 2] = 1.0
        #: each env's step limit this episode: task.max_steps, or what the env sets from the episode's shortest
        #: path (:meth:`set_limits`); until then the map-size rule of :func:`default_step_limit`
        self.limits = np.full(n, default_step_limit(config, world), dtype=np.int64)
        # outputs
        self.scans = np.zeros((n, k))
        self.obs = np.zeros((n, self.obs_dim), dtype=np.float32)
        self.tbox = np.full((n, 4), -1, dtype=np.int64)
        self.min_range = np.zeros(n)
        self.reward = np.zeros(n)
        self.terms = np.zeros((n, len(B.TERM_NAMES)))
        self.terminated = np.zeros(n, dtype=np.bool_)
        self.truncated = np.zeros(n, dtype=np.bool_)
        self.success = np.zeros(n, dtype=np.bool_)
        self.collision = np.zeros(n, dtype=np.bool_)
        self._ok = np.ones(n, dtype=np.bool_)
        self.frames: np.ndarray | None = None
        if config.frames:
            self.frames = np.zeros((n, cam.height, cam.width, 3), dtype=np.uint8)
        #: step the robots on numba's threads (from PARALLEL_MIN_ENVS robots on); False: on the calling thread
        self.parallel = n >= PARALLEL_MIN_ENVS
        self._all = np.arange(n, dtype=np.int64)
        self._bundle()

    # ------------------------------------------------------------------------------------------ kernel bundles

    def _bundle(self) -> None:
        """The kernels' argument bundles (:mod:`hybridnav.sim.arrays`): the state, the sensed and the outcome
        arrays. They hold the very array objects, which are updated in place and never rebound."""
        self.state = EnvState(*(getattr(self, name) for name in EnvState._fields))
        self.sensed = Sensed(*(getattr(self, name) for name in Sensed._fields))
        self.outcome = Outcome(*(getattr(self, name) for name in Outcome._fields))
        self._x, self._y, self._r = tuple(self.state), tuple(self.sensed), tuple(self.outcome)

    # ------------------------------------------------------------------------------------------ episodes

    def reset_envs(self, mask: np.ndarray) -> None:
        """Start the next episode (``episodes[i]`` as set by the caller) of every env where ``mask``."""
        self._ok[:] = True
        B.reset_batch(
            mask,
            self.params,
            self.beam_cs,
            self._x,
            self._y,
            self.scene.spawn_cells,
            self.scene.spawn_res,
            self._s,
            self._m,
            self._t,
            self._ok,
        )
        if not self._ok[mask].all():
            bad = int(np.flatnonzero(mask & ~self._ok)[0])
            raise SpawnError(
                f"env {bad}: no collision-free start and target found on map {self.world.name!r} after 2000 draws "
                "each; lower task.min_goal_distance_m or the robot radius"
            )
        self.terminated[mask] = False
        self.truncated[mask] = False
        self.success[mask] = False
        self.collision[mask] = False
        self.terms[mask] = 0.0
        self.reward[mask] = 0.0
        if self.frames is not None:
            self.refresh_frames(np.flatnonzero(mask))

    def set_limits(self, idx: np.ndarray, steps: np.ndarray) -> None:
        """Set the step limit of the current episode of envs ``idx`` (each >= 1)."""
        self.limits[idx] = np.maximum(1, np.asarray(steps, dtype=np.int64))

    def place(self, i: int, start: tuple[float, float, float] | None, goal: tuple[float, float] | None) -> None:
        """Put env ``i``'s robot at ``start`` [x, y, theta] and/or its target at ``goal`` [x, y] (map frame, m)
        and recompute its observation; a position inside (or touching) an obstacle is a ``ValueError``."""
        if start is not None:
            x, y, th = (float(v) for v in start)
            if not all(math.isfinite(v) for v in (x, y, th)):
                raise ValueError(f"start {start} must be finite")
            gap = self.body_gap(i, x, y, th)
            if C.body_hits(gap, self.footprint):
                raise ValueError(
                    f"start ({x:.3f}, {y:.3f}, {th:.3f}) puts robot {self.config.robot.name!r} inside or touching "
                    f"an obstacle on map {self.world.name!r} (gap {gap:.3f} m)"
                )
            self.poses[i] = (x, y, wrap_angle(th))
        if goal is not None:
            gx, gy = (float(v) for v in goal)
            need = self.scene.t_footprint_r
            c = C.clearance(gx, gy, need, self.static, self.dboxes[i], self.dcircles[i])
            if not (math.isfinite(gx) and math.isfinite(gy)) or c < need:
                raise ValueError(
                    f"goal ({gx:.3f}, {gy:.3f}) is not free on map {self.world.name!r}: the target needs "
                    f"{need:.3f} m of clearance, it has {c:.3f} m"
                )
            self.tgt[i] = (gx, gy, 1.0, 0.0)
        B.observe_one(i, self.params, self.beam_cs, self.state, self.sensed, self.static, self.target_shape)
        if self.frames is not None:
            self.refresh_frames(np.array([i], dtype=np.int64))

    def static_clearance(self, x: float, y: float, horizon_m: float) -> float:
        """The distance (m) from the point (x, y) (map frame) to the static scene, searched to ``horizon_m`` (the
        moving obstacles and the target are not counted)."""
        none = np.zeros((0, self.dboxes.shape[2])), np.zeros((0, self.dcircles.shape[2]))
        return float(C.clearance(x, y, horizon_m, self.static, *none))

    def body_gap(self, i: int, x: float, y: float, theta: float, horizon_m: float = 0.0) -> float:
        """The gap (m) between env ``i``'s robot body posed at [x, y, theta] (map frame) and the nearest solid
        now, searched to ``horizon_m`` (see :func:`hybridnav.sim.clearance.body_gap`)."""
        V = np.empty((self.footprint.shape[0], 2))
        r = self.params[B.P_RADIUS]
        return float(
            C.body_gap(x, y, theta, r, self.footprint, V, horizon_m, self.static, self.dboxes[i], self.dcircles[i])
        )

    # ------------------------------------------------------------------------------------------ stepping

    def step(self, actions: np.ndarray) -> None:
        """Advance every env by one control period with normalized actions (N, 2) in [-1, 1] (Eq. 1)."""
        act = np.asarray(actions, dtype=np.float64)
        if act.shape != (self.num_envs, 2):
            raise ActionError(f"actions must have shape ({self.num_envs}, 2), got {act.shape}")
        if not np.isfinite(act).all():
            bad = np.argwhere(~np.isfinite(act))[0]
            raise ActionError(
                f"action of env {bad[0]} is not finite ({act[bad[0]].tolist()}); actions are (v, w) in [-1, 1]"
            )
        fn = B.step_batch if self.parallel else B.step_batch_serial
        fn(
            act,
            self.params,
            self.weights,
            self.beam_cs,
            self._x,
            self._y,
            self._r,
            self._s,
            self._m,
            self._t,
            self.footprint,
        )
        if self.frames is not None:
            self.refresh_frames(self._all)

    def refresh_frames(self, idx: np.ndarray) -> None:
        """Render the camera frames of envs ``idx`` and take Target from binarizing them (paper's sim detector)."""
        assert self.frames is not None
        idx = np.ascontiguousarray(idx, dtype=np.int64)
        if idx.size == 0:
            return
        F.render_batch(
            idx,
            self.params,
            self.poses,
            self.dboxes,
            self.dcircles,
            self.tgt,
            self._s,
            self._t,
            PALETTE,
            self.frames,
        )
        cols = np.zeros((idx.size, 2), dtype=np.int64)
        F.binarize_columns(self.frames, idx, 50.0, 2.0, cols)
        w = self.config.camera.width
        seen = cols[:, 0] >= 0
        centre = (cols[:, 1] - cols[:, 0]) / 2.0 + cols[:, 0]
        self.obs[idx, 0] = np.where(seen, 2.0 * centre / (w - 1) - 1.0, self.config.observation.target_absent_value)
        if self.config.observation.target_flag:
            self.obs[idx, 1 + self.config.lidar.beams] = seen.astype(np.float32)

    def render_camera(self, i: int) -> np.ndarray:
        """The camera frame (H, W, 3) uint8 of env ``i`` now (rendered on demand when frames are off)."""
        if self.frames is not None:
            return np.array(self.frames[i])
        cam = self.config.camera
        out = np.zeros((1, cam.height, cam.width, 3), dtype=np.uint8)
        F.render_batch(
            np.array([i], dtype=np.int64),
            self.params,
            self.poses[i : i + 1],
            self.dboxes[i : i + 1],
            self.dcircles[i : i + 1],
            self.tgt[i : i + 1],
            self._s,
            self._t,
            PALETTE,
            out,
        )
        frame: np.ndarray = out[0]
        return frame

    # ------------------------------------------------------------------------------------------ queries

    def goal_distance(self) -> np.ndarray:
        """Distance (m) from each robot centre to its target centre."""
        return np.asarray(np.hypot(self.tgt[:, 0] - self.poses[:, 0], self.tgt[:, 1] - self.poses[:, 1]))

    def info_arrays(self) -> dict[str, Any]:
        """Per-env diagnostics (copies): reward terms, pose, min range, flags, target column and box."""
        tb = self.tbox.copy()
        seen = tb[:, 0] >= 0
        col = np.where(seen, (tb[:, 2] - tb[:, 0]) / 2.0 + tb[:, 0], -1.0)
        info: dict[str, Any] = {name: self.terms[:, j].copy() for j, name in enumerate(B.TERM_NAMES)}
        info.update(
            pose=self.poses.copy(),
            velocity=self.vels.copy(),
            goal=self.tgt[:, :2].copy(),
            goal_distance=self.goal_distance(),
            min_range=self.min_range.copy(),
            success=self.success.copy(),
            collision=self.collision.copy(),
            target_visible=seen,
            target_column=col,
            target_bbox=tb,
            time_s=self.times.copy(),
            episode_step=self.steps.copy(),
            step_limit=self.limits.copy(),
        )
        if self.frames is not None:
            info["frame"] = self.frames.copy()
        return info

    def describe(self) -> dict[str, Any]:
        """A JSON-friendly summary of the configuration in force."""
        from hybridnav.config import to_dict

        return {"config": to_dict(dataclasses.replace(self.config, reward=self.reward_config))}


def reward_weights(rc: RewardConfig) -> np.ndarray:
    """The reward's weights as the step kernel reads them (``W_*`` slots of :mod:`hybridnav.sim.batch`)."""
    W = np.zeros(B.W_SIZE)
    W[B.W_DIS] = rc.w_distance
    W[B.W_LAMBDA] = rc.lambda_m
    W[B.W_ANGLE] = rc.w_angle
    W[B.W_ACTION] = rc.w_action
    W[B.W_SCAN] = rc.w_scan
    W[B.W_SCAN_THR] = rc.scan_threshold_m
    W[B.W_REACH] = rc.reach_bonus
    W[B.W_COLLISION] = rc.collision_penalty
    W[B.W_PROGRESS] = rc.w_progress
    return W
