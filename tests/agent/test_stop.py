"""The shared stop rule."""

from __future__ import annotations

import math

import pytest

from robot_nav.agent.stop import (
    GoalSignal,
    StopConfig,
    StopInputs,
    StopReason,
    StopRule,
    ValueConcentration,
    first_stop,
)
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


def test_grounding_needs_distinct_views_when_reported() -> None:
    rule = StopRule(StopConfig(confirm_steps=2, min_views=2))
    one = GoalSignal(0.9, 0.5, (1.0, 0.0), views=1)
    two = GoalSignal(0.9, 0.5, (1.0, 0.0), views=2)
    assert not rule.check(0, one, True).stop
    assert not rule.check(1, one, True).stop  # one viewpoint (e.g. turning in place) never stops
    assert not rule.check(2, two, True).stop
    d = rule.check(3, two, True)
    assert d.stop and d.reason is StopReason.GOAL_GROUNDED
    # a reasoner that does not report views is not gated
    rule = StopRule(StopConfig(confirm_steps=1, min_views=5))
    assert rule.check(0, NEAR, True).stop


def test_grounded_xy_must_stay_consistent() -> None:
    rule = StopRule(StopConfig(confirm_steps=2, consistency_radius=0.5))
    a = GoalSignal(0.9, 0.5, (1.0, 0.0))
    b = GoalSignal(0.9, 0.5, (-1.0, 2.0))  # a different place: restarts the streak
    assert not rule.check(0, a, True).stop
    assert not rule.check(1, b, True).stop
    d = rule.check(2, GoalSignal(0.9, 0.4, (-1.2, 2.1)), True)
    assert d.stop and d.reason is StopReason.GOAL_GROUNDED


def test_new_fields_validation() -> None:
    with pytest.raises(ValueError, match="views"):
        GoalSignal(0.5, 1.0, None, views=-1)
    with pytest.raises(ConfigError, match="min_views"):
        StopConfig(min_views=0)
    with pytest.raises(ConfigError, match="consistency_radius"):
        StopConfig(consistency_radius=0.0)


def test_goal_stop_needs_progress_through_earlier_clauses() -> None:
    rule = StopRule(StopConfig(confirm_steps=1, travel_per_clause=1.0))
    rule.reset(clauses=3)  # two clauses before the goal's: 2 m of travel first
    assert not rule.check(0, NEAR, True, travelled=0.3).stop  # the goal's category right by the start
    assert not rule.check(1, NEAR, True, travelled=1.9).stop
    d = rule.check(2, NEAR, True, travelled=2.1)
    assert d.stop and d.reason is StopReason.GOAL_GROUNDED
    rule.reset()  # a bare goal ("find a chair"): no travel needed
    assert rule.check(0, NEAR, True, travelled=0.0).stop
    rule.reset(clauses=3)
    assert rule.check(0, NEAR, True).stop  # travel not tracked: no gate
    with pytest.raises(ValueError, match="clauses"):
        rule.reset(clauses=0)
    with pytest.raises(ConfigError, match="travel_per_clause"):
        StopConfig(travel_per_clause=-1.0)


def test_first_stop_replays_the_rule() -> None:
    far = StopInputs(GoalSignal(0.9, 2.5, (3.0, 0.0), views=3), True, travelled=1.0)
    near = StopInputs(GoalSignal(0.9, 0.8, (3.0, 0.1), views=3), True, travelled=2.0)
    trace = [far, far, near, near, near]
    assert first_stop(StopConfig(), trace) == (3, StopReason.GOAL_GROUNDED)  # confirmed on the 2nd near
    assert first_stop(StopConfig(stop_distance=3.0), trace) == (1, StopReason.GOAL_GROUNDED)
    assert first_stop(StopConfig(confirm_steps=4), trace) == (4, StopReason.NONE)  # never within the trace
    # three clauses need 2 x 1 m of travel before the goal's clause: only reached at index 2
    assert first_stop(StopConfig(stop_distance=3.0, travel_per_clause=1.0), trace, clauses=3) == (
        3,
        StopReason.GOAL_GROUNDED,
    )
    lost = [StopInputs(GoalSignal.none(), False)] * 3
    assert first_stop(StopConfig(no_frontier_patience=2), lost) == (1, StopReason.NO_FRONTIER)
    assert first_stop(StopConfig(max_steps=2), [far] * 5)[1] is StopReason.STEP_LIMIT
