# mypy: disable-error-code="misc, call-arg"
# ruff: noqa: N801  (ROS 2 type names: NavigateToPose_Goal is rosidl's NavigateToPose_Goal_)
"""The ROS 2 messages hybridnav speaks, as DDS types (cyclonedds IDL structs), with ROS 2's names and layouts.

Conventions (ROS 2 design, "Topic and Service name mapping to DDS"; rosidl_generator_dds_idl; rmw_cyclonedds_cpp):

- ROS type ``pkg/msg/T`` is the DDS type ``pkg::msg::dds_::T_`` (rosidl's DDS IDL puts messages in the ``dds_``
  module and appends ``_`` to the name).
- Topic ``/name`` is the DDS topic ``rt/name`` (``rq/``, ``rr/`` are services' requests and replies).
- Every struct is *final* and plain: rmw_cyclonedds_cpp and Fast DDS exchange ROS 2 messages as XCDR1 (plain CDR,
  little-endian, encapsulation ``00 01 00 00``). ``@appendable`` would make cyclonedds write XCDR2 (``00 07``), which
  ROS 2 nodes do not decode.
- Field layouts follow ros2/common_interfaces and rcl_interfaces: ``builtin_interfaces/Time`` is ``int32 sec`` +
  ``uint32 nanosec``; ``std_msgs/Header`` has no ``seq`` (ROS 1's had one); Odometry's covariances are
  ``float64[36]`` (fixed arrays, no length prefix); ``uint8[]`` / ``int8[]`` are sequences (a uint32 count, then the
  bytes).

Each field layout is checked against an independent serializer (``rosbags``' CDR for ROS 2 Humble) in
``tests/ros2/test_ros2.py``, byte for byte, over random field values.

(No ``from __future__ import annotations`` here: cyclonedds reads the field types from the live annotations.)
"""

from dataclasses import dataclass, field

import cyclonedds.idl.annotations as annotate
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import (
    array,
    float32,
    float64,
    int8,
    int16,
    int32,
    int64,
    sequence,
    uint8,
    uint16,
    uint32,
    uint64,
)

from hybridnav.ros2 import cdr


def _zeros36() -> list[float]:
    return [0.0] * 36


@dataclass
@annotate.final
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
@annotate.final
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
@annotate.final
class String(IdlStruct, typename="std_msgs::msg::dds_::String_"):
    data: str = ""


@dataclass
@annotate.final
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
@annotate.final
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
@annotate.final
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
@annotate.final
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
@annotate.final
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose = field(default_factory=Pose)
    covariance: array[float64, 36] = field(default_factory=_zeros36)


@dataclass
@annotate.final
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    header: Header = field(default_factory=Header)
    pose: Pose = field(default_factory=Pose)


@dataclass
@annotate.final
class PoseWithCovarianceStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovarianceStamped_"):
    header: Header = field(default_factory=Header)
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)


@dataclass
@annotate.final
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
@annotate.final
class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    twist: Twist = field(default_factory=Twist)
    covariance: array[float64, 36] = field(default_factory=_zeros36)


@dataclass
@annotate.final
class Transform(IdlStruct, typename="geometry_msgs::msg::dds_::Transform_"):
    translation: Vector3 = field(default_factory=Vector3)
    rotation: Quaternion = field(default_factory=Quaternion)


@dataclass
@annotate.final
class TransformStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TransformStamped_"):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    transform: Transform = field(default_factory=Transform)


@dataclass
@annotate.final
class TFMessage(IdlStruct, typename="tf2_msgs::msg::dds_::TFMessage_"):
    transforms: sequence[TransformStamped] = field(default_factory=list)


@dataclass
@annotate.final
class LaserScan(IdlStruct, typename="sensor_msgs::msg::dds_::LaserScan_"):
    header: Header = field(default_factory=Header)
    angle_min: float32 = 0.0
    angle_max: float32 = 0.0
    angle_increment: float32 = 0.0
    time_increment: float32 = 0.0
    scan_time: float32 = 0.0
    range_min: float32 = 0.0
    range_max: float32 = 0.0
    ranges: sequence[float32] = field(default_factory=list)
    intensities: sequence[float32] = field(default_factory=list)


@dataclass
@annotate.final
class Image(IdlStruct, typename="sensor_msgs::msg::dds_::Image_"):
    header: Header = field(default_factory=Header)
    height: uint32 = 0
    width: uint32 = 0
    encoding: str = ""
    is_bigendian: uint8 = 0
    step: uint32 = 0
    data: sequence[uint8] = field(default_factory=bytes)


@dataclass
@annotate.final
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)


