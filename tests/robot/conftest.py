"""Shared fixtures of the robot tests."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

from robot_nav import paths
from robot_nav.robot import RobotSpec, load_robot_spec


@pytest.fixture(scope="session")
def spec() -> RobotSpec:
    return load_robot_spec()


def tb3_urdf(model: str) -> Path:
    path = paths.shared_dir() / "robots" / "turtlebot3_description" / "urdf" / f"turtlebot3_{model}.urdf"
    if not path.is_file():
        pytest.skip(f"TurtleBot3 URDF not available at {path}")
    return path


@pytest.fixture(scope="session")
def waffle_spec() -> RobotSpec:
    return load_robot_spec(tb3_urdf("waffle_pi"))


@pytest.fixture(scope="session")
def burger_spec() -> RobotSpec:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # no camera: virtual camera warning
        return load_robot_spec(tb3_urdf("burger"))
