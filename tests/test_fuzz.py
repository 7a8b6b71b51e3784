"""Property: no input reaches a Python traceback. Every loader, fed mutated valid files, random bytes and random
field values, returns a valid object or raises the project's own error (:class:`HybridnavError`); so do the env's
``reset`` and ``step``. The number of generated cases is reported at the end of the run (``conftest.py``).

``make test`` runs the ``default`` Hypothesis profile; ``make test-all`` sets ``HYPOTHESIS_PROFILE=all`` (10x)."""

from __future__ import annotations

import copy
import io
import json
import math
import os
import pathlib
import zipfile
from collections import Counter
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from hybridnav.errors import HybridnavError

settings.register_profile(
    "default", max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)
settings.register_profile("all", max_examples=600, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

DATA = pathlib.Path(__file__).resolve().parents[1] / "src" / "hybridnav" / "world" / "data"

#: generated cases per property (reported by conftest.py's terminal summary)
CASES: Counter[str] = Counter()

#: any value a YAML or JSON file can hold, non-finite numbers included
scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**12), 10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
)
values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=10,
)


def _paths(tree: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every path (keys / indices) into a nested structure of dicts and lists."""
    out = [prefix]
    if isinstance(tree, dict):
        for k, v in tree.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            out += _paths(v, (*prefix, i))
    return out


def _mutate(tree: Any, data: st.DataObject) -> Any:
    """``tree`` with one node replaced by a random value, deleted, or given an unknown key."""
    tree = copy.deepcopy(tree)
    paths = [p for p in _paths(tree) if p]
    path = data.draw(st.sampled_from(paths))
    parent = tree
    for k in path[:-1]:
        parent = parent[k]
    how = data.draw(st.sampled_from(["replace", "replace", "replace", "delete", "extra"]))
    if how == "replace":
        parent[path[-1]] = data.draw(values)
    elif how == "delete":
        del parent[path[-1]]
    elif isinstance(parent, dict):
        parent[data.draw(st.text(min_size=1, max_size=8))] = data.draw(values)
    return tree


def _expect_ours(fn: Any, *args: Any) -> Any:
    """Call ``fn``; any exception must be the project's own (with a one-line-able message)."""
    try:
        return fn(*args)
    except HybridnavError as e:
        assert str(e).strip(), f"{type(e).__name__} without a message"
        return None


def _bytes_mutations(data: st.DataObject, raw: bytes) -> bytes:
    kind = data.draw(st.sampled_from(["truncate", "flip", "random", "empty", "splice"]))
    if kind == "truncate":
        return raw[: data.draw(st.integers(0, max(len(raw) - 1, 0)))]
    if kind == "flip":
        b = bytearray(raw)
        for _ in range(data.draw(st.integers(1, 8))):
            i = data.draw(st.integers(0, len(b) - 1))
            b[i] = data.draw(st.integers(0, 255))
        return bytes(b)
    if kind == "random":
        return data.draw(st.binary(max_size=2048))
    if kind == "empty":
        return b""
    i = data.draw(st.integers(0, len(raw)))
    return raw[:i] + data.draw(st.binary(max_size=64)) + raw[i:]


# ------------------------------------------------------------------------------------------------ worlds


def _use_world(world: Any) -> None:
    """A world that loaded must work: an env on it resets and steps (or says it cannot place the robot)."""
    from hybridnav.envs.nav import NavEnv

    env = NavEnv({"task": {"max_steps": 5}}, world=world)
    env.reset(seed=0)
    env.step(np.zeros(2))


@pytest.mark.parametrize("name", ["map1", "map2", "map3", "irsim_world"])
@given(data=st.data())
def test_world_yaml_fuzz(name: str, data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    from hybridnav.world.registry import load_map

    CASES["world YAML"] += 1
    good = yaml.safe_load((DATA / f"{name}.yaml").read_text())
    tree = _mutate(good, data)
    path = tmp_path_factory.mktemp("w") / "world.yaml"
    if data.draw(st.booleans()):
        path.write_text(yaml.safe_dump(tree))
    else:
        path.write_bytes(_bytes_mutations(data, (DATA / f"{name}.yaml").read_bytes()))
    world = _expect_ours(load_map, str(path))
    if world is not None:
        _expect_ours(_use_world, world)


def _use_profile(profile: Any) -> None:
    """A robot profile that loaded must work: an env of that robot resets and steps (or says it cannot place it)."""
    from hybridnav.envs.config import with_overrides
    from hybridnav.envs.nav import NavEnv

    env = NavEnv(**with_overrides(profile, {"map": "map1", "task": {"max_steps": 5}}))
    env.reset(seed=0)
    env.step(np.zeros(2))


@pytest.mark.parametrize("name", ["limo", "turtlebot3_burger"])
@given(data=st.data())
def test_robot_profile_fuzz(name: str, data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    from hybridnav.robot import load_profile

    CASES["robot profile YAML"] += 1
    src = DATA.parents[1] / "profiles" / f"{name}.yaml"
    tree = _mutate(yaml.safe_load(src.read_text()), data)
    path = tmp_path_factory.mktemp("p") / "bot.yaml"
    if data.draw(st.booleans()):
        path.write_text(yaml.safe_dump(tree))
    else:
        path.write_bytes(_bytes_mutations(data, src.read_bytes()))
    profile = _expect_ours(load_profile, str(path))
    if profile is not None:
        _expect_ours(_use_profile, profile)


@given(data=st.data())
def test_ros_map_and_pgm_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    from hybridnav.world.maps import load_ros_map

    CASES["ROS map YAML + PGM"] += 1
    folder = tmp_path_factory.mktemp("rosmap")
    h, w = data.draw(st.integers(1, 12)), data.draw(st.integers(1, 12))
    pixels = data.draw(st.binary(min_size=h * w, max_size=h * w))
    pgm = f"P5\n{w} {h}\n255\n".encode() + pixels
    meta: dict[str, Any] = {
        "image": "m.pgm",
        "resolution": 0.05,
        "origin": [-1.0, -1.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    if data.draw(st.booleans()):
        meta = _mutate(meta, data)
    else:
        pgm = _bytes_mutations(data, pgm)
    (folder / "m.pgm").write_bytes(pgm)
    (folder / "m.yaml").write_text(yaml.safe_dump(meta) if isinstance(meta, dict) else str(meta))
    grid = _expect_ours(load_ros_map, folder / "m.yaml")
    if grid is not None:
        assert np.isfinite(grid.resolution) and grid.resolution > 0
        assert all(math.isfinite(v) for v in grid.extent())


@given(data=st.data())
def test_movingai_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    from hybridnav.world.maps import load_movingai_map

    CASES["Moving AI map"] += 1
    rows = ["".join(data.draw(st.sampled_from([".", "@", "T", "G"])) for _ in range(6)) for _ in range(5)]
    raw = ("type octile\nheight 5\nwidth 6\nmap\n" + "\n".join(rows) + "\n").encode()
    raw = _bytes_mutations(data, raw) if data.draw(st.booleans()) else raw
    path = tmp_path_factory.mktemp("mai") / "m.map"
    path.write_bytes(raw)
    res = data.draw(st.sampled_from([1.0, 0.5, 0.0, -1.0, math.nan, math.inf]))
    grid = _expect_ours(load_movingai_map, path, res)
    if grid is not None:
        assert grid.resolution > 0 and math.isfinite(grid.resolution)


# ------------------------------------------------------------------------------------------------ policies, data


def _policy_bytes() -> bytes:
    from hybridnav.policy import NumpyPolicy

    rng = np.random.default_rng(0)
    pol = NumpyPolicy([(rng.normal(size=(25, 8)), np.zeros(8)), (rng.normal(size=(8, 2)), np.zeros(2))], {"beams": 24})
    buf = io.BytesIO()
    np.savez(
        buf,
        **{f"W{i}": w for i, (w, _) in enumerate(pol.weights)},
        **{f"b{i}": b for i, (_, b) in enumerate(pol.weights)},
    )
    return buf.getvalue()


@given(data=st.data())
def test_policy_file_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    from hybridnav.policy import NumpyPolicy

    CASES["policy file"] += 1
    raw = _policy_bytes()
    path = tmp_path_factory.mktemp("pol") / "p.npz"
    kind = data.draw(st.sampled_from(["bytes", "arrays"]))
    if kind == "bytes":
        path.write_bytes(_bytes_mutations(data, raw))
    else:  # well-formed npz, wrong contents: shapes, dtypes, NaN weights, odd metadata
        with np.load(io.BytesIO(raw)) as z:
            arrays = {k: z[k] for k in z.files}
        key = data.draw(st.sampled_from(sorted(arrays)))
        arrays[key] = data.draw(
            st.sampled_from(
                [
                    np.full_like(arrays[key], np.nan),
                    np.full_like(arrays[key], np.inf),
                    arrays[key].T,
                    arrays[key][..., :1],
                    np.zeros(0),
                    np.array("text"),
                    arrays[key].astype(np.int8),
                ]
            )
        )
        if data.draw(st.booleans()):
            arrays["meta"] = np.frombuffer(json.dumps(data.draw(values)).encode(), dtype=np.uint8)
        np.savez(path, **arrays)
    pol = _expect_ours(NumpyPolicy.load, path)
    if pol is not None:
        obs = np.zeros(pol.weights[0][0].shape[0])
        act = pol.act(obs)
        assert act.shape == (2,) and np.all(np.isfinite(act)) and np.all(np.abs(act) <= 1.0)


@given(data=st.data())
def test_demonstrations_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    from hybridnav.learning.demos import Demonstrations

    CASES["demonstrations"] += 1
    n = data.draw(st.integers(1, 20))
    demos = Demonstrations(
        obs=np.zeros((n, 25), np.float32), act=np.zeros((n, 2), np.float32), episode=np.zeros(n, np.int64), meta={}
    )
    path = tmp_path_factory.mktemp("demo") / "d.npz"
    demos.save(path)
    if data.draw(st.booleans()):
        path.write_bytes(_bytes_mutations(data, path.read_bytes()))
    else:
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files}
        key = data.draw(st.sampled_from(sorted(arrays)))
        arrays[key] = data.draw(st.sampled_from([np.full((n, 3), np.nan), np.zeros(0), np.array("x"), arrays[key][:1]]))
        np.savez(path, **arrays)
    got = _expect_ours(Demonstrations.load, path)
    if got is not None:
        assert len(got.obs) == len(got.act) == len(got.episode)
        assert np.all(np.isfinite(got.obs)) and np.all(np.isfinite(got.act))


@given(data=st.data())
def test_detector_model_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    from hybridnav.perception.detectors import make_detector, shipped_model_path

    CASES["detector model"] += 1
    raw = shipped_model_path().read_bytes()
    path = tmp_path_factory.mktemp("onnx") / "m.onnx"
    path.write_bytes(_bytes_mutations(data, raw[:4096]) if data.draw(st.booleans()) else data.draw(st.binary()))
    assume(path.read_bytes() != raw)
    _expect_ours(make_detector, f"onnx:{path}")


@given(data=st.data())
def test_train_config_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    import argparse

    from hybridnav.cli import _train_config
    from hybridnav.config import to_dict
    from hybridnav.learning.config import TrainConfig

    CASES["train config"] += 1
    good = to_dict(TrainConfig())
    tree = _mutate(good, data)
    path = tmp_path_factory.mktemp("cfg") / "c.yaml"
    path.write_text(yaml.safe_dump(tree) if data.draw(st.booleans()) else data.draw(st.text(max_size=200)))
    _expect_ours(_train_config, argparse.Namespace(config=str(path)), {})


# ------------------------------------------------------------------------------------------------ the env


@given(
    seed=st.integers(0, 2**31 - 1),
    actions=st.lists(
        st.tuples(st.floats(allow_nan=True, allow_infinity=True), st.floats(allow_nan=True, allow_infinity=True)),
        min_size=1,
        max_size=12,
    ),
    name=st.sampled_from(["map1", "map2", "map3"]),
)
def test_env_reset_and_step_fuzz(seed: int, actions: list[tuple[float, float]], name: str) -> None:
    """Any seed, any action (NaN and inf included): a finite observation in the space, or the project's error."""
    CASES["env reset/step"] += 1
    env = _env(name)
    obs, _ = env.reset(seed=seed)
    assert env.observation_space.contains(obs)
    for a in actions:
        try:
            obs, r, term, trunc, _ = env.step(np.array(a))
        except HybridnavError:
            assert not np.all(np.isfinite(a)), "a finite action was refused"
            continue
        assert np.all(np.isfinite(a)), "a non-finite action was accepted"
        assert env.observation_space.contains(obs) and math.isfinite(r)
        if term or trunc:
            obs, _ = env.reset(seed=seed + 1)


_ENVS: dict[str, Any] = {}


def _env(name: str) -> Any:
    from hybridnav.envs.nav import NavEnv

    if name not in _ENVS:
        _ENVS[name] = NavEnv(map=name)
    return _ENVS[name]


@given(data=st.data())
def test_env_config_fuzz(data: st.DataObject) -> None:
    """Random values for any EnvConfig field: the env refuses them (our error) or runs."""
    from hybridnav.config import to_dict
    from hybridnav.envs.nav import NavEnv
    from hybridnav.sim.config import EnvConfig

    CASES["env config"] += 1
    tree = _mutate({**to_dict(EnvConfig()), "map": "map1"}, data)
    env = _expect_ours(NavEnv, tree)
    if env is not None:
        _expect_ours(lambda: (env.reset(seed=0), env.step(np.zeros(2))))


def test_a_zipped_policy_that_is_no_policy_is_refused(tmp_path: pathlib.Path) -> None:
    from hybridnav.policy import NumpyPolicy, PolicyError

    with zipfile.ZipFile(tmp_path / "p.npz", "w") as z:
        z.writestr("W0.npy", b"not an array")
    with pytest.raises(PolicyError, match="not a (readable|hybridnav) policy file"):
        NumpyPolicy.load(tmp_path / "p.npz")


@pytest.mark.skipif(
    os.environ.get("HYBRIDNAV_REQUIRE_ROS") != "1" and not __import__("hybridnav.ros").ros.ros_available(),
    reason="ROS 1 is not installed (HYBRIDNAV_REQUIRE_ROS=1 makes this a failure)",
)
@given(data=st.data())
def test_ros_bag_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    """``hybridnav ros metrics`` on truncated, corrupted and random bags."""
    from hybridnav.ros.record import metrics

    CASES["ROS 1 bag"] += 1
    path = tmp_path_factory.mktemp("bag") / "s.bag"
    path.write_bytes(_bytes_mutations(data, _bag_bytes()))
    got = _expect_ours(metrics, str(path))
    if got is not None:
        assert got["odom_messages"] >= 1 and math.isfinite(got["path_length_m"])


_BAG: list[bytes] = []


def _bag_bytes() -> bytes:
    """A small valid session bag: a goal, odometry, scans and commands."""
    if not _BAG:
        import tempfile

        from hybridnav.ros import import_rospy

        rospy = import_rospy()
        import geometry_msgs.msg as gm
        import nav_msgs.msg as nm
        import rosbag
        import sensor_msgs.msg as sm

        with tempfile.TemporaryDirectory() as d:
            f = pathlib.Path(d) / "s.bag"
            with rosbag.Bag(str(f), "w") as bag:
                g = gm.PoseStamped()
                g.pose.position.x = 1.0
                bag.write("/move_base_simple/goal", g, rospy.Time(1))
                for i in range(5):
                    o = nm.Odometry()
                    o.pose.pose.position.x, o.pose.pose.orientation.w = 0.1 * i, 1.0
                    bag.write("/odom", o, rospy.Time(1 + i))
                    s = sm.LaserScan(angle_min=0.0, angle_max=3.0, angle_increment=1.0, range_min=0.1, range_max=3.5)
                    s.ranges = [1.0, 2.0, 3.0, 1.5]
                    bag.write("/scan", s, rospy.Time(1 + i))
                    bag.write("/cmd_vel", gm.Twist(), rospy.Time(1 + i))
            _BAG.append(f.read_bytes())
    return _BAG[0]


@given(data=st.data())
def test_ros2_bag_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    """``hybridnav ros metrics`` on rosbag2 bags (MCAP) whose data file or metadata is truncated or corrupted."""
    import shutil

    from hybridnav.ros.record import metrics

    CASES["ROS 2 bag"] += 1
    src = _ros2_bag()
    bag = tmp_path_factory.mktemp("bag2") / "s"
    shutil.copytree(src, bag)
    target = data.draw(st.sampled_from(sorted(p.name for p in bag.iterdir())))
    (bag / target).write_bytes(_bytes_mutations(data, (bag / target).read_bytes()))
    got = _expect_ours(metrics, str(bag))
    if got is not None:
        assert got["odom_messages"] >= 1 and math.isfinite(got["path_length_m"])


_BAG2: list[pathlib.Path] = []


def _ros2_bag() -> pathlib.Path:
    """A small valid rosbag2 (MCAP): odometry and commands, written by rosbags from our CDR bytes."""
    if not _BAG2:
        import tempfile

        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        from hybridnav.ros2 import msgs as M

        path = pathlib.Path(tempfile.mkdtemp()) / "s"
        ts = get_typestore(Stores.ROS2_HUMBLE)
        with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
            odom = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
            cmd = w.add_connection("/cmd_vel", "geometry_msgs/msg/Twist", typestore=ts)
            for i in range(5):
                o = M.Odometry(pose=M.PoseWithCovariance(pose=M.Pose(position=M.Point(x=0.1 * i))))
                w.write(odom, (1 + i) * 10**9, o.serialize())
                w.write(cmd, (1 + i) * 10**9, M.Twist().serialize())
        _BAG2.append(path)
    return _BAG2[0]


@given(data=st.data())
def test_sweep_config_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    from hybridnav.learning.sweep import load_sweep

    CASES["sweep config"] += 1
    good = {
        "base": {"map": "map1", "method": "sac", "steps": 2000},
        "space": {"learning_rate": {"loguniform": [1e-4, 1e-3]}, "batch_size": {"choice": [64, 128]}},
        "trials": 3,
        "minutes": 5.0,
    }
    tree = _mutate(good, data)
    path = tmp_path_factory.mktemp("sweep") / "s.yaml"
    path.write_text(yaml.safe_dump(tree) if data.draw(st.booleans()) else data.draw(st.text(max_size=200)))
    got = _expect_ours(load_sweep, path)
    if got is not None:
        assert got.trials >= 1 and got.minutes > 0 and got.space


# ------------------------------------------------------------------------------------------------ by type

#: one value of every YAML type, and numbers out of any sane range
TYPED_VALUES: list[Any] = [
    None,
    True,
    0,
    -1,
    10**30,
    1e308,
    -1e308,
    math.nan,
    math.inf,
    "text",
    [],
    [1.0, 2.0],
    {},
    {"key": 1},
]


def _typed_mutations(tree: Any) -> list[Any]:
    """``tree`` with each field (the first item of each list stands for the others) replaced by each of
    :data:`TYPED_VALUES` in turn."""
    out = []
    for path in _paths(tree):
        if not path or any(isinstance(k, int) and k > 0 for k in path):
            continue
        for v in TYPED_VALUES:
            t = copy.deepcopy(tree)
            parent = t
            for k in path[:-1]:
                parent = parent[k]
            parent[path[-1]] = copy.deepcopy(v)
            out.append(t)
    return out


def _world_case(tree: Any, folder: pathlib.Path) -> None:
    from hybridnav.world.registry import load_map

    path = folder / "world.yaml"
    path.write_text(yaml.safe_dump(tree))
    world = _expect_ours(load_map, str(path))
    if world is not None:
        _expect_ours(_use_world, world)


def _profile_case(tree: Any, folder: pathlib.Path) -> None:
    from hybridnav.robot import load_profile

    path = folder / "bot.yaml"
    path.write_text(yaml.safe_dump(tree))
    profile = _expect_ours(load_profile, str(path))
    if profile is not None:
        _expect_ours(_use_profile, profile)


def _train_config_case(tree: Any, folder: pathlib.Path) -> None:
    import argparse

    from hybridnav.cli import _train_config

    path = folder / "c.yaml"
    path.write_text(yaml.safe_dump(tree))
    _expect_ours(_train_config, argparse.Namespace(config=str(path)), {})


def _env_config_case(tree: Any, folder: pathlib.Path) -> None:
    from hybridnav.envs.nav import NavEnv

    env = _expect_ours(NavEnv, tree)
    if env is not None:
        _expect_ours(lambda: (env.reset(seed=0), env.step(np.zeros(2))))


def _ros_map_case(tree: Any, folder: pathlib.Path) -> None:
    from hybridnav.world.maps import load_ros_map

    (folder / "m.pgm").write_bytes(b"P5\n4 3\n255\n" + bytes(range(0, 240, 20)))
    (folder / "m.yaml").write_text(yaml.safe_dump(tree))
    grid = _expect_ours(load_ros_map, folder / "m.yaml")
    if grid is not None:
        assert np.isfinite(grid.resolution) and grid.resolution > 0
        assert all(math.isfinite(v) for v in grid.extent())


def _sweep_case(tree: Any, folder: pathlib.Path) -> None:
    from hybridnav.learning.sweep import load_sweep

    path = folder / "s.yaml"
    path.write_text(yaml.safe_dump(tree))
    got = _expect_ours(load_sweep, path)
    if got is not None:
        assert got.trials >= 1 and got.minutes > 0 and got.space


ROS_MAP_YAML = {
    "image": "m.pgm",
    "resolution": 0.05,
    "origin": [-1.0, -1.0, 0.0],
    "negate": 0,
    "occupied_thresh": 0.65,
    "free_thresh": 0.196,
}
SWEEP_YAML = {
    "base": {"map": "map1", "method": "sac", "steps": 2000},
    "space": {"learning_rate": {"loguniform": [1e-4, 1e-3]}, "batch_size": {"choice": [64, 128]}},
    "trials": 3,
    "minutes": 5.0,
}


def _typed_formats() -> dict[str, tuple[Any, Any]]:
    from hybridnav.config import to_dict
    from hybridnav.learning.config import TrainConfig
    from hybridnav.sim.config import EnvConfig

    profiles = DATA.parents[1] / "profiles"
    return {
        "world YAML map2": (yaml.safe_load((DATA / "map2.yaml").read_text()), _world_case),
        "world YAML irsim_world": (yaml.safe_load((DATA / "irsim_world.yaml").read_text()), _world_case),
        "robot profile limo": (yaml.safe_load((profiles / "limo.yaml").read_text()), _profile_case),
        "train config": (to_dict(TrainConfig()), _train_config_case),
        "env config": ({**to_dict(EnvConfig()), "map": "map1", "task": {"max_steps": 5}}, _env_config_case),
        "ROS map YAML": (ROS_MAP_YAML, _ros_map_case),
        "sweep config": (SWEEP_YAML, _sweep_case),
    }


@pytest.mark.parametrize("fmt", list(_typed_formats()))
def test_every_field_of_every_format_takes_any_yaml_type_without_a_traceback(fmt: str, tmp_path: pathlib.Path) -> None:
    """Each field of each file format, given each YAML type and out-of-range numbers: a loaded, working object
    or the project's own one-line error, never another exception."""
    good, case = _typed_formats()[fmt]
    case(good, tmp_path)  # the unmutated file loads
    cases = _typed_mutations(good)
    assert len(cases) >= 5 * len(TYPED_VALUES)
    for tree in cases:
        CASES[f"by type: {fmt}"] += 1
        case(tree, tmp_path)


# ------------------------------------------------------------------------------------------------ SLAM inputs

SLAM_DATA = pathlib.Path(__file__).resolve().parent / "data" / "slam"


def _carmen_head() -> bytes:
    import lzma

    text = lzma.decompress((SLAM_DATA / "intel_excerpt.log.xz").read_bytes()).decode()
    return "".join(text.splitlines(True)[:60]).encode()


@given(data=st.data())
def test_carmen_log_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    """``slam build --log`` on truncated, corrupted and random CARMEN logs (plain and xz)."""
    import lzma

    from hybridnav.slam.logs import read_carmen

    CASES["CARMEN log"] += 1
    raw = _bytes_mutations(data, _carmen_head())
    compress = data.draw(st.booleans())
    f = tmp_path_factory.mktemp("carmen") / ("d.log.xz" if compress else "d.log")
    f.write_bytes(lzma.compress(raw) if compress and data.draw(st.booleans()) else raw)
    d = _expect_ours(read_carmen, f)
    if d is not None:
        assert len(d) >= 2 and np.isfinite(d.odom).all() and d.ranges.shape == (len(d), d.angles.shape[0])


_SLAM_BAG: list[pathlib.Path] = []


def _slam_bag() -> pathlib.Path:
    if not _SLAM_BAG:
        import tempfile

        from hybridnav.eval.mapping import simulated_drive, write_drive_bag

        sd = simulated_drive("turtlebot3_world", seed=0)
        sd.drive, sd.truth = sd.drive.slice(0, 20), sd.truth[:20]
        _SLAM_BAG.append(write_drive_bag(sd, pathlib.Path(tempfile.mkdtemp()) / "drive"))
    return _SLAM_BAG[0]


@given(data=st.data())
def test_slam_bag_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    """``slam build --bag`` on rosbag2 drives whose data file or metadata is truncated or corrupted."""
    import shutil

    from hybridnav.slam.logs import read_bag

    CASES["SLAM bag"] += 1
    bag = tmp_path_factory.mktemp("slambag") / "b"
    shutil.copytree(_slam_bag(), bag)
    target = data.draw(st.sampled_from(sorted(p.name for p in bag.iterdir())))
    (bag / target).write_bytes(_bytes_mutations(data, (bag / target).read_bytes()))
    d = _expect_ours(read_bag, bag)
    if d is not None:
        assert len(d) >= 2 and np.isfinite(d.odom).all()


_GRAPH: list[pathlib.Path] = []


def _graph_folder() -> pathlib.Path:
    if not _GRAPH:
        import tempfile

        from hybridnav.slam.logs import read_carmen
        from hybridnav.slam.mapper import build_map
        from hybridnav.slam.output import write_result

        d = read_carmen(SLAM_DATA / "intel_excerpt.log.xz").slice(0, 120)
        out = pathlib.Path(tempfile.mkdtemp()) / "m"
        write_result(build_map(d), out)
        _GRAPH.append(out)
    return _GRAPH[0]


@given(data=st.data())
def test_slam_graph_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    """``slam build --continue`` on graph files with mutated fields, bytes or points."""
    import shutil

    pytest.importorskip("gtsam")
    from hybridnav.slam.store import load_mapper

    CASES["SLAM graph"] += 1
    folder = tmp_path_factory.mktemp("graph") / "m"
    shutil.copytree(_graph_folder(), folder)
    if data.draw(st.booleans()):
        tree = json.loads((folder / "graph.json").read_text())
        (folder / "graph.json").write_text(json.dumps(_mutate(tree, data)))
    else:
        name = data.draw(st.sampled_from(["graph.json", "graph.npz"]))
        (folder / name).write_bytes(_bytes_mutations(data, (folder / name).read_bytes()))
    m = _expect_ours(load_mapper, folder)
    if m is not None:
        assert np.isfinite(m.poses).all() and len(m.keyframes) == m.poses.shape[0]


@given(data=st.data())
def test_relations_and_poses_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    """``slam eval`` on mutated relations and poses files."""
    from hybridnav.slam.metrics import read_poses, read_relations, score_relations

    CASES["SLAM relations / poses"] += 1
    folder = tmp_path_factory.mktemp("rel")
    rel = b"".join((SLAM_DATA / "intel_excerpt.relations").read_bytes().splitlines(True)[:20])
    poses = b"".join(f"{t} 0 0 0\n".encode() for t in np.loadtxt(io.BytesIO(rel))[:, :2].ravel())
    (folder / "r").write_bytes(_bytes_mutations(data, rel) if data.draw(st.booleans()) else rel)
    (folder / "p").write_bytes(_bytes_mutations(data, poses) if data.draw(st.booleans()) else poses)

    def score() -> Any:
        t, p = read_poses(folder / "p")
        return score_relations(t, p, read_relations(folder / "r"))

    s = _expect_ours(score)
    if s is not None:
        assert s.relations >= 1 and math.isfinite(s.trans_mean_m)
