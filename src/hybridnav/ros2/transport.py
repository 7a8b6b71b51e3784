"""ROS 2 topics over DDS without rclpy: a participant, publishers and subscriptions with ROS 2's names and QoS.

- Domain: ``ROS_DOMAIN_ID`` (default 0), as rmw does.
- Topic ``/name`` is DDS topic ``rt/name`` (a relative name gets a leading ``/``; ``~`` is the node's namespace).
- QoS (rmw's profiles, ``rmw/qos_profiles.h``): sensor data (/scan, the camera) best effort, volatile, keep last 5;
  default (/cmd_vel, /odom, /tf, the mode) reliable, volatile, keep last 10; /map and the goal, as a map server's
  and a latched goal: reliable, transient local, keep last 1. A best-effort subscription matches both kinds of
  publisher; a reliable one does not match a best-effort publisher, as in ROS 2.
- Type hash: ROS 2 Iron and later put ``typehash=RIHS01_<sha256>;`` in each reader's and writer's USER_DATA
  (rmw_dds_common) and the security enclave (``enclave=/;``) in the participant's; both are set here, the hashes
  computed by ``rosbags`` from the message definitions of ROS 2 Jazzy.
"""

from __future__ import annotations

import functools
import gc
import logging
import os
import threading
import time
from collections.abc import Callable
from typing import Any

from cyclonedds.core import Listener
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.qos import Policy, Qos
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from hybridnav.ros2 import msgs

log = logging.getLogger(__name__)

SENSOR = "sensor_data"
DEFAULT = "default"
LATCHED = "latched"


def qos(profile: str, type_hash: str | None = None) -> Qos:
    """The DDS QoS of a ROS 2 profile (sensor_data, default, latched), with the type hash in USER_DATA."""
    policies: list[Any] = []
    if profile == SENSOR:
        policies += [Policy.Reliability.BestEffort, Policy.Durability.Volatile, Policy.History.KeepLast(5)]
    elif profile == DEFAULT:
        policies += [
            Policy.Reliability.Reliable(duration(milliseconds=100)),
            Policy.Durability.Volatile,
            Policy.History.KeepLast(10),
        ]
    elif profile == LATCHED:
        policies += [
            Policy.Reliability.Reliable(duration(milliseconds=100)),
            Policy.Durability.TransientLocal,
            Policy.History.KeepLast(1),
        ]
    else:
        raise ValueError(f"unknown QoS profile {profile!r}")
    if type_hash:
        policies.append(Policy.Userdata(f"typehash={type_hash};".encode()))
    return Qos(*policies)


def extend_store(store: Any) -> Any:
    """``store`` (a rosbags type store) with the action and service types of :data:`msgs.DEFINITIONS` and the
    services' event and service types (rosidl's layout: request_message, response_message, event_message). A
    store that has ``service_msgs/ServiceEventInfo`` gets it re-registered with ``uint8[16] client_gid``: its .msg
    says ``char[16]``, which rosidl turns into uint8 (rosbags hashes it as char, and the event's hash would
    differ from rosidl's: checked against rosidl's generated hashes of rosapi_msgs/srv/GetROSVersion and
    action_msgs/srv/CancelGoal in tests/ros2)."""
    from rosbags.typesys import get_types_from_msg

    def fix(node: Any) -> Any:  # rosbags reads a nested pkg/srv/T or pkg/action/T as pkg/srv/msg/T
        if isinstance(node, str):
            return node.replace("/srv/msg/", "/srv/").replace("/action/msg/", "/action/")
        return tuple(fix(x) for x in node) if isinstance(node, tuple) else node

    def register(name: str, text: str) -> None:
        ((_, (consts, fields)),) = get_types_from_msg(text, "hybridnav_tmp/msg/T").items()
        store.fielddefs.pop(name, None)
        store.register({name: (consts, [(n, fix(d)) for n, d in fields])})

    if "service_msgs/msg/ServiceEventInfo" in store.fielddefs:
        register("service_msgs/msg/ServiceEventInfo", "uint8 event_type\nbuiltin_interfaces/Time stamp\n"
                 "uint8[16] client_gid\nint64 sequence_number")  # fmt: skip
    for name, text in msgs.DEFINITIONS.items():
        register(name, text)
    if "service_msgs/msg/ServiceEventInfo" in store.fielddefs:
        for srv in msgs.SERVICES:
            register(f"{srv}_Event", f"service_msgs/ServiceEventInfo info\n{srv}_Request[<=1] request\n"
                     f"{srv}_Response[<=1] response")  # fmt: skip
            register(srv, f"{srv}_Request request_message\n{srv}_Response response_message\n"
                     f"{srv}_Event event_message")  # fmt: skip
    return store


