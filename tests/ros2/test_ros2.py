"""ROS 2 over DDS: the messages' CDR bytes against an independent serializer (rosbags), and the nodes over a real
DDS domain (cyclonedds), as separate processes."""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import subprocess
import time
from typing import Any

import numpy as np
import pytest
from dds_helpers import build_fastdds_peer, spawn, stop, wait_up
from hypothesis import given, settings
from hypothesis import strategies as st

from extras_skip import require_extra

require_extra("ros2")
from hybridnav.ros2 import msgs as M

_DTYPES = {"float32": np.float32, "float64": np.float64, "uint8": np.uint8, "int8": np.int8}
_INTS = {"int8": (-128, 127), "uint8": (0, 255), "int32": (-(2**31), 2**31 - 1), "uint32": (0, 2**32 - 1)}
_INTS |= {"int16": (-(2**15), 2**15 - 1), "uint16": (0, 2**16 - 1)}


def _typestore() -> Any:
    """rosbags' ROS 2 Humble store, with the Nav2 action's and action_msgs' service types from their definitions."""
    from rosbags.typesys import Stores, get_typestore

    from hybridnav.ros2.transport import extend_store

    return extend_store(get_typestore(Stores.ROS2_HUMBLE))


TS = _typestore()


def _to_rosbags(obj: Any, rtype: str) -> Any:
    """Our DDS struct as the same message of rosbags' own (independent) type system."""
    kw: dict[str, Any] = {}
    for name, (node, detail) in TS.get_msgdef(rtype).fields:
        v = getattr(obj, name)
        if node == 2:  # a nested message
            kw[name] = _to_rosbags(v, detail)
        elif node in (3, 4):  # fixed array or sequence
            (sub_node, sub), _n = detail
            if sub_node == 2:
                kw[name] = [_to_rosbags(x, sub) for x in v]
            else:
                dt = _DTYPES[sub[0]]
                kw[name] = np.frombuffer(v, dt) if isinstance(v, bytes | bytearray) else np.asarray(v, dtype=dt)
        else:
            kw[name] = v
    return TS.types[rtype](**kw)


def _random(cls: type, draw: Any) -> Any:
    """A message of ``cls`` with random field values of the right kinds (non-finite floats included)."""
    hints = {f.name: f for f in dataclasses.fields(cls)}
    rtype = M.ros_type_name(cls)
    kw: dict[str, Any] = {}
    for name, (node, detail) in TS.get_msgdef(rtype).fields:
        if node == 2:
            kw[name] = _random(M.TYPES[detail], draw)
        elif node in (3, 4):
            (sub_node, sub), n = detail
            size = n if node == 3 else draw(st.integers(0, 6))
            if sub_node == 2:
                kw[name] = [_random(M.TYPES[sub], draw) for _ in range(size)]
            else:
                kw[name] = _prims(sub[0], size, draw)
                if sub[0] == "uint8":
                    kw[name] = bytes(kw[name])
        else:
            kw[name] = _prim(detail[0], draw)
    if issubclass(cls, M.ServiceMessage):  # rmw_cyclonedds' request header, not part of the ROS type
        kw["guid"], kw["seq"] = draw(st.integers(0, 2**64 - 1)), draw(st.integers(-(2**63), 2**63 - 1))
    assert set(kw) == set(hints), (rtype, set(kw) ^ set(hints))
    return cls(**kw)


def _prim(kind: str, draw: Any) -> Any:
    if kind == "string":
        return draw(st.text(max_size=12))
    if kind == "bool":
        return draw(st.booleans())
    if kind in _INTS:
        lo, hi = _INTS[kind]
        return draw(st.integers(lo, hi))
    width = 32 if kind == "float32" else 64
    return draw(st.floats(width=width, allow_nan=False))  # NaN != NaN would fail the round trip, not the bytes


def _prims(kind: str, n: int, draw: Any) -> list[Any]:
    return [_prim(kind, draw) for _ in range(n)]


@settings(max_examples=int(os.environ.get("ROS2_CDR_EXAMPLES", "25")), deadline=None)
@given(data=st.data())
def test_every_message_serializes_to_the_same_cdr_bytes_as_rosbags(data: st.DataObject) -> None:
    for rtype, cls in M.TYPES.items():
        msg = _random(cls, data.draw)
        ours = msg.serialize()
        theirs = bytes(TS.serialize_cdr(_to_rosbags(msg, rtype), rtype))
        assert ours[:4] == b"\x00\x01\x00\x00", rtype  # XCDR1, little-endian: what ROS 2 nodes read
        assert ours == theirs, rtype
        # and what rosbags writes, we read back
        assert cls.deserialize(theirs) == cls.deserialize(ours)


