"""Fixtures of the driver-contract tests: our robot's spec and the built-in test room (session-cached)."""

from __future__ import annotations

import pytest

from robot_nav.robot.spec import load_robot_spec
from robot_nav.sim import build_test_room


@pytest.fixture(scope="session")
def spec():
    return load_robot_spec()


@pytest.fixture(scope="session")
def room():
    return build_test_room()
