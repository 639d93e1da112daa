"""Planner reachability (issue 4, "no_frontier" stops): squeezing through gaps the inflation closes,
approaching frontiers that lie in the inflated zone (but not through walls), the trail of the driven
path, the collision fallback, and the agent's retry of given-up targets before a "no target" stop."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest

from robot_nav.agent.agent import Agent, AgentConfig, StepMode
from robot_nav.agent.planner import Planner, PlannerConfig, PlannerLimits
from robot_nav.errors import ConfigError
from robot_nav.mapping import Mapper, MapperConfig, MapState
from robot_nav.mapping.mapper import Frontier
from robot_nav.mapping.synthetic import SegmentWorld, forward_camera, synthetic_observation
from robot_nav.robot.types import CameraIntrinsics, Pose2D

INTR = CameraIntrinsics.from_hfov(128, 128, 79.0)
CAM = forward_camera(0.5)
LIMITS = PlannerLimits(v_max=0.5, omega_max=1.5, control_dt=0.1, a_max=1.0, alpha_max=3.0, robot_radius=0.18)
RES = 0.05


def gap_world(gap: float) -> SegmentWorld:
    """Two rooms (x 0-4 and 4-7, y 0-3) joined by a gap of width `gap` [m] centred at y = 1.5."""
    lo, hi = 1.5 - gap / 2, 1.5 + gap / 2
    return SegmentWorld.from_polylines(
        [[(0, 0), (7, 0), (7, 3), (0, 3), (0, 0)], [(4, 0), (4, lo)], [(4, hi), (4, 3)]]
    )


def spun(world: SegmentWorld, pose: Pose2D, config: MapperConfig | None = None) -> MapState:
    mapper = Mapper(config)
    state = None
    for yaw in np.linspace(0.0, 2 * np.pi, 13)[:-1]:
        state = mapper.update(synthetic_observation(world, Pose2D(pose.x, pose.y, float(yaw)), INTR, CAM))
    assert state is not None
    return state


def hand_map(explored: np.ndarray, obstacle: np.ndarray, frontier_cells: list[np.ndarray]) -> MapState:
    """A MapState from grids, with navigable / clearance as the mapper computes them (r + inflation 0.21)."""
    obst = obstacle.astype(np.uint8)
    clearance = cv2.distanceTransform(1 - obst, cv2.DIST_L2, 5).astype(np.float32) * RES
    disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (11, 11))
    navigable = explored & ~obstacle & ~cv2.dilate(obst, disk).astype(bool)
    fronts = []
    for i, cells in enumerate(frontier_cells):
        c = (cells.mean(axis=0)[::-1] + 0.5) * RES
        fronts.append(
            Frontier(i, cells, (float(c[0]), float(c[1])), (float(c[0]), float(c[1])), len(cells), 1.0)
        )
    return MapState(
        RES, (0.0, 0.0), explored, obstacle, navigable, tuple(fronts), Pose2D(1, 1, 0), 1, clearance
    )


def test_gap_narrower_than_the_inflation_is_squeezed_through() -> None:
    state = spun(gap_world(0.46), Pose2D(2.0, 1.5, 0.0))  # 0.46 m < 2 * 0.25 m of inflation
    default = Planner(PlannerConfig(), LIMITS).plan(state, Pose2D(2.0, 1.5, 0.0))
    assert default.candidates and all(c.target[0] > 4.0 for c in default.candidates)
    for cand in default.candidates:  # the path's cells keep the squeeze clearance
        cells = state.world_to_cell(cand.path[1:])
        assert np.all(state.clearance[cells[:, 0], cells[:, 1]] >= PlannerConfig().squeeze_clearance - 1e-6)
    strict = PlannerConfig(squeeze_clearance=math.inf, frontier_approach=0.01)
    assert Planner(strict, LIMITS).plan(state, Pose2D(2.0, 1.5, 0.0)).candidates == ()


def test_squeeze_margin_keeps_a_large_footprint_out_of_a_gap_it_would_touch() -> None:
    """0.46 m gap: squeezable at 0.20 m clearance, but a 0.265 m body needs 2 x (0.265 + 0.02) = 0.57 m."""
    state = spun(gap_world(0.46), Pose2D(2.0, 1.5, 0.0))
    big = PlannerLimits(
        v_max=0.5, omega_max=1.5, control_dt=0.1, a_max=1.0, alpha_max=3.0, robot_radius=0.265
    )
    loose = Planner(PlannerConfig(squeeze_margin=None), big).plan(state, Pose2D(2.0, 1.5, 0.0))
    assert any(c.path[:, 0].max() > 4.0 for c in loose.candidates)  # the old squeeze routes through it
    tight = Planner(PlannerConfig(), big).plan(state, Pose2D(2.0, 1.5, 0.0))  # default margin 0.02 m
    assert PlannerConfig().squeeze_margin == 0.02
    assert all(c.path[:, 0].max() <= 4.0 - 0.265 for c in tight.candidates)
    # a small robot still squeezes through with the margin set (max(0.20, 0.18 + 0.02) = 0.20)
    small = Planner(PlannerConfig(), LIMITS).plan(state, Pose2D(2.0, 1.5, 0.0))
    assert small.candidates and all(c.target[0] > 4.0 for c in small.candidates)
    with pytest.raises(ConfigError, match="squeeze_margin"):
        PlannerConfig(squeeze_margin=-0.1)


def test_gap_too_narrow_for_the_robot_stays_closed() -> None:
    state = spun(gap_world(0.30), Pose2D(2.0, 1.5, 0.0))  # 0.30 m < footprint diameter 0.36 m
    result = Planner(PlannerConfig(), LIMITS).plan(state, Pose2D(2.0, 1.5, 0.0))
    # it may go and look into the gap, but no path enters it
    for cand in result.candidates:
        assert cand.path[:, 0].max() <= 4.0 - LIMITS.robot_radius


def test_frontier_in_the_inflated_zone_is_approached_but_not_through_a_wall() -> None:
    n = 60
    explored = np.ones((n, n), bool)
    obstacle = np.zeros((n, n), bool)
    obstacle[:, 40] = True  # a wall at x = 2.0 m
    obstacle[0, :] = obstacle[-1, :] = obstacle[:, 0] = True
    explored[:, 44:] = False  # unexplored beyond x = 2.2 m
    # frontier A: a pocket of unexplored space right by the wall, on the robot's side (inflated zone)
    explored[28:33, 37:40] = False
    pocket = np.array([[y, 36] for y in range(28, 33)])
    # frontier B: behind the wall (x = 2.15 m), 0.3 m from reachable cells, but only through the wall
    behind = np.array([[y, 43] for y in range(10, 20)])
    state = hand_map(explored, obstacle, [pocket, behind])
    assert not state.navigable[pocket[:, 0], pocket[:, 1]].any()
    no_squeeze = PlannerConfig(squeeze_clearance=math.inf)  # the approach alone
    result = Planner(no_squeeze, LIMITS).plan(state, Pose2D(1.0, 1.5, 0.0))
    assert result.n_seeds == 1 and {c.frontier_id for c in result.candidates} == {0}
    best = result.best
    assert best is not None and math.dist(best.target, state.frontiers[0].centroid) <= 0.75
    strict = PlannerConfig(frontier_approach=0.01, squeeze_clearance=math.inf)
    none = Planner(strict, LIMITS).plan(state, Pose2D(1.0, 1.5, 0.0))
    assert none.candidates == ()


def test_the_trail_keeps_a_driven_passage_navigable() -> None:
    # a corridor 0.44 m wide: after driving through it, its centre line stays navigable and plannable
    world = SegmentWorld.from_polylines([[(0, -0.22), (3, -0.22)], [(0, 0.22), (3, 0.22)]])
    mapper = Mapper()
    for x in np.arange(0.2, 2.6, 0.1):
        state = mapper.update(synthetic_observation(world, Pose2D(float(x), 0.0, 0.0), INTR, CAM))
    assert state.trail is not None
    cells = state.world_to_cell(np.array([[x, 0.0] for x in np.arange(0.3, 2.5, 0.1)]))
    assert state.trail[cells[:, 0], cells[:, 1]].all() and state.navigable[cells[:, 0], cells[:, 1]].all()
    off = Mapper(MapperConfig(trail_radius=-1.0))
    for x in np.arange(0.2, 2.6, 0.1):
        plain = off.update(synthetic_observation(world, Pose2D(float(x), 0.0, 0.0), INTR, CAM))
    assert plain.trail is None and not plain.navigable[cells[:, 0], cells[:, 1]].all()


def test_new_config_fields_are_validated() -> None:
    with pytest.raises(ConfigError, match="frontier_approach"):
        PlannerConfig(frontier_approach=-1.0)
    with pytest.raises(ConfigError, match="squeeze_clearance"):
        PlannerConfig(squeeze_clearance=float("nan"))
    with pytest.raises(ConfigError, match="collide_fallback"):
        PlannerConfig(collide_fallback=-0.1)
    with pytest.raises(ConfigError, match="frontier_clearance"):
        MapperConfig(frontier_clearance=-0.1)
    assert PlannerConfig(squeeze_clearance=math.inf).squeeze_clearance == math.inf
    assert PlannerConfig(collide_fallback=0.0).collide_fallback == 0.0  # 0 = off


def test_collide_fallback_only_when_every_rollout_is_too_close() -> None:
    state = spun(gap_world(0.8), Pose2D(2.0, 1.5, 0.0))
    start = Pose2D(2.0, 1.5, 0.0)
    # a footprint radius larger than any clearance in the room: every rollout "collides"
    huge = PlannerLimits(v_max=0.5, omega_max=1.5, control_dt=0.1, robot_radius=5.0)
    # (at full speed: slowed by the clearance cap, some rollouts along the room's long axis keep the start
    # clearance, which a robot already that close may)
    full = PlannerConfig(slow_clearance=0.0)
    assert Planner(dataclasses.replace(full, collide_fallback=0.0), huge).plan(state, start).candidates == ()
    rescued = Planner(dataclasses.replace(full, collide_fallback=0.12), huge).plan(state, start)
    assert rescued.candidates
    for cand in rescued.candidates:
        assert np.all(state.sample(state.clearance, cand.poses[:, :2], fill=1e6) >= 0.12)
    normal = Planner(PlannerConfig(), LIMITS).plan(state, start)  # unaffected when rollouts are clear
    for cand in normal.candidates:
        assert np.all(state.sample(state.clearance, cand.poses[:, :2], fill=1e6) >= LIMITS.robot_radius)


def test_given_up_targets_are_retried_once_before_searching() -> None:
    world = gap_world(0.8)
    agent = Agent(AgentConfig(initial_spin=False), LIMITS)
    agent.reset("go")
    obs = synthetic_observation(world, Pose2D(2.0, 1.5, 0.0), INTR, CAM)
    for yaw in np.linspace(0.0, 2 * np.pi, 13)[:-1]:
        agent.mapper.update(synthetic_observation(world, Pose2D(2.0, 1.5, float(yaw)), INTR, CAM))
    first = agent.step(obs)
    assert first.mode is StepMode.PLAN and first.chosen is not None
    # block every target the planner can offer, as a stuck robot would
    targets = [c.target for c in first.plan.candidates]
    agent._blocked = [(t, 10_000) for t in targets]
    retried = agent.step(obs)
    assert retried.mode is StepMode.PLAN  # unblocked once instead of searching
    agent._blocked = [(t, 10_000) for t in targets]
    again = agent.step(obs)
    assert again.mode is StepMode.SEARCH  # retried targets are not unblocked a second time
    no_retry = Agent(AgentConfig(initial_spin=False, retry_blocked=False), LIMITS)
    no_retry.reset("go")
    for yaw in np.linspace(0.0, 2 * np.pi, 13)[:-1]:
        no_retry.mapper.update(synthetic_observation(world, Pose2D(2.0, 1.5, float(yaw)), INTR, CAM))
    no_retry.step(obs)
    no_retry._blocked = [(t, 10_000) for t in targets]
    assert no_retry.step(obs).mode is StepMode.SEARCH
