"""`Ros2Robot`: the `Robot` interface over ROS 2 topics, spoken directly on DDS with Cyclone DDS (no rclpy).

    from robot_nav.drivers import Ros2Config, Ros2Robot
    with Ros2Robot(load_robot_spec("turtlebot3_waffle_pi.urdf"), Ros2Config(domain_id=30)) as robot:
        obs = robot.reset()
        robot.apply(Action(0.02, 0.0, 0.0))

Topics (ROS 2 names; DDS topic `rt/<name>`), all configurable in `Ros2Config`:

- publishes `geometry_msgs/Twist` on `cmd_topic` (default `/cmd_vel`, reliable): every sample of the
  limiter's profile at its sample period (0.01 s), so what the base receives is the jerk-limited profile;
- subscribes `nav_msgs/Odometry` (`/odom`), `sensor_msgs/Image` RGB and depth, `sensor_msgs/CameraInfo`
  with ROS 2's sensor QoS (best effort, keep last); intrinsics come from CameraInfo, the camera's
  extrinsics `T_base_camera` from the URDF spec.

What is checked and what happens on a fault (every error is a `Ros2Error`, a `RobotNavError`, whose
message names the topic and what happened; after a fault the driver sends zero velocity and keeps
sending it until `close()`):

- connect: each subscribed topic must deliver a message within `connect_timeout` and the command topic
  must have a subscriber, or `Ros2ConnectError` names the missing topics; the camera size must match the
  spec's camera (`Ros2ConnectError` otherwise);
- the link: no odometry for `link_timeout` (the robot's process died, the network dropped) or no image
  for `image_timeout` (the camera stopped) -> `Ros2LinkError`, zero velocity at once (from the driver's
  own control thread, not at the agent's next call);
- odometry jumps: consecutive odometry messages further apart than the robot can move
  (`v_max * dt + odom_jump_tolerance`, or the heading likewise) -> `OdometryJumpError`, zero velocity;
- stale observations: `observe()` whose newest image is older than `stale_timeout` -> `Ros2StaleError`;
  after an `apply` it waits up to `frame_wait` for a frame newer than the last one it returned;
- the agent stalls: no `apply` for `stall_timeout` after the last profile ended -> the watchdog
  decelerates with the limiter's STOP (jerk-limited) to standstill and holds zero (`watchdog_stops`
  counts it). Between steps, the last sample of the profile is repeated at the sample rate, which keeps a
  base's own `cmd_vel` timeout from firing mid-plan.

`reset()`: with `sim_reset` (a served simulator, robot_nav.drivers.serve_sim) the driver asks `/sim/reset`
to place the robot and reseed it and waits for the acknowledgement on `/sim/reset_done`; on a real robot it
stops the robot and starts from wherever it is (a requested pose cannot be enforced and is reported in
`notes`).
"""

from __future__ import annotations

import bisect
import math
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
from cyclonedds.internal import InvalidSample

from robot_nav.drivers import convert
from robot_nav.drivers import ros2_msgs as m
from robot_nav.drivers.dds import DdsNode, check_domain_id, reliable_qos, sensor_qos
from robot_nav.errors import ConfigError, RobotNavError
from robot_nav.robot.interface import Robot
from robot_nav.robot.types import Action, Observation, Pose2D, VelocityProfile


class Ros2Error(RobotNavError):
    """A ROS 2 driver fault; the message names the topic and what happened."""


class Ros2ConnectError(Ros2Error):
    """A topic never appeared (or does not fit the robot spec) at connect time."""


class Ros2LinkError(Ros2Error):
    """The link dropped: odometry or images stopped arriving."""


class OdometryJumpError(Ros2Error):
    """Odometry moved further between two messages than the robot can."""


class Ros2StaleError(Ros2Error):
    """The newest observation is older than allowed."""


