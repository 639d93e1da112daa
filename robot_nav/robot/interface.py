"""The sim/real boundary: any robot (PyBullet simulation, a real driver, a log replay) implements `Robot`.

Beside the robot, the harness reads a `GroundTruthSource` for the metrics and recordings (the in-process
`SimRobot`, or `drivers.truth.SimTruth` for a served simulator); the agent never sees it. A source fed by
messages (`GroundTruthStream`) is waited on once before the episode starts.
"""

from __future__ import annotations

import abc
from types import TracebackType
from typing import Protocol, runtime_checkable

from robot_nav.robot.types import Action, Observation, Pose2D, VelocityProfile


class Robot(abc.ABC):
    """A differential-drive robot that senses RGB-D + odometry and executes limited velocity commands.

    Lifecycle: `connect()` (or `with robot:`), `reset(...)`, then alternate `observe()` / `apply(action)`,
    finally `close()`. `apply` returns the command actually sent after limiting, never the raw request.
    """

    @abc.abstractmethod
    def connect(self) -> None: ...

    @abc.abstractmethod
    def reset(self, pose: Pose2D | None = None, seed: int | None = None) -> Observation: ...

    @abc.abstractmethod
    def observe(self) -> Observation: ...

    @abc.abstractmethod
    def apply(self, action: Action) -> VelocityProfile:
        """Limit `action` into a feasible profile, execute it for one control step, return what was sent."""

    @abc.abstractmethod
    def close(self) -> None: ...

    @property
    @abc.abstractmethod
    def is_connected(self) -> bool: ...

    def __enter__(self) -> Robot:
        if not self.is_connected:
            self.connect()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


@runtime_checkable
class GroundTruthSource(Protocol):
    """The ground truth the harness reads beside a robot: the true pose, collisions, time and how far
    odometry (and an estimate in the odom frame) is from the truth."""

    @property
    def collisions(self) -> int: ...  # [-] collision events so far

    @property
    def sim_time(self) -> float: ...  # [s]

    @property
    def odom_origin(self) -> Pose2D: ...  # the true pose the odometry frame started at

    def ground_truth_pose(self) -> Pose2D: ...

    def odometry_in_map(self) -> Pose2D: ...  # the odometry pose in the world frame

    # [m], [rad] between a pose in the odometry frame and the true pose
    def pose_estimate_error(self, estimate: Pose2D) -> tuple[float, float]: ...

    def odometry_error(self) -> float: ...  # [m]

    def odometry_heading_error(self) -> float: ...  # [rad]

    def close(self) -> None: ...


@runtime_checkable
class GroundTruthStream(Protocol):
    """A ground-truth source fed by messages: `wait_ready` returns once the first have arrived (raises
    after `timeout` seconds without them)."""

    def wait_ready(self, timeout: float = 10.0) -> None: ...


__all__ = ["GroundTruthSource", "GroundTruthStream", "Robot"]
