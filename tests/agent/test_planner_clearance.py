"""Clearance options of the planner: the hard margin, the trail exemption, speed scaled with clearance."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from robot_nav.agent.planner import Planner, PlannerConfig, PlannerLimits
from robot_nav.errors import ConfigError
from robot_nav.mapping import Mapper, MapState
from robot_nav.mapping.mapper import Frontier
from robot_nav.mapping.synthetic import SegmentWorld, forward_camera, synthetic_observation
from robot_nav.robot.types import CameraIntrinsics, Pose2D

INTR = CameraIntrinsics.from_hfov(128, 128, 79.0)
CAM = forward_camera(0.5)
LIMITS = PlannerLimits(v_max=0.5, omega_max=1.5, control_dt=0.1, a_max=1.0, alpha_max=3.0, robot_radius=0.18)
RES = 0.05
# the clearance options off (the planner before them), each test switches one on
OFF = PlannerConfig(clearance_margin=0.0, trail_exempt=True, slow_clearance=0.0)


def gap_state(start: Pose2D, gap: float = 0.8) -> MapState:
    """Two rooms (x 0-4, 4-7; y 0-3) joined by a gap of width `gap` at y = 1.5, mapped turning on the spot."""
    lo, hi = 1.5 - gap / 2, 1.5 + gap / 2
    world = SegmentWorld.from_polylines(
        [[(0, 0), (7, 0), (7, 3), (0, 3), (0, 0)], [(4, 0), (4, lo)], [(4, hi), (4, 3)]]
    )
    mapper = Mapper()
    state = None
    for yaw in np.linspace(0.0, 2 * np.pi, 13)[:-1]:
        state = mapper.update(synthetic_observation(world, Pose2D(start.x, start.y, float(yaw)), INTR, CAM))
    assert state is not None
    return state


def min_clearance(state: MapState, poses: np.ndarray) -> float:
    return float(state.sample(state.clearance, poses[:, :2], fill=1e6).min())


def test_clearance_margin_keeps_every_pose_that_far_from_the_map() -> None:
    start = Pose2D(3.2, 1.5, 0.0)  # 0.8 m in front of a 0.8 m gap: free-space clearance 0.4 m at its centre
    state = gap_state(start)
    plain = Planner(OFF, LIMITS).plan(state, start)
    assert plain.candidates
    assert min(min_clearance(state, c.poses) for c in plain.candidates) < 0.18 + 0.3  # would enter the gap
    strict = Planner(dataclasses.replace(OFF, clearance_margin=0.3), LIMITS).plan(state, start)
    assert strict.candidates  # it still moves, but stops short of the gap
    for cand in strict.candidates:
        assert min_clearance(state, cand.poses) >= 0.18 + 0.3 - 1e-6
        assert cand.poses[:, 0].max() < 4.0 - 0.3


def test_slow_clearance_lowers_planned_speed_near_obstacles_only() -> None:
    start = Pose2D(3.2, 1.5, 0.0)
    state = gap_state(start)
    cfg = dataclasses.replace(OFF, slow_clearance=0.5, slow_min_scale=0.2)
    fast = Planner(OFF, LIMITS).plan(state, start).best
    slow = Planner(cfg, LIMITS).plan(state, start).best
    assert fast is not None and slow is not None

    def speeds(c) -> np.ndarray:
        T = c.actions[0].kappa * LIMITS.control_dt
        return np.array([math.hypot(a.dx, a.dy) / T for a in c.actions])

    assert speeds(slow)[-1] < speeds(fast)[-1] - 0.1  # approaching the gap: slower
    for a, pose in zip(speeds(slow), np.vstack([[start.x, start.y, 0.0], slow.poses[:-1]]), strict=True):
        c = float(state.sample(state.clearance, pose[None, :2], fill=1e6)[0])
        assert a <= LIMITS.v_max * max(0.2, (c - 0.18) / 0.5) + 0.02  # cap of the pose the step starts from
    # in the open (clearance > radius + slow_clearance everywhere along the rollout) nothing changes
    open_start = Pose2D(1.5, 1.5, 0.0)
    open_state = gap_state(open_start, gap=0.8)
    near = dataclasses.replace(cfg, slow_clearance=0.05)
    a = Planner(OFF, LIMITS).plan(open_state, open_start).best
    b = Planner(near, LIMITS).plan(open_state, open_start).best
    assert a is not None and b is not None and np.allclose(a.poses, b.poses)


def _trail_state() -> tuple[MapState, Pose2D]:
    """A driven trail (y = 1.0) that runs 0.15 m under a wall segment (y = 1.15, x 1.3-2.0): closer than the
    0.18 m footprint; a frontier beyond it at x = 2.6."""
    import cv2

    n = 60
    explored = np.zeros((n, n), bool)
    explored[10:40, 5:55] = True
    obstacle = np.zeros((n, n), bool)
    obstacle[23, 26:40] = True  # y = 1.15 m, x 1.3-2.0 m
    obstacle[10, 5:55] = obstacle[39, 5:55] = True
    trail = np.zeros((n, n), bool)
    trail[19:21, 16:54] = True  # y = 0.95-1.05 m, x 0.8-2.7 m
    obst = obstacle.astype(np.uint8)
    clearance = cv2.distanceTransform(1 - obst, cv2.DIST_L2, 5).astype(np.float32) * RES
    disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (9, 9))
    navigable = (explored & ~obstacle & ~cv2.dilate(obst, disk).astype(bool)) | trail
    cells = np.array([[y, 53] for y in range(14, 26)])
    c = (cells.mean(axis=0)[::-1] + 0.5) * RES
    front = Frontier(0, cells, (float(c[0]), float(c[1])), (float(c[0]), float(c[1])), len(cells), 1.0)
    pose = Pose2D(1.0, 1.0, 0.0)
    state = MapState(RES, (0.0, 0.0), explored, obstacle, navigable, (front,), pose, 1, clearance, trail)
    return state, pose


def test_the_trail_is_exempt_from_the_collision_test_unless_turned_off() -> None:
    state, start = _trail_state()
    cfg = dataclasses.replace(OFF, squeeze_clearance=math.inf, beam_layers=3)
    exempt = Planner(cfg, LIMITS).plan(state, start)
    assert exempt.candidates and min(min_clearance(state, c.poses) for c in exempt.candidates) < 0.18
    tested = Planner(dataclasses.replace(cfg, trail_exempt=False), LIMITS).plan(state, start)
    for cand in tested.candidates:
        assert min_clearance(state, cand.poses) >= 0.18 - 1e-6


def test_clearance_options_are_validated() -> None:
    for kw in ({"clearance_margin": -0.1}, {"slow_clearance": math.nan}, {"slow_min_scale": 1.5}):
        with pytest.raises(ConfigError, match=next(iter(kw))):
            PlannerConfig(**kw)
    default = PlannerConfig()  # measured on val_seen: benchmarks/results/collisions/README.md
    assert (default.clearance_margin, default.trail_exempt, default.slow_clearance) == (0.04, False, 0.3)


def test_support_min_is_the_least_of_the_four_cells_around_the_point() -> None:
    from robot_nav.agent.planner import support_min

    start = Pose2D(3.2, 1.5, 0.0)
    state = gap_state(start)
    grid = state.clearance
    iy, ix = (int(v) for v in state.world_to_cell(np.array([3.2, 0.4])))
    cx = state.origin[0] + (ix + 0.5) * RES  # centre of that cell
    cy = state.origin[1] + (iy + 0.5) * RES
    # a point up-right of the centre lies between this cell and its +x, +y neighbours
    got = support_min(state, grid, np.array([cx + 0.01, cy + 0.01]))
    assert got == pytest.approx(float(grid[iy : iy + 2, ix : ix + 2].min()))
    got = support_min(state, grid, np.array([cx - 0.01, cy - 0.01]))
    assert got == pytest.approx(float(grid[iy - 1 : iy + 1, ix - 1 : ix + 1].min()))
    # outside the map: the fill
    assert support_min(state, grid, np.array([1e4, 1e4]), fill=7.0) == 7.0
    # never above the point's own cell (what the planner's start test read before)
    for dx, dy in ((0.02, -0.02), (-0.024, 0.024), (0.0, 0.0)):
        xy = np.array([cx + dx, cy + dy])
        assert support_min(state, grid, xy) <= float(state.sample(grid, xy[None])[0]) + 1e-9
