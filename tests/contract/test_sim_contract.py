"""The simulator passes the driver contract (robot_nav.robot.contract), nominal and under faults."""

from __future__ import annotations

import numpy as np
import pytest

from robot_nav.robot.contract import (
    ContractError,
    RobotContract,
    check_camera_frame,
    check_observation,
    check_profile,
    run_contract,
)
from robot_nav.robot.guard import GuardedRobot
from robot_nav.robot.types import Action
from robot_nav.sim import SimConfig, SimRobot
from robot_nav.sim.faults import parse_faults


class TestSimContract(RobotContract):
    @pytest.fixture(autouse=True)
    def _setup(self, spec, room):
        self._spec, self._room = spec, room

    def make_robot(self):
        return SimRobot(self._spec, self._room, SimConfig())

    def robot_spec(self):
        return self._spec


def test_guarded_and_faulted_sim_pass_the_contract(spec, room):
    faults = parse_faults("frame_drop=0.3,depth_noise=0.02,latency=2,timing_jitter=0.3,weak_wheel=0.5")
    rep = run_contract(lambda: GuardedRobot(SimRobot(spec, room, SimConfig(faults=faults)), spec), spec)
    assert rep.samples > 100 and "close" in rep.checks


def test_contract_catches_broken_drivers(spec, room):
    """The checks can fail: a driver with a y-up camera, NaN depth, or an unlimited profile is caught."""
    robot = SimRobot(spec, room, SimConfig.noiseless())
    with robot:
        obs = robot.reset()
    flipped = obs.T_base_camera.copy()
    flipped[:3, 1] *= -1
    flipped[:3, 0] *= -1  # still a rotation (det +1) but y points up: not the optical convention
    with pytest.raises(ContractError, match="does not point down"):
        check_camera_frame(flipped)
    import dataclasses

    bad = dataclasses.replace(obs, depth=np.where(obs.depth > 0, np.nan, 0).astype(np.float32))
    with pytest.raises(ContractError, match="NaN"):
        check_observation(bad, spec)
    mm = dataclasses.replace(obs, depth=(obs.depth * 1000).astype(np.float32))  # millimetres
    with pytest.raises(ContractError, match="not metric"):
        check_observation(mm, spec)
    from robot_nav.robot.limiter import Limiter

    p = Limiter(spec).step(Action(0.06, 0, 0))
    with pytest.raises(ContractError, match="outside the limits"):
        check_profile(dataclasses.replace(p, v=p.v + 1.0), spec)
