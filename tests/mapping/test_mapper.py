"""Mapper checks against analytically rendered depth (robot_nav.mapping.synthetic)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_nav.errors import ConfigError
from robot_nav.mapping import Mapper, MapperConfig, MapState
from robot_nav.mapping.synthetic import SegmentWorld, forward_camera, render_depth, synthetic_observation
from robot_nav.robot.types import CameraIntrinsics, Observation, Pose2D

INTR = CameraIntrinsics.from_hfov(128, 128, 79.0)
CAM = forward_camera(0.5)


def obstacle_xy(state: MapState) -> np.ndarray:
    ys, xs = np.nonzero(state.obstacle)
    return state.cell_to_world(np.stack([ys, xs], axis=-1))


def test_render_depth_flat_wall_is_exact() -> None:
    world = SegmentWorld.from_polylines([[(2.0, -10.0), (2.0, 10.0)]])
    depth = render_depth(world, Pose2D(0.0, 0.0, 0.0), INTR, forward_camera(0.5))
    # a level camera facing a wall at 2 m sees z-depth 2 m on every pixel that hits the wall
    assert np.allclose(depth[: INTR.height // 2], 2.0, atol=1e-5)


def test_flat_wall_at_2m_gives_a_line_of_obstacles() -> None:
    world = SegmentWorld.from_polylines([[(2.0, -10.0), (2.0, 10.0)]])
    state = Mapper().update(synthetic_observation(world, Pose2D(0.0, 0.0, 0.0), INTR, CAM))
    xy = obstacle_xy(state)
    assert len(xy) > 40
    assert np.all(np.abs(xy[:, 0] - 2.0) <= 0.05 + 1e-9)  # the cell holding x = 2.0
    half_fov = math.tan(INTR.hfov / 2) * 2.0
    assert xy[:, 1].max() > 0.8 * half_fov and xy[:, 1].min() < -0.8 * half_fov
    # free space in front of the wall is explored, nothing behind it is
    cells = state.world_to_cell(np.array([[1.0, 0.0], [1.8, 0.3], [2.5, 0.0], [3.5, 0.5]]))
    assert state.explored[cells[0, 0], cells[0, 1]] and state.explored[cells[1, 0], cells[1, 1]]
    assert not state.explored[cells[2, 0], cells[2, 1]] and not state.explored[cells[3, 0], cells[3, 1]]
    assert state.navigable[cells[0, 0], cells[0, 1]]
    assert not state.navigable[cells[1, 0], cells[1, 1]]  # within robot radius of the wall


def test_corridor_walls_and_navigable_band() -> None:
    world = SegmentWorld.from_polylines([[(-1.0, 0.75), (10.0, 0.75)], [(-1.0, -0.75), (10.0, -0.75)]])
    cfg = MapperConfig(robot_radius=0.2, inflation=0.0)
    state = Mapper(cfg).update(synthetic_observation(world, Pose2D(0.0, 0.0, 0.0), INTR, CAM))
    xy = obstacle_xy(state)
    assert len(xy) > 40
    assert np.all(np.abs(np.abs(xy[:, 1]) - 0.75) <= 0.05 + 1e-9)
    ys, xs = np.nonzero(state.navigable)
    nav = state.cell_to_world(np.stack([ys, xs], axis=-1))
    seen = (nav[:, 0] > 1.2) & (nav[:, 0] < 4.5)  # beside the robot the walls are outside the view
    assert np.all(np.abs(nav[seen, 1]) < 0.75 - 0.2 + 0.05)
    # the corridor ahead is explored far down its length
    assert nav[:, 0].max() > 3.0


def test_height_band_filters_low_and_high_things() -> None:
    base = SegmentWorld(np.zeros((0, 4)), np.zeros(0))
    low = base.with_box(1.5, 0.0, 0.4, 0.4, 0.05)  # below obstacle_z_min = 0.10
    tall = base.with_box(1.5, 0.0, 0.4, 0.4, 0.5)
    s_low = Mapper().update(synthetic_observation(low, Pose2D(0, 0, 0), INTR, CAM))
    s_tall = Mapper().update(synthetic_observation(tall, Pose2D(0, 0, 0), INTR, CAM))
    assert not s_low.obstacle.any()
    xy = obstacle_xy(s_tall)
    assert len(xy) > 5 and np.all(np.abs(xy[:, 0] - 1.3) < 0.1)  # the near face at x = 1.3
    # an overhang above the band is not an obstacle either
    high = SegmentWorld(np.array([[1.5, -1.0, 1.5, 1.0]]), np.array([3.0]))
    s_high = Mapper(MapperConfig(obstacle_z_max=1.0)).update(
        synthetic_observation(high, Pose2D(0, 0, 0), INTR, forward_camera(0.5))
    )
    assert s_high.obstacle.any()  # the wall's lower part is in the band
    far_up = Mapper(MapperConfig(obstacle_z_min=2.6, obstacle_z_max=3.0)).update(
        synthetic_observation(high, Pose2D(0, 0, 0), INTR, forward_camera(0.5))
    )
    assert not far_up.obstacle.any()  # wall top is 3.0 m but the camera cannot see above ~2.2 m at 1.5 m


def test_odometry_drift_maps_consistently_in_the_odom_frame() -> None:
    """Same image, different odom pose: the map moves rigidly with the odom pose."""
    world = SegmentWorld.box_room(3.0, 2.0, -1.0, -2.0)
    obs = synthetic_observation(world, Pose2D(0.0, 0.0, 0.0), INTR, CAM)
    a = obstacle_xy(Mapper().update(obs))
    odom = Pose2D(1.3, -0.7, 0.6)
    b = obstacle_xy(Mapper().update(Observation(**{**obs.__dict__, "odom": odom})))
    c, s = math.cos(odom.yaw), math.sin(odom.yaw)
    a_in_odom = a @ np.array([[c, s], [-s, c]]) + np.array([odom.x, odom.y])
    # every transformed cell of A is within ~1.5 cells of a cell of B and vice versa
    d_ab = np.min(np.hypot(*(a_in_odom[:, None, :] - b[None, :, :]).transpose(2, 0, 1)), axis=1)
    d_ba = np.min(np.hypot(*(b[:, None, :] - a_in_odom[None, :, :]).transpose(2, 0, 1)), axis=1)
    assert np.percentile(d_ab, 95) < 0.075 and np.percentile(d_ba, 95) < 0.075


def test_moving_robot_integrates_views_and_grows_window() -> None:
    world = SegmentWorld.from_polylines([[(-1.0, 1.0), (30.0, 1.0)], [(-1.0, -1.0), (30.0, -1.0)]])
    mapper = Mapper(MapperConfig(initial_size=12.0, max_range=4.0))
    first = mapper.update(synthetic_observation(world, Pose2D(0.0, 0.0, 0.0), INTR, CAM))
    state = first
    for x in np.arange(1.0, 15.0, 1.0):
        state = mapper.update(synthetic_observation(world, Pose2D(x, 0.0, 0.0), INTR, CAM))
    assert state.shape[1] > first.shape[1]  # grew along +x
    assert state.step == 15
    xy = obstacle_xy(state)
    assert xy[:, 0].max() > 17.0 and xy[:, 0].min() < 3.0  # early obstacles survive the growth
    assert np.all(np.abs(np.abs(xy[:, 1]) - 1.0) <= 0.05 + 1e-9)


def test_frontiers_in_a_room_and_small_ones_dropped() -> None:
    world = SegmentWorld.box_room(5.0, 4.0)
    obs = synthetic_observation(world, Pose2D(1.0, 2.0, 0.0), INTR, CAM)
    state = Mapper().update(obs)
    assert len(state.frontiers) >= 1
    for f in state.frontiers:
        assert f.size >= MapperConfig().min_frontier_cells and f.gain > 0
        iy, ix = state.world_to_cell(np.array(f.target))
        assert state.navigable[iy, ix]
        # a frontier cell borders unexplored space
        win = state.explored[iy - 1 : iy + 2, ix - 1 : ix + 2]
        assert not win.all()
    none = Mapper(MapperConfig(min_frontier_cells=10_000)).update(obs)
    assert none.frontiers == ()


def test_full_spin_in_closed_room_leaves_no_frontier() -> None:
    world = SegmentWorld.box_room(4.0, 3.0)
    mapper = Mapper()
    for yaw in np.linspace(0.0, 2 * np.pi, 13)[:-1]:
        state = mapper.update(synthetic_observation(world, Pose2D(2.0, 1.5, float(yaw)), INTR, CAM))
    assert state.frontiers == ()
    assert 0.8 * 12.0 < state.explored_area < 1.3 * 12.0


def test_invalid_depth_pixels_are_ignored() -> None:
    world = SegmentWorld.from_polylines([[(2.0, -10.0), (2.0, 10.0)]])
    obs = synthetic_observation(world, Pose2D(0, 0, 0), INTR, CAM)
    depth = obs.depth.copy()
    depth[:, :64] = 0.0
    depth[:, 64:70] = np.nan
    state = Mapper().update(Observation(**{**obs.__dict__, "depth": depth}))
    xy = obstacle_xy(state)
    assert len(xy) > 0 and np.all(xy[:, 1] < 0.05)  # only the right half (y < 0) is mapped


def test_bad_inputs_and_config_raise() -> None:
    with pytest.raises(ConfigError, match="obstacle_z_max"):
        MapperConfig(obstacle_z_min=1.0, obstacle_z_max=0.5)
    with pytest.raises(ConfigError, match="resolution"):
        MapperConfig(resolution=0.0)
    with pytest.raises(ConfigError, match="robot_radius"):
        MapperConfig(robot_radius=-0.1)
    world = SegmentWorld.box_room(3.0, 3.0)
    obs = synthetic_observation(world, Pose2D(1, 1, 0), INTR, CAM)
    with pytest.raises(ValueError, match="depth shape"):
        Mapper().update(Observation(**{**obs.__dict__, "depth": np.zeros((4, 4), np.float32)}))
    with pytest.raises(ValueError, match="odometry"):
        Mapper().update(Observation(**{**obs.__dict__, "odom": Pose2D(math.nan, 0, 0)}))
    m = Mapper(MapperConfig(initial_size=12.0, max_size=14.0))
    m.update(obs)
    with pytest.raises(ConfigError, match="max_size"):
        m.update(Observation(**{**obs.__dict__, "odom": Pose2D(40.0, 0, 0)}))


def test_snapshot_is_read_only() -> None:
    state = Mapper().update(synthetic_observation(SegmentWorld.box_room(3, 3), Pose2D(1, 1, 0), INTR, CAM))
    with pytest.raises(ValueError):
        state.obstacle[0, 0] = True


def test_low_obstacle_in_the_blind_zone_is_not_erased() -> None:
    world = SegmentWorld(np.zeros((0, 4)), np.zeros(0)).with_box(3.0, 0.0, 0.2, 0.6, 0.15)
    cam = forward_camera(0.9)  # sees the floor only from ~1 m on
    mapper = Mapper()
    far = mapper.update(synthetic_observation(world, Pose2D(0.0, 0.0, 0.0), INTR, cam))
    face = obstacle_xy(far)
    assert len(face) > 3 and np.all((face[:, 0] > 2.85) & (face[:, 0] < 3.15))
    for _ in range(4):  # the box is now 0.5-0.7 m ahead, below every ray of the camera
        near = mapper.update(synthetic_observation(world, Pose2D(2.4, 0.0, 0.0), INTR, cam))
    assert len(obstacle_xy(near)) >= len(face)
    cells = near.world_to_cell(np.array([2.7, 0.0]))
    assert near.explored[cells[0], cells[1]]  # the blind zone still counts as explored