@dataclass
@annotate.final
class MapMetaData(IdlStruct, typename="nav_msgs::msg::dds_::MapMetaData_"):
    map_load_time: Time = field(default_factory=Time)
    resolution: float32 = 0.0
    width: uint32 = 0
    height: uint32 = 0
    origin: Pose = field(default_factory=Pose)


@dataclass
@annotate.final
class OccupancyGrid(IdlStruct, typename="nav_msgs::msg::dds_::OccupancyGrid_"):
    header: Header = field(default_factory=Header)
    info: MapMetaData = field(default_factory=MapMetaData)
    data: sequence[int8] = field(default_factory=list)


@dataclass
@annotate.final
class Path(IdlStruct, typename="nav_msgs::msg::dds_::Path_"):
    header: Header = field(default_factory=Header)
    poses: sequence[PoseStamped] = field(default_factory=list)


@dataclass
@annotate.final
class Clock(IdlStruct, typename="rosgraph_msgs::msg::dds_::Clock_"):
    clock: Time = field(default_factory=Time)


@dataclass
@annotate.final
class Duration(IdlStruct, typename="builtin_interfaces::msg::dds_::Duration_"):
    sec: int32 = 0
    nanosec: uint32 = 0


def _zeros16() -> list[int]:
    return [0] * 16


@dataclass
@annotate.final
class UUID(IdlStruct, typename="unique_identifier_msgs::msg::dds_::UUID_"):
    uuid: array[uint8, 16] = field(default_factory=_zeros16)


@dataclass
@annotate.final
class GoalInfo(IdlStruct, typename="action_msgs::msg::dds_::GoalInfo_"):
    goal_id: UUID = field(default_factory=UUID)
    stamp: Time = field(default_factory=Time)


@dataclass
@annotate.final
class GoalStatus(IdlStruct, typename="action_msgs::msg::dds_::GoalStatus_"):
    goal_info: GoalInfo = field(default_factory=GoalInfo)
    status: int8 = 0


@dataclass
@annotate.final
class GoalStatusArray(IdlStruct, typename="action_msgs::msg::dds_::GoalStatusArray_"):
    status_list: sequence[GoalStatus] = field(default_factory=list)


@dataclass
@annotate.final
class NavigateToPose_Goal(IdlStruct, typename="nav2_msgs::action::dds_::NavigateToPose_Goal_"):
    pose: PoseStamped = field(default_factory=PoseStamped)
    behavior_tree: str = ""


@dataclass
@annotate.final
class NavigateToPose_Result(IdlStruct, typename="nav2_msgs::action::dds_::NavigateToPose_Result_"):
    error_code: uint16 = 0
    error_msg: str = ""


@dataclass
@annotate.final
class NavigateToPose_Feedback(IdlStruct, typename="nav2_msgs::action::dds_::NavigateToPose_Feedback_"):
    current_pose: PoseStamped = field(default_factory=PoseStamped)
    navigation_time: Duration = field(default_factory=Duration)
    estimated_time_remaining: Duration = field(default_factory=Duration)
    number_of_recoveries: int16 = 0
    distance_remaining: float32 = 0.0


@dataclass
@annotate.final
class NavigateToPose_FeedbackMessage(IdlStruct, typename="nav2_msgs::action::dds_::NavigateToPose_FeedbackMessage_"):
    goal_id: UUID = field(default_factory=UUID)
    feedback: NavigateToPose_Feedback = field(default_factory=NavigateToPose_Feedback)


# ---- services, in rmw_cyclonedds_cpp's mapping: every request and reply starts with the request header
# (``cdds_request_header_t``: the client's 64-bit id, then the request's sequence number, both 8 bytes), which the
# server copies into its reply so the client can match it. 16 bytes keep the fields' CDR alignment as without it.


class _Malformed:
    """Set on a request that did not deserialize (or left bytes over): ``malformed`` says why; the header fields
    hold what the first 16 bytes said, so the server can still answer."""

    malformed: str = ""


class ServiceMessage(IdlStruct):
    """A service request or reply: ``guid`` and ``seq`` are the request header. A payload that does not parse as
    the type (a peer with another layout, a truncated sample) comes back as a default instance with
    ``malformed`` set instead of raising in the DDS listener."""

    @classmethod
    def deserialize(cls, data: bytes, has_header: bool = True, use_version_2: bool | None = None) -> "ServiceMessage":
        import struct

        try:
            obj: ServiceMessage = super().deserialize(data, has_header=has_header, use_version_2=use_version_2)
            used = len(obj.serialize())
            if abs(len(data) - used) >= 4:  # padding aside, the payload must be exactly this type
                raise ValueError(f"{len(data)} bytes for a {used}-byte {cls.__name__}")
            return obj
        except Exception as e:
            obj = cls()
            raw = bytes(data[4:20]) if has_header else bytes(data[:16])
            if len(raw) == 16:
                endian = "<" if not has_header or data[1] & 1 else ">"
                obj.guid, obj.seq = struct.unpack(endian + "Qq", raw)  # type: ignore[attr-defined]
            obj.malformed = f"{type(e).__name__}: {e}"  # type: ignore[attr-defined]
            return obj


