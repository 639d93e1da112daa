"""ROS 2 message types as Cyclone DDS IDL structs, in the ROS 2 IDL field layout (`rosidl` DDS mapping).

A ROS 2 message `pkg/msg/Name` is the DDS type `pkg::msg::dds_::Name_` with the same fields in the same
order; a ROS 2 topic `/name` is the DDS topic `rt/name` (`ros2_topic`). The structs here are wire
compatible with `rmw_cyclonedds_cpp` (ROS 2 Humble / Jazzy), so `ros2 topic echo /cmd_vel` on the same
domain decodes what the driver publishes, and a real robot's `/odom` decodes into `Odometry`.

    from robot_nav.drivers.ros2_msgs import Twist, Vector3
    Twist(linear=Vector3(0.2, 0.0, 0.0), angular=Vector3(0.0, 0.0, 0.5))

Standard types: builtin_interfaces/Time, std_msgs/Header, std_msgs/UInt32, geometry_msgs/{Vector3, Point,
Quaternion, Pose, Pose2D, PoseStamped, PoseWithCovariance, Twist, TwistWithCovariance, Transform,
TransformStamped}, nav_msgs/Odometry, sensor_msgs/{Image, CameraInfo, RegionOfInterest},
tf2_msgs/TFMessage. Two non-standard types, `SimReset` and `SimStep`, are used only on the served
simulator's `/sim/reset` and `/sim/step` topics (a real robot has no such topics).
"""

# no `from __future__ import annotations`: cyclonedds resolves the field annotations at run time
import math
from dataclasses import dataclass, field

from robot_nav.optional import require_cyclonedds

require_cyclonedds()

from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.idl.types import array, float64, int32, int64, sequence, uint8, uint32  # noqa: E402


def ros2_topic(name: str) -> str:
    """The DDS topic of a ROS 2 topic name: `/cmd_vel` -> `rt/cmd_vel` (the rmw's topic prefix)."""
    return "rt/" + name.lstrip("/")


# ------------------------------------------------------------------------------------------ builtin / std
@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32 = 0  # [s]
    nanosec: uint32 = 0  # [ns]

    @classmethod
    def from_sec(cls, stamp: float) -> "Time":
        sec = math.floor(stamp)
        nsec = round((stamp - sec) * 1e9)
        if nsec >= 1_000_000_000:
            sec, nsec = sec + 1, nsec - 1_000_000_000
        return cls(int(sec), int(nsec))

    def to_sec(self) -> float:
        return float(self.sec) + 1e-9 * float(self.nanosec)


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class UInt32(IdlStruct, typename="std_msgs::msg::dds_::UInt32_"):
    data: uint32 = 0


# ------------------------------------------------------------------------------------------ geometry_msgs
@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0

    @classmethod
    def from_yaw(cls, yaw: float) -> "Quaternion":
        """The rotation about z by `yaw` [rad], nudged by at most a few ulps so that `yaw()` gives `yaw` back
        bit for bit (an odometry yaw survives the message exactly: the served simulator's observations equal
        the in-process ones)."""
        z, w = math.sin(0.5 * yaw), math.cos(0.5 * yaw)
        cand = z
        for _ in range(8):
            got = cls(0.0, 0.0, cand, w).yaw()
            if got == yaw:
                return cls(0.0, 0.0, cand, w)
            cand = math.nextafter(cand, math.inf if got < yaw else -math.inf)
        return cls(0.0, 0.0, z, w)

    def yaw(self) -> float:
        """Heading [rad] in [-pi, pi] (the z-axis rotation of the quaternion's ZYX Euler angles)."""
        if self.x == 0.0 and self.y == 0.0:  # a pure yaw: the half-angle form
            yaw = 2.0 * math.atan2(self.z, self.w)
            if yaw > math.pi:
                yaw -= 2.0 * math.pi
            elif yaw < -math.pi:
                yaw += 2.0 * math.pi
            return yaw
        return math.atan2(2.0 * (self.w * self.z + self.x * self.y), 1.0 - 2.0 * (self.y**2 + self.z**2))


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class Pose2D(IdlStruct, typename="geometry_msgs::msg::dds_::Pose2D_"):
    x: float64 = 0.0
    y: float64 = 0.0
    theta: float64 = 0.0


@dataclass
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    header: Header = field(default_factory=Header)
    pose: Pose = field(default_factory=Pose)


def _zeros36() -> list[float]:
    return [0.0] * 36


@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose = field(default_factory=Pose)
    covariance: array[float64, 36] = field(default_factory=_zeros36)


@dataclass
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3 = field(default_factory=Vector3)  # [m/s]
    angular: Vector3 = field(default_factory=Vector3)  # [rad/s]


