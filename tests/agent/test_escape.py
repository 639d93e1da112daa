"""AgentConfig.escape: a robot already inside its footprint of an obstacle ahead reverses out of it."""

from __future__ import annotations

import dataclasses
import math

import pytest

from robot_nav.agent import VARIANTS, Agent, PlannerLimits, StepMode
from robot_nav.agent.agent import EscapeConfig
from robot_nav.errors import ConfigError
from robot_nav.mapping.synthetic import SegmentWorld, SegmentWorldRobot, forward_camera
from robot_nav.robot.types import CameraIntrinsics, Pose2D

INTR = CameraIntrinsics.from_hfov(128, 128, 79.0)
CAM = forward_camera(0.6)
LIMITS = PlannerLimits(v_max=0.5, omega_max=2.0, control_dt=0.1, a_max=1.0, robot_radius=0.25)
ROOM = SegmentWorld.box_room(4.0, 3.0, 0.0, 0.0)  # x 0-4, y 0-3


def _agent(escape: EscapeConfig | None) -> Agent:
    cfg = dataclasses.replace(VARIANTS["frontier"], initial_spin=False, escape=escape)
    agent = Agent(cfg, LIMITS)
    agent.reset("")
    return agent


def test_a_robot_facing_a_wall_inside_its_footprint_backs_off_before_turning() -> None:
    start = Pose2D(3.82, 1.5, 0.0)  # centre 0.18 m from the wall at x = 4, facing it; footprint 0.25 m
    robot = SegmentWorldRobot(ROOM, INTR, CAM, start, radius=0.05, seed=1)
    agent = _agent(EscapeConfig())
    info = agent.step(robot.observe())
    assert info.mode is StepMode.ESCAPE
    assert info.action.dx < 0 and info.action.dy == 0 and info.action.dtheta == 0  # straight back
    for _ in range(12):  # it reverses until the footprint clears the wall, then plans again
        robot.apply(info.action)
        info = agent.step(robot.observe())
        if info.mode is not StepMode.ESCAPE:
            break
    assert info.mode is not StepMode.ESCAPE
    assert 4.0 - robot.odom.x >= LIMITS.robot_radius  # the body clears the wall now
    # without the option the same robot turns on the spot there (what sweeps its wheels into the wall)
    plain = _agent(None).step(SegmentWorldRobot(ROOM, INTR, CAM, start, radius=0.05, seed=1).observe())
    assert plain.mode is not StepMode.ESCAPE and plain.action.dx >= 0


def test_no_escape_in_the_open_or_from_an_obstacle_behind() -> None:
    open_robot = SegmentWorldRobot(ROOM, INTR, CAM, Pose2D(2.0, 1.5, 0.0), radius=0.05, seed=1)
    assert _agent(EscapeConfig()).step(open_robot.observe()).mode is not StepMode.ESCAPE
    agent = _agent(EscapeConfig())
    wall_ahead = SegmentWorldRobot(ROOM, INTR, CAM, Pose2D(3.82, 1.5, 0.0), radius=0.05, seed=1)
    agent.step(wall_ahead.observe())  # maps the wall
    # turned away from it (the wall now behind): forward motion leaves it, no reversing into the unknown
    behind = SegmentWorldRobot(ROOM, INTR, CAM, Pose2D(3.82, 1.5, math.pi), radius=0.05, seed=1)
    assert agent.step(behind.observe()).mode is not StepMode.ESCAPE
    with pytest.raises(ConfigError, match="speed"):
        EscapeConfig(speed=-1.0)