@functools.lru_cache(maxsize=1)
def typestore() -> Any:
    """rosbags' ROS 2 Jazzy type store with hybridnav's action and service types (:func:`extend_store`)."""
    from rosbags.typesys import Stores, get_typestore

    return extend_store(get_typestore(Stores.ROS2_JAZZY))


@functools.lru_cache(maxsize=64)
def type_hash(ros_type: str) -> str:
    """The RIHS01 hash of a ROS 2 message or service type (as ROS 2 Jazzy computes it), or '' if it cannot be
    computed."""
    try:
        return str(typestore().hash_rihs01(ros_type))
    except Exception:  # an older rosbags without the hash: ROS 2 Humble peers do not need it
        return ""


def endpoint_hash(cls: type) -> str:
    """The type hash an endpoint of ``cls`` advertises: its message's, or for a service request / reply its
    service's (as rmw does)."""
    return type_hash(msgs.SERVICE_TYPES.get(cls) or msgs.ros_type_name(cls))


def dds_topic(name: str, namespace: str = "/") -> str:
    """ROS 2 topic name -> DDS topic name: ``/scan`` -> ``rt/scan``; ``~/mode`` -> ``rt/<node ns>/mode``."""
    if name.startswith("~"):
        name = namespace.rstrip("/") + "/" + name[1:].lstrip("/")
    if not name.startswith("/"):
        name = "/" + name
    return "rt" + name


def domain_id() -> int:
    raw = os.environ.get("ROS_DOMAIN_ID", "0") or "0"
    try:
        d = int(raw)
    except ValueError:
        raise ValueError(f"ROS_DOMAIN_ID must be an integer 0..232, got {raw!r}") from None
    if not 0 <= d <= 232:
        raise ValueError(f"ROS_DOMAIN_ID must be in 0..232, got {d}")
    return d