@dataclass
class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    twist: Twist = field(default_factory=Twist)
    covariance: array[float64, 36] = field(default_factory=_zeros36)


@dataclass
class Transform(IdlStruct, typename="geometry_msgs::msg::dds_::Transform_"):
    translation: Vector3 = field(default_factory=Vector3)
    rotation: Quaternion = field(default_factory=Quaternion)


@dataclass
class TransformStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TransformStamped_"):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    transform: Transform = field(default_factory=Transform)


# ------------------------------------------------------------------------------------------ nav / sensor / tf
@dataclass
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)


@dataclass
class Image(IdlStruct, typename="sensor_msgs::msg::dds_::Image_"):
    header: Header = field(default_factory=Header)
    height: uint32 = 0  # [px]
    width: uint32 = 0  # [px]
    encoding: str = ""  # "rgb8", "bgr8", "32FC1" (depth [m]), "16UC1" (depth [mm]), ...
    is_bigendian: uint8 = 0
    step: uint32 = 0  # [bytes] row length
    data: sequence[uint8] = field(default_factory=bytes)  # raw bytes (see _raw_byte_sequence)


def _raw_byte_sequence(cls: type, member: str) -> None:
    """Serialise `cls.member` (a `sequence<uint8>`) from / to `bytes` in one copy.

    cyclonedds's generic machine packs a uint8 sequence element by element (~30 ms for a 128x128 RGB
    image); its bytes machine writes the same CDR (uint32 length, then the raw bytes), so the type's
    declaration (and XTypes type information) stays `sequence<uint8>` while the data moves as bytes.
    """
    from cyclonedds.idl._machinery import BytesMachine

    idl = cls.__idl__
    idl.populate()
    for machine in (idl.v1_machine, idl.v2_machine):
        machine.members_machines[member] = BytesMachine()


_raw_byte_sequence(Image, "data")


@dataclass
class RegionOfInterest(IdlStruct, typename="sensor_msgs::msg::dds_::RegionOfInterest_"):
    x_offset: uint32 = 0
    y_offset: uint32 = 0
    height: uint32 = 0
    width: uint32 = 0
    do_rectify: bool = False


def _zeros(n: int):
    return lambda: [0.0] * n


@dataclass
class CameraInfo(IdlStruct, typename="sensor_msgs::msg::dds_::CameraInfo_"):
    header: Header = field(default_factory=Header)
    height: uint32 = 0  # [px]
    width: uint32 = 0  # [px]
    distortion_model: str = ""
    d: sequence[float64] = field(default_factory=list)
    k: array[float64, 9] = field(default_factory=_zeros(9))  # row-major 3x3 intrinsics
    r: array[float64, 9] = field(default_factory=_zeros(9))
    p: array[float64, 12] = field(default_factory=_zeros(12))
    binning_x: uint32 = 0
    binning_y: uint32 = 0
    roi: RegionOfInterest = field(default_factory=RegionOfInterest)


@dataclass
class TFMessage(IdlStruct, typename="tf2_msgs::msg::dds_::TFMessage_"):
    transforms: sequence[TransformStamped] = field(default_factory=list)


# ------------------------------------------------------------------------------------------ simulator only
@dataclass
class SimReset(IdlStruct, typename="robot_nav_msgs::msg::dds_::SimReset_"):
    """Request on `/sim/reset` (served simulator only): place the robot, reseed the noise, zero odometry."""

    request_id: uint32 = 0
    use_pose: bool = False  # False: the scene's start hint
    pose: Pose2D = field(default_factory=Pose2D)  # map frame
    seed: int64 = -1  # < 0: the simulator's own seed sequence


@dataclass
class SimStep(IdlStruct, typename="robot_nav_msgs::msg::dds_::SimStep_"):
    """Announcement on `/sim/step` (served simulator in lock step only): the next `samples` Twists on the
    command topic are one profile with sample period `dt`; `/sim/step_done` acknowledges `step_id`."""

    step_id: uint32 = 0
    samples: uint32 = 0
    dt: float64 = 0.01  # [s]


MESSAGE_TYPES: tuple[type, ...] = (
    Time,
    Header,
    UInt32,
    Vector3,
    Point,
    Quaternion,
    Pose,
    Pose2D,
    PoseStamped,
    PoseWithCovariance,
    Twist,
    TwistWithCovariance,
    Transform,
    TransformStamped,
    Odometry,
    Image,
    RegionOfInterest,
    CameraInfo,
    TFMessage,
    SimReset,
    SimStep,
)

__all__ = [m.__name__ for m in MESSAGE_TYPES] + ["MESSAGE_TYPES", "ros2_topic"]
