"""Closed loop in PyBullet: the frontier agent explores the built-in test room with noisy odometry.

Slow (renders and simulates ~100 steps): `python -m pytest tests/agent -m slow -q`.
"""

from __future__ import annotations

import numpy as np
import pytest

from robot_nav.agent import VARIANTS, Agent, PlannerLimits, run_episode

pytestmark = pytest.mark.slow


def test_frontier_agent_explores_test_room_with_noisy_odometry() -> None:
    sim_robot = pytest.importorskip("robot_nav.sim.sim_robot")
    test_room = pytest.importorskip("robot_nav.scenes.test_room")
    sim_config = pytest.importorskip("robot_nav.sim.config")
    spec_mod = pytest.importorskip("robot_nav.robot.spec")
    from robot_nav.robot.types import Pose2D

    spec = spec_mod.load_robot_spec()
    config = sim_config.SimConfig(render_segmentation=False, seed=7)
    robot = sim_robot.SimRobot(spec, test_room.build_test_room(), config)
    try:
        robot.connect()
        robot.reset(Pose2D(1.5, 2.5, 0.0), seed=7)
        agent = Agent(VARIANTS["frontier"], PlannerLimits.from_spec(spec, control_dt=config.control_dt))
        agent.reset("explore the room")
        trace = run_episode(robot, agent, 100)
        drift = robot.odometry_error()
    finally:
        robot.close()
    assert trace.n_steps >= 60  # the room is not exhausted immediately
    area = trace.explored_area
    assert area[-1] > 2.5 * area[0] and area[-1] > 12.0  # [m^2] of a 6 m x 5 m room
    assert trace.collisions is not None and trace.collisions <= 2
    path = np.hypot(*np.diff(trace.odom[:, :2], axis=0).T).sum()
    assert path > 1.5  # [m] it actually drove
    assert drift > 0.0  # odometry was noisy, and the agent only ever saw it
