"""ScanMatcher: drift correction of odometry against the agent's own map (robot_nav.mapping.scan_match)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from robot_nav.errors import ConfigError
from robot_nav.mapping import Mapper
from robot_nav.mapping.scan_match import ScanMatchConfig, ScanMatcher, scan_points
from robot_nav.mapping.synthetic import SegmentWorld, forward_camera, synthetic_observation
from robot_nav.robot.types import CameraIntrinsics, Pose2D

INTR = CameraIntrinsics.from_hfov(96, 72, 79.0)
T_CAM = forward_camera(0.25, 0.15)
WORLD = (
    SegmentWorld.box_room(6, 5)
    .with_box(2.0, 3.5, 0.8, 0.5, 0.7)
    .with_box(4.5, 1.2, 0.6, 0.6, 0.5)
    .with_box(1.0, 1.0, 0.4, 0.9, 0.9)
)


def _yaw_err(a: Pose2D, b: Pose2D) -> float:
    return abs(math.atan2(math.sin(a.yaw - b.yaw), math.cos(a.yaw - b.yaw)))


def _drive(matcher: ScanMatcher | None, slip: float) -> tuple[float, float]:
    """Spin in place (map building), then drive an arc while the odometry slips `slip` [rad] in 5 steps.
    Returns the final (position [m], heading [rad]) error of the pose the map was built with."""
    mapper = Mapper()
    start = true = Pose2D(3.0, 2.5, 0.0)
    odom = Pose2D(0.0, 0.0, 0.0)
    for k in range(70):
        delta = Pose2D(0.0, 0.0, 2 * math.pi / 50) if k < 50 else Pose2D(0.02, 0.0, 0.015)
        true = true.compose(delta)
        extra = slip / 5 if 55 <= k < 60 else 0.0
        odom = odom.compose(Pose2D(delta.x * 1.03, delta.y, delta.yaw + extra))
        obs = synthetic_observation(WORLD, true, INTR, T_CAM, odom)
        if matcher is not None:
            obs = matcher.correct(obs, mapper.state)
        state = mapper.update(obs)
    est = start.compose(state.pose)
    return math.hypot(est.x - true.x, est.y - true.y), _yaw_err(est, true)


def test_scan_matching_removes_a_heading_slip_that_raw_odometry_keeps() -> None:
    _, raw_yaw = _drive(None, slip=0.5)
    matcher = ScanMatcher()
    xy, yaw = _drive(matcher, slip=0.5)
    assert raw_yaw > 0.45  # the slip stays in raw odometry
    assert yaw < 0.05 and xy < 0.1, (xy, yaw)
    assert 0 < matcher.accepted < matcher.frames
    assert matcher.correction is not None and abs(matcher.correction.yaw) > 0.4  # the frame moved off odom


def test_no_correction_without_evidence() -> None:
    matcher = ScanMatcher()
    true = Pose2D(3.0, 2.5, 0.0)
    first = matcher.match(synthetic_observation(WORLD, true, INTR, T_CAM, Pose2D(0, 0, 0)), None)
    assert (first.reason, first.accepted, first.pose) == ("first", False, Pose2D(0, 0, 0))
    # the odometry increment is propagated when there is no map to match against
    obs = synthetic_observation(WORLD, true, INTR, T_CAM, Pose2D(0.1, 0.0, 0.2))
    young = matcher.match(obs, None)
    assert young.reason == "young_map" and young.pose == Pose2D(0.1, 0.0, 0.2)
    # a dropped camera frame (stale depth) is never matched
    mapper = Mapper()
    for k in range(30):
        mapper.update(synthetic_observation(WORLD, true.compose(Pose2D(0, 0, 0.2 * k)), INTR, T_CAM))
    stale = dataclasses.replace(obs, frame_ok=False)
    assert matcher.match(stale, mapper.state).reason == "frame_dropped"
    # an empty world gives no scan points
    empty = synthetic_observation(SegmentWorld.box_room(60, 60, -60, -60), true, INTR, T_CAM, obs.odom)
    assert matcher.match(empty, mapper.state).reason == "few_points"
    with pytest.raises(ValueError, match="finite"):
        matcher.match(dataclasses.replace(obs, odom=Pose2D(math.nan, 0.0, 0.0)), mapper.state)


def test_scan_points_are_the_obstacle_band_in_base_link() -> None:
    world = SegmentWorld.from_polylines([[(2.0, -5.0), (2.0, 5.0)]])  # a wall 2 m ahead
    obs = synthetic_observation(world, Pose2D(0.0, 0.0, 0.0), INTR, T_CAM)
    pts = scan_points(obs.depth, INTR, T_CAM, Mapper().config)
    assert len(pts) > 50
    assert np.allclose(pts[:, 0], 2.0, atol=1e-6)  # floor returns are outside the band


@pytest.mark.parametrize(
    ("field", "value"),
    [("search_xy", 0.0), ("sigma", math.nan), ("min_score", 1.5), ("max_points", 0), ("rotation_cost", -1.0)],
)
def test_config_names_the_bad_value(field: str, value: float) -> None:
    with pytest.raises(ConfigError, match=field):
        ScanMatchConfig(**{field: value})
    with pytest.raises(ConfigError, match="min_points"):
        ScanMatchConfig(min_points=500, max_points=100)


def test_a_frame_that_fits_nowhere_is_not_mapped_until_the_matcher_gives_up() -> None:
    cfg = ScanMatchConfig(max_unmapped=2)
    matcher, mapper = ScanMatcher(cfg), Mapper()
    true = Pose2D(3.0, 2.5, 0.0)
    for k in range(30):  # spin: a full map of the room
        obs = matcher.correct(
            synthetic_observation(
                WORLD, true.compose(Pose2D(0, 0, 0.21 * k)), INTR, T_CAM, Pose2D(0, 0, 0.21 * k)
            ),
            mapper.state,
        )
        mapper.update(obs, integrate=matcher.trusted)
    before = mapper.state
    # the same pose reports a different room: a wall 1.3 m ahead where the map has free space
    other = SegmentWorld.from_polylines([[(4.3, -5.0), (4.3, 10.0)]])
    odom = Pose2D(0, 0, 0.21 * 29)
    reasons, trusted = [], []
    for _ in range(4):
        obs = synthetic_observation(other, true.compose(odom), INTR, T_CAM, odom)
        obs = matcher.correct(obs, mapper.state)
        reasons.append(matcher.last.reason)
        trusted.append(matcher.trusted)
        mapper.update(obs, integrate=matcher.trusted)
        if len(trusted) == 1:  # not mapped: the grids did not change, the pose did move on
            assert np.array_equal(mapper.state.obstacle, before.obstacle)
            assert np.array_equal(mapper.state.explored, before.explored)
            assert mapper.state.step == before.step + 1
    assert reasons == ["poor_fit"] * 4, reasons
    assert trusted == [False, False, True, True]  # max_unmapped=2 poor fits in a row, then mapped again
    assert matcher.unmapped == 2
