"""Lazy imports of optional heavy extras, each failing with a message that says how to install it."""

from __future__ import annotations

from typing import Any

from robot_nav.errors import ConfigError


def import_ray() -> Any:
    """The `ray` module (`--backend ray` of eval / collect), or a ConfigError naming the optional extra."""
    try:
        import ray
    except ImportError as exc:
        raise ConfigError(
            f"--backend ray needs Ray, which is not installed ({exc}): pip install 'robot_nav[ray]' "
            "(or pip install 'ray[default]>=2.40')"
        ) from None
    return ray


def require_cyclonedds() -> None:
    """ConfigError naming the optional extra unless the `cyclonedds` package (ROS 2 over DDS) imports."""
    try:
        import cyclonedds.domain  # noqa: F401
    except ImportError as exc:
        raise ConfigError(
            f"the ROS 2 driver and serve-sim need Cyclone DDS, which is not installed ({exc}): "
            "pip install 'robot_nav[ros2]' (or pip install cyclonedds)"
        ) from None


def require_rosbags() -> None:
    """ConfigError naming the optional extra unless `rosbags` (ROS 2 bag read / write) imports."""
    try:
        import rosbags.rosbag2  # noqa: F401
    except ImportError as exc:
        raise ConfigError(
            f"ROS 2 bags need rosbags, which is not installed ({exc}): pip install 'robot_nav[ros2]' "
            "(or pip install rosbags)"
        ) from None
