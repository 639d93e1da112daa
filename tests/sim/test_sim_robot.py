"""SimRobot: sensing (shapes, metric depth, segmentation), odometry noise, wheel limits, collisions, time."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pybullet as p
import pytest

from robot_nav.errors import ConfigError
from robot_nav.robot.types import Action, Pose2D, VelocityProfile
from robot_nav.sim import SimConfig, SimRobot
from robot_nav.sim.cli import random_actions


def drive_forward(robot: SimRobot, distance: float, speed_frac: float = 0.6) -> list[VelocityProfile]:
    """Command forward steps at speed_frac * v_max until `distance` [m] is commanded, then stop."""
    spec, dt = robot.spec, robot.config.control_dt
    step = speed_frac * spec.v_max * dt
    profiles = [robot.apply(Action(step, 0.0, 0.0)) for _ in range(round(distance / step))]
    profiles += [robot.apply(Action(0.0, 0.0, 0.0)) for _ in range(8)]
    return profiles


def test_observation_shapes_and_dtypes(make_robot, spec):
    robot = make_robot()
    obs = robot.reset()
    h, w = spec.intrinsics.height, spec.intrinsics.width
    assert obs.rgb.shape == (h, w, 3) and obs.rgb.dtype == np.uint8
    assert obs.depth.shape == (h, w) and obs.depth.dtype == np.float32
    assert (
        np.isfinite(obs.depth).all() and (obs.depth >= 0).all() and (obs.depth <= spec.intrinsics.far).all()
    )
    assert obs.rgb.std() > 5  # an actual image, not a constant
    assert obs.odom == Pose2D(0.0, 0.0, 0.0)
    gt = robot.ground_truth()
    assert gt.segmentation.shape == (h, w) and gt.segmentation.dtype == np.int32
    assert obs.T_base_camera.shape == (4, 4)


def test_forward_1m_noiseless_odometry_is_close(make_robot):
    robot = make_robot(SimConfig.noiseless())
    robot.reset(Pose2D(1.0, 2.5, 0.0))
    start = robot.ground_truth().pose
    drive_forward(robot, 1.0)
    gt = robot.ground_truth().pose
    travelled = math.hypot(gt.x - start.x, gt.y - start.y)
    assert 0.85 < travelled < 1.15, travelled
    assert abs(gt.y - start.y) < 0.05
    # physics-only error (the wheels do not slip on the floor): tiny
    assert robot.odometry_error() < 0.005, robot.odometry_error()
    assert robot.odometry_heading_error() < 0.01, robot.odometry_heading_error()
    assert robot.collisions == 0


def _odom_error(make_robot, config: SimConfig, seed: int) -> tuple[float, Pose2D]:
    robot = make_robot(config)
    robot.reset(Pose2D(1.0, 2.5, 0.0), seed=seed)
    drive_forward(robot, 1.0)
    robot.apply(Action(0.0, 0.0, 0.25))
    err, odom = robot.odometry_error(), robot.odometry_in_map()
    yaw_err = robot.odometry_heading_error()
    gt = robot.ground_truth().pose
    d = abs(math.atan2(math.sin(odom.yaw - gt.yaw), math.cos(odom.yaw - gt.yaw)))
    assert 0.0 <= yaw_err <= math.pi and yaw_err == pytest.approx(d, abs=1e-9)
    robot.close()
    return err, odom


def test_odometry_noise_is_configurable_and_seeded(make_robot):
    noisy = SimConfig(odom_slip_std=0.1, odom_scale_std=0.05, odom_yaw_drift_std=0.1, odom_yaw_walk_std=0.02)
    e0, _ = _odom_error(make_robot, SimConfig.noiseless(), seed=0)
    runs = [_odom_error(make_robot, noisy, seed=s) for s in (1, 2, 3)]
    errors = [e for e, _ in runs]
    assert np.mean(errors) > 3 * e0 + 0.01, (e0, errors)
    again, odom_again = _odom_error(make_robot, noisy, seed=1)
    assert again == pytest.approx(errors[0], abs=1e-12) and odom_again == runs[0][1]  # reproducible
    assert len({round(e, 9) for e in errors}) == 3  # different seeds, different noise


def test_wheel_targets_never_exceed_limits(make_robot, spec):
    robot = make_robot()
    robot.reset(Pose2D(2.0, 2.0, 0.0))
    wmax = spec.wheel_speed_max
    for action in random_actions(25, spec, robot.config.control_dt, seed=3):
        profile = robot.apply(action)
        assert np.all(np.abs(profile.wheel_left) <= wmax * (1 + 1e-9))
        assert np.all(np.abs(profile.wheel_right) <= wmax * (1 + 1e-9))
    assert robot.max_wheel_target <= wmax * (1 + 1e-9)
    assert robot.wheel_clamps == 0  # the limiter already kept every sample feasible


def test_sim_clamps_an_infeasible_profile(make_robot, spec):
    """Defence in depth: a profile beyond the wheel limit (a limiter bug) is clamped and counted."""
    robot = make_robot()
    robot.reset()
    n = 10
    v = np.full(n, 3.0 * spec.v_max)
    z = np.zeros(n)
    bad = VelocityProfile(0.01, v, z, z, z, z, z, z, z, float(v[0]), 0.0)
    sent = robot._execute(bad)
    assert robot.wheel_clamps == n
    assert np.abs(sent.wheel_left).max() == pytest.approx(spec.wheel_speed_max)
    assert np.abs(sent.wheel_right).max() == pytest.approx(spec.wheel_speed_max)
    assert np.abs(sent.v).max() == pytest.approx(spec.wheel_speed_max * spec.wheel_radius)  # twist sent


def test_collision_with_wall_is_counted_once_per_contact(make_robot):
    robot = make_robot()
    robot.reset(Pose2D(3.3, 2.5, 0.0))  # partition wall at x = 4.0, 0.7 m ahead
    for _ in range(25):
        robot.apply(Action(robot.spec.v_max * robot.config.control_dt, 0.0, 0.0))
    assert 1 <= robot.collisions <= 2, robot.collision_events  # pushing on: one event, not one per step
    assert robot.collision_events[0][1] == "wall_partition"
    assert robot.ground_truth().collisions == robot.collisions
    assert robot.ground_truth().pose.x < 4.0 - 0.1  # the wall stopped it


def test_segmentation_maps_to_categories(make_robot, spec):
    robot = make_robot()
    robot.reset(Pose2D(4.6, 0.5, 0.0))  # in the side room, facing the cabinet at x = 5.4
    gt = robot.ground_truth()
    h, w = spec.intrinsics.height, spec.intrinsics.width
    seg = gt.segmentation
    assert set(np.unique(seg)) - {-1} <= set(gt.instance_categories)
    centre = seg[h // 2 - 2 : h // 2 + 2, w // 2 - 2 : w // 2 + 2]
    assert {gt.instance_categories[int(i)] for i in np.unique(centre)} == {"cabinet"}
    cats = robot.loaded_scene.category_mask(seg)
    assert robot.loaded_scene.categories[int(cats[h // 2, w // 2])] == "cabinet"
    robot.reset(Pose2D(1.5, 2.5, 0.0))  # main room, facing the partition wall 2.5 m ahead
    gt = robot.ground_truth()
    assert gt.instance_categories[int(gt.segmentation[h // 2, w // 2])] == "wall"
    assert gt.instance_categories[int(gt.segmentation[-1, w // 2])] == "floor"


def test_depth_is_metric_at_image_centre(make_robot, spec):
    robot = make_robot()
    obs = robot.reset(Pose2D(3.0, 2.5, 0.0))  # partition wall face at x = 4.0
    T = robot.camera_pose()
    eye, axis = T[:3, 3], T[:3, 2]
    hit = p.rayTest(eye.tolist(), (eye + 5.0 * axis).tolist(), physicsClientId=robot.client_id)[0]
    expected = hit[2] * 5.0  # hit fraction along the 5 m optical axis = z-depth of the centre ray
    h, w = spec.intrinsics.height, spec.intrinsics.width
    centre = float(obs.depth[h // 2 - 1 : h // 2 + 1, w // 2 - 1 : w // 2 + 1].mean())
    assert centre == pytest.approx(expected, abs=0.01)
    assert centre == pytest.approx(4.0 - eye[0], abs=0.06)  # the geometry, whatever the robot's tilt


def test_depth_no_return_is_zero_and_projection_is_exact():
    from robot_nav.robot.types import CameraIntrinsics
    from robot_nav.sim import linearize_depth, projection_from_intrinsics

    cid = p.connect(p.DIRECT)
    try:
        half = [0.05, 0.5, 3.0]
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
        p.createMultiBody(0, -1, vis, [2.05, -0.5, 1.0], physicsClientId=cid)  # face at x = 2 m, right half
        intr = CameraIntrinsics.from_hfov(64, 48, 79.0, near=0.05, far=10.0)
        view = p.computeViewMatrix([0, 0, 1], [1, 0, 1], [0, 0, 1], physicsClientId=cid)
        _, _, _, buf, _ = p.getCameraImage(
            64, 48, view, projection_from_intrinsics(intr), renderer=p.ER_TINY_RENDERER, physicsClientId=cid
        )
        depth = linearize_depth(np.asarray(buf).reshape(48, 64), intr.near, intr.far)
    finally:
        p.disconnect(cid)
    assert depth.dtype == np.float32
    assert depth[24, 40] == pytest.approx(2.0, abs=1e-3)  # right of centre (optical x right = world -y)
    assert depth[24, 3] == 0.0  # left side: nothing within range -> 0 (no return)


def test_timestamps_are_monotonic_across_reset(make_robot):
    robot = make_robot()
    stamps = [robot.reset().stamp]
    for _ in range(3):
        robot.apply(Action(0.02, 0.0, 0.0))
        stamps.append(robot.observe().stamp)
    stamps.append(robot.reset().stamp)
    assert all(b > a for a, b in itertools.pairwise(stamps)), stamps
    assert stamps[1] - stamps[0] == pytest.approx(robot.config.control_dt, abs=1e-9)


def test_kappa_scales_step_duration(make_robot):
    robot = make_robot()
    robot.reset()
    t0 = robot.sim_time
    robot.apply(Action(0.05, 0.0, 0.0, kappa=2.0))
    assert robot.sim_time - t0 == pytest.approx(
        2.0 * robot.config.control_dt, abs=1.0 / robot.config.physics_hz
    )


def test_two_sims_coexist(make_robot):
    a, b = make_robot(), make_robot()
    assert a.client_id != b.client_id
    a.reset(Pose2D(1.0, 2.5, 0.0))
    b.reset(Pose2D(1.0, 2.5, 0.0))
    for _ in range(5):
        a.apply(Action(0.05, 0.0, 0.0))
    assert a.ground_truth().pose.x > b.ground_truth().pose.x + 0.02
    assert b.ground_truth().pose.x == pytest.approx(1.0, abs=0.01)


def test_context_manager_closes(spec, room):
    with SimRobot(spec, room, SimConfig.noiseless()) as robot:
        robot.reset()
        assert robot.is_connected
    assert not robot.is_connected


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"physics_hz": 0}, "physics_hz"),
        ({"control_dt": float("nan")}, "control_dt"),
        ({"odom_slip_std": -0.1}, "odom_slip_std"),
        ({"encoder_ticks_per_rev": -1}, "encoder_ticks_per_rev"),
        ({"non_collision_categories": "floor"}, "non_collision_categories"),
    ],
)
def test_sim_config_validation_names_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        SimConfig(**kwargs)


def test_render_at_is_the_camera_at_that_pose_and_touches_nothing(make_robot, spec):
    """SimRobot.render_at: the true frame the camera would see with base_link at a pose (the oracle frame
    source of the imagination term): at the robot's own pose it is the observation; rendering elsewhere
    moves nothing, steps no physics and leaves the cached observation frame alone."""
    from robot_nav.errors import RobotNavError
    from robot_nav.robot.types import Pose2D

    robot = make_robot(SimConfig.noiseless(render_segmentation=False))
    obs = robot.reset()
    pose = robot.ground_truth_pose()
    rgb, depth = robot.render_at(pose)
    assert rgb.shape == obs.rgb.shape and rgb.dtype == np.uint8 and depth.dtype == np.float32
    assert np.mean(np.abs(rgb.astype(int) - obs.rgb.astype(int))) < 1.0
    assert np.mean(np.abs(depth - obs.depth)) < 0.01
    t, frame = robot.sim_time, robot._frame
    ahead = Pose2D(pose.x + 0.5 * math.cos(pose.yaw), pose.y + 0.5 * math.sin(pose.yaw), pose.yaw + 0.8)
    _, depth2 = robot.render_at(ahead)
    assert not np.array_equal(depth2, depth)  # another view
    assert robot.sim_time == t and robot._frame is frame and robot.ground_truth_pose() == pose
    again = robot.observe()
    assert np.array_equal(again.rgb, obs.rgb)
    with pytest.raises(RobotNavError, match="finite"):
        robot.render_at(Pose2D(float("nan"), 0.0, 0.0))
