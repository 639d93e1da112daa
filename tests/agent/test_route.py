from __future__ import annotations

import math

import numpy as np
import pytest

from robot_nav.agent.interfaces import RouteState, RouteStep, ScoreContext
from robot_nav.agent.planner import Candidate
from robot_nav.agent.route import RouteConfig, RouteTerm, RouteTracker, path_heading, route_steps
from robot_nav.errors import ConfigError
from robot_nav.language.prior import LandmarkEvidence
from robot_nav.language.text import parse_instruction
from robot_nav.robot.types import Pose2D


def _steps(text: str) -> list[tuple[str | None, tuple[str, ...]]]:
    return [(s.turn, s.phrases) for s in route_steps(parse_instruction(text))]


def test_route_steps_follow_the_clauses_in_order():
    assert _steps(
        "Turn to your left. Next, move out into the hall. Hang a right and step into the bedroom."
    ) == [
        ("left", ()),
        (None, ("hall",)),  # "Next" alone is dropped
        ("right", ()),  # the splitter makes "and step into ..." a clause of its own
        (None, ("bedroom",)),
    ]
    # a turn *at* a landmark: reach it first, then turn
    assert _steps("turn left at the sofa and stop by the bed") == [
        (None, ("sofa",)),
        ("left", ()),
        (None, ("bed",)),
    ]
    assert _steps("once you enter the kitchen, take a right")[:2] == [(None, ("kitchen",)), ("right", ())]
    steps = route_steps(parse_instruction("Walk past the table. Stop at the bed."))
    assert steps[-1].stop and steps[-1].phrases == ("bed",)
    assert route_steps(parse_instruction("")) == ()


def _ev(phrase, confidence=0.9, distance=1.0, coverage=0.1):
    return LandmarkEvidence(phrase, confidence, distance, coverage)


def _drive(tracker, xs, y=0.0, yaw=0.0, evidence=()):
    state = None
    for x in xs:
        state = tracker.update(Pose2D(x, y, yaw), evidence)
    return state


def test_tracker_advances_on_a_near_landmark_only():
    steps = route_steps(parse_instruction("walk past the sofa, go into the kitchen and stop by the bed"))
    assert [s.phrases for s in steps] == [("sofa",), ("kitchen",), ("bed",)]
    t = RouteTracker()
    t.reset(steps)
    assert t.update(Pose2D(0, 0, 0), [_ev("sofa", distance=3.0)]).index == 0  # too far
    assert t.update(Pose2D(0, 0, 0), [_ev("sofa", confidence=0.4)]).index == 0  # not clear
    s = t.update(Pose2D(0.1, 0, 0), [_ev("sofa")])
    assert s.index == 1 and s.advanced_by == "landmark"
    # a room: near is not enough, it must fill part of the view
    assert t.update(Pose2D(0.2, 0, 0), [_ev("kitchen", distance=2.0, coverage=0.1)]).index == 1
    assert t.update(Pose2D(0.3, 0, 0), [_ev("kitchen", distance=2.0, coverage=0.5)]).index == 2
    # the last step (the goal) is never left
    assert t.update(Pose2D(0.4, 0, 0), [_ev("bed", distance=0.2)]).index == 2


def test_tracker_skips_ahead_to_a_later_landmark_and_gives_up_a_missed_one():
    steps = route_steps(
        parse_instruction("walk past the sofa, go past the table, then the lamp, stop at the bed")
    )
    t = RouteTracker(RouteConfig(clause_distance=2.0))
    t.reset(steps)
    assert t.update(Pose2D(0, 0, 0), [_ev("table")]).index == 2  # sofa missed, table seen near
    s = _drive(t, np.arange(0.0, 2.2, 0.1))  # lamp never seen: given up after 2 m
    assert s.index == 3 and s.advanced_by == "distance"


def test_turns_are_relative_to_the_start_heading_then_to_the_direction_driven():
    steps = route_steps(parse_instruction("Turn left. Walk into the hall. Turn right and stop at the bed."))
    t = RouteTracker(RouteConfig(turn_distance=1.0, heading_window=0.5))
    t.reset(steps)
    s = t.update(Pose2D(0, 0, 0.3))  # start heading 0.3 rad
    assert s.wanted_heading == pytest.approx(0.3 + math.pi / 2)
    # drive 1 m north (the left turn taken): the turn-only step is done
    s = None
    for y in np.arange(0.1, 1.15, 0.1):
        s = t.update(Pose2D(0.0, y, math.pi / 2))
    assert s.index == 1 and s.advanced_by == "turned" and s.wanted_heading is None
    s = t.update(Pose2D(0.0, 1.2, math.pi / 2), [_ev("hall", distance=1.0, coverage=0.6)])
    assert s.index == 2 and s.reference_heading == pytest.approx(math.pi / 2, abs=1e-6)
    assert s.wanted_heading == pytest.approx(0.0, abs=1e-6)  # right of north = east
    for x in np.arange(0.1, 1.15, 0.1):
        s = t.update(Pose2D(x, 1.2, 0.0))
    # the turn is done: on to the last step ("and stop at the bed" is a clause of its own)
    assert s.index == 3 and s.advanced_by == "turned" and s.wanted_heading is None
    assert s.step is not None and s.step.stop and s.step.phrases == ("bed",)


def _cand(path):
    path = np.asarray(path, dtype=np.float64)
    return Candidate((), np.zeros((0, 3)), path, tuple(path[-1]), 0.0, None)


