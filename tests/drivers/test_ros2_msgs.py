"""ROS 2 message types over loopback DDS: every type round-trips; conversions to the robot types."""

# no `from __future__ import annotations`: cyclonedds resolves the IDL annotations at run time
import time

import numpy as np
import pytest

from robot_nav.drivers import convert
from robot_nav.drivers import ros2_msgs as m
from robot_nav.drivers.dds import DdsNode, reliable_qos
from robot_nav.robot.types import CameraIntrinsics, Pose2D


def _samples() -> dict[type, object]:
    intr = CameraIntrinsics.from_hfov(16, 12, 79.0)
    rgb = np.arange(16 * 12 * 3, dtype=np.uint8).reshape(12, 16, 3)
    T = np.eye(4)
    T[:3, 3] = [0.1, 0.0, 0.9]
    tf = convert.transform_message(T, 1.5, "base_link", "camera_optical_frame")
    return {
        m.Time: m.Time(3, 500),
        m.Header: convert.header(2.25, "odom"),
        m.UInt32: m.UInt32(7),
        m.Vector3: m.Vector3(1.0, 2.0, 3.0),
        m.Point: m.Point(-1.0, 0.5, 0.0),
        m.Quaternion: m.Quaternion.from_yaw(0.3),
        m.Pose: m.Pose(m.Point(1, 2, 0), m.Quaternion.from_yaw(-1.0)),
        m.Pose2D: m.Pose2D(1.0, -2.0, 0.5),
        m.PoseStamped: convert.pose_stamped_message(Pose2D(1.0, 2.0, 0.3), 4.0),
        m.PoseWithCovariance: m.PoseWithCovariance(m.Pose(), [float(i) for i in range(36)]),
        m.Twist: m.Twist(m.Vector3(0.2, 0, 0), m.Vector3(0, 0, -0.5)),
        m.TwistWithCovariance: m.TwistWithCovariance(m.Twist(m.Vector3(0.1, 0, 0)), [0.5] * 36),
        m.Transform: tf.transform,
        m.TransformStamped: tf,
        m.Odometry: convert.odometry_message(Pose2D(0.5, -0.25, 2.0), 0.3, 0.1, 7.5),
        m.Image: convert.rgb_message(rgb, 1.0, "cam"),
        m.RegionOfInterest: m.RegionOfInterest(1, 2, 3, 4, True),
        m.CameraInfo: convert.camera_info_message(intr, 1.0, "cam"),
        m.TFMessage: m.TFMessage([tf, tf]),
        m.SimReset: m.SimReset(3, True, m.Pose2D(1.0, 2.0, 0.5), 42),
    }


def test_typenames_follow_the_ros2_idl_mapping() -> None:
    assert m.Twist.__idl_typename__ == "geometry_msgs::msg::dds_::Twist_"
    assert m.Odometry.__idl_typename__ == "nav_msgs::msg::dds_::Odometry_"
    assert m.Image.__idl_typename__ == "sensor_msgs::msg::dds_::Image_"
    assert m.CameraInfo.__idl_typename__ == "sensor_msgs::msg::dds_::CameraInfo_"
    assert m.TFMessage.__idl_typename__ == "tf2_msgs::msg::dds_::TFMessage_"
    assert m.Header.__idl_typename__ == "std_msgs::msg::dds_::Header_"
    assert m.Time.__idl_typename__ == "builtin_interfaces::msg::dds_::Time_"
    assert m.ros2_topic("/cmd_vel") == "rt/cmd_vel" and m.ros2_topic("odom") == "rt/odom"


def test_image_data_is_a_uint8_sequence_on_the_wire() -> None:
    """The fast bytes path writes exactly the CDR of a generic sequence<uint8> (ROS 2's `uint8[] data`)."""
    from dataclasses import dataclass, field

    from cyclonedds.idl import IdlStruct
    from cyclonedds.idl.types import sequence, uint8, uint32

    @dataclass
    class GenericImage(IdlStruct, typename="sensor_msgs::msg::dds_::Image_"):
        header: m.Header = field(default_factory=m.Header)
        height: uint32 = 0
        width: uint32 = 0
        encoding: str = ""
        is_bigendian: uint8 = 0
        step: uint32 = 0
        data: sequence[uint8] = field(default_factory=list)

    img = _samples()[m.Image]
    ref = GenericImage(img.header, img.height, img.width, img.encoding, 0, img.step, list(img.data))
    assert ref.serialize() == img.serialize()
    assert bytes(GenericImage.deserialize(img.serialize()).data) == img.data


