"""`WatchedRobot`: the harness's proxy between the agent and the simulator. It hands the agent only what
`observe()` returns and keeps, beside it, the ground truth that metrics and recordings need, and an
independent count of profile samples outside the robot's limits."""

from __future__ import annotations

from typing import Any

import numpy as np

from robot_nav.robot.interface import Robot
from robot_nav.robot.limiter import LimiterLimits, violation_mask
from robot_nav.robot.types import Action, GroundTruth, Observation, Pose2D, VelocityProfile


class WatchedRobot(Robot):
    """Delegates to a SimRobot and remembers, per observation, the ground truth the metrics/recording need.

    The agent only ever receives what `observe()` returns (an Observation). `robot`: the robot the agent
    drives when it is not `sim` itself (a driver such as the ROS 2 one); `sim` is then the ground-truth
    source beside it (the served simulator's topics), or None when there is no ground truth (a real robot).
    """

    def __init__(self, sim: Any, record: bool, robot: Robot | None = None) -> None:
        self.sim = sim
        self.robot = robot if robot is not None else sim
        self.record = record
        self.last_obs: Observation | None = None
        self.last_gt: GroundTruth | None = None
        self.last_pose3d: np.ndarray | None = None
        self.last_odom_map: Pose2D | None = None
        self.gt_positions: list[tuple[float, float]] = []
        self.commands = 0  # [-] profiles the limiter sent to the motors
        self.limit_violations = 0  # [-] samples of those outside the robot's limits (expected 0)
        self._limits = LimiterLimits.from_spec(self.robot.spec)  # the spec's limits, checked independently

    def connect(self) -> None:
        self.robot.connect()

    def reset(self, pose: Pose2D | None = None, seed: int | None = None) -> Observation:
        self.gt_positions = []
        return self.robot.reset(pose, seed=seed)

    def observe(self) -> Observation:
        obs = self.robot.observe()
        self.last_obs = obs
        if self.sim is None:
            return obs
        pose = self.sim.ground_truth_pose()
        self.gt_positions.append((pose.x, pose.y))
        if self.record:
            self.last_gt = self.sim.ground_truth()
            self.last_pose3d = self.sim.base_pose_3d()
            self.last_odom_map = self.sim.odometry_in_map()
        return obs

    def apply(self, action: Action) -> VelocityProfile:
        """The simulator's apply, with an independent check of what left the limiter against the spec."""
        profile = self.robot.apply(action)
        self.commands += 1
        self.limit_violations += int(np.count_nonzero(violation_mask(profile, self._limits)))
        return profile

    def close(self) -> None:
        self.robot.close()

    @property
    def is_connected(self) -> bool:
        return self.robot.is_connected

    @property
    def collisions(self) -> int:
        return int(self.sim.collisions) if self.sim is not None else 0


__all__ = ["WatchedRobot"]