@settings(max_examples=int(os.environ.get("ROS2_CDR_EXAMPLES", "25")), deadline=None)
@given(data=st.data())
def test_service_requests_and_replies_are_the_header_then_the_ros_types_cdr(data: st.DataObject) -> None:
    """rmw_cyclonedds_cpp's service samples: 16 bytes of request header (client id, sequence number, little
    endian), then the request's or reply's CDR exactly as rosbags serializes the ROS type."""
    import struct

    for cls in M.SERVICE_TYPES:
        rtype = M.ros_type_name(cls)
        msg = _random(cls, data.draw)
        ours = msg.serialize()
        theirs = bytes(TS.serialize_cdr(_to_rosbags(msg, rtype), rtype))
        assert ours[:4] == theirs[:4] == b"\x00\x01\x00\x00", rtype
        assert struct.unpack("<Qq", ours[4:20]) == (msg.guid, msg.seq)
        assert ours[20:] == theirs[4:], rtype
        back = cls.deserialize(ours)
        assert back == msg and not getattr(back, "malformed", ""), rtype
        # a truncated or padded-out sample is flagged, with its header still read
        short = cls.deserialize(ours[: max(20, len(ours) - 9)])
        assert short.malformed and (short.guid, short.seq) == (msg.guid, msg.seq), rtype
        assert cls.deserialize(ours + bytes(8)).malformed, rtype


def test_type_hashes_are_rosidls() -> None:
    """The RIHS01 hashes a reader or writer advertises (rmw puts them in USER_DATA): a service's endpoints carry
    the service's hash (request, response and event), which for action_msgs/srv/CancelGoal is the one rosidl
    generates (action_msgs' cancel_goal__struct.h, ROS 2 Jazzy); messages carry their own."""
    from hybridnav.ros2.transport import endpoint_hash, type_hash

    cancel = "RIHS01_573d8b0a534451d7bc2ac8c5ffde8ac14b8593b7001175d0cd6516dcbeb8689a"
    assert endpoint_hash(M.CancelGoal_Request) == endpoint_hash(M.CancelGoal_Response) == cancel
    assert endpoint_hash(M.GoalStatusArray) == type_hash("action_msgs/msg/GoalStatusArray") != ""
    send, get = (endpoint_hash(M.NavigateToPose_SendGoal_Request), endpoint_hash(M.NavigateToPose_GetResult_Request))
    assert send.startswith("RIHS01_") and get.startswith("RIHS01_") and len({send, get, cancel}) == 3
    assert endpoint_hash(M.NavigateToPose_SendGoal_Response) == send


def test_type_names_follow_the_ros2_dds_mapping() -> None:
    assert M.LaserScan.__idl_typename__ == "sensor_msgs::msg::dds_::LaserScan_"
    assert M.ros_type_name(M.Odometry) == "nav_msgs/msg/Odometry"
    assert all(M.ros_type_name(c) == name for name, c in M.TYPES.items())
    assert M.stamp(12.5) == M.Time(sec=12, nanosec=500_000_000) and M.seconds(M.stamp(3.25)) == 3.25


# ------------------------------------------------------------------------------------------------ over DDS