def test_every_type_round_trips_over_loopback_dds(domain: int) -> None:
    samples = _samples()
    pub, sub = DdsNode(domain), DdsNode(domain)
    try:
        pairs = []
        for k, (cls, msg) in enumerate(samples.items()):
            name = f"/test/{cls.__name__.lower()}_{k}"
            pairs.append(
                (sub.reader(name, cls, reliable_qos(10)), pub.writer(name, cls, reliable_qos(10)), msg)
            )
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:  # discovery: wait until every writer sees its reader
            if all(w.get_publication_matched_status().current_count > 0 for _, w, _ in pairs):
                break
            time.sleep(0.05)
        for _, w, msg in pairs:
            w.write(msg)
        got: dict[int, object] = {}
        while time.monotonic() < deadline and len(got) < len(pairs):
            for i, (r, _, _) in enumerate(pairs):
                for s in r.take(N=4):
                    got[i] = s
            time.sleep(0.02)
        assert len(got) == len(pairs), f"received {len(got)} of {len(pairs)} types"
        for i, (_, _, msg) in enumerate(pairs):
            assert got[i] == msg, type(msg).__name__
    finally:
        pub.close()
        sub.close()


def test_image_and_camera_conversions() -> None:
    rgb = np.random.default_rng(0).integers(0, 255, (12, 16, 3), dtype=np.uint8)
    assert np.array_equal(convert.decode_rgb(convert.rgb_message(rgb, 0.0, "c")), rgb)
    bgr = convert.rgb_message(rgb[:, :, ::-1], 0.0, "c")
    bgr.encoding = "bgr8"
    assert np.array_equal(convert.decode_rgb(bgr), rgb)
    depth = np.linspace(0.0, 12.0, 12 * 16, dtype=np.float32).reshape(12, 16)
    back = convert.decode_depth(convert.depth_message(depth, 0.0, "c"), far=10.0)
    assert back.dtype == np.float32 and back[0, 0] == 0.0  # 0 -> NaN on the wire -> 0
    ok = (depth > 0) & (depth <= 10.0)
    assert np.allclose(back[ok], depth[ok]) and np.all(back[~ok] == 0.0)  # beyond far: no return
    mm = m.Image(convert.header(0, "c"), 12, 16, "16UC1", 0, 32, (depth * 1000).astype("<u2").tobytes())
    assert np.allclose(convert.decode_depth(mm, 10.0)[ok], depth[ok], atol=1e-3)
    with pytest.raises(convert.MessageError, match="encoding"):
        convert.decode_rgb(m.Image(convert.header(0, "c"), 12, 16, "yuv422", 0, 32, bytes(384)))
    with pytest.raises(convert.MessageError, match="do not hold"):
        convert.decode_rgb(m.Image(convert.header(0, "c"), 12, 16, "rgb8", 0, 48, bytes(10)))
    intr = CameraIntrinsics.from_hfov(16, 12, 79.0)
    info = convert.camera_info_message(intr, 0.0, "c")
    assert convert.intrinsics_from_camera_info(info, intr.near, intr.far) == intr
    with pytest.raises(convert.MessageError, match="focal"):
        convert.intrinsics_from_camera_info(m.CameraInfo(width=16, height=12), 0.05, 10.0)


def test_pose_conversions() -> None:
    for yaw in (-3.0, -0.5, 0.0, 1.0, 3.1):
        q = m.Quaternion.from_yaw(yaw)
        assert q.yaw() == yaw  # bit for bit: the served simulator's odometry equals the in-process one
    odom = convert.odometry_message(Pose2D(1.0, 2.0, 0.5), 0.2, 0.1, 3.25)
    assert convert.pose2d_of(odom.pose.pose) == pytest.approx(Pose2D(1.0, 2.0, 0.5))
    assert odom.header.stamp.to_sec() == 3.25 and m.Time.from_sec(1.9999999999).sec == 2
    T = np.eye(4)
    T[:3, :3] = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]
    T[:3, 3] = [0.1, 0.0, 0.9]
    assert np.allclose(convert.transform_matrix(convert.transform_message(T, 0, "a", "b").transform), T)