class Ros2Node:
    """A ROS 2 "node" on plain DDS: one participant; publishers and subscriptions by ROS name, type and profile.

    Subscription callbacks run on cyclonedds' listener threads, one message at a time per subscription (or the
    newest only); a callback that raises is logged (throttled) and the message dropped."""

    def __init__(self, name: str, namespace: str = "/") -> None:
        self.name = name
        self.namespace = namespace
        self.participant = DomainParticipant(domain_id(), qos=Qos(Policy.Userdata(b"enclave=/;")))
        self._topics: dict[str, Topic] = {}
        self._keep: list[Any] = []
        self._warned: dict[str, float] = {}
        #: per topic, the stale messages dropped by latest-only subscriptions
        self.dropped: dict[str, int] = {}
        self._boxes: list[Mailbox] = []

    def _topic(self, name: str, cls: type) -> Topic:
        """The DDS topic of ROS topic ``name``, or of the DDS name itself when it starts with ``rq/`` / ``rr/``
        (a service's requests and replies, :mod:`hybridnav.ros2.action`)."""
        dds = name if name.startswith(("rq/", "rr/")) else dds_topic(name, self.namespace.rstrip("/") + "/" + self.name)
        if dds not in self._topics:
            self._topics[dds] = Topic(self.participant, dds, cls)
        return self._topics[dds]

    def other_writers(self, name: str) -> int:
        """How many writers of other participants (other nodes) are alive on the ROS 2 topic ``name`` now, by DDS
        discovery (the built-in publication topic)."""
        from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication
        from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState

        if not hasattr(self, "_publications"):
            self._publications = BuiltinDataReader(self.participant, BuiltinTopicDcpsPublication)
            self._alive = ReadCondition(self._publications, InstanceState.Alive | ViewState.Any | SampleState.Any)
        dds = dds_topic(name, self.namespace.rstrip("/") + "/" + self.name)
        me = self.participant.guid
        found = self._publications.read(N=1000, condition=self._alive)
        return len({s.key for s in found if s.topic_name == dds and s.participant_key != me})

    def publisher(self, name: str, cls: type, profile: str = DEFAULT) -> Callable[[Any], None]:
        """A function that publishes a ``cls`` message on the ROS 2 topic ``name``."""
        writer = DataWriter(self.participant, self._topic(name, cls), qos=qos(profile, endpoint_hash(cls)))
        self._keep.append(writer)
        write: Callable[[Any], None] = writer.write
        return write

    def subscribe(
        self, name: str, cls: type, callback: Callable[[Any], None], profile: str = DEFAULT, latest: bool = False
    ) -> None:
        """Call ``callback(message)`` for each ``cls`` message on ``name``; with ``latest`` only for the newest of
        those that arrived while the last callback ran: the older ones are stale, dropped and counted in
        :attr:`dropped` (a controller slower than its sensor then acts on fresh data, instead of working through a
        queue that makes every answer later than the last; a mapper or a recorder wants every message). A latest
        subscription's callback runs on a thread of its own: cyclonedds calls a listener on the thread that reads
        the socket, so a slow listener would leave the queue in the socket's buffer, where nothing can drop it."""

        def call(sample: Any) -> None:
            try:
                callback(sample)
            except Exception as e:  # a malformed message must not kill the listener thread
                now = time.monotonic()
                if now - self._warned.get(name, -1e9) > 5.0:
                    self._warned[name] = now
                    log.warning("hybridnav: dropped a malformed %s message on %s: %s", cls.__name__, name, e)

        box = Mailbox(name, call, self.dropped) if latest else None

        def on_data(reader: DataReader | None) -> None:
            if reader is None:  # data that arrived while the node was closing
                return
            samples = [s for s in reader.take(N=100) if isinstance(s, cls)]  # not an invalid sample (a writer gone)
            if box is not None:
                if samples:
                    box.put(samples[-1], len(samples) - 1)
                return
            for sample in samples:
                call(sample)

        # a node does not hear its own messages: a local reader of a topic this participant writes would have the
        # writer (holding the GIL) deliver to it, waiting on a listener thread that waits for the GIL
        reader_qos = qos(profile, endpoint_hash(cls))
        reader_qos += Qos(Policy.IgnoreLocal.Participant)
        reader = DataReader(
            self.participant,
            self._topic(name, cls),
            qos=reader_qos,
            listener=Listener(on_data_available=on_data),
        )
        self._keep.append(reader)
        if box is not None:
            self._boxes.append(box)

    def close(self) -> None:
        """Stop the subscriptions and delete the node's DDS entities now. They sit in reference cycles (a reader's
        listener holds the callback that holds the node), so without a collection here the cyclic garbage
        collector deletes them at some later moment, in the middle of whatever runs then: in a process that made
        another node meanwhile, that node's readers stopped hearing anything (tests/ros2/test_nav2.py's probes,
        reproducibly in a fresh session; a collection at close fixed it)."""
        for box in self._boxes:
            box.close()
        self._boxes.clear()
        self._keep.clear()
        self._topics.clear()
        for name in ("_alive", "_publications"):
            self.__dict__.pop(name, None)
        self.participant = None  # type: ignore[assignment]
        gc.collect()


class Mailbox:
    """One message's room between a listener and a thread of its own that calls ``call`` with it: a message put
    while the last one waits replaces it (counted in ``dropped[name]``, with the ``older`` the listener skipped)."""

    def __init__(self, name: str, call: Callable[[Any], None], dropped: dict[str, int]) -> None:
        self.name, self.call, self.dropped = name, call, dropped
        self._cond = threading.Condition()
        self._item: Any = None
        self._has = False
        self._closed = False
        self._thread = threading.Thread(target=self._run, name=f"latest {name}", daemon=True)
        self._thread.start()

    def put(self, item: Any, older: int = 0) -> None:
        with self._cond:
            stale = older + (1 if self._has else 0)
            if stale:
                self.dropped[self.name] = self.dropped.get(self.name, 0) + stale
            self._item, self._has = item, True
            self._cond.notify()

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._has and not self._closed:
                    self._cond.wait()
                if self._closed:
                    return
                item, self._item, self._has = self._item, None, False
            self.call(item)

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