@dataclass
@annotate.final
class NavigateToPose_SendGoal_Request(
    ServiceMessage, typename="nav2_msgs::action::dds_::NavigateToPose_SendGoal_Request_"
):
    guid: uint64 = 0
    seq: int64 = 0
    goal_id: UUID = field(default_factory=UUID)
    goal: NavigateToPose_Goal = field(default_factory=NavigateToPose_Goal)


@dataclass
@annotate.final
class NavigateToPose_SendGoal_Response(
    ServiceMessage, typename="nav2_msgs::action::dds_::NavigateToPose_SendGoal_Response_"
):
    guid: uint64 = 0
    seq: int64 = 0
    accepted: bool = False
    stamp: Time = field(default_factory=Time)


@dataclass
@annotate.final
class NavigateToPose_GetResult_Request(
    ServiceMessage, typename="nav2_msgs::action::dds_::NavigateToPose_GetResult_Request_"
):
    guid: uint64 = 0
    seq: int64 = 0
    goal_id: UUID = field(default_factory=UUID)


@dataclass
@annotate.final
class NavigateToPose_GetResult_Response(
    ServiceMessage, typename="nav2_msgs::action::dds_::NavigateToPose_GetResult_Response_"
):
    guid: uint64 = 0
    seq: int64 = 0
    status: int8 = 0
    result: NavigateToPose_Result = field(default_factory=NavigateToPose_Result)


@dataclass
@annotate.final
class CancelGoal_Request(ServiceMessage, typename="action_msgs::srv::dds_::CancelGoal_Request_"):
    guid: uint64 = 0
    seq: int64 = 0
    goal_info: GoalInfo = field(default_factory=GoalInfo)


@dataclass
@annotate.final
class CancelGoal_Response(ServiceMessage, typename="action_msgs::srv::dds_::CancelGoal_Response_"):
    guid: uint64 = 0
    seq: int64 = 0
    return_code: int8 = 0
    goals_canceling: sequence[GoalInfo] = field(default_factory=list)


#: ROS 2 type name -> DDS type (the ones hybridnav publishes or subscribes)
TYPES: dict[str, type[IdlStruct]] = {
    "builtin_interfaces/msg/Time": Time,
    "std_msgs/msg/Header": Header,
    "std_msgs/msg/String": String,
    "geometry_msgs/msg/Vector3": Vector3,
    "geometry_msgs/msg/Point": Point,
    "geometry_msgs/msg/Quaternion": Quaternion,
    "geometry_msgs/msg/Pose": Pose,
    "geometry_msgs/msg/PoseWithCovariance": PoseWithCovariance,
    "geometry_msgs/msg/PoseStamped": PoseStamped,
    "geometry_msgs/msg/PoseWithCovarianceStamped": PoseWithCovarianceStamped,
    "geometry_msgs/msg/Twist": Twist,
    "geometry_msgs/msg/TwistWithCovariance": TwistWithCovariance,
    "geometry_msgs/msg/Transform": Transform,
    "geometry_msgs/msg/TransformStamped": TransformStamped,
    "tf2_msgs/msg/TFMessage": TFMessage,
    "sensor_msgs/msg/LaserScan": LaserScan,
    "sensor_msgs/msg/Image": Image,
    "nav_msgs/msg/Odometry": Odometry,
    "nav_msgs/msg/MapMetaData": MapMetaData,
    "nav_msgs/msg/OccupancyGrid": OccupancyGrid,
    "nav_msgs/msg/Path": Path,
    "rosgraph_msgs/msg/Clock": Clock,
    "builtin_interfaces/msg/Duration": Duration,
    "unique_identifier_msgs/msg/UUID": UUID,
    "action_msgs/msg/GoalInfo": GoalInfo,
    "action_msgs/msg/GoalStatus": GoalStatus,
    "action_msgs/msg/GoalStatusArray": GoalStatusArray,
    "nav2_msgs/action/NavigateToPose_Goal": NavigateToPose_Goal,
    "nav2_msgs/action/NavigateToPose_Result": NavigateToPose_Result,
    "nav2_msgs/action/NavigateToPose_Feedback": NavigateToPose_Feedback,
    "nav2_msgs/action/NavigateToPose_FeedbackMessage": NavigateToPose_FeedbackMessage,
}

