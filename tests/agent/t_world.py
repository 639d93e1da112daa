"""The analytic T-shaped world the agent tests drive in, and its robot.

The robot starts in the stem at the odom origin facing +x; the branches go to the left (y > 0) and right
(y < 0) in odom, each ending about 6 m to the side.
"""

from __future__ import annotations

from robot_nav.agent import PlannerLimits
from robot_nav.mapping.synthetic import SegmentWorld, SegmentWorldRobot, forward_camera
from robot_nav.robot.types import CameraIntrinsics, Pose2D

INTR = CameraIntrinsics.from_hfov(128, 128, 79.0)
CAM = forward_camera(0.6)
LIMITS = PlannerLimits(v_max=0.5, omega_max=2.0, control_dt=0.1, a_max=1.0, robot_radius=0.2)
T_WORLD = SegmentWorld.from_polylines(
    [
        [
            (-1.0, -0.8),
            (3.0, -0.8),
            (3.0, -6.0),
            (4.8, -6.0),
            (4.8, 6.0),
            (3.0, 6.0),
            (3.0, 0.8),
            (-1.0, 0.8),
        ],
        [(-1.0, -0.8), (-1.0, 0.8)],
    ]
)
ROBOT_RADIUS = 0.2  # [m]


def make_robot(
    start: Pose2D | None = None, odom_scale_std: float = 0.0, odom_yaw_drift: float = 0.0, seed: int = 0
) -> SegmentWorldRobot:
    """A robot in T_WORLD at `start` (default: the odom origin) with SegmentWorldRobot's odometry noise."""
    return SegmentWorldRobot(
        T_WORLD,
        INTR,
        CAM,
        start or Pose2D(0.0, 0.0, 0.0),
        radius=ROBOT_RADIUS,
        odom_scale_std=odom_scale_std,
        odom_yaw_drift=odom_yaw_drift,
        seed=seed,
    )
