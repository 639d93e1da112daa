"""Shared fixtures of the simulator tests: our robot's spec and the built-in test room (both cached)."""

from __future__ import annotations

import pytest

from robot_nav.robot.spec import load_robot_spec
from robot_nav.sim import SimConfig, SimRobot, build_test_room


@pytest.fixture(scope="session")
def spec():
    return load_robot_spec()


@pytest.fixture(scope="session")
def room():
    return build_test_room()


@pytest.fixture
def make_robot(spec, room):
    """Factory: make_robot(config) -> connected SimRobot, closed after the test."""
    made: list[SimRobot] = []

    def make(config: SimConfig | None = None, robot_spec=None) -> SimRobot:
        robot = SimRobot(robot_spec or spec, room, config or SimConfig.noiseless())
        robot.connect()
        made.append(robot)
        return robot

    yield make
    for robot in made:
        robot.close()