@dataclass(frozen=True)
class Ros2Config:
    domain_id: int = 0  # [-] ROS_DOMAIN_ID of the robot
    cmd_topic: str = "/cmd_vel"
    odom_topic: str = "/odom"
    rgb_topic: str = "/camera/color/image_raw"
    depth_topic: str = "/camera/depth/image_raw"
    camera_info_topic: str = "/camera/color/camera_info"
    control_dt: float = 0.1  # [s] duration of an Action with kappa = 1
    sample_dt: float = 0.01  # [s] period of the published Twist samples (the limiter's sample period)
    connect_timeout: float = 10.0  # [s] every topic must deliver a message within this at connect
    link_timeout: float = 1.0  # [s] no odometry this long = link dropped
    image_timeout: float = 1.0  # [s] no RGB or depth image this long = camera stopped
    stale_timeout: float = 0.5  # [s] observe() refuses a newest image older than this
    frame_wait: float = 0.3  # [s] after apply, how long observe() waits for a newer frame
    stall_timeout: float = 1.0  # [s] no apply this long after a profile ended = agent stalled (decelerate)
    odom_jump_tolerance: float = 0.25  # [m] position jump beyond v_max * dt that counts as an odometry jump
    odom_yaw_jump_tolerance: float = 0.5  # [rad] heading jump beyond omega_max * dt likewise
    sync_tolerance: float = 0.05  # [s] RGB and depth stamps further apart than this: frame_ok = False
    sim_reset: bool = False  # reset() places the robot through /sim/reset (served simulator only)
    # lock step with `serve-sim --lockstep`: apply() announces its profile on /sim/step, sends the samples at
    # once and returns when /sim/step_done acknowledges it (the simulator waits for the agent; no hold, no
    # watchdog)
    lockstep: bool = False
    reset_timeout: float = 10.0  # [s] wait for /sim/reset_done

    def __post_init__(self) -> None:
        check_domain_id(self.domain_id)
        for name in ("cmd_topic", "odom_topic", "rgb_topic", "depth_topic", "camera_info_topic"):
            v = getattr(self, name)
            if not isinstance(v, str) or not v.strip("/") or " " in v:
                raise ConfigError(f"Ros2Config.{name} must be a ROS 2 topic name like /cmd_vel, got {v!r}")
        for name in (
            "control_dt",
            "sample_dt",
            "connect_timeout",
            "link_timeout",
            "image_timeout",
            "stale_timeout",
            "frame_wait",
            "stall_timeout",
            "odom_jump_tolerance",
            "odom_yaw_jump_tolerance",
            "sync_tolerance",
            "reset_timeout",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ConfigError(f"Ros2Config.{name} must be a finite number > 0, got {v!r}")
        if self.sample_dt > self.control_dt:
            raise ConfigError(
                f"Ros2Config.sample_dt ({self.sample_dt}) must not exceed control_dt ({self.control_dt})"
            )


@dataclass(frozen=True)
class _Stamped:
    stamp: float  # [s] header stamp (the robot's clock)
    rx: float  # [s] local monotonic receive time
    msg: Any


class Ros2Robot(Robot):
    """A ROS 2 robot as a `Robot` (see the module docstring for topics, checks and faults)."""

    def __init__(self, spec: Any, config: Ros2Config | None = None) -> None:
        self.spec = spec
        self.config = config or Ros2Config()
        self.notes: list[str] = []
        self.watchdog_stops = 0  # [-] times the watchdog decelerated a stalled agent's robot
        self.twists_sent = 0  # [-] Twist messages published
        self._node: DdsNode | None = None
        self._thread: threading.Thread | None = None
        self._running = False
        self._closed = False
        self._cv = threading.Condition()
        self._fault: Ros2Error | None = None
        self._odom: deque[_Stamped] = deque(maxlen=400)
        self._rgb: deque[_Stamped] = deque(maxlen=4)
        self._depth: deque[_Stamped] = deque(maxlen=8)
        self._info: _Stamped | None = None
        self._reset_ack: dict[int, float] = {}
        self._plan: deque[tuple[float, float]] = deque()  # (v, omega) samples still to publish
        self._plan_done = threading.Event()
        self._plan_end = time.monotonic()  # [s] monotonic time the last profile finished
        self._hold = (0.0, 0.0)  # (v, omega) repeated between profiles
        self._watchdog_active = False
        self._wd_time = 0.0  # [s] monotonic time of the watchdog's last sample
        self._limiter: Any | None = None
        self._limiter_lock = threading.Lock()
        self._last_stamp = -math.inf  # stamp of the last observation returned
        self._applied_since_obs = False
        self._min_stamp = -math.inf  # observations must be at least this new (after a reset)
        self._reset_id = 0
        self._step_id = 0
        self._step_ack: dict[int, float] = {}
        self._resetting = False  # a /sim/reset is under way: odometry restarts at zero, no jump check
        self.intrinsics: Any | None = None
        self.T_base_camera = np.asarray(spec.T_base_camera, dtype=np.float64)

    # ------------------------------------------------------------------ lifecycle
    @property
    def is_connected(self) -> bool:
        return self._node is not None and not self._closed

    def connect(self) -> None:
        if self._closed:
            raise Ros2Error("Ros2Robot.connect after close()")
        if self._node is not None:
            return
        from robot_nav.robot.limiter import Limiter

        cfg = self.config
        self._limiter = Limiter(self.spec, control_dt=cfg.control_dt, sample_dt=cfg.sample_dt)
        node = DdsNode(cfg.domain_id)
        self._node = node
        # lock step: no sample of a step may be overwritten before the simulator took it
        self._cmd = node.writer(cfg.cmd_topic, m.Twist, reliable_qos(1000 if cfg.lockstep else 10))
        self._readers = [
            (node.reader(cfg.odom_topic, m.Odometry, sensor_qos(50)), self._on_odom),
            (node.reader(cfg.rgb_topic, m.Image, sensor_qos(2)), self._on_rgb),
            (node.reader(cfg.depth_topic, m.Image, sensor_qos(2)), self._on_depth),
            (node.reader(cfg.camera_info_topic, m.CameraInfo, sensor_qos(1)), self._on_info),
        ]
        if cfg.sim_reset:
            self._reset_writer = node.writer("/sim/reset", m.SimReset, reliable_qos(10))
            self._readers.append((node.reader("/sim/reset_done", m.Header, reliable_qos(10)), self._on_ack))
        if cfg.lockstep:
            self._step_writer = node.writer("/sim/step", m.SimStep, reliable_qos(100))
            self._readers.append(
                (node.reader("/sim/step_done", m.Header, reliable_qos(100)), self._on_step_ack)
            )
        self._running = True
        self._thread = threading.Thread(target=self._loop, name="ros2-robot", daemon=True)
        self._thread.start()
        try:
            self._wait_for_topics()
        except BaseException:
            self.close()
            raise

    def _wait_for_topics(self) -> None:
        cfg = self.config
        deadline = time.monotonic() + cfg.connect_timeout
        wanted = {
            cfg.odom_topic: ("nav_msgs/Odometry", lambda: bool(self._odom)),
            cfg.rgb_topic: ("sensor_msgs/Image", lambda: bool(self._rgb)),
            cfg.depth_topic: ("sensor_msgs/Image", lambda: bool(self._depth)),
            cfg.camera_info_topic: ("sensor_msgs/CameraInfo", lambda: self._info is not None),
        }
        missing: list[str] = []
        with self._cv:
            while time.monotonic() < deadline:
                missing = [f"{t} ({k})" for t, (k, have) in wanted.items() if not have()]
                cmd_ok = self._cmd.get_publication_matched_status().current_count > 0
                reset_ok = not cfg.sim_reset or (
                    self._reset_writer.get_publication_matched_status().current_count > 0
                )
                step_ok = (
                    not cfg.lockstep or self._step_writer.get_publication_matched_status().current_count > 0
                )
                if not missing and cmd_ok and reset_ok and step_ok:
                    break
                self._cv.wait(0.05)
            else:
                cmd_ok = self._cmd.get_publication_matched_status().current_count > 0
                reset_ok = not cfg.sim_reset or (
                    self._reset_writer.get_publication_matched_status().current_count > 0
                )
                step_ok = (
                    not cfg.lockstep or self._step_writer.get_publication_matched_status().current_count > 0
                )
        problems = [f"no message on {t}" for t in missing]
        if not cmd_ok:
            problems.append(f"nothing subscribes to {cfg.cmd_topic} (geometry_msgs/Twist)")
        if not reset_ok:
            problems.append("nothing serves /sim/reset (is robot-nav serve-sim running?)")
        if not step_ok:
            problems.append("nothing serves /sim/step (lock step needs robot-nav serve-sim --lockstep)")
        if problems:
            raise Ros2ConnectError(
                f"ROS 2 robot on domain {cfg.domain_id}: " + "; ".join(problems) + f" within "
                f"{cfg.connect_timeout:g} s (check ROS_DOMAIN_ID, CYCLONEDDS_URI and the topic names)"
            )
        assert self._info is not None
        spec_intr = self.spec.intrinsics
        try:
            intr = convert.intrinsics_from_camera_info(self._info.msg, spec_intr.near, spec_intr.far)
        except convert.MessageError as exc:
            raise Ros2ConnectError(f"{cfg.camera_info_topic}: {exc}") from None
        if (intr.width, intr.height) != (spec_intr.width, spec_intr.height):
            raise Ros2ConnectError(
                f"{cfg.camera_info_topic}: camera {intr.width}x{intr.height} != the robot spec's "
                f"{spec_intr.width}x{spec_intr.height} (resize the camera stream to it, e.g. with "
                "image_proc's resize node)"
            )
        self.intrinsics = intr

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._node is not None:
            try:
                for _ in range(3):  # leave the robot standing (reliable writer: the base gets it)
                    self._cmd.write(m.Twist())
            finally:
                self._node.close()
                self._node = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass

    # ------------------------------------------------------------------ receive / control thread
    def _on_odom(self, msg: m.Odometry, rx: float) -> None:
        stamp = msg.header.stamp.to_sec()
        try:
            pose = convert.pose2d_of(msg.pose.pose)
        except convert.MessageError as exc:
            self._set_fault(OdometryJumpError(f"{self.config.odom_topic}: {exc}"))
            return
        if self._odom and not self._resetting:
            self._check_jump(self._odom[-1], pose, stamp)
        twist = msg.twist.twist
        self._odom.append(_Stamped(stamp, rx, (pose, float(twist.linear.x), float(twist.angular.z))))

    def _check_jump(self, prev: _Stamped, pose: Pose2D, stamp: float) -> None:
        cfg = self.config
        p0: Pose2D = prev.msg[0]
        dt = max(stamp - prev.stamp, 0.0)
        dist = math.hypot(pose.x - p0.x, pose.y - p0.y)
        dyaw = abs(math.atan2(math.sin(pose.yaw - p0.yaw), math.cos(pose.yaw - p0.yaw)))
        max_dist = self.spec.v_max * dt + cfg.odom_jump_tolerance
        max_yaw = self.spec.omega_max * dt + cfg.odom_yaw_jump_tolerance
        if dist > max_dist or dyaw > max_yaw:
            self._set_fault(
                OdometryJumpError(
                    f"{cfg.odom_topic}: odometry jumped {dist:.3f} m / {dyaw:.3f} rad in {dt:.3f} s "
                    f"(at most {max_dist:.3f} m / {max_yaw:.3f} rad possible): stopped the robot"
                )
            )

    def _on_rgb(self, msg: m.Image, rx: float) -> None:
        self._rgb.append(_Stamped(msg.header.stamp.to_sec(), rx, msg))

    def _on_depth(self, msg: m.Image, rx: float) -> None:
        self._depth.append(_Stamped(msg.header.stamp.to_sec(), rx, msg))

    def _on_info(self, msg: m.CameraInfo, rx: float) -> None:
        self._info = _Stamped(msg.header.stamp.to_sec(), rx, msg)

    def _on_ack(self, msg: m.Header, rx: float) -> None:
        try:
            self._reset_ack[int(msg.frame_id)] = msg.stamp.to_sec()
        except ValueError:
            pass

    def _on_step_ack(self, msg: m.Header, rx: float) -> None:
        try:
            self._step_ack[int(msg.frame_id)] = msg.stamp.to_sec()
        except ValueError:
            pass

    def _set_fault(self, fault: Ros2Error) -> None:
        """Latch the first fault, drop the plan and stop the robot (called with self._cv held)."""
        if self._fault is None:
            self._fault = fault
        self._plan.clear()
        self._plan_done.set()
        self._publish(0.0, 0.0)
        self._cv.notify_all()

    def _publish(self, v: float, omega: float) -> None:
        if self._node is None:
            return
        self._cmd.write(m.Twist(m.Vector3(float(v), 0.0, 0.0), m.Vector3(0.0, 0.0, float(omega))))
        self.twists_sent += 1

    def _drain(self) -> None:
        rx = time.monotonic()
        for reader, handler in self._readers:
            for sample in reader.take(N=64):
                if not isinstance(sample, InvalidSample):  # instance-state notices (a writer left)
                    handler(sample, rx)

    def _loop(self) -> None:
        cfg = self.config
        dt = cfg.sample_dt
        next_tick = time.monotonic()
        while self._running:
            node = self._node
            if node is None:
                break
            node.wait(max(0.0, min(next_tick - time.monotonic(), dt)))
            with self._cv:
                self._drain()
                self._cv.notify_all()
                now = time.monotonic()
                if now < next_tick:
                    continue
                next_tick = max(next_tick + dt, now - dt)  # no burst of catch-up samples after a hiccup
                self._check_link(now)
                if self._fault is not None:
                    if not cfg.lockstep:
                        self._publish(0.0, 0.0)
                    continue
                if cfg.lockstep:  # the simulator moves only on apply's samples
                    continue
                if self._plan:
                    v, w = self._plan.popleft()
                    self._publish(v, w)
                    self._hold = (v, w)
                    if not self._plan:
                        self._plan_end = now + dt
                        self._plan_done.set()
                    continue
                if not self._watchdog_active and now - self._plan_end > cfg.stall_timeout:
                    if abs(self._hold[0]) > 1e-9 or abs(self._hold[1]) > 1e-9:
                        self.watchdog_stops += 1
                    self._watchdog_active = True
                    self._wd_time = now - dt
                if self._watchdog_active:
                    self._hold = self._watchdog_sample(now)
                self._publish(*self._hold)

    def _watchdog_sample(self, now: float) -> tuple[float, float]:
        """The jerk-limited STOP's sample at wall time `now` (limiter state follows), zero once standing.
        The limiter advances by the time since the last sample, so a late tick does not slow the stop."""
        last, self._wd_time = self._wd_time, now
        if abs(self._hold[0]) <= 1e-9 and abs(self._hold[1]) <= 1e-9:
            return 0.0, 0.0
        cfg = self.config
        elapsed = min(max(now - last, cfg.sample_dt), cfg.control_dt)
        with self._limiter_lock:
            assert self._limiter is not None
            p = self._limiter.step(Action.make_stop(elapsed / cfg.control_dt))
        v, w = float(p.v[-1]), float(p.omega[-1])
        return (0.0 if abs(v) < 1e-6 else v), (0.0 if abs(w) < 1e-6 else w)

    def _check_link(self, now: float) -> None:
        cfg = self.config
        if self._fault is not None or not self._odom or not self._rgb or not self._depth:
            return
        silent = now - self._odom[-1].rx
        quiet = {t: now - b[-1].rx for t, b in ((cfg.rgb_topic, self._rgb), (cfg.depth_topic, self._depth))}
        camera_out = [t for t, q in quiet.items() if q > cfg.image_timeout]
        # everything quiet (odometry too, for half its timeout): the link or the process, not the camera
        if silent > cfg.link_timeout or (camera_out and silent > 0.5 * cfg.link_timeout):
            self._set_fault(
                Ros2LinkError(
                    f"{cfg.odom_topic}: no odometry for {silent:.2f} s (and no image for "
                    f"{min(quiet.values()):.2f} s): the robot's publisher died or the link dropped; "
                    "stopped the robot"
                )
            )
        elif camera_out:
            topic = camera_out[0]
            self._set_fault(
                Ros2LinkError(
                    f"{topic}: no image for {quiet[topic]:.2f} s (image_timeout {cfg.image_timeout:g} s) "
                    "while odometry arrives: the camera stopped; stopped the robot"
                )
            )

    # ------------------------------------------------------------------ Robot interface
    def _check_usable(self, what: str) -> None:
        if self._closed:
            raise Ros2Error(f"Ros2Robot.{what} after close()")
        if self._node is None:
            raise Ros2Error(f"Ros2Robot.{what} before connect()")
        if self._fault is not None:
            raise self._fault

    def reset(self, pose: Pose2D | None = None, seed: int | None = None) -> Observation:
        if self._node is None and not self._closed:
            self.connect()
        self._check_usable("reset")
        cfg = self.config
        with self._cv:
            self._plan.clear()
            self._plan_done.set()
            self._hold = (0.0, 0.0)
            self._watchdog_active = True  # hold zero until the first apply
        if cfg.sim_reset:
            self._reset_id += 1
            rid = self._reset_id
            req = m.SimReset(rid, pose is not None, m.Pose2D(*(pose.as_array() if pose else (0, 0, 0))))
            req.seed = -1 if seed is None else int(seed)
            with self._cv:
                self._resetting = True
            self._reset_writer.write(req)
            deadline = time.monotonic() + cfg.reset_timeout
            with self._cv:
                try:
                    while rid not in self._reset_ack:
                        if self._fault is not None:
                            raise self._fault
                        if time.monotonic() > deadline:
                            raise Ros2Error(f"/sim/reset: no acknowledgement within {cfg.reset_timeout:g} s")
                        self._cv.wait(0.05)
                finally:
                    self._resetting = False
                # the simulator zeroed odometry: keep only what it sent after the reset
                t_reset = self._min_stamp = self._reset_ack[rid]
                for buf in (self._odom, self._rgb, self._depth):
                    kept = [s for s in buf if s.stamp >= t_reset]
                    buf.clear()
                    buf.extend(kept)
        elif pose is not None:
            self.notes.append(f"reset pose {pose} ignored: a real robot starts where it stands")
        with self._limiter_lock:
            assert self._limiter is not None
            self._limiter.reset(0.0, 0.0)
        self._applied_since_obs = True  # the first observe waits for a fresh frame
        return self.observe()

    def _newest_frame(self) -> tuple[_Stamped, _Stamped, bool]:
        """Newest RGB frame, the depth frame nearest to it, whether they agree in time (self._cv held)."""
        rgb = self._rgb[-1]
        depth = min(self._depth, key=lambda d: abs(d.stamp - rgb.stamp))
        return rgb, depth, abs(depth.stamp - rgb.stamp) <= self.config.sync_tolerance

    def _odom_at(self, stamp: float) -> _Stamped:
        """The odometry message nearest in time to `stamp` (self._cv held)."""
        stamps = [o.stamp for o in self._odom]
        i = bisect.bisect_left(stamps, stamp)
        cands = [self._odom[j] for j in (i - 1, i) if 0 <= j < len(stamps)]
        return min(cands, key=lambda o: abs(o.stamp - stamp))

    def observe(self) -> Observation:
        self._check_usable("observe")
        cfg = self.config
        with self._cv:

            def ready() -> bool:
                if self._fault is not None or not self._rgb or not self._depth or not self._odom:
                    return self._fault is not None
                stamp = self._rgb[-1].stamp
                if stamp < self._min_stamp:
                    return False
                return not self._applied_since_obs or stamp > self._last_stamp

            waited = self._cv.wait_for(ready, timeout=max(cfg.frame_wait, cfg.stale_timeout))
            if self._fault is not None:
                raise self._fault
            if not self._rgb or not self._depth or not self._odom or self._rgb[-1].stamp < self._min_stamp:
                self._set_fault(Ros2StaleError(f"{cfg.rgb_topic}: no frame after the reset (stopped)"))
                raise self._fault  # type: ignore[misc]
            rgb_s, depth_s, in_sync = self._newest_frame()
            now = time.monotonic()
            age, odom_age = now - rgb_s.rx, now - self._odom[-1].rx
            if age > cfg.stale_timeout:
                if odom_age > cfg.stale_timeout:  # everything went quiet: the link, not the camera
                    err: Ros2Error = Ros2LinkError(
                        f"{cfg.odom_topic} and {cfg.rgb_topic}: nothing received for "
                        f"{min(age, odom_age):.2f} s: "
                        "the robot's publisher died or the link dropped; stopped the robot"
                    )
                else:
                    err = Ros2StaleError(
                        f"{cfg.rgb_topic}: newest image is {age:.2f} s old "
                        f"(stale_timeout {cfg.stale_timeout:g} s): stopped the robot"
                    )
                self._set_fault(err)
                raise err
            del waited
            odom = self._odom_at(rgb_s.stamp)
            self._applied_since_obs = False
        intr = self.intrinsics
        try:
            rgb = convert.decode_rgb(rgb_s.msg)
            depth = convert.decode_depth(depth_s.msg, intr.far)
        except convert.MessageError as exc:
            raise Ros2Error(f"{cfg.rgb_topic} / {cfg.depth_topic}: {exc}") from None
        if rgb.shape[:2] != (intr.height, intr.width) or depth.shape != (intr.height, intr.width):
            raise Ros2Error(
                f"image size {rgb.shape[1]}x{rgb.shape[0]} / depth {depth.shape[1]}x{depth.shape[0]} != "
                f"CameraInfo's {intr.width}x{intr.height}"
            )
        pose, v, w = odom.msg
        stamp = max(rgb_s.stamp, self._last_stamp)
        self._last_stamp = stamp
        return Observation(
            stamp=float(stamp),
            rgb=rgb,
            depth=depth,
            odom=pose,
            odom_v=float(v),
            odom_omega=float(w),
            intrinsics=intr,
            T_base_camera=self.T_base_camera.copy(),
            frame_ok=bool(in_sync),
        )

    def apply(self, action: Action) -> VelocityProfile:
        """Limit `action`, publish its samples at the sample rate, return when the last one is out."""
        self._check_usable("apply")
        with self._limiter_lock:
            assert self._limiter is not None
            profile = self._limiter.step(action)
        v_s, w_s = np.asarray(profile.v, float).tolist(), np.asarray(profile.omega, float).tolist()
        samples = list(zip(v_s, w_s, strict=True))
        if self.config.lockstep:
            return self._apply_lockstep(profile)
        with self._cv:
            if self._fault is not None:
                raise self._fault
            self._plan_done.clear()
            self._plan = deque(samples)
            self._watchdog_active = False
            self._applied_since_obs = True
        if not self._plan_done.wait(timeout=profile.duration + self.config.link_timeout + 1.0):
            with self._cv:
                self._set_fault(Ros2Error(f"{self.config.cmd_topic}: the control thread stopped publishing"))
        if self._fault is not None:
            raise self._fault
        return profile

    def _apply_lockstep(self, profile: VelocityProfile) -> VelocityProfile:
        """Announce the profile on /sim/step, send its samples at once, wait for /sim/step_done."""
        cfg = self.config
        with self._cv:
            if self._fault is not None:
                raise self._fault
            self._step_id += 1
            sid = self._step_id
            self._step_writer.write(m.SimStep(sid, profile.n, float(profile.dt)))
            for v, w in zip(np.asarray(profile.v, float), np.asarray(profile.omega, float), strict=True):
                self._publish(float(v), float(w))
            self._applied_since_obs = True
            done = self._cv.wait_for(
                lambda: self._fault is not None or sid in self._step_ack,
                timeout=cfg.link_timeout + 1.0 + 20.0 * profile.duration,
            )
            if self._fault is not None:
                raise self._fault
            if not done:
                self._set_fault(Ros2LinkError(f"/sim/step: step {sid} not acknowledged (lock step)"))
                raise self._fault  # type: ignore[misc]
            self._min_stamp = self._step_ack.pop(sid)
        return profile


__all__ = [
    "OdometryJumpError",
    "Ros2Config",
    "Ros2ConnectError",
    "Ros2Error",
    "Ros2LinkError",
    "Ros2Robot",
    "Ros2StaleError",
]
