"""The sim/real boundary: any robot (PyBullet simulation, a real driver, a log replay) implements `Robot`."""

from __future__ import annotations

import abc
from types import TracebackType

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
