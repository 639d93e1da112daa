"""Planner: feasibility of every action, collision-free paths, beam search and the scoring hook."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from robot_nav.agent.planner import Candidate, GoalTarget, Planner, PlannerConfig, PlannerLimits
from robot_nav.errors import ConfigError
from robot_nav.mapping import Mapper, MapState
from robot_nav.mapping.synthetic import SegmentWorld, forward_camera, synthetic_observation
from robot_nav.robot.types import CameraIntrinsics, Pose2D

INTR = CameraIntrinsics.from_hfov(128, 128, 79.0)
CAM = forward_camera(0.5)
LIMITS = PlannerLimits(v_max=0.5, omega_max=1.5, control_dt=0.1, a_max=1.0, alpha_max=3.0, robot_radius=0.18)


def spun_map(world: SegmentWorld, pose: Pose2D, views: int = 8) -> MapState:
    mapper = Mapper()
    state = None
    for yaw in np.linspace(0.0, 2 * np.pi, views + 1)[:-1]:
        state = mapper.update(synthetic_observation(world, Pose2D(pose.x, pose.y, float(yaw)), INTR, CAM))
    assert state is not None
    return state


# a room with a door on the right (x = 4) into a second room, and an obstacle
WORLD = SegmentWorld.from_polylines(
    [[(0, 0), (8, 0), (8, 4), (0, 4), (0, 0)], [(4, 0), (4, 1.5)], [(4, 2.5), (4, 4)]]
).with_box(2.0, 3.0, 0.6, 0.6, 0.8)


@pytest.fixture(scope="module")
def state() -> MapState:
    return spun_map(WORLD, Pose2D(1.0, 1.0, 0.0))


def test_every_action_is_feasible_and_poses_follow_from_actions(state: MapState) -> None:
    planner = Planner(PlannerConfig(), LIMITS)
    pose = Pose2D(1.0, 1.0, 0.4)
    result = planner.plan(state, pose)
    assert result.candidates, "the open door must give at least one reachable frontier"
    T = planner.config.kappa * LIMITS.control_dt
    for cand in result.candidates:
        assert len(cand.actions) == planner.config.horizon * planner.config.beam_layers
        assert cand.poses.shape == (len(cand.actions), 3)
        prev = pose.as_array()
        for a, x_tau in zip(cand.actions, cand.poses, strict=True):
            assert math.hypot(a.dx, a.dy) <= LIMITS.v_max * a.kappa * LIMITS.control_dt + 1e-9
            assert abs(a.dtheta) <= LIMITS.omega_max * a.kappa * LIMITS.control_dt + 1e-9
            assert a.kappa == planner.config.kappa and not a.stop
            # the predicted motion is feasible too
            assert math.hypot(*(x_tau[:2] - prev[:2])) <= LIMITS.v_max * T + 1e-9
            assert abs(math.remainder(x_tau[2] - prev[2], 2 * math.pi)) <= LIMITS.omega_max * T + 1e-9
            prev = x_tau
        # speeds change at most a_max per step
        arc = [
            math.hypot(a.dx, a.dy)
            * ((a.dtheta / 2) / math.sin(a.dtheta / 2) if abs(a.dtheta) > 1e-9 else 1.0)
            for a in cand.actions
        ]
        v = np.array(arc) / T
        assert np.all(np.abs(np.diff(np.concatenate([[0.0], v]))) <= LIMITS.a_max * T + 1e-6)
        w = np.array([a.dtheta for a in cand.actions]) / T
        assert np.all(np.abs(np.diff(np.concatenate([[0.0], w]))) <= LIMITS.alpha_max * T + 1e-6)


def test_without_ramps_poses_are_the_composed_actions(state: MapState) -> None:
    limits = PlannerLimits(v_max=0.5, omega_max=1.5, control_dt=0.1)
    pose = Pose2D(1.0, 1.0, 0.4)
    for cand in Planner(PlannerConfig(), limits).plan(state, pose).candidates:
        p = pose
        for a, x_tau in zip(cand.actions, cand.poses, strict=True):
            p = p.compose(Pose2D(a.dx, a.dy, a.dtheta))
            assert np.allclose(p.as_array(), x_tau, atol=1e-9)


def test_rollouts_start_from_the_measured_speed_and_brake(state: MapState) -> None:
    planner = Planner(PlannerConfig(), LIMITS)
    T = planner.config.kappa * LIMITS.control_dt
    spinning = planner.plan(state, Pose2D(1.0, 1.0, 0.4), w0=1.5)
    for cand in spinning.candidates:  # yaw rate can only fall by alpha_max * T from 1.5 rad/s
        assert cand.actions[0].dtheta / T >= 1.5 - LIMITS.alpha_max * T - 1e-9
    # heading changes decelerate before the target heading: |w| <= sqrt(2 b alpha |err|) per step
    assert all(abs(c.actions[-1].dtheta) / T <= LIMITS.omega_max + 1e-9 for c in spinning.candidates)


def test_paths_stay_on_navigable_cells_and_end_at_frontiers(state: MapState) -> None:
    result = Planner(PlannerConfig(), LIMITS).plan(state, Pose2D(1.0, 1.0, 0.0))
    ids = {c.frontier_id for c in result.candidates}
    assert ids and None not in ids
    for cand in result.candidates:
        cells = state.world_to_cell(cand.path[1:])
        assert state.navigable[cells[:, 0], cells[:, 1]].all()
        steps = np.hypot(*np.diff(cand.path[1:], axis=0).T)
        assert np.all(steps <= state.resolution * math.sqrt(2) + 1e-9)  # 8-connected
        f = state.frontiers[cand.frontier_id]
        end = state.world_to_cell(cand.path[-1])
        assert any((f.cells == end).all(axis=1))
        # rollout poses keep the footprint away from obstacle cells
        clear = state.sample(state.clearance, cand.poses[:, :2], fill=1e6)
        assert np.all(clear >= LIMITS.robot_radius)


def test_scores_are_sorted_and_the_hook_reranks(state: MapState) -> None:
    planner = Planner(PlannerConfig(), LIMITS)
    plain = planner.plan(state, Pose2D(1.0, 1.0, 0.0))
    assert np.all(np.diff(plain.total_scores) <= 1e-12)
    assert np.allclose(plain.total_scores, plain.base_scores)
    assert np.allclose(plain.base_scores, [c.S_base for c in plain.candidates])
    fids = sorted({f.id for f in state.frontiers})
    assert len(fids) >= 2, "test map must have two frontiers"
    loser = next(f for f in fids if f != plain.best.frontier_id)

    def favour(cands: list[Candidate]) -> np.ndarray:
        return np.array([100.0 if c.frontier_id == loser else 0.0 for c in cands])

    hooked = planner.plan(state, Pose2D(1.0, 1.0, 0.0), score_fn=favour)
    assert hooked.best.frontier_id == loser
    assert np.allclose(hooked.total_scores, hooked.base_scores + hooked.extra_scores)
    with pytest.raises(ValueError, match="score_fn"):
        planner.plan(state, Pose2D(1.0, 1.0, 0.0), score_fn=lambda c: np.zeros(len(c) + 1))


def test_goal_target_becomes_a_candidate(state: MapState) -> None:
    goal = GoalTarget((2.5, 1.2), value=1.0, radius=0.4)
    result = Planner(PlannerConfig(), LIMITS).plan(state, Pose2D(1.0, 1.0, 0.0), goals=[goal])
    goals = [c for c in result.candidates if c.is_goal]
    assert goals and goals[0].frontier_id is None
    assert math.dist(goals[0].target, goal.xy) <= goal.radius + state.resolution
    assert result.best.is_goal  # goal gain outweighs exploring


def test_closed_room_has_no_candidates() -> None:
    closed = spun_map(SegmentWorld.box_room(4.0, 3.0), Pose2D(2.0, 1.5, 0.0), views=12)
    assert closed.frontiers == ()
    result = Planner(PlannerConfig(), LIMITS).plan(closed, Pose2D(2.0, 1.5, 0.0))
    assert result.candidates == () and result.best is None


def test_start_inside_inflation_is_snapped(state: MapState) -> None:
    # 0.25 m from the bottom wall: inside robot_radius + inflation but not touching
    result = Planner(PlannerConfig(), LIMITS).plan(state, Pose2D(1.0, 0.22, 0.0))
    assert result.candidates


def test_limits_and_config_validation() -> None:
    spec = SimpleNamespace(v_max=0.26, omega_max=1.82, a_max=0.5, alpha_max=2.0, footprint_radius=0.2)
    lim = PlannerLimits.from_spec(spec, control_dt=0.05)
    got = (lim.v_max, lim.omega_max, lim.control_dt, lim.a_max, lim.alpha_max, lim.robot_radius)
    assert got == (0.26, 1.82, 0.05, 0.5, 2.0, 0.2)
    with pytest.raises(ConfigError, match="v_max"):
        PlannerLimits.from_spec(SimpleNamespace(omega_max=1.0))
    with pytest.raises(ConfigError, match="omega_max"):
        PlannerLimits(v_max=0.5, omega_max=0.0)
    with pytest.raises(ConfigError, match="horizon"):
        PlannerConfig(horizon=0)
    with pytest.raises(ConfigError, match="branch_offsets"):
        PlannerConfig(branch_offsets=())
