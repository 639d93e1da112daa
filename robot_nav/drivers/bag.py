"""ROS 2 bags of runs: `BagRecorder` writes what any `Robot` observed and was sent as a ROS 2 bag (MCAP, via
rosbags) with the standard message types; `bag_to_run_log` turns such a bag (also one recorded on a real
robot with `ros2 bag record`) into a run log the replay driver (`ReplayRobot`) plays back.

    robot-nav run --episode ... --bag runs/ep1.bag          # the run as a ROS 2 bag (a directory)
    ros2 bag info runs/ep1.bag                              # or open runs/ep1.bag/*.mcap in Foxglove
    python -c "from robot_nav.drivers.bag import replay_bag; r = replay_bag('runs/ep1.bag'); print(len(r))"

Topics: `/cmd_vel` (geometry_msgs/Twist, every sample of every profile, stamped at its time), `/odom`
(nav_msgs/Odometry), `/camera/color/image_raw` (rgb8), `/camera/depth/image_raw` (32FC1 [m]),
`/camera/color/camera_info`, `/tf` (odom -> base_link) per observation and `/tf_static` (base_link ->
camera optical frame) once. Message stamps and bag times are the robot's clock (sim time for the
simulator). The messages are serialised as CDR by the driver's own types and must decode with rosbags'
independent ROS 2 (Humble) definitions: that is what a bag reader checks.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from robot_nav.drivers import convert
from robot_nav.drivers import ros2_msgs as m
from robot_nav.errors import ConfigError, RobotNavError
from robot_nav.optional import require_rosbags
from robot_nav.robot.interface import Robot
from robot_nav.robot.types import Action, Observation, Pose2D, VelocityProfile

CMD, ODOM, RGB, DEPTH, INFO, TF, TF_STATIC = (
    "/cmd_vel",
    "/odom",
    "/camera/color/image_raw",
    "/camera/depth/image_raw",
    "/camera/color/camera_info",
    "/tf",
    "/tf_static",
)
BAG_TOPICS: dict[str, str] = {
    CMD: "geometry_msgs/msg/Twist",
    ODOM: "nav_msgs/msg/Odometry",
    RGB: "sensor_msgs/msg/Image",
    DEPTH: "sensor_msgs/msg/Image",
    INFO: "sensor_msgs/msg/CameraInfo",
    TF: "tf2_msgs/msg/TFMessage",
    TF_STATIC: "tf2_msgs/msg/TFMessage",
}


def _ns(stamp: float) -> int:
    return max(0, round(stamp * 1e9))


class BagRecorder(Robot):
    """Wraps any `Robot` and writes its run as a ROS 2 bag (see the module docstring); sim-only extras of the
    wrapped robot pass through."""

    def __init__(self, robot: Robot, bag_dir: str | Path, spec: Any, storage: str = "mcap") -> None:
        require_rosbags()
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        if storage not in ("mcap", "sqlite3"):
            raise ConfigError(f"bag storage must be mcap or sqlite3, got {storage!r}")
        self.robot = robot
        self.spec = spec
        self.bag_dir = Path(bag_dir)
        if self.bag_dir.exists():
            raise ConfigError(f"--bag {self.bag_dir} exists already (a bag is a new directory)")
        self.bag_dir.parent.mkdir(parents=True, exist_ok=True)
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        self._writer: Any | None = Writer(self.bag_dir, version=8, storage_plugin=plugin)
        self._writer.open()
        store = get_typestore(Stores.ROS2_HUMBLE)
        self._conn = {t: self._writer.add_connection(t, ty, typestore=store) for t, ty in BAG_TOPICS.items()}
        self._static_written = False
        self._last_stamp = 0.0
        self.frame = getattr(spec, "camera_frame", None) or "camera_optical_frame"
        self.messages = 0  # [-] messages written

    def _write(self, topic: str, stamp: float, msg: Any) -> None:
        if self._writer is None:
            raise RobotNavError(f"bag {self.bag_dir} is closed")
        self._writer.write(self._conn[topic], _ns(stamp), msg.serialize(use_version_2=False))
        self.messages += 1

    def _log_observation(self, obs: Observation) -> None:
        t = float(obs.stamp)
        self._last_stamp = t
        if not self._static_written:
            tf = convert.transform_message(obs.T_base_camera, t, "base_link", self.frame)
            self._write(TF_STATIC, t, m.TFMessage([tf]))
            self._static_written = True
        self._write(ODOM, t, convert.odometry_message(obs.odom, obs.odom_v, obs.odom_omega, t))
        c, s = math.cos(obs.odom.yaw), math.sin(obs.odom.yaw)
        T = np.eye(4)
        T[:2, :2] = [[c, -s], [s, c]]
        T[:2, 3] = [obs.odom.x, obs.odom.y]
        self._write(TF, t, m.TFMessage([convert.transform_message(T, t, "odom", "base_link")]))
        if obs.frame_ok:  # a dropped frame is a missing image, as on the wire
            self._write(RGB, t, convert.rgb_message(obs.rgb, t, self.frame))
            self._write(DEPTH, t, convert.depth_message(obs.depth, t, self.frame))
        self._write(INFO, t, convert.camera_info_message(obs.intrinsics, t, self.frame))

    @property
    def is_connected(self) -> bool:
        return self.robot.is_connected

    def connect(self) -> None:
        self.robot.connect()

    def reset(self, pose: Pose2D | None = None, seed: int | None = None) -> Observation:
        obs = self.robot.reset(pose, seed)
        self._log_observation(obs)
        return obs

    def observe(self) -> Observation:
        return self.robot.observe()

    def apply(self, action: Action) -> VelocityProfile:
        t0 = self._last_stamp
        profile = self.robot.apply(action)
        for k, (v, w) in enumerate(zip(np.asarray(profile.v), np.asarray(profile.omega), strict=True)):
            twist = m.Twist(m.Vector3(float(v), 0.0, 0.0), m.Vector3(0.0, 0.0, float(w)))
            self._write(CMD, t0 + k * profile.dt, twist)
        self._log_observation(self.robot.observe())
        return profile

    def close(self) -> None:
        try:
            self.robot.close()
        finally:
            if self._writer is not None:
                self._writer.close()
                self._writer = None

    def __getattr__(self, name: str) -> Any:  # sim-only extras (collisions, ground truth) pass through
        if name in ("robot", "_writer", "_conn"):
            raise AttributeError(name)
        return getattr(self.robot, name)


def read_bag(bag_dir: str | Path) -> dict[str, list[tuple[int, Any]]]:
    """Every message of the standard topics of a ROS 2 bag, decoded with rosbags' ROS 2 definitions:
    topic -> [(bag time [ns], message)] in time order."""
    require_rosbags()
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    bag_dir = Path(bag_dir)
    if not (bag_dir / "metadata.yaml").is_file():
        raise ConfigError(f"{bag_dir} is not a ROS 2 bag (no metadata.yaml)")
    store = get_typestore(Stores.ROS2_HUMBLE)
    out: dict[str, list[tuple[int, Any]]] = {}
    with Reader(bag_dir) as reader:
        conns = [c for c in reader.connections if c.topic in BAG_TOPICS]
        for conn, t, raw in reader.messages(connections=conns):
            out.setdefault(conn.topic, []).append((t, store.deserialize_cdr(raw, conn.msgtype)))
    return out


def _stamp(msg: Any) -> float:
    return float(msg.header.stamp.sec) + 1e-9 * float(msg.header.stamp.nanosec)


def _as_image(msg: Any) -> m.Image:
    return m.Image(
        m.Header(m.Time(msg.header.stamp.sec, msg.header.stamp.nanosec), msg.header.frame_id),
        int(msg.height),
        int(msg.width),
        str(msg.encoding),
        int(msg.is_bigendian),
        int(msg.step),
        bytes(np.asarray(msg.data, dtype=np.uint8)),
    )


def bag_to_run_log(bag_dir: str | Path, log_dir: str | Path, spec: Any, control_dt: float = 0.1) -> Path:
    """Write the run log (robot_nav.robot.replay format) of a ROS 2 bag: one observation per RGB image
    (with the nearest depth image and odometry), the Twist samples between two observations as the command
    sent after the first (the logged action is the equivalent displacement). Returns `log_dir`."""
    from robot_nav.robot.kinematics import wheel_speeds
    from robot_nav.robot.replay import RunLogger

    msgs = read_bag(bag_dir)
    for topic in (RGB, DEPTH, ODOM, INFO):
        if not msgs.get(topic):
            raise ConfigError(f"bag {bag_dir} has no {topic} ({BAG_TOPICS[topic]}) messages")
    info = msgs[INFO][0][1]
    intr = spec.intrinsics
    K = np.asarray(info.k, dtype=np.float64)
    if (int(info.width), int(info.height)) != (intr.width, intr.height) or not np.allclose(
        K[[0, 4, 2, 5]], [intr.fx, intr.fy, intr.cx, intr.cy], atol=1e-6
    ):
        raise ConfigError(
            f"bag {bag_dir}: camera {info.width}x{info.height} K={K.tolist()} != the spec's camera"
        )
    depths = [(_stamp(d), d) for _, d in msgs[DEPTH]]
    odoms = [(_stamp(o), o) for _, o in msgs[ODOM]]
    cmds = [(t * 1e-9, c) for t, c in msgs.get(CMD, [])]
    o_st = np.asarray([s for s, _ in odoms])
    d_st = np.asarray([s for s, _ in depths])
    obs_list: list[Observation] = []
    for _, img in msgs[RGB]:
        t = _stamp(img)
        d = depths[int(np.argmin(np.abs(d_st - t)))][1]
        o = odoms[int(np.argmin(np.abs(o_st - t)))][1]
        twist = o.twist.twist
        q = o.pose.pose.orientation
        obs_list.append(
            Observation(
                stamp=t,
                rgb=convert.decode_rgb(_as_image(img)),
                depth=convert.decode_depth(_as_image(d), intr.far),
                odom=Pose2D(
                    float(o.pose.pose.position.x),
                    float(o.pose.pose.position.y),
                    float(m.Quaternion(q.x, q.y, q.z, q.w).yaw()),
                ),
                odom_v=float(twist.linear.x),
                odom_omega=float(twist.angular.z),
                intrinsics=intr,
                T_base_camera=np.asarray(spec.T_base_camera, dtype=np.float64),
                frame_ok=abs(_stamp(d) - t) <= 0.05,
            )
        )
    with RunLogger(log_dir, spec, control_dt) as logger:
        for k, obs in enumerate(obs_list):
            logger.log_observation(obs)
            if k + 1 == len(obs_list):
                break
            t_next = obs_list[k + 1].stamp
            seg = [c for s, c in cmds if obs.stamp - 1e-9 <= s < t_next - 1e-9]
            if not seg:
                continue
            v = np.asarray([c.linear.x for c in seg], dtype=np.float64)
            w = np.asarray([c.angular.z for c in seg], dtype=np.float64)
            dt = (t_next - obs.stamp) / len(seg)
            acc = np.diff(v, prepend=0.0) / dt
            alp = np.diff(w, prepend=0.0) / dt
            wl, wr = wheel_speeds(v, w, spec)
            profile = VelocityProfile(
                dt=dt,
                v=v,
                omega=w,
                accel=acc,
                alpha=alp,
                jerk=np.diff(acc, prepend=0.0) / dt,
                jerk_omega=np.diff(alp, prepend=0.0) / dt,
                wheel_left=np.asarray(wl, dtype=np.float64),
                wheel_right=np.asarray(wr, dtype=np.float64),
                commanded_v=float(v[-1]),
                commanded_omega=float(w[-1]),
            )
            action = Action(float(v.sum() * dt), 0.0, float(w.sum() * dt), len(seg) * dt / control_dt)
            logger.log_command(action, profile)
    return Path(log_dir)


def replay_bag(bag_dir: str | Path, spec: Any | None = None, control_dt: float = 0.1) -> Any:
    """A `ReplayRobot` playing a ROS 2 bag back (its run log is written to `<bag_dir>.replay` once)."""
    from robot_nav.robot.replay import ReplayRobot
    from robot_nav.robot.spec import load_robot_spec

    spec = spec if spec is not None else load_robot_spec()
    log_dir = Path(str(bag_dir).rstrip("/") + ".replay")
    if not (log_dir / "run.jsonl").is_file():
        bag_to_run_log(bag_dir, log_dir, spec, control_dt)
    return ReplayRobot(log_dir, spec, control_dt)


def bag_driver(bag_dir: str | Path, inner: Any | None = None) -> Any:
    """A robot factory for `execute_run` that records the run as a ROS 2 bag: the in-process simulator
    (`inner` None; it is also the ground truth) or another factory's robot (e.g. `truth.ros2_driver`)."""

    def make(spec: Any, config: Any, scene: Any) -> tuple[Robot, Any]:
        if inner is None:
            from robot_nav.sim.sim_robot import SimRobot

            sim = SimRobot(spec, scene, config.sim)
            return BagRecorder(sim, bag_dir, spec), sim
        robot, truth = inner(spec, config, scene)
        return BagRecorder(robot, bag_dir, spec), truth

    return make


__all__ = ["BAG_TOPICS", "BagRecorder", "bag_driver", "bag_to_run_log", "read_bag", "replay_bag"]
