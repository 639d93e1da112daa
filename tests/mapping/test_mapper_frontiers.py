"""Frontier definition (issue 4): frontiers on explored free cells, not only on navigable ones."""

from __future__ import annotations

import numpy as np

from robot_nav.mapping import Mapper, MapperConfig, MapState
from robot_nav.mapping.synthetic import SegmentWorld, forward_camera, synthetic_observation
from robot_nav.robot.types import CameraIntrinsics, Pose2D

INTR = CameraIntrinsics.from_hfov(128, 128, 79.0)
CAM = forward_camera(0.5)


def spun(world: SegmentWorld, pose: Pose2D, config: MapperConfig | None = None) -> MapState:
    mapper = Mapper(config)
    state = None
    for yaw in np.linspace(0.0, 2 * np.pi, 13)[:-1]:
        state = mapper.update(synthetic_observation(world, Pose2D(pose.x, pose.y, float(yaw)), INTR, CAM))
    assert state is not None
    return state


# a room with a gap of 0.46 m in its right wall (narrower than 2 x (robot_radius + inflation)) and a box
WORLD = SegmentWorld.from_polylines(
    [[(0, 0), (7, 0), (7, 3), (0, 3), (0, 0)], [(4, 0), (4, 1.27)], [(4, 1.73), (4, 3)]]
).with_box(1.0, 2.4, 0.5, 0.5, 0.8)


def test_free_frontier_cells_border_unexplored_space_and_keep_clearance() -> None:
    cfg = MapperConfig()
    state = spun(WORLD, Pose2D(2.0, 1.5, 0.0), cfg)
    assert state.frontiers
    unexplored = ~state.explored
    h, w = state.shape
    non_navigable = 0
    for f in state.frontiers:
        assert f.size >= cfg.min_frontier_cells
        for iy, ix in f.cells:
            assert state.explored[iy, ix] and not state.obstacle[iy, ix]
            assert state.clearance[iy, ix] >= cfg.frontier_clearance - 1e-6
            nbrs = [(iy + 1, ix), (iy - 1, ix), (iy, ix + 1), (iy, ix - 1)]
            assert any(0 <= y < h and 0 <= x < w and unexplored[y, x] for y, x in nbrs)  # 4-adjacent
            non_navigable += int(not state.navigable[iy, ix])
    assert non_navigable > 0  # the boundary seen through the gap lies partly in the inflated zone


def test_navigable_only_frontiers_when_asked() -> None:
    state = spun(WORLD, Pose2D(2.0, 1.5, 0.0), MapperConfig(frontier_on_free=False))
    for f in state.frontiers:
        assert state.navigable[f.cells[:, 0], f.cells[:, 1]].all()


def test_closed_room_free_frontiers_only_behind_furniture() -> None:
    world = SegmentWorld.box_room(4.0, 3.0).with_box(3.2, 2.3, 0.5, 0.5, 0.8)
    state = spun(world, Pose2D(1.5, 1.2, 0.0))
    # unexplored space the robot can still see into lies only in the box's shadow: no spurious frontiers
    # along the walls (wall cells without obstacle evidence, corners cut by the fan polygon)
    for f in state.frontiers:
        assert np.hypot(f.centroid[0] - 3.2, f.centroid[1] - 2.3) < 0.7
    assert spun(SegmentWorld.box_room(4.0, 3.0), Pose2D(1.5, 1.2, 0.0)).frontiers == ()