def test_path_heading_reads_the_path_look_ahead_metres_along():
    c = _cand([[0, 0], [1, 0], [1, 2]])
    assert path_heading(c, Pose2D(0, 0, 0), 0.5) == pytest.approx(0.0)
    assert path_heading(c, Pose2D(0, 0, 0), 2.0) == pytest.approx(math.atan2(1, 1))
    assert path_heading(c, Pose2D(0, 0, 0), 10.0) == pytest.approx(math.atan2(2, 1))  # the end
    assert path_heading(_cand([[0, 0]]), Pose2D(0, 0, 0), 1.0) is None


class _Obs:
    odom = Pose2D(0.0, 0.0, 0.0)


def _context(route):
    return ScoreContext(0, "", _Obs(), None, None, route=route)  # type: ignore[arg-type]


def test_route_term_prefers_the_candidates_heading_the_wanted_way():
    left, ahead, right = _cand([[0, 0], [0, 2]]), _cand([[0, 0], [2, 0]]), _cand([[0, 0], [0, -2]])
    term = RouteTerm(RouteConfig(w_turn=2.0))
    step = RouteStep("turn left", "left", ())
    pending = RouteState(0, (step,), 0.0, math.pi / 2, 0.0, "start")
    np.testing.assert_allclose(
        term.score([left, ahead, right], _context(pending)), [2.0, 0.0, -2.0], atol=1e-9
    )
    done = RouteState(0, (step,), 0.0, None, 2.0, "start")
    assert not term.score([left, ahead, right], _context(done)).any()
    assert not term.score([left], _context(None)).any()


def test_route_config_validation_names_the_field():
    with pytest.raises(ConfigError, match="w_turn"):
        RouteConfig(w_turn=-1.0)
    with pytest.raises(ConfigError, match="reach_confidence"):
        RouteConfig(reach_confidence=1.5)
    with pytest.raises(ConfigError, match="look_ahead"):
        RouteConfig(look_ahead=0.0)


def _parsing_reasoner(goal_xy=None):
    """test_agent's SideReasoner with a flat prior (side 0) that parses its instruction and sees no landmark;
    with `goal_xy` the goal is grounded (0.9) within 4 m of it."""
    from tests.agent.test_agent import SideReasoner

    class ParsingReasoner(SideReasoner):
        def __init__(self):
            super().__init__(side=0.0, goal_xy=goal_xy)
            self.text = ""

        def reset(self, instruction):
            self.text = instruction

        @property
        def parsed(self):
            return parse_instruction(self.text)

        @property
        def landmark_evidence(self):
            return ()

    return ParsingReasoner()


def test_agent_takes_the_branch_the_instruction_turns_to():
    # the T world of test_agent: a stem facing +x, branches to the left (y > 0) and the right (y < 0); the
    # prior is flat, so only the instruction's turn can choose the branch
    import dataclasses

    from robot_nav.agent import VARIANTS, Agent, run_episode
    from tests.agent.test_agent import LIMITS, make_robot

    def final_side(text):
        robot = make_robot(Pose2D(1.5, 0.0, 0.0))
        route = RouteConfig(look_ahead=3.0, turn_distance=3.0, w_turn=2.0)
        config = dataclasses.replace(VARIANTS["vlfm_route"], initial_spin=False, route=route)
        agent = Agent(config, LIMITS, reasoner=_parsing_reasoner())
        agent.reset(text)
        trace = run_episode(robot, agent, 40)
        assert trace.collisions == 0
        info = agent.last_info
        assert info is not None and info.route is not None and info.route.steps[0].turn in ("left", "right")
        return float(np.sign(robot.pose.y))

    assert final_side("Turn right down the hall and stop at the bed.") == -1.0
    assert final_side("Turn left down the hall and stop at the bed.") == +1.0


def test_a_landmark_never_skips_a_turn_not_taken_yet():
    steps = route_steps(
        parse_instruction("Turn right. Walk past the sink. Turn left into the hall. Stop at the bed.")
    )
    assert [(s.turn, s.phrases) for s in steps][:3] == [("right", ()), (None, ("sink",)), ("left", ("hall",))]
    t = RouteTracker(RouteConfig(turn_distance=1.0))
    t.reset(steps)
    # the sink (and the hall) are in view at the start: the first turn is still pending, nothing advances
    assert t.update(Pose2D(0, 0, 0), [_ev("sink"), _ev("hall", coverage=0.5)]).index == 0
    s = _drive(t, np.arange(0.1, 1.15, 0.1), evidence=[_ev("sink"), _ev("hall", coverage=0.5)])
    # the turn done; the sink then reached at once, but the hall belongs to a step whose turn comes first
    assert s.index == 2 and s.step.turn == "left" and s.wanted_heading is not None


def test_gate_goal_ignores_the_grounded_goal_until_the_last_step():
    import dataclasses

    from robot_nav.agent import VARIANTS, Agent
    from tests.agent.test_agent import LIMITS, make_robot

    def first_goal(gate: bool) -> float:
        robot = make_robot(Pose2D(1.5, 0.0, 0.0))
        route = RouteConfig(gate_goal=gate)
        agent = Agent(
            dataclasses.replace(VARIANTS["vlfm_route"], route=route),
            LIMITS,
            reasoner=_parsing_reasoner(goal_xy=(2.5, 0.0)),
        )
        agent.reset("Turn right down the hall and stop at the bed.")
        robot.connect() if hasattr(robot, "connect") else None
        info = agent.step(robot.observe())
        assert info.route is not None and info.route.index == 0
        return info.goal.confidence

    assert first_goal(False) == pytest.approx(0.9)
    assert first_goal(True) == 0.0  # the turn (step 0 of 2) comes first