#: the primitive sequences read and written as one block of bytes (:mod:`hybridnav.ros2.cdr`): field -> element type
BLOCKS: dict[type[IdlStruct], dict[str, str]] = {
    LaserScan: {"ranges": "float32", "intensities": "float32"},
    Image: {"data": "uint8"},
    OccupancyGrid: {"data": "int8"},
}
#: whether they are (False: this cyclonedds lays its machines out otherwise, and they are read element by element)
BLOCKS_INSTALLED = all([cdr.install(cls, fields) for cls, fields in BLOCKS.items()])

#: service request / reply types (with rmw_cyclonedds_cpp's request header in front) -> their service's ROS name
SERVICE_TYPES: dict[type[IdlStruct], str] = {
    NavigateToPose_SendGoal_Request: "nav2_msgs/action/NavigateToPose_SendGoal",
    NavigateToPose_SendGoal_Response: "nav2_msgs/action/NavigateToPose_SendGoal",
    NavigateToPose_GetResult_Request: "nav2_msgs/action/NavigateToPose_GetResult",
    NavigateToPose_GetResult_Response: "nav2_msgs/action/NavigateToPose_GetResult",
    CancelGoal_Request: "action_msgs/srv/CancelGoal",
    CancelGoal_Response: "action_msgs/srv/CancelGoal",
}


#: the definitions (ROS 2 Jazzy's .msg / .srv / .action, split as rosidl splits them) of the types above that
#: rosbags' Jazzy store lacks: nav2_msgs/action/NavigateToPose (Nav2 Jazzy) and action_msgs/srv/CancelGoal (rcl
#: interfaces). For the type hashes and the serializer cross-check. Services get rosidl's three parts: request,
#: response and the service event (``service_msgs/ServiceEventInfo`` + at most one of each).
_NAV = "nav2_msgs/action/NavigateToPose"
DEFINITIONS: dict[str, str] = {
    f"{_NAV}_Goal": "geometry_msgs/PoseStamped pose\nstring behavior_tree",
    f"{_NAV}_Result": "uint16 error_code\nstring error_msg",
    f"{_NAV}_Feedback": (
        "geometry_msgs/PoseStamped current_pose\nbuiltin_interfaces/Duration navigation_time\n"
        "builtin_interfaces/Duration estimated_time_remaining\nint16 number_of_recoveries\nfloat32 distance_remaining"
    ),
    f"{_NAV}_FeedbackMessage": f"unique_identifier_msgs/UUID goal_id\n{_NAV}_Feedback feedback",
    f"{_NAV}_SendGoal_Request": f"unique_identifier_msgs/UUID goal_id\n{_NAV}_Goal goal",
    f"{_NAV}_SendGoal_Response": "bool accepted\nbuiltin_interfaces/Time stamp",
    f"{_NAV}_GetResult_Request": "unique_identifier_msgs/UUID goal_id",
    f"{_NAV}_GetResult_Response": f"int8 status\n{_NAV}_Result result",
    "action_msgs/srv/CancelGoal_Request": "action_msgs/GoalInfo goal_info",
    "action_msgs/srv/CancelGoal_Response": "int8 return_code\naction_msgs/GoalInfo[] goals_canceling",
}
#: the services among them (their type hash is the service's: request, response and event)
SERVICES = (f"{_NAV}_SendGoal", f"{_NAV}_GetResult", "action_msgs/srv/CancelGoal")


def ros_type_name(cls: type[IdlStruct]) -> str:
    """``sensor_msgs::msg::dds_::LaserScan_`` -> ``sensor_msgs/msg/LaserScan``."""
    dds = cls.__idl_typename__
    pkg, sub, _, name = dds.split("::")
    return f"{pkg}/{sub}/{name.removesuffix('_')}"


def stamp(t_s: float) -> Time:
    """A ``builtin_interfaces/Time`` from seconds (floor to the nanosecond, nanosec in [0, 1e9))."""
    ns = round(t_s * 1e9)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def seconds(t: Time) -> float:
    return float(t.sec) + 1e-9 * float(t.nanosec)


def transform_stamped(parent: str, child: str, x: float, y: float, yaw: float, at: Time) -> TransformStamped:
    """The planar transform ``parent`` -> ``child`` (x, y in m, yaw in rad about +z) stamped ``at``: the one way the
    nodes and the simulator write ``map -> odom`` and the robot's frames."""
    from hybridnav.geometry import quaternion_from_yaw

    qx, qy, qz, qw = quaternion_from_yaw(yaw)
    return TransformStamped(
        header=Header(stamp=at, frame_id=parent),
        child_frame_id=child,
        transform=Transform(translation=Vector3(x=float(x), y=float(y)), rotation=Quaternion(x=qx, y=qy, z=qz, w=qw)),
    )
