"""Our robot does not skid in PyBullet: commanded (v, omega) are achieved within 5 %."""

from __future__ import annotations

import pytest

from robot_nav.robot import Pose2D
from robot_nav.robot.pybullet_setup import base_link_pose, load_robot, measure_tracking


def test_our_robot_tracks_commands(spec):
    report = measure_tracking(spec, settle_s=0.5, measure_s=1.0)
    assert len(report.samples) == 8
    assert report.max_rel_err_v < 0.05
    assert report.max_rel_err_omega < 0.05


@pytest.mark.slow
def test_waffle_tracks_commands(waffle_spec):
    report = measure_tracking(waffle_spec, settle_s=0.5, measure_s=1.0)
    assert report.max_rel_err_v < 0.05 and report.max_rel_err_omega < 0.05


def test_pose_roundtrip(waffle_spec):
    import pybullet as p

    client = p.connect(p.DIRECT)
    try:
        body = load_robot(client, waffle_spec, Pose2D(1.0, -2.0, 0.7))
        pose = base_link_pose(client, body, waffle_spec)
        assert (pose.x, pose.y, pose.yaw) == pytest.approx((1.0, -2.0, 0.7), abs=1e-9)
    finally:
        p.disconnect(client)
