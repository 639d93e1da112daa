"""`robot-nav serve-sim`: the PyBullet robot served as a ROS 2 robot, on the topics and types a real one uses.

    robot-nav serve-sim --scene test_room --domain 30          # until Ctrl-C
    robot-nav run --driver ros2 --ros2-domain 30 --scene test_room --instruction "go to the bed"

`SimServer` runs the simulator in wall-clock time (`realtime_factor` 1): every `1 / odom_hz` seconds it
executes the newest `/cmd_vel` Twist for that long (as a base controller does; no Twist for `cmd_timeout`
-> zero, like a real base's command timeout), then publishes

- `/odom` (nav_msgs/Odometry, the noisy wheel odometry, frames odom -> base_link) at `odom_hz`,
- `/camera/color/image_raw` (rgb8), `/camera/depth/image_raw` (32FC1 [m], NaN = no return),
  `/camera/color/camera_info` at `camera_hz` (a dropped frame of the `frame_drop` fault is not sent),
- `/tf` (odom -> base_link) and, once and latched, `/tf_static` (base_link -> the camera optical frame).

What only a simulator knows goes on topics under `/sim/`, which the agent's driver never subscribes to (only
the harness's metrics do, robot_nav.drivers.truth): `/sim/ground_truth_pose` (geometry_msgs/PoseStamped,
map frame), `/sim/collisions` (std_msgs/UInt32, collision events since reset), `/sim/odom_origin`
(PoseStamped, the ground-truth pose where odometry was zeroed). `/sim/reset` (robot_nav_msgs/SimReset)
places the robot; `/sim/reset_done` (std_msgs/Header: frame_id = the request id, stamp = the sim time
after the reset) acknowledges it.

Header stamps are sim time [s] (it only grows, resets included). Link faults for rehearsing the driver's
fault handling: `stop_images_at` (the camera stops publishing at that sim time) and `jump_odometry_at`
(odometry jumps `odometry_jump` metres forward once).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from robot_nav.drivers import convert
from robot_nav.drivers import ros2_msgs as m
from robot_nav.drivers.dds import DdsNode, check_domain_id, latched_qos, reliable_qos, sensor_qos
from robot_nav.errors import ConfigError
from robot_nav.robot.types import Pose2D

GROUND_TRUTH_TOPIC = "/sim/ground_truth_pose"
COLLISIONS_TOPIC = "/sim/collisions"
ODOM_ORIGIN_TOPIC = "/sim/odom_origin"
RESET_TOPIC = "/sim/reset"
RESET_DONE_TOPIC = "/sim/reset_done"
STEP_TOPIC = "/sim/step"
STEP_DONE_TOPIC = "/sim/step_done"


@dataclass(frozen=True)
class ServeConfig:
    domain_id: int = 0  # [-] ROS_DOMAIN_ID
    cmd_topic: str = "/cmd_vel"
    odom_topic: str = "/odom"
    rgb_topic: str = "/camera/color/image_raw"
    depth_topic: str = "/camera/depth/image_raw"
    camera_info_topic: str = "/camera/color/camera_info"
    odom_hz: float = 50.0  # [Hz] physics chunk and odometry rate
    camera_hz: float = 20.0  # [Hz] RGB-D rate
    cmd_timeout: float = 0.5  # [s] no Twist this long -> the base holds zero velocity
    realtime_factor: float = 1.0  # [-] sim seconds per wall second
    duration: float | None = None  # [s] wall time to serve; None = until stopped
    stop_images_at: float | None = None  # [s] sim time from which no image is published (link fault)
    jump_odometry_at: float | None = None  # [s] sim time at which odometry jumps once (link fault)
    odometry_jump: float = 1.0  # [m] size of that jump, forward in odom
    # lock step: the simulator advances only by the profiles announced on /sim/step (it waits for the
    # agent, as in process); the driver must run with Ros2Config(lockstep=True)
    lockstep: bool = False

    def __post_init__(self) -> None:
        check_domain_id(self.domain_id)
        for name in ("odom_hz", "camera_hz", "cmd_timeout", "realtime_factor", "odometry_jump"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ConfigError(f"ServeConfig.{name} must be a finite number > 0, got {v!r}")
        for name in ("duration", "stop_images_at", "jump_odometry_at"):
            v = getattr(self, name)
            if v is not None and (not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0):
                raise ConfigError(f"ServeConfig.{name} must be None or a finite number >= 0, got {v!r}")
        if self.camera_hz > self.odom_hz:
            raise ConfigError(
                f"ServeConfig.camera_hz ({self.camera_hz}) must not exceed odom_hz ({self.odom_hz})"
            )


@dataclass
class ServeStats:
    ticks: int = 0  # [-] physics chunks run
    overruns: int = 0  # [-] chunks that finished after their wall-clock deadline
    twists: int = 0  # [-] Twist messages received
    frames: int = 0  # [-] RGB-D frames published
    resets: int = 0  # [-] /sim/reset requests served


class SimServer:
    """Serves a connected `SimRobot` on ROS 2 topics (see the module docstring). `serve()` blocks."""

    def __init__(self, sim: Any, config: ServeConfig | None = None) -> None:
        self.sim = sim
        self.config = config or ServeConfig()
        self.stats = ServeStats()
        self.stop_event = threading.Event()
        self._node: DdsNode | None = None
        self._cmd: tuple[float, float, float] | None = None  # (v, omega, local receive time)
        self._jumped = False
        self._odom_offset = Pose2D(0.0, 0.0, 0.0)

    def _open(self) -> None:
        cfg = self.config
        node = DdsNode(cfg.domain_id)
        self._node = node
        self._w_odom = node.writer(cfg.odom_topic, m.Odometry, reliable_qos(10))
        self._w_rgb = node.writer(cfg.rgb_topic, m.Image, sensor_qos(1))
        self._w_depth = node.writer(cfg.depth_topic, m.Image, sensor_qos(1))
        self._w_info = node.writer(cfg.camera_info_topic, m.CameraInfo, sensor_qos(1))
        self._w_tf = node.writer("/tf", m.TFMessage, reliable_qos(10))
        self._w_tf_static = node.writer("/tf_static", m.TFMessage, latched_qos())
        self._w_gt = node.writer(GROUND_TRUTH_TOPIC, m.PoseStamped, reliable_qos(10))
        self._w_coll = node.writer(COLLISIONS_TOPIC, m.UInt32, reliable_qos(10))
        self._w_origin = node.writer(ODOM_ORIGIN_TOPIC, m.PoseStamped, latched_qos())
        self._w_ack = node.writer(RESET_DONE_TOPIC, m.Header, reliable_qos(10))
        self._r_cmd = node.reader(cfg.cmd_topic, m.Twist, reliable_qos(1000 if cfg.lockstep else 10))
        self._r_reset = node.reader(RESET_TOPIC, m.SimReset, reliable_qos(10))
        if cfg.lockstep:
            self._r_step = node.reader(STEP_TOPIC, m.SimStep, reliable_qos(100))
            self._w_step_done = node.writer(STEP_DONE_TOPIC, m.Header, reliable_qos(100))

    def close(self) -> None:
        if self._node is not None:
            self._node.close()
            self._node = None

    # ------------------------------------------------------------------ publishing
    def _publish_static(self) -> None:
        spec = self.sim.spec
        camera = getattr(spec, "camera_frame", None) or "camera_optical_frame"
        tf = convert.transform_message(spec.T_base_camera, self.sim.sim_time, "base_link", camera)
        self._w_tf_static.write(m.TFMessage([tf]))

    def _publish_state(self, stamp: float) -> None:
        pose, v, w = self.sim.odometry()
        if self._jumped:
            pose = self._odom_offset.compose(pose)
        self._w_odom.write(convert.odometry_message(pose, v, w, stamp))
        T = np.eye(4)
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        T[:2, :2] = [[c, -s], [s, c]]
        T[:2, 3] = [pose.x, pose.y]
        self._w_tf.write(m.TFMessage([convert.transform_message(T, stamp, "odom", "base_link")]))
        self._w_gt.write(convert.pose_stamped_message(self.sim.ground_truth_pose(), stamp))
        self._w_coll.write(m.UInt32(int(self.sim.collisions)))

    def _publish_frame(self, stamp: float) -> None:
        cfg = self.config
        if cfg.stop_images_at is not None and stamp >= cfg.stop_images_at:
            return
        obs = self.sim.observe()
        if not obs.frame_ok:  # the frame_drop fault: a dropped frame is a missing message
            return
        frame = getattr(self.sim.spec, "camera_frame", None) or "camera_optical_frame"
        self._w_rgb.write(convert.rgb_message(obs.rgb, stamp, frame))
        self._w_depth.write(convert.depth_message(obs.depth, stamp, frame))
        self._w_info.write(convert.camera_info_message(obs.intrinsics, stamp, frame))
        self.stats.frames += 1

    # ------------------------------------------------------------------ loop
    def _serve_reset(self, req: m.SimReset) -> None:
        pose = Pose2D(req.pose.x, req.pose.y, req.pose.theta) if req.use_pose else None
        seed = int(req.seed) if req.seed >= 0 else None
        self.sim.reset(pose, seed=seed)
        self._cmd = None
        self._jumped = False
        self.stats.resets += 1
        stamp = self.sim.sim_time
        self._w_origin.write(convert.pose_stamped_message(self.sim.odom_origin, stamp))
        self._w_ack.write(m.Header(m.Time.from_sec(stamp), str(int(req.request_id))))
        self._publish_state(stamp)
        self._publish_frame(stamp)

    def serve(self, on_ready: Any | None = None) -> ServeStats:
        """Serve until `stop_event` is set or `config.duration` passed; returns the counters."""
        cfg = self.config
        if self._node is None:
            self._open()
        sim = self.sim
        if not sim.is_connected:
            sim.reset()
        stamp = sim.sim_time
        self._w_origin.write(convert.pose_stamped_message(sim.odom_origin, stamp))
        self._publish_static()
        self._publish_state(stamp)
        self._publish_frame(stamp)
        if on_ready is not None:
            on_ready()
        if cfg.lockstep:
            return self._serve_lockstep()
        chunk = 1.0 / cfg.odom_hz  # [s] sim time per tick
        frame_every = max(1, round(cfg.odom_hz / cfg.camera_hz))
        wall_chunk = chunk / cfg.realtime_factor
        t0 = time.monotonic()
        deadline = t0 + wall_chunk
        end = None if cfg.duration is None else t0 + cfg.duration
        while not self.stop_event.is_set() and (end is None or time.monotonic() < end):
            for req in self._r_reset.take(N=8):
                if isinstance(req, m.SimReset):
                    self._serve_reset(req)
            now = time.monotonic()
            for tw in self._r_cmd.take(N=64):
                if isinstance(tw, m.Twist):
                    self._cmd = (float(tw.linear.x), float(tw.angular.z), now)
                    self.stats.twists += 1
            v = w = 0.0
            if self._cmd is not None and now - self._cmd[2] <= cfg.cmd_timeout:
                v, w = self._cmd[0], self._cmd[1]
            if not (math.isfinite(v) and math.isfinite(w)):
                v = w = 0.0
            sim.execute_twist(v, w, chunk)
            self.stats.ticks += 1
            stamp = sim.sim_time
            if cfg.jump_odometry_at is not None and not self._jumped and stamp >= cfg.jump_odometry_at:
                self._jumped = True
                self._odom_offset = Pose2D(cfg.odometry_jump, 0.0, 0.0)
            self._publish_state(stamp)
            if self.stats.ticks % frame_every == 0:
                self._publish_frame(stamp)
            now = time.monotonic()
            if now > deadline:
                self.stats.overruns += 1
                deadline = now + wall_chunk  # late: do not try to catch up with a burst
            else:
                time.sleep(deadline - now)
                deadline += wall_chunk
        return self.stats

    def _serve_lockstep(self) -> ServeStats:
        """Execute each announced profile in one piece (as `SimRobot.apply` does after its limiter), then
        publish the state and a frame and acknowledge the step; heartbeats (same stamps) while idle."""
        from collections import deque

        from robot_nav.robot.kinematics import wheel_speeds
        from robot_nav.robot.types import VelocityProfile

        cfg = self.config
        sim = self.sim
        assert self._node is not None
        t0 = time.monotonic()
        end = None if cfg.duration is None else t0 + cfg.duration
        next_state = next_frame = t0
        steps: deque[m.SimStep] = deque()
        twists: deque[tuple[float, float]] = deque()
        while not self.stop_event.is_set() and (end is None or time.monotonic() < end):
            self._node.wait(0.005)
            for req in self._r_reset.take(N=8):
                if isinstance(req, m.SimReset):
                    steps.clear()
                    twists.clear()
                    self._serve_reset(req)
            steps.extend(s for s in self._r_step.take(N=64) if isinstance(s, m.SimStep))
            for tw in self._r_cmd.take(N=4096):
                if isinstance(tw, m.Twist):
                    v, w = float(tw.linear.x), float(tw.angular.z)
                    twists.append((v, w) if math.isfinite(v) and math.isfinite(w) else (0.0, 0.0))
                    self.stats.twists += 1
            stepped = False
            while steps and len(twists) >= steps[0].samples:
                step = steps.popleft()
                n = max(1, int(step.samples))
                got = [twists.popleft() for _ in range(min(n, len(twists)))] or [(0.0, 0.0)]
                v = np.asarray([g[0] for g in got], dtype=np.float64)
                w = np.asarray([g[1] for g in got], dtype=np.float64)
                zero = np.zeros_like(v)
                wl, wr = wheel_speeds(v, w, sim.spec)
                sim.execute(
                    VelocityProfile(
                        float(step.dt),
                        v,
                        w,
                        zero,
                        zero,
                        zero,
                        zero,
                        np.asarray(wl),
                        np.asarray(wr),
                        float(v[-1]),
                        float(w[-1]),
                    )
                )
                self.stats.ticks += 1
                stamp = sim.sim_time
                if cfg.jump_odometry_at is not None and not self._jumped and stamp >= cfg.jump_odometry_at:
                    self._jumped = True
                    self._odom_offset = Pose2D(cfg.odometry_jump, 0.0, 0.0)
                self._publish_state(stamp)
                self._publish_frame(stamp)
                self._w_step_done.write(m.Header(m.Time.from_sec(stamp), str(int(step.step_id))))
                stepped = True
            now = time.monotonic()
            if stepped:
                next_state, next_frame = now + 1.0 / cfg.odom_hz, now + 1.0 / cfg.camera_hz
                continue
            if now >= next_state:  # heartbeat: the link is alive while the agent thinks
                self._publish_state(sim.sim_time)
                next_state = now + 1.0 / cfg.odom_hz
            if now >= next_frame:
                self._publish_frame(sim.sim_time)
                next_frame = now + 1.0 / cfg.camera_hz
        return self.stats


__all__ = [
    "COLLISIONS_TOPIC",
    "GROUND_TRUTH_TOPIC",
    "ODOM_ORIGIN_TOPIC",
    "RESET_DONE_TOPIC",
    "RESET_TOPIC",
    "STEP_DONE_TOPIC",
    "STEP_TOPIC",
    "ServeConfig",
    "ServeStats",
    "SimServer",
]
