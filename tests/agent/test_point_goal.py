"""The `pointgoal` ceiling: the goal position is given, no language; same mapper, planner and stop rule."""

from __future__ import annotations

import math

import numpy as np
import pytest
from t_world import LIMITS, make_robot

from robot_nav.agent import (
    VARIANTS,
    Agent,
    AgentConfig,
    Candidate,
    PointGoalConfig,
    PointGoalTerm,
    StepMode,
    StopReason,
    run_episode,
)
from robot_nav.errors import ConfigError
from robot_nav.mapping.synthetic import SegmentWorldRobot


def _robot() -> SegmentWorldRobot:
    return make_robot(seed=3)


@pytest.mark.parametrize("goal", [(3.9, 4.5), (3.9, -4.5)])
def test_point_goal_drives_to_the_given_goal_and_stops_there(goal: tuple[float, float]) -> None:
    agent = Agent(VARIANTS["pointgoal"], LIMITS)  # no reasoner: no language at all
    agent.reset("this text is ignored", point_goal=goal)
    robot = _robot()
    infos = []
    trace = run_episode(robot, agent, 250, on_step=lambda info, _: infos.append(info))
    assert trace.stopped and trace.stop_reason is StopReason.GOAL_GROUNDED
    assert math.dist((robot.odom.x, robot.odom.y), goal) <= agent.config.stop.stop_distance + 0.3
    # it went to the goal's branch, never into the other one
    ys = np.array([i.map_state.pose.y for i in infos])
    assert np.all(np.sign(goal[1]) * ys > -1.0)
    assert infos[-1].mode is StepMode.STOP and agent.terms[0].name == "point_goal"


def test_point_goal_needs_a_goal_and_no_language() -> None:
    agent = Agent(VARIANTS["pointgoal"], LIMITS)
    agent.reset("walk to the sofa")  # no goal given
    with pytest.raises(ConfigError, match="needs a goal"):
        agent.step(_robot().observe())
    with pytest.raises(ConfigError, match="finite"):
        agent.reset("", point_goal=(math.nan, 0.0))
    from robot_nav.agent.scoring import PriorTermConfig

    with pytest.raises(ConfigError, match="point-goal"):
        AgentConfig(variant="x", point_goal=PointGoalConfig(), prior=PriorTermConfig())
    with pytest.raises(ConfigError, match="w_goal"):
        PointGoalConfig(w_goal=-1.0)
    # language-guided variants ignore a point goal handed to them
    frontier = Agent(VARIANTS["frontier"], LIMITS)
    frontier.reset("", point_goal=(1.0, 2.0))
    assert frontier.point_goal is None


def test_point_goal_term_prefers_targets_near_the_goal() -> None:
    term = PointGoalTerm(PointGoalConfig(w_goal=2.0))
    empty = np.zeros((0, 3))

    def cand(target: tuple[float, float]) -> Candidate:
        return Candidate((), empty, np.zeros((0, 2)), target, 0.0, None)

    cands = [cand((0.0, 0.0)), cand((3.0, 4.0))]
    assert np.allclose(term.score(cands, None), 0.0)  # no goal yet: no opinion
    term.goal = (3.0, 4.0)
    assert term.score(cands, None) == pytest.approx([-10.0, 0.0])
