"""The shared stop rule."""

from __future__ import annotations

import math

import pytest

from robot_nav.agent.stop import GoalSignal, StopConfig, StopReason, StopRule, ValueConcentration
from robot_nav.errors import ConfigError

FAR = GoalSignal(0.9, 3.0)
NEAR = GoalSignal(0.9, 0.5)
WEAK = GoalSignal(0.2, 0.5)


def test_goal_grounded_needs_confidence_distance_and_confirmation() -> None:
    rule = StopRule(StopConfig(confirm_steps=2))
    assert not rule.check(0, FAR, True).stop
    assert not rule.check(1, WEAK, True).stop
    assert not rule.check(2, NEAR, True).stop  # first grounded decision
    d = rule.check(3, NEAR, True)
    assert d.stop and d.reason is StopReason.GOAL_GROUNDED
    rule.reset()
    assert not rule.check(0, NEAR, True).stop


def test_grounding_streak_resets() -> None:
    rule = StopRule(StopConfig(confirm_steps=2))
    rule.check(0, NEAR, True)
    rule.check(1, FAR, True)
    assert not rule.check(2, NEAR, True).stop


def test_no_frontier_patience_and_step_limit() -> None:
    rule = StopRule(StopConfig(no_frontier_patience=3, max_steps=500))
    assert not rule.check(0, GoalSignal.none(), False).stop
    assert not rule.check(1, GoalSignal.none(), False).stop
    d = rule.check(2, GoalSignal.none(), False)
    assert d.stop and d.reason is StopReason.NO_FRONTIER
    rule = StopRule(StopConfig(max_steps=5))
    assert not rule.check(3, GoalSignal.none(), True).stop
    d = rule.check(4, GoalSignal.none(), True)
    assert d.stop and d.reason is StopReason.STEP_LIMIT


def test_value_concentration_cue_is_off_by_default() -> None:
    cue = ValueConcentration(0.95)
    assert not StopRule().check(0, GoalSignal(0.5, 2.0), True, cue).stop
    rule = StopRule(StopConfig(value_mass_threshold=0.8, value_confidence_floor=0.3))
    assert not rule.check(0, GoalSignal(0.1, 2.0), True, cue).stop  # too little grounding
    d = rule.check(1, GoalSignal(0.5, 2.0), True, cue)
    assert d.stop and d.reason is StopReason.VALUE_CONCENTRATED


def test_validation() -> None:
    with pytest.raises(ValueError, match="confidence"):
        GoalSignal(1.5, 1.0)
    with pytest.raises(ValueError, match="distance"):
        GoalSignal(0.5, math.nan)
    with pytest.raises(ConfigError, match="max_steps"):
        StopConfig(max_steps=0)
    with pytest.raises(ConfigError, match="value_mass_threshold"):
        StopConfig(value_mass_threshold=1.5)