def test_the_ros2_sim_and_navigator_reach_the_target_over_dds(domain: dict[str, str], tmp_path: pathlib.Path) -> None:
    """Two processes, nothing but DDS between them: the robot reaches map2's target (seed 0) with drifting odometry
    and noisy ranges; the recorded session maps map2 (`slam build --bag`) closer to the truth than the odometry."""
    from hybridnav.ros2.transport import LATCHED, Ros2Node

    bag = tmp_path / "session"
    rec = spawn(domain, tmp_path / "rec.log", "ros2", "record", "--out", str(bag))
    time.sleep(2.0)  # the recorder is up before the latched goal and map go out
    sim = spawn(domain, tmp_path / "sim.log", "ros2", "sim", "--map", "map2", "--seed", "0", "--speed", "2",
                 "--odometry-slip", "0.05", "--lidar-noise", "0.01")  # fmt: skip
    nav = spawn(
        domain,
        tmp_path / "nav.log",
        "ros2",
        "navigate",
        "-p",
        "use_sim_time:=true",
        "-p",
        "publish_on_scan:=true",
        "-p",
        f"stats_file:={tmp_path / 'stats.json'}",
    )
    status: list[dict[str, Any]] = []
    modes: list[str] = []
    probe = Ros2Node("probe")
    probe.subscribe("/hybridnav_sim/status", M.String, lambda m: status.append(json.loads(m.data)), LATCHED)
    probe.subscribe("/hybridnav_navigator/mode", M.String, lambda m: modes.append(m.data), LATCHED)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not (status and status[-1]["done"]):
            assert sim.poll() is None and nav.poll() is None, (tmp_path / "nav.log").read_text()[-2000:]
            time.sleep(0.5)
        assert status and status[-1]["done"], (tmp_path / "nav.log").read_text()[-2000:]
        assert status[-1]["success"] and not status[-1]["collision"], status[-1]
        assert "policy" in modes and any(m.startswith("classical") for m in modes), modes
    finally:
        stop(nav, sim, rec)
        probe.close()
    assert nav.returncode == 0 and sim.returncode == 0, (tmp_path / "nav.log").read_text()[-2000:]
    assert rec.returncode == 0, (tmp_path / "rec.log").read_text()[-2000:]
    stats = json.loads((tmp_path / "stats.json").read_text())
    assert stats["latency"]["samples"] > 10
    # the bag (rosbag2, MCAP) says what the simulator said
    from hybridnav.ros1.record import convert_bag, metrics

    m = metrics(str(bag))
    assert m["success"] == status[-1]["success"] and m["sim"]["success"]
    assert m["odom_messages"] > 20 and m["cmd_vel_messages"] > 20
    # and an independent MCAP reader (mcap + mcap-ros2-support) decodes it
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    (mcap_file,) = bag.glob("*.mcap")
    with open(mcap_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        decoded = list(reader.iter_decoded_messages(topics=["/scan", "/odom", "/cmd_vel"]))
    assert {c.topic for _, c, _, _ in decoded} == {"/scan", "/odom", "/cmd_vel"}
    scans = [d for _, c, _, d in decoded if c.topic == "/scan"]
    assert len(scans[0].ranges) == 360 and scans[0].header.frame_id == "base_scan"
    # SLAM from the recorded session: every scan's pose against the simulator's truth (its status messages, of
    # which some may be dropped under load)
    require_extra("slam", "gtsam")
    from hybridnav.explore.drive import score_session

    s = score_session(bag, tmp_path / "map")
    assert s["with_truth"] >= max(50, s["scans"] // 2), s
    assert s["ate_m"] < 0.05 and s["ate_m"] < s["ate_odometry_m"], s
    assert (tmp_path / "map" / "map.yaml").is_file()
    # converted to a ROS 1 bag, the same figures
    convert_bag(str(bag), str(tmp_path / "session.bag"))
    from hybridnav.ros1 import ros_available

    if ros_available():
        m1 = metrics(str(tmp_path / "session.bag"))
        assert m1["odom_messages"] == m["odom_messages"] and m1["success"] == m["success"]


def test_the_ros2_navigator_localizes_itself_broadcasts_map_to_odom_and_takes_initialpose(
    domain: dict[str, str], tmp_path: pathlib.Path
) -> None:
    """With localization:=builtin (as on ROS 1): AMCL started at the robot's pose sends map -> odom on /tf near the
    truth (the simulator's odom frame is its map frame); a pose on /initialpose 0.6 m off starts it again there."""
    import math

    from hybridnav.ros2.transport import Ros2Node

    peer = Ros2Node("peer")
    odom: list[tuple[float, float, float]] = []
    tfs: list[tuple[float, float, float, float]] = []

    def on_odom(m: Any) -> None:
        q = m.pose.pose.orientation
        odom.append((m.pose.pose.position.x, m.pose.pose.position.y, 2.0 * math.atan2(q.z, q.w)))

    def on_tf(m: Any) -> None:
        # the navigator's own: map -> odom alone (the simulator's /tf carries its identity map -> odom, its exact
        # localization, together with odom -> base_footprint)
        for t in m.transforms if len(m.transforms) == 1 else ():
            if t.header.frame_id == "map" and t.child_frame_id == "odom":
                tr, q = t.transform.translation, t.transform.rotation
                tfs.append((time.monotonic(), tr.x, tr.y, 2.0 * math.atan2(q.z, q.w)))

    peer.subscribe("/odom", M.Odometry, on_odom)
    peer.subscribe("/tf", M.TFMessage, on_tf)
    sim = spawn(domain, tmp_path / "sim.log", "ros2", "sim", "--map", "map2", "--seed", "0")
    nav: subprocess.Popen[bytes] | None = None
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not odom:
            time.sleep(0.1)
        assert odom, (tmp_path / "sim.log").read_text()[-2000:]
        x0, y0, th0 = odom[-1]
        nav = spawn(domain, tmp_path / "nav.log", "ros2", "navigate", "-p", "method:=navigation", "-p",
                     "localization:=builtin", "-p", f"initial_x:={x0}", "-p", f"initial_y:={y0}", "-p",
                     f"initial_yaw:={th0}")  # fmt: skip
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and len(tfs) < 5:
            assert nav.poll() is None, (tmp_path / "nav.log").read_text()[-2000:]
            time.sleep(0.1)
        assert len(tfs) >= 5, (tmp_path / "nav.log").read_text()[-2000:]
        _, tx, ty, tyaw = tfs[-1]
        assert math.hypot(tx, ty) < 0.15 and abs(tyaw) < 0.1, tfs[-1]
        x, y, th = odom[-1]
        pub = peer.publisher("/initialpose", M.PoseWithCovarianceStamped)
        pose = M.Pose(
            position=M.Point(x=x + 0.6, y=y), orientation=M.Quaternion(z=math.sin(th / 2), w=math.cos(th / 2))
        )
        t_init = time.monotonic()
        # a tight spread (0.05 m, 0.02 rad), which the filter takes from the covariance: it starts 0.6 m off, not
        # anywhere within AMCL's default 0.25 m and 0.2 rad
        cov = [0.0] * 36
        cov[0] = cov[7] = 0.05**2
        cov[35] = 0.02**2
        pub(M.PoseWithCovarianceStamped(header=M.Header(frame_id="map"), pose=M.PoseWithCovariance(pose, cov)))
        deadline = t_init + 10
        moved = []
        while time.monotonic() < deadline and not moved:
            # the filter starts again 0.6 m off (along +x of the map): map -> odom jumps from near zero to about
            # that, before the scans pull it back (the robot drives on meanwhile)
            moved = [t for t in tfs if t[0] > t_init and t[1] > 0.3 and math.hypot(t[1], t[2]) > 0.3]
            time.sleep(0.05)
        assert moved, [t for t in tfs if t[0] > t_init][:5]
        assert "initial pose" in (tmp_path / "nav.log").read_text()
    finally:
        stop(*([nav] if nav is not None else []), sim)
        peer.close()
    assert nav is not None and nav.returncode == 0, (tmp_path / "nav.log").read_text()[-2000:]


def test_the_ros2_navigator_answers_scans_and_stops_when_theystop(
    domain: dict[str, str], tmp_path: pathlib.Path
) -> None:
    """A peer of our own on DDS publishes /scan and /odom and the goal and listens to /cmd_vel: commands while the
    scans come; a 1 kHz burst of bad scans and NaN odometry keeps them within limits and the node alive; zero on
    untrustworthy scans, and within the watchdog's timeout once the scans stop."""
    import math

    from hybridnav.ros2.transport import LATCHED, SENSOR, Ros2Node

    nav = spawn(domain, tmp_path / "nav.log", "ros2", "navigate", "-p", "method:=navigation", "-p", "world:=map2")
    peer = Ros2Node("peer")
    cmds: list[tuple[float, float, float]] = []
    peer.subscribe("/cmd_vel", M.Twist, lambda m: cmds.append((time.monotonic(), m.linear.x, m.angular.z)))
    scan_pub = peer.publisher("/scan", M.LaserScan, SENSOR)
    odom_pub = peer.publisher("/odom", M.Odometry)
    goal_pub = peer.publisher("/move_base_simple/goal", M.PoseStamped, LATCHED)
    inc = math.radians(1.0)

    def scan(ranges: list[float]) -> M.LaserScan:
        return M.LaserScan(angle_min=0.0, angle_max=inc * (len(ranges) - 1), angle_increment=inc, range_min=0.12,
                           range_max=3.5, ranges=ranges)  # fmt: skip

    odom = M.Odometry(pose=M.PoseWithCovariance(pose=M.Pose(position=M.Point(x=-1.5, y=-1.5))))
    goal_pub(M.PoseStamped(header=M.Header(frame_id="map"), pose=M.Pose(position=M.Point(x=1.5, y=1.5))))

    def moving(window: list[tuple[float, float, float]]) -> bool:
        return any(abs(v) > 1e-3 or abs(w) > 1e-3 for _, v, w in window)

    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not moving(cmds[-3:]):
            scan_pub(scan([3.0] * 360))
            odom_pub(odom)
            time.sleep(0.1)
        assert moving(cmds[-3:]), (tmp_path / "nav.log").read_text()[-2000:]
        # a 1 kHz burst of inconsistent, oversized, all-NaN scans and NaN odometry: within limits, alive
        nan_odom = M.Odometry(pose=M.PoseWithCovariance(pose=M.Pose(position=M.Point(x=math.nan))))
        wrong = M.LaserScan(angle_min=0.0, angle_max=6.2, angle_increment=0.6, range_min=0.1, range_max=3.5,
                            ranges=[3.0] * 5000)  # fmt: skip
        t_burst = time.monotonic()
        for i in range(1000):
            scan_pub([wrong, scan([math.nan] * 360), scan([3.0] * 30_000), scan([3.0] * 360)][i % 4])
            odom_pub(nan_odom if i % 7 == 0 else odom)
            time.sleep(0.001)
        burst = [(v, w) for t, v, w in cmds if t >= t_burst]
        assert burst and all(abs(v) <= 0.22 + 1e-6 and abs(w) <= 2.84 + 1e-6 for v, w in burst)
        assert nav.poll() is None
        t_bad = time.monotonic()  # all-NaN scans: zero at once
        while time.monotonic() - t_bad < 1.0:
            scan_pub(scan([math.nan] * 360))
            odom_pub(odom)
            time.sleep(0.05)
        assert all(v == 0.0 and w == 0.0 for t, v, w in cmds if t > t_bad + 0.3)
        while time.monotonic() - t_bad < 3.0 and not moving(cmds[-3:]):
            scan_pub(scan([3.0] * 360))
            odom_pub(odom)
            time.sleep(0.1)
        assert moving(cmds[-3:])
        t_stop = time.monotonic()  # then nothing more comes
        time.sleep(1.5)
        late = [(v, w) for t, v, w in cmds if t > t_stop + 0.8]
        assert late and all(v == 0.0 and w == 0.0 for v, w in late)
        assert nav.poll() is None
    finally:
        stop(nav)
        peer.close()
    assert nav.returncode == 0


def test_ros2_parameters_come_from_a_params_file_and_flags(tmp_path: pathlib.Path) -> None:
    from hybridnav.config import ConfigError
    from hybridnav.ros2.navigate import parse_params

    f = tmp_path / "p.yaml"
    f.write_text(
        "hybridnav_navigator:\n  ros__parameters:\n    method: navigation\n    rate_hz: 20.0\n    use_sim_time: true\n"
    )
    p, sim_time = parse_params(str(f), ["rate_hz:=5", "world:=map2"])
    assert (p.method, p.rate_hz, p.world, sim_time) == ("navigation", 5.0, "map2", True)
    with pytest.raises(ConfigError, match="did you mean 'rate_hz'"):
        parse_params(None, ["rate_h:=5"])
    with pytest.raises(ConfigError, match="parameter timeout_s"):
        parse_params(None, ["timeout_s:=soon"])


@pytest.fixture(scope="session")
def fastdds_peer(tmp_path_factory: pytest.TempPathFactory) -> pathlib.Path:
    """The C++ Fast DDS robot stand-in (tests/peers/fastdds/peer.cpp)."""
    return build_fastdds_peer(tmp_path_factory, "ros2_nav.idl", "peer.cpp")


def test_ros2_navigate_interoperates_with_fast_dds(
    fastdds_peer: pathlib.Path, domain: dict[str, str], tmp_path: pathlib.Path
) -> None:
    """ROS 2's default middleware, built from IDL with the ROS 2 names, as the robot: the node answers its scans
    with commands, and stops (zero /cmd_vel within the watchdog's timeout) when the scans stop."""
    nav = spawn(domain, tmp_path / "nav.log", "ros2", "navigate", "-p", "method:=navigation", "-p", "world:=map2")
    try:
        wait_up(tmp_path / "nav.log")  # the node is up (imports, navigator) before the peer starts counting
        r = subprocess.run([str(fastdds_peer), "8", "3"], env=domain, capture_output=True, text=True, timeout=60)
        assert r.returncode == 0, r.stderr
    finally:
        stop(nav)
    lines = [line.split() for line in r.stdout.splitlines()]
    cmds = [(float(t), float(v), float(w)) for kind, t, v, w in (x for x in lines if x[0] == "cmd")]
    (quiet,) = [float(x[1]) for x in lines if x[0] == "quiet"]
    moving = [c for c in cmds if c[0] < quiet and (c[1] != 0.0 or c[2] != 0.0)]
    assert len(moving) > 20, (cmds[:10], (tmp_path / "nav.log").read_text()[-2000:])
    late = [c for c in cmds if c[0] > quiet + 0.8]
    assert late and all(v == 0.0 and w == 0.0 for _, v, w in late)  # the watchdog (0.5 s), over Fast DDS
    assert nav.returncode == 0


def test_ros2_record_writes_sqlite3_bags_and_endpoints_carry_the_type_hash(
    domain: dict[str, str], tmp_path: pathlib.Path
) -> None:
    """Humble's storage: sqlite3, read back by rosbags; and each writer's QoS carries the RIHS01 type hash in its
    USER_DATA, where ROS 2 Iron and later look for it. (Reading it from a remote participant's builtin topics
    crashes this cyclonedds binding, so the writer's own QoS is checked.)"""
    import threading

    from cyclonedds.pub import DataWriter
    from cyclonedds.qos import Policy

    from hybridnav.ros1.record import metrics
    from hybridnav.ros2.record import record2
    from hybridnav.ros2.transport import Ros2Node, type_hash

    bag = tmp_path / "humble"
    stop = threading.Event()
    t = threading.Thread(target=record2, args=(bag, ["/odom", "/cmd_vel"], 0.0, "sqlite3", stop), daemon=True)
    t.start()
    node = Ros2Node("talker")
    odom_pub = node.publisher("/odom", M.Odometry)
    time.sleep(1.5)
    for i in range(20):
        odom_pub(M.Odometry(pose=M.PoseWithCovariance(pose=M.Pose(position=M.Point(x=0.05 * i)))))
        time.sleep(0.02)
    time.sleep(0.5)
    (writer,) = [w for w in node._keep if isinstance(w, DataWriter)]
    userdata = writer.get_qos()[Policy.Userdata].data
    stop.set()
    t.join(20)
    node.close()
    assert not bag.with_name(".humble").exists() and list(bag.glob("*.db3")), list(tmp_path.iterdir())
    m = metrics(str(bag))
    assert m["odom_messages"] == 20 and abs(m["path_length_m"] - 0.95) < 1e-9
    want = type_hash("nav_msgs/msg/Odometry")
    assert want.startswith("RIHS01_") and len(want) == 7 + 64
    assert userdata == f"typehash={want};".encode()


def _built_grid(folder: pathlib.Path) -> Any:
    """A written map as the SLAM grid type (probability 1 occupied, 0 free, NaN unknown)."""
    from hybridnav.slam.output import GridMap
    from hybridnav.world.maps import load_ros_map

    g = load_ros_map(folder / "map.yaml")
    prob = np.where(g.data == 100, 1.0, np.where(g.data == 0, 0.0, np.nan))
    return GridMap(prob, (g.origin[0], g.origin[1]), g.resolution)


@pytest.mark.slow  # ~40 s
def test_live_slam_maps_the_world_and_the_navigator_reaches_the_target_on_that_map(
    domain: dict[str, str], tmp_path: pathlib.Path
) -> None:
    """The paper's chain on ROS 2: ros2 sim (drifting odometry, noisy LiDAR) + ros2 slam + a scripted /cmd_vel
    driver make a map that matches the world; then ros2 navigate, localizing itself on that map (builtin AMCL,
    started where the robot was put down), reaches the target in a new session."""
    import math

    from hybridnav.explore.score import map_match
    from hybridnav.ros2.transport import LATCHED, Ros2Node
    from hybridnav.world.registry import load_map

    out = tmp_path / "map"
    sim = spawn(domain, tmp_path / "sim.log", "ros2", "sim", "--map", "map2", "--seed", "0", "--speed", "2",
                 "--odometry-slip", "0.05", "--lidar-noise", "0.01")  # fmt: skip
    slam = spawn(domain, tmp_path / "slam.log", "ros2", "slam", "-p", "map_topic:=/slam_map", "-p", f"out:={out}",
                  "-p", "map_update_interval:=1.0", "-p", "save_every_s:=2.0")  # fmt: skip
    peer = Ros2Node("driver")
    maps: list[Any] = []
    tfs: list[Any] = []
    peer.subscribe("/slam_map", M.OccupancyGrid, maps.append, LATCHED)

    def on_tf(m: Any) -> None:
        tfs.extend(t for t in m.transforms if t.header.frame_id == "map" and len(m.transforms) == 1)

    peer.subscribe("/tf", M.TFMessage, on_tf)
    cmd = peer.publisher("/cmd_vel", M.Twist)
    try:
        deadline = time.monotonic() + 120  # a fresh install compiles the SLAM kernels first (about 20 s)
        while time.monotonic() < deadline and not tfs:
            assert sim.poll() is None and slam.poll() is None, (tmp_path / "slam.log").read_text()[-2000:]
            time.sleep(0.2)
        assert tfs, (tmp_path / "slam.log").read_text()[-2000:]
        # a turn, a metre ahead, a quarter turn right, 1.5 m ahead between the cylinders, a turn (sim time; the
        # sim runs at twice real time)
        for v, w, secs in ((0.0, 0.8, 8.0), (0.15, 0.0, 6.0), (0.0, -0.8, 2.0), (0.15, 0.0, 10.0), (0.0, 0.8, 8.0)):
            end = time.monotonic() + secs / 2
            while time.monotonic() < end:
                cmd(M.Twist(linear=M.Vector3(x=v), angular=M.Vector3(z=w)))
                time.sleep(0.05)
        cmd(M.Twist())
        time.sleep(1.5)
        assert maps and (out / "map.yaml").is_file(), (tmp_path / "slam.log").read_text()[-2000:]
    finally:
        stop(slam, sim)
        peer.close()
    assert slam.returncode == 0 and "wrote" in (tmp_path / "slam.log").read_text(), (tmp_path / "slam.log").read_text()
    # the map (its frame: the first odometry pose's, which is the world's in this simulator) against the world
    match = map_match(_built_grid(out), load_map("map2"), np.zeros(3))
    assert match["complete"] >= 0.8 and match["precise"] >= 0.9, match  # measured: 0.86, 0.97
    # navigate on it, in a new session: the robot put down at the same start, the target marked where it is
    odom: list[tuple[float, float, float]] = []
    status: list[dict[str, Any]] = []
    probe = Ros2Node("probe")

    def on_odom(m: Any) -> None:
        q = m.pose.pose.orientation
        odom.append((m.pose.pose.position.x, m.pose.pose.position.y, 2.0 * math.atan2(q.z, q.w)))

    probe.subscribe("/odom", M.Odometry, on_odom)
    probe.subscribe("/hybridnav_sim/status", M.String, lambda m: status.append(json.loads(m.data)), LATCHED)
    sim = spawn(domain, tmp_path / "sim2.log", "ros2", "sim", "--map", "map2", "--seed", "0", "--speed", "2")
    nav: subprocess.Popen[bytes] | None = None
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not odom:
            time.sleep(0.1)
        assert odom, (tmp_path / "sim2.log").read_text()[-2000:]
        x0, y0, th0 = odom[0]
        nav = spawn(domain, tmp_path / "nav.log", "ros2", "navigate", "-p", "use_sim_time:=true", "-p",
                     f"world:={out / 'map.yaml'}", "-p", "map_topic:=/no_map", "-p", "localization:=builtin",
                     "-p", f"initial_x:={x0}", "-p", f"initial_y:={y0}", "-p", f"initial_yaw:={th0}")  # fmt: skip
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not (status and status[-1]["done"]):
            assert sim.poll() is None and nav.poll() is None, (tmp_path / "nav.log").read_text()[-2000:]
            time.sleep(0.5)
        assert status and status[-1]["done"], (tmp_path / "nav.log").read_text()[-2000:]
        assert status[-1]["success"] and not status[-1]["collision"], status[-1]
    finally:
        stop(*([nav] if nav is not None else []), sim)
        probe.close()
