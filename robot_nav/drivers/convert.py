"""Conversions between ROS 2 messages (robot_nav.drivers.ros2_msgs) and the robot interface's types.

Images: RGB `rgb8` / `bgr8` / `rgba8` / `bgra8`; depth `32FC1` [m] (ROS's NaN / inf "no return" -> 0) or
`16UC1` [mm]. Depth beyond the sensor's far range is reported as 0 (no return), as `Observation` defines.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from robot_nav.drivers import ros2_msgs as m
from robot_nav.errors import RobotNavError
from robot_nav.robot.types import CameraIntrinsics, Pose2D


class MessageError(RobotNavError):
    """A ROS 2 message cannot be converted (unknown encoding, wrong size, non-finite numbers)."""


def header(stamp: float, frame_id: str) -> m.Header:
    return m.Header(m.Time.from_sec(stamp), frame_id)


# ------------------------------------------------------------------------------------------ images
def rgb_message(rgb: np.ndarray, stamp: float, frame_id: str) -> m.Image:
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    h, w = rgb.shape[:2]
    return m.Image(header(stamp, frame_id), h, w, "rgb8", 0, 3 * w, rgb.tobytes())


def depth_message(depth: np.ndarray, stamp: float, frame_id: str) -> m.Image:
    """32FC1 [m]; our 0 (no return) goes out as NaN, ROS's convention for an invalid depth pixel."""
    d = np.ascontiguousarray(depth, dtype=np.float32).copy()
    d[d <= 0.0] = np.nan
    h, w = d.shape
    return m.Image(header(stamp, frame_id), h, w, "32FC1", 0, 4 * w, d.astype("<f4").tobytes())


def _pixels(msg: m.Image, channels: int, dtype: str) -> np.ndarray:
    h, w = int(msg.height), int(msg.width)
    itemsize = np.dtype(dtype).itemsize
    row = channels * w * itemsize
    if h <= 0 or w <= 0 or msg.step < row or len(msg.data) < msg.step * h:
        raise MessageError(
            f"image {w}x{h} {msg.encoding}: step {msg.step} / {len(msg.data)} bytes do not hold the pixels"
        )
    order = ">" if msg.is_bigendian else "<"
    flat = np.frombuffer(msg.data, dtype=np.uint8, count=msg.step * h).reshape(h, msg.step)[:, :row]
    arr = np.ascontiguousarray(flat).view(np.dtype(dtype).newbyteorder(order) if itemsize > 1 else dtype)
    return arr.reshape(h, w, channels) if channels > 1 else arr.reshape(h, w)


def decode_rgb(msg: m.Image) -> np.ndarray:
    """(H, W, 3) uint8 RGB."""
    enc = msg.encoding.lower()
    if enc in ("rgb8", "bgr8"):
        px = _pixels(msg, 3, "u1")
    elif enc in ("rgba8", "bgra8"):
        px = _pixels(msg, 4, "u1")[:, :, :3]
    else:
        raise MessageError(f"RGB image encoding {msg.encoding!r} not supported (rgb8, bgr8, rgba8, bgra8)")
    if enc.startswith("bgr"):
        px = px[:, :, ::-1]
    return np.ascontiguousarray(px, dtype=np.uint8)


def decode_depth(msg: m.Image, far: float) -> np.ndarray:
    """(H, W) float32 metric z-depth [m]; NaN / inf / 0 / beyond `far` -> 0 (no return)."""
    enc = msg.encoding.upper()
    if enc == "32FC1":
        d = _pixels(msg, 1, "f4").astype(np.float32)
    elif enc in ("16UC1", "MONO16"):
        d = _pixels(msg, 1, "u2").astype(np.float32) * np.float32(0.001)
    else:
        raise MessageError(f"depth image encoding {msg.encoding!r} not supported (32FC1 [m], 16UC1 [mm])")
    d = np.where(np.isfinite(d) & (d > 0.0) & (d <= far), d, np.float32(0.0)).astype(np.float32)
    return d


# ------------------------------------------------------------------------------------------ camera
def camera_info_message(intr: CameraIntrinsics, stamp: float, frame_id: str) -> m.CameraInfo:
    k = [intr.fx, 0.0, intr.cx, 0.0, intr.fy, intr.cy, 0.0, 0.0, 1.0]
    p = [intr.fx, 0.0, intr.cx, 0.0, 0.0, intr.fy, intr.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    return m.CameraInfo(
        header(stamp, frame_id), intr.height, intr.width, "plumb_bob", [0.0] * 5, k, r, p, 0, 0
    )


def intrinsics_from_camera_info(msg: m.CameraInfo, near: float, far: float) -> CameraIntrinsics:
    """Pinhole intrinsics from CameraInfo's K (row-major 3x3); near / far come from the robot spec."""
    k = [float(v) for v in msg.k]
    fx, fy, cx, cy = k[0], k[4], k[2], k[5]
    if not all(math.isfinite(v) for v in (fx, fy, cx, cy)) or fx <= 0 or fy <= 0:
        raise MessageError(f"CameraInfo K = {k} has no valid focal length (uncalibrated camera?)")
    if msg.width <= 0 or msg.height <= 0:
        raise MessageError(f"CameraInfo image size {msg.width}x{msg.height} is empty")
    return CameraIntrinsics(int(msg.width), int(msg.height), fx, fy, cx, cy, near, far)


# ------------------------------------------------------------------------------------------ poses
def odometry_message(
    pose: Pose2D, v: float, omega: float, stamp: float, frame_id: str = "odom", child: str = "base_link"
) -> m.Odometry:
    pwc = m.PoseWithCovariance(m.Pose(m.Point(pose.x, pose.y, 0.0), m.Quaternion.from_yaw(pose.yaw)))
    twc = m.TwistWithCovariance(m.Twist(m.Vector3(v, 0.0, 0.0), m.Vector3(0.0, 0.0, omega)))
    return m.Odometry(header(stamp, frame_id), child, pwc, twc)


def pose2d_of(pose: m.Pose) -> Pose2D:
    yaw = pose.orientation.yaw()
    out = Pose2D(float(pose.position.x), float(pose.position.y), float(yaw))
    if not all(math.isfinite(v) for v in (out.x, out.y, out.yaw)):
        raise MessageError(f"pose {out} is not finite")
    return out


def pose_stamped_message(pose: Pose2D, stamp: float, frame_id: str = "map") -> m.PoseStamped:
    return m.PoseStamped(
        header(stamp, frame_id), m.Pose(m.Point(pose.x, pose.y, 0.0), m.Quaternion.from_yaw(pose.yaw))
    )


def transform_message(T: np.ndarray, stamp: float, parent: str, child: str) -> m.TransformStamped:
    T = np.asarray(T, dtype=np.float64)
    qx, qy, qz, qw = Rotation.from_matrix(T[:3, :3]).as_quat()
    tr = m.Transform(m.Vector3(*(float(v) for v in T[:3, 3])), m.Quaternion(qx, qy, qz, qw))
    return m.TransformStamped(header(stamp, parent), child, tr)


def transform_matrix(tf: m.Transform) -> np.ndarray:
    q = tf.rotation
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
    T[:3, 3] = [tf.translation.x, tf.translation.y, tf.translation.z]
    return T


__all__ = [
    "MessageError",
    "camera_info_message",
    "decode_depth",
    "decode_rgb",
    "depth_message",
    "header",
    "intrinsics_from_camera_info",
    "odometry_message",
    "pose2d_of",
    "pose_stamped_message",
    "rgb_message",
    "transform_matrix",
    "transform_message",
]
