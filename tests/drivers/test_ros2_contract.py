"""The ROS 2 driver passes the driver contract against `robot-nav serve-sim` in another process (real DDS
transport on loopback)."""

from __future__ import annotations

import pytest

from robot_nav.drivers.ros2_robot import Ros2Config, Ros2Robot
from robot_nav.robot.contract import RobotContract, run_contract


def _robot(spec, domain: int) -> Ros2Robot:
    return Ros2Robot(spec, Ros2Config(domain_id=domain, sim_reset=True, connect_timeout=30.0))


def test_ros2_driver_passes_the_contract_against_serve_sim(served_domain, spec):
    rep = run_contract(lambda: _robot(spec, served_domain), spec)
    assert rep.samples > 100 and rep.stop_steps >= 1 and "close" in rep.checks


@pytest.mark.slow
class TestRos2Contract(RobotContract):
    @pytest.fixture(autouse=True)
    def _setup(self, spec, served_domain):
        self._spec, self._domain = spec, served_domain

    def make_robot(self):
        return _robot(self._spec, self._domain)

    def robot_spec(self):
        return self._spec
