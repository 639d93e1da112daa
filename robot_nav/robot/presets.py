"""Published velocity limits of known robots whose URDFs carry no wheel velocity limits.

Used by `load_robot_spec` only when the URDF lacks `<limit velocity>` on the wheel joints and the user gave
no override; the choice is recorded in `RobotSpec.limit_notes`. Keys are the URDF's `<robot name>`.
Sources: ROBOTIS turtlebot3_teleop (see ../shared/robots/README.md).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PublishedLimits:
    v_max: float  # [m/s]
    omega_max: float  # [rad/s]
    label: str  # human-readable robot name used in limit notes
    source: str  # where the numbers come from


_TB3 = "ROBOTIS turtlebot3_teleop published maximum speeds"

PRESETS: dict[str, PublishedLimits] = {
    "turtlebot3_waffle": PublishedLimits(0.26, 1.82, "TurtleBot3 Waffle", _TB3),
    "turtlebot3_waffle_pi": PublishedLimits(0.26, 1.82, "TurtleBot3 Waffle Pi", _TB3),
    "turtlebot3_burger": PublishedLimits(0.22, 2.84, "TurtleBot3 Burger", _TB3),
}


def published_limits(robot_name: str) -> PublishedLimits | None:
    """The published limits for a URDF `<robot name>`, or None if the robot is unknown."""
    return PRESETS.get(robot_name)
