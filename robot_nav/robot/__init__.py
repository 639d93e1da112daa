"""The robot room: URDF spec via Pinocchio, diff-drive kinematics, Ruckig limiter, the Robot interface.

from robot_nav.robot import load_robot_spec, Limiter, Action
spec = load_robot_spec()                      # our robot, robots/rn_diffbot/rn_diffbot.urdf
profile = Limiter(spec).step(Action(0.05, 0.0, 0.1))
"""

from robot_nav.robot.interface import GroundTruthSource, GroundTruthStream, Robot
from robot_nav.robot.kinematics import action_to_twist, arc_endpoint, body_twist, wheel_speeds
from robot_nav.robot.limiter import Limiter, LimiterLimits, LimiterStats, violation_mask
from robot_nav.robot.presets import PRESETS, PublishedLimits, published_limits
from robot_nav.robot.pybullet_setup import (
    WheelDynamics,
    apply_wheel_dynamics,
    base_link_pose,
    load_robot,
    reset_base_pose,
    set_wheel_speeds,
    wheel_joint_indices,
)
from robot_nav.robot.spec import RobotConfig, RobotSpec, load_robot_spec
from robot_nav.robot.types import (
    Action,
    CameraIntrinsics,
    GroundTruth,
    InvalidActionError,
    Observation,
    Pose2D,
    VelocityProfile,
)

__all__ = [
    "PRESETS",
    "Action",
    "CameraIntrinsics",
    "GroundTruth",
    "GroundTruthSource",
    "GroundTruthStream",
    "InvalidActionError",
    "Limiter",
    "LimiterLimits",
    "LimiterStats",
    "Observation",
    "Pose2D",
    "PublishedLimits",
    "Robot",
    "RobotConfig",
    "RobotSpec",
    "VelocityProfile",
    "WheelDynamics",
    "action_to_twist",
    "apply_wheel_dynamics",
    "arc_endpoint",
    "base_link_pose",
    "body_twist",
    "load_robot",
    "load_robot_spec",
    "published_limits",
    "reset_base_pose",
    "set_wheel_speeds",
    "violation_mask",
    "wheel_joint_indices",
    "wheel_speeds",
]
