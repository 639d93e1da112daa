"""Agent variants, the reasoner/score-term interfaces and closed loops in an analytic world."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
import pytest
from t_world import CAM, INTR, LIMITS, T_WORLD, make_robot

from robot_nav.agent import (
    VARIANTS,
    Agent,
    AgentConfig,
    Candidate,
    GoalSignal,
    Reasoner,
    ScoreContext,
    ScoreTerm,
    StepMode,
    StopReason,
    run_episode,
    variant_config,
)
from robot_nav.errors import ConfigError
from robot_nav.mapping import MapState
from robot_nav.mapping.synthetic import SegmentWorld, SegmentWorldRobot
from robot_nav.robot.types import Observation, Pose2D


class SideReasoner:
    """Fake reasoner: V_prior = 1 on one side (sign of y in odom), goal grounded once near `goal_xy`."""

    def __init__(self, side: float, goal_xy: tuple[float, float] | None = None) -> None:
        self.side = side
        self.goal_xy = goal_xy
        self.resets: list[str] = []

    def reset(self, instruction: str) -> None:
        self.resets.append(instruction)

    def prior(self, instruction: str, obs: Observation, map_state: MapState) -> np.ndarray:
        h, w = map_state.shape
        ys = map_state.origin[1] + (np.arange(h) + 0.5) * map_state.resolution
        return np.repeat((np.sign(ys) == self.side).astype(np.float64)[:, None], w, axis=1)

    def goal_confidence(self, instruction: str, obs: Observation, map_state: MapState) -> GoalSignal:
        if self.goal_xy is None:
            return GoalSignal.none()
        d = math.dist((obs.odom.x, obs.odom.y), self.goal_xy)
        return GoalSignal(0.9 if d < 4.0 else 0.0, d, self.goal_xy if d < 4.0 else None)


def test_registry_and_protocols() -> None:
    assert set(VARIANTS) >= {"frontier", "vlfm"}
    assert VARIANTS["frontier"].prior is None and VARIANTS["vlfm"].prior is not None
    with pytest.raises(ConfigError, match="unknown agent variant 'nope'"):
        variant_config("nope")
    assert isinstance(SideReasoner(1.0), Reasoner)
    with pytest.raises(ConfigError, match="needs a reasoner"):
        Agent(VARIANTS["vlfm"], LIMITS)
    with pytest.raises(ConfigError, match="imagination"):
        Agent(AgentConfig(variant="vistav2", use_imagination=True), LIMITS)


def first_turn_side(variant: str, side: float) -> float:
    robot = make_robot(Pose2D(1.5, 0.0, 0.0))
    config = dataclasses.replace(VARIANTS[variant], initial_spin=False)
    agent = Agent(config, LIMITS, reasoner=SideReasoner(side))
    agent.reset("go to the kitchen")
    trace = run_episode(robot, agent, 30)
    assert trace.collisions == 0
    return float(np.sign(robot.pose.y))


def test_vlfm_follows_the_prior_frontier_does_not_care() -> None:
    assert first_turn_side("vlfm", +1.0) == +1.0
    assert first_turn_side("vlfm", -1.0) == -1.0
    # the frontier variant goes the same way whatever the prior says
    assert first_turn_side("frontier", +1.0) == first_turn_side("frontier", -1.0)


class CountingTerm:
    """A score term (the imagination plug-in point): prefers candidates turning right."""

    name = "imagination"

    def __init__(self) -> None:
        self.calls = 0

    def reset(self, instruction: str) -> None:
        self.calls = 0

    def score(self, candidates: Sequence[Candidate], context: ScoreContext) -> np.ndarray:
        self.calls += 1
        assert context.v_prior is not None and context.v_prior.shape == context.map_state.shape
        return np.array([-c.poses[-1, 1] for c in candidates])


def test_extra_score_term_plugs_into_the_same_fusion() -> None:
    term = CountingTerm()
    assert isinstance(term, ScoreTerm)
    cfg = AgentConfig(
        variant="vistav2-test", prior=VARIANTS["vlfm"].prior, use_imagination=True, initial_spin=False
    )
    agent = Agent(cfg, LIMITS, reasoner=SideReasoner(1.0), imagination=term)
    robot = make_robot()
    agent.reset("x")
    info = agent.step(robot.observe())
    assert info.mode is StepMode.PLAN and term.calls == agent.config.planner.beam_layers
    assert info.term_names == ("prior", "imagination")
    k = len(info.plan.candidates)
    assert info.term_scores.shape == (2, k)
    assert np.allclose(info.term_scores.sum(axis=0), info.plan.extra_scores)
    assert np.allclose(info.term_scores[1], [-c.poses[-1, 1] for c in info.plan.candidates])
    assert info.action == info.plan.best.first_action
    assert info.timings.total_s >= info.timings.planning_s >= info.timings.scoring_s > 0


def test_bad_prior_grid_is_rejected() -> None:
    class Bad(SideReasoner):
        def prior(self, instruction, obs, map_state):
            return np.zeros((3, 3))

    agent = Agent(VARIANTS["vlfm"], LIMITS, reasoner=Bad(1.0))
    agent.reset("x")
    with pytest.raises(ValueError, match=r"Reasoner\.prior"):
        agent.step(make_robot().observe())


def test_closed_loop_explores_then_stops_on_goal() -> None:
    goal = (3.9, 4.5)  # in the left branch
    reasoner = SideReasoner(+1.0, goal_xy=goal)
    agent = Agent(VARIANTS["vlfm"], LIMITS, reasoner=reasoner)
    agent.reset("walk to the end of the left hallway")
    robot = make_robot(odom_scale_std=0.02, odom_yaw_drift=0.01, seed=4)
    infos = []
    trace = run_episode(robot, agent, 200, on_step=lambda info, _: infos.append(info))
    assert reasoner.resets == ["", "walk to the end of the left hallway"]
    assert trace.stopped and trace.stop_reason is StopReason.GOAL_GROUNDED
    assert math.dist((robot.odom.x, robot.odom.y), goal) <= agent.config.stop.stop_distance + 0.3
    assert trace.collisions == 0
    assert trace.explored_area[-1] > 2 * trace.explored_area[0]
    assert infos[0].mode is StepMode.SPIN and infos[-1].mode is StepMode.STOP
    assert any(c.is_goal for i in infos if i.plan for c in i.plan.candidates)


def test_closed_loop_frontier_exhausts_a_closed_world() -> None:
    world = SegmentWorld.box_room(4.0, 3.0, -0.5, -1.5).with_box(2.0, 0.5, 0.5, 0.5, 0.6)
    robot = SegmentWorldRobot(
        world, INTR, CAM, Pose2D(0.0, 0.0, 0.0), radius=0.2, odom_scale_std=0.02, seed=1
    )
    agent = Agent(VARIANTS["frontier"], LIMITS)
    agent.reset("")
    trace = run_episode(robot, agent, 300)
    assert trace.stopped and trace.stop_reason is StopReason.NO_FRONTIER
    assert trace.collisions == 0
    assert trace.explored_area[-1] > 0.85 * 4.5 * 4.5 - 0.25


def test_agent_gives_up_a_target_it_makes_no_progress_to() -> None:
    class Stuck(SegmentWorldRobot):
        def apply(self, action):  # wheels spin, robot stays (e.g. wedged); odometry is honest
            return None

    robot = Stuck(T_WORLD, INTR, CAM, Pose2D(0.0, 0.0, 0.0), radius=0.2)
    config = dataclasses.replace(VARIANTS["frontier"], initial_spin=False, stuck_window=10)
    agent = Agent(config, LIMITS)
    agent.reset("")
    infos = []
    run_episode(robot, agent, 20, on_step=lambda info, _: infos.append(info))
    first = infos[0].chosen.target
    assert not infos[9].blocked
    assert any(i.blocked for i in infos[10:13])
    blocked = next(i for i in infos if i.blocked).blocked[0]
    assert math.dist(blocked, first) < 0.5
    later = [i.chosen.target for i in infos[12:] if i.chosen is not None]
    assert all(math.dist(t, blocked) > config.planner.blocked_radius for t in later)


@pytest.mark.parametrize("guard", [True, False])
def test_stall_guard_gives_up_targets_the_robot_alternates_between_without_moving(guard: bool) -> None:
    """Two targets chosen in turn restart the per-target count at every switch; only the stall guard (the
    robot itself did not move over the window) gives them up."""
    from types import SimpleNamespace

    config = dataclasses.replace(VARIANTS["frontier"], initial_spin=False, stuck_window=10, stall_guard=guard)
    agent = Agent(config, LIMITS)
    agent.reset("")
    a, b = (2.0, 0.0), (0.0, 2.0)
    for k in range(12):
        target = a if (k // 3) % 2 == 0 else b  # switches every 3 decisions
        path = np.array([[0.0, 0.0], target])
        agent._step = k
        agent._track_progress(SimpleNamespace(target=target, path=path), (0.01 * (k % 2), 0.0))
        agent._previous_target = target
    blocked = [xy for xy, _ in agent._blocked]
    if guard:
        assert len(blocked) == 2 and {a, b} == set(blocked)
    else:
        assert blocked == []
    # moving robot: nothing is given up
    agent.reset("")
    for k in range(12):
        target = a if (k // 3) % 2 == 0 else b
        agent._step = k
        agent._track_progress(
            SimpleNamespace(target=target, path=np.array([[0.0, 0.0], target])), (0.1 * k, 0)
        )
        agent._previous_target = target
    assert agent._blocked == []


def test_goal_stop_waits_for_progress_through_the_instruction() -> None:
    """A goal grounded at the start of a multi-clause instruction does not stop the robot there."""

    class _Parsed:
        sub_instructions = ("veer right", "enter the corridor", "stop at the painting")

    class AtStart(SideReasoner):
        parsed = _Parsed()

        def goal_confidence(self, instruction, obs, map_state):
            d = math.dist((obs.odom.x, obs.odom.y), (0.5, 0.0))
            return GoalSignal(0.9, d, (0.5, 0.0))  # always grounded next to the start pose

    stop = dataclasses.replace(VARIANTS["frontier"].stop, travel_per_clause=1.0, stop_distance=20.0)
    config = dataclasses.replace(VARIANTS["frontier"], initial_spin=False, stop=stop)
    agent = Agent(config, LIMITS, reasoner=AtStart(1.0))
    agent.reset("veer right, enter the corridor, and stop at the painting")
    robot = make_robot()
    trace = run_episode(robot, agent, 150)
    assert trace.stopped and trace.stop_reason is StopReason.GOAL_GROUNDED
    path = float(np.hypot(*np.diff(trace.odom[:, :2], axis=0).T).sum())
    assert path >= 2.0 - 1e-9  # 2 clauses before the goal's x 1 m
    assert agent.travelled == pytest.approx(path, rel=0.05)  # what the gate read, from odometry
    assert trace.n_steps > 2


@pytest.mark.parametrize("localization", [True, False])
def test_agent_maps_with_the_scan_matched_pose_unless_told_not_to(localization: bool) -> None:
    config = VARIANTS["frontier"]
    if not localization:
        config = dataclasses.replace(config, localization=None)
    agent = Agent(config, LIMITS)
    agent.reset("")
    robot = make_robot(odom_yaw_drift=0.15, seed=2)  # 0.15 rad of heading drift per metre driven
    passed_through = []
    for i in range(120):
        obs = robot.observe()
        info = agent.step(obs)
        passed_through.append(info.map_state.pose == obs.odom)
        if info.action.stop or i == 119:  # the last observation is of the final pose
            break
        robot.apply(info.action)
    assert robot.path_length > 1.0

    def yaw_err(odom_pose: Pose2D) -> float:
        yaw = robot.start.compose(odom_pose).yaw
        return abs(math.atan2(math.sin(yaw - robot.pose.yaw), math.cos(yaw - robot.pose.yaw)))

    err, raw_err = yaw_err(agent.last_info.map_state.pose), yaw_err(obs.odom)
    assert raw_err > 0.1
    if localization:
        assert agent.localizer is not None and agent.localizer.accepted > 0
        assert err < 0.4 * raw_err, (err, raw_err)
        assert not all(passed_through)
    else:
        assert agent.localizer is None and all(passed_through) and err == raw_err
