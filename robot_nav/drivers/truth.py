"""`SimTruth`: the served simulator's ground truth, read from its `/sim/*` topics for the run's metrics.

The agent's driver (`Ros2Robot`) never subscribes to these topics; only the harness reads them, through
this class, exactly as it reads `SimRobot.ground_truth_pose()` in process. Like a `SimRobot` it is a
`robot_nav.robot.interface.GroundTruthSource` (ground_truth_pose, collisions, odometry errors, sim_time), and
a `GroundTruthStream` (`wait_ready`: the harness waits for the first messages before the episode).

`ros2_driver(config)` is the harness's robot factory for `robot-nav run --driver ros2`: it builds the
`Ros2Robot` (with `/sim/reset`) and, beside it, a `SimTruth` on the same domain.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from typing import Any

from robot_nav.drivers import convert
from robot_nav.drivers import ros2_msgs as m
from robot_nav.drivers.dds import DdsNode, latched_qos, reliable_qos, sensor_qos
from robot_nav.drivers.ros2_robot import Ros2Config, Ros2Robot
from robot_nav.drivers.serve_sim import COLLISIONS_TOPIC, GROUND_TRUTH_TOPIC, ODOM_ORIGIN_TOPIC
from robot_nav.errors import RobotNavError
from robot_nav.robot.types import Pose2D


class SimTruth:
    """Latest ground-truth pose, collision count and odometry of a served simulator (own participant)."""

    def __init__(self, spec: Any, domain_id: int, odom_topic: str = "/odom") -> None:
        self.spec = spec
        self.faults = None  # faults are the server's (serve-sim --fault); not counted here
        self._node = DdsNode(domain_id)
        self._r_gt = self._node.reader(GROUND_TRUTH_TOPIC, m.PoseStamped, reliable_qos(10))
        self._r_coll = self._node.reader(COLLISIONS_TOPIC, m.UInt32, reliable_qos(10))
        self._r_origin = self._node.reader(ODOM_ORIGIN_TOPIC, m.PoseStamped, latched_qos())
        self._r_odom = self._node.reader(odom_topic, m.Odometry, sensor_qos(10))
        self._lock = threading.Lock()
        self._gt: tuple[float, Pose2D] | None = None
        self._origin: Pose2D | None = None
        self._odom: Pose2D | None = None
        self._odom_stamp = -math.inf
        self._collisions = 0
        self._running = True
        self._thread = threading.Thread(target=self._loop, name="sim-truth", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while self._running:
            self._node.wait(0.02)
            with self._lock:
                for s in self._r_gt.take(N=64):
                    if isinstance(s, m.PoseStamped):
                        self._gt = (s.header.stamp.to_sec(), convert.pose2d_of(s.pose))
                for s in self._r_coll.take(N=64):
                    if isinstance(s, m.UInt32):
                        self._collisions = int(s.data)
                for s in self._r_origin.take(N=8):
                    if isinstance(s, m.PoseStamped):
                        self._origin = convert.pose2d_of(s.pose)
                for s in self._r_odom.take(N=64):
                    if isinstance(s, m.Odometry):
                        self._odom = convert.pose2d_of(s.pose.pose)
                        self._odom_stamp = max(self._odom_stamp, s.header.stamp.to_sec())

    def wait_ready(self, timeout: float = 10.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                if self._gt is not None and self._origin is not None:
                    return
            time.sleep(0.02)
        raise RobotNavError(
            f"no ground truth on {GROUND_TRUTH_TOPIC} / {ODOM_ORIGIN_TOPIC} within {timeout:g} s "
            "(is the other side robot-nav serve-sim?)"
        )

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=2.0)
        self._node.close()

    # ---------------------------------------------------------------- the ground truth the harness reads
    def ground_truth_pose(self) -> Pose2D:
        """The newest ground-truth pose, once it is as new as the newest odometry seen (both are published
        together each tick; waits at most 0.2 s for the ground truth to catch up)."""
        deadline = time.monotonic() + 0.2
        while True:
            with self._lock:
                if self._gt is None:
                    raise RobotNavError(f"no ground truth received on {GROUND_TRUTH_TOPIC}")
                if self._gt[0] >= self._odom_stamp or time.monotonic() > deadline:
                    return self._gt[1]
            time.sleep(0.002)

    @property
    def collisions(self) -> int:
        with self._lock:
            return self._collisions

    @property
    def sim_time(self) -> float:  # [s]
        with self._lock:
            return self._gt[0] if self._gt is not None else 0.0

    @property
    def odom_origin(self) -> Pose2D:
        with self._lock:
            return self._origin or Pose2D(0.0, 0.0, 0.0)

    def odometry_in_map(self) -> Pose2D:
        with self._lock:
            odom = self._odom or Pose2D(0.0, 0.0, 0.0)
        return self.odom_origin.compose(odom)

    def pose_estimate_error(self, estimate: Pose2D) -> tuple[float, float]:
        a, b = self.odom_origin.compose(estimate), self.ground_truth_pose()
        dyaw = math.atan2(math.sin(a.yaw - b.yaw), math.cos(a.yaw - b.yaw))
        return math.hypot(a.x - b.x, a.y - b.y), abs(dyaw)

    def odometry_error(self) -> float:
        with self._lock:
            odom = self._odom or Pose2D(0.0, 0.0, 0.0)
        return self.pose_estimate_error(odom)[0]

    def odometry_heading_error(self) -> float:
        with self._lock:
            odom = self._odom or Pose2D(0.0, 0.0, 0.0)
        return self.pose_estimate_error(odom)[1]


def ros2_driver(config: Ros2Config, ground_truth: bool = True) -> Any:
    """A robot factory for `execute_run`: (spec, run config, scene) -> (Ros2Robot, SimTruth or None).

    `ground_truth`: a served simulator (reset through /sim/reset, metrics from /sim/*); False: a real robot
    (no reset, no metrics)."""

    def make(spec: Any, run_config: Any, scene: Any) -> tuple[Ros2Robot, SimTruth | None]:
        del scene  # the served simulator has its own
        cfg = dataclasses.replace(config, control_dt=run_config.sim.control_dt, sim_reset=ground_truth)
        truth = SimTruth(spec, cfg.domain_id, cfg.odom_topic) if ground_truth else None
        return Ros2Robot(spec, cfg), truth

    return make


__all__ = ["SimTruth", "ros2_driver"]
