"""Typed, frozen boundary dataclasses of the robot interface (REP-103: x forward, y left, z up, yaw CCW).

These are the contracts between the agent and any robot implementation (simulator or real driver).
All quantities are SI.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from robot_nav.errors import RobotNavError


class InvalidActionError(RobotNavError, ValueError):
    """An action contains a non-finite number or an out-of-domain value (e.g. kappa <= 0)."""


@dataclass(frozen=True)
class Pose2D:
    """A planar pose of `base_link` in some frame (`map` for ground truth, `odom` for odometry)."""

    x: float  # [m]
    y: float  # [m]
    yaw: float  # [rad], counter-clockwise from +x

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.yaw], dtype=np.float64)

    def compose(self, delta: Pose2D) -> Pose2D:
        """self (+) delta, with delta expressed in self's body frame."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        yaw = math.atan2(math.sin(self.yaw + delta.yaw), math.cos(self.yaw + delta.yaw))
        return Pose2D(self.x + c * delta.x - s * delta.y, self.y + s * delta.x + c * delta.y, yaw)

    def relative_to(self, origin: Pose2D) -> Pose2D:
        """This pose expressed in `origin`'s body frame (origin^-1 (+) self)."""
        c, s = math.cos(origin.yaw), math.sin(origin.yaw)
        dx, dy = self.x - origin.x, self.y - origin.y
        dyaw = math.atan2(math.sin(self.yaw - origin.yaw), math.cos(self.yaw - origin.yaw))
        return Pose2D(c * dx + s * dy, -s * dx + c * dy, dyaw)


@dataclass(frozen=True)
class Action:
    """One control step in the robot frame: move by (dx, dy, dtheta) over kappa * control_dt seconds.

    Feasibility (DESIGN.md): hypot(dx, dy) <= v_max * kappa * dt and |dtheta| <= omega_max * kappa * dt.
    Construction rejects non-finite numbers and kappa <= 0 with `InvalidActionError`; `Action.stop()` is
    the STOP action (zero motion for one step). See `robot_nav.robot.kinematics` for how dy is executed.
    """

    dx: float  # [m] forward displacement
    dy: float  # [m] leftward displacement (a diff-drive base executes it as an arc, see kinematics)
    dtheta: float  # [rad] heading change, CCW positive
    kappa: float = 1.0  # [-] duration of the step in units of control_dt
    stop: bool = False  # True: the agent's STOP decision (ends an episode)

    def __post_init__(self) -> None:
        for name in ("dx", "dy", "dtheta", "kappa"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise InvalidActionError(f"Action.{name} must be a real number, got {value!r}")
            if not math.isfinite(float(value)):
                raise InvalidActionError(f"Action.{name} must be finite, got {value!r}")
        if float(self.kappa) <= 0.0:
            raise InvalidActionError(f"Action.kappa must be > 0 (control periods), got {self.kappa!r}")

    @classmethod
    def make_stop(cls, kappa: float = 1.0) -> Action:
        return cls(0.0, 0.0, 0.0, kappa, stop=True)

    def as_array(self) -> np.ndarray:
        return np.array([self.dx, self.dy, self.dtheta, self.kappa], dtype=np.float64)


@dataclass(frozen=True)
class VelocityProfile:
    """A jerk-limited base velocity profile sampled at `dt`, as produced by the limiter.

    Arrays all have length N (samples at t = dt, 2 dt, ..., N dt; the state *after* each sample period).
    `commanded_*` is what the caller asked for (after mapping an action to a velocity target),
    the arrays are what is actually sent.
    """

    dt: float  # [s] sample period of the arrays
    v: np.ndarray  # [m/s] forward velocity, shape (N,)
    omega: np.ndarray  # [rad/s] yaw rate, shape (N,)
    accel: np.ndarray  # [m/s^2], shape (N,)
    alpha: np.ndarray  # [rad/s^2], shape (N,)
    jerk: np.ndarray  # [m/s^3], shape (N,)
    jerk_omega: np.ndarray  # [rad/s^3], shape (N,)
    wheel_left: np.ndarray  # [rad/s] left wheel angular speed, shape (N,)
    wheel_right: np.ndarray  # [rad/s] right wheel angular speed, shape (N,)
    commanded_v: float  # [m/s] velocity target requested before limiting
    commanded_omega: float  # [rad/s] yaw-rate target requested before limiting
    stop: bool = False  # the action was STOP (or an invalid action mapped to STOP)

    @property
    def duration(self) -> float:
        return float(self.dt * len(self.v))

    @property
    def n(self) -> int:
        return len(self.v)


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of the RGB-D camera (optical frame: x right, y down, z forward)."""

    width: int  # [px]
    height: int  # [px]
    fx: float  # [px]
    fy: float  # [px]
    cx: float  # [px]
    cy: float  # [px]
    near: float = 0.05  # [m] near clip of the depth sensor
    far: float = 10.0  # [m] far clip / max range; no return within it is reported as depth 0

    @classmethod
    def from_hfov(cls, width: int, height: int, hfov_deg: float, near: float = 0.05, far: float = 10.0):
        if not (0.0 < hfov_deg < 180.0):
            raise ValueError(f"hfov_deg must be in (0, 180), got {hfov_deg}")
        fx = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(width, height, fx, fx, (width - 1) / 2.0, (height - 1) / 2.0, near, far)

    @property
    def hfov(self) -> float:  # [rad]
        return 2.0 * math.atan(self.width / (2.0 * self.fx))

    @property
    def vfov(self) -> float:  # [rad]
        return 2.0 * math.atan(self.height / (2.0 * self.fy))

    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], dtype=np.float64)


@dataclass(frozen=True)
class Observation:
    """What a real robot senses; the only input of the agent. Ground truth is never in here."""

    stamp: float  # [s] monotonic time of the observation
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 [m], metric z-depth; invalid/no-return pixels = 0
    odom: Pose2D  # pose of base_link in the odom frame, integrated from noisy wheel encoders
    odom_v: float  # [m/s] forward velocity estimate from encoders
    odom_omega: float  # [rad/s] yaw-rate estimate from encoders
    intrinsics: CameraIntrinsics
    T_base_camera: np.ndarray  # (4, 4) pose of the camera optical frame in base_link
    frame_ok: bool = True  # False when the camera dropped this frame (rgb/depth are the last good ones)


@dataclass(frozen=True)
class GroundTruth:
    """Simulator-only truth, for metrics and training labels; never passed to the agent."""

    stamp: float  # [s]
    pose: Pose2D  # base_link in the map frame
    segmentation: np.ndarray  # (H, W) int32 instance ids; -1 = nothing
    instance_categories: dict[int, str] = field(default_factory=dict)  # instance id -> category name
    collisions: int = 0  # number of collision events since reset
