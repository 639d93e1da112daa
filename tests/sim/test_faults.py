"""Fault injection: parsing, the physical effect of every fault, seeding, and the limiter guarantee."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_nav.errors import ConfigError
from robot_nav.robot.limiter import LimiterLimits, violation_mask
from robot_nav.robot.types import Action
from robot_nav.sim import SimConfig
from robot_nav.sim.cli import random_actions
from robot_nav.sim.faults import (
    FAULT_NAMES,
    FAULTS,
    FaultSpec,
    fault_table_markdown,
    parse_fault,
    parse_faults,
)

FWD = Action(0.04, 0.0, 0.0)  # 0.4 m/s for one control period


def _faulted(make_robot, text: str, **cfg):
    robot = make_robot(SimConfig.noiseless(faults=parse_faults(text), **cfg))
    robot.reset(seed=3)
    return robot


# ------------------------------------------------------------------------------------------------ parsing
def test_parse_levels_defaults_and_several():
    assert parse_fault("latency=2") == FaultSpec("latency", 2.0)
    assert parse_fault(" frame_drop ") == FaultSpec("frame_drop", 0.2)  # the registry default
    specs = parse_faults(["frame_drop=0.3,depth_holes=0.1", "late_obstacle=5"])
    assert [s.name for s in specs] == ["frame_drop", "depth_holes", "late_obstacle"]
    assert SimConfig(faults=specs).faults == specs


@pytest.mark.parametrize(
    "text, needle",
    [
        ("gremlins=1", "valid faults: frame_drop"),
        ("frame_drop=2", "outside [0, 1]"),
        ("frame_drop=nan", "finite"),
        ("latency=abc", "not a number"),
        ("late_obstacle=2.5", "whole number"),
        ("", "NAME[=LEVEL]"),
    ],
)
def test_parse_errors_name_the_problem(text, needle):
    with pytest.raises(ConfigError, match=None) as info:
        parse_fault(text)
    assert needle in str(info.value)


def test_duplicates_and_bad_config_types_are_config_errors():
    with pytest.raises(ConfigError, match="more than once"):
        parse_faults(["latency=1", "latency=2"])
    with pytest.raises(ConfigError, match="tuple of FaultSpec"):
        SimConfig(faults=["latency=1"])  # type: ignore[arg-type]


def test_registry_is_documented():
    table = fault_table_markdown()
    for info in FAULTS:
        assert info.meaning and info.level_unit and f"`{info.name}`" in table
        FaultSpec(info.name, info.default)  # every default is a valid level


# ------------------------------------------------------------------------------------------------ sensors
def test_frame_drop_repeats_last_good_frame(make_robot):
    robot = _faulted(make_robot, "frame_drop=1")
    first = robot.observe()
    assert first.frame_ok  # the first frame after reset is always delivered
    robot.apply(FWD)
    obs = robot.observe()
    assert not obs.frame_ok and robot.faults.stats.frames_dropped == 1
    assert np.array_equal(obs.rgb, first.rgb) and np.array_equal(obs.depth, first.depth)
    assert obs.stamp > first.stamp  # the clock still runs


def test_depth_noise_grows_with_depth_squared_and_holes_drop_pixels(make_robot):
    clean = make_robot().reset(seed=3).depth
    noisy = _faulted(make_robot, "depth_noise=0.05").observe().depth
    valid = clean > 0
    err = (noisy - clean)[valid]
    rel = np.abs(err) / (0.05 * clean[valid] ** 2)
    assert 0.6 < float(np.median(rel)) < 0.8  # |N(0, 1)| has median 0.674
    assert np.all(noisy >= 0) and np.all(noisy[~valid] == 0)
    holes = _faulted(make_robot, "depth_holes=0.3").observe().depth
    frac = float(np.mean(holes[valid] == 0))
    assert 0.25 < frac < 0.35
    assert np.array_equal(holes[holes > 0], clean[holes > 0])


def test_rgb_noise_blur_and_exposure(make_robot):
    clean = make_robot().reset(seed=3).rgb.astype(np.float64)
    bright = _faulted(make_robot, "exposure=1").observe().rgb.astype(np.float64)
    dark = _faulted(make_robot, "exposure=-1").observe().rgb.astype(np.float64)
    assert bright.mean() > clean.mean() > dark.mean()
    assert abs(dark.mean() - clean.mean() / 2) < 1.0
    blur = _faulted(make_robot, "rgb_blur=3").observe().rgb.astype(np.float64)
    grad = lambda im: float((np.diff(im, axis=1) ** 2).mean())  # noqa: E731  (edge energy)
    assert grad(blur) < 0.7 * grad(clean)
    noisy = _faulted(make_robot, "rgb_noise=10").observe().rgb.astype(np.float64)
    mid = (clean > 40) & (clean < 215)  # away from clipping
    assert 8.0 < float(np.std((noisy - clean)[mid])) < 12.0


# ------------------------------------------------------------------------------------------------ odometry
def _drive(robot, n=10, action=FWD):
    return [robot.apply(action) for _ in range(n)]


def test_odometry_drift_and_slip_bursts_corrupt_odometry_not_motion(make_robot):
    base = make_robot()
    base.reset(seed=3)
    _drive(base)
    for text in ("odom_drift=0.5", "slip_burst=20"):
        robot = _faulted(make_robot, text)
        _drive(robot)
        gt, gt0 = robot.ground_truth_pose(), base.ground_truth_pose()
        assert math.hypot(gt.x - gt0.x, gt.y - gt0.y) < 1e-3  # the base moved the same
        assert robot.odometry_error() > 20 * max(base.odometry_error(), 1e-4), text
    assert robot.faults.stats.slip_bursts >= 1


# ------------------------------------------------------------------------------------------------ actuation
def test_latency_delays_motion(make_robot):
    base = make_robot()
    base.reset(seed=3)
    robot = _faulted(make_robot, "latency=3")
    x0 = robot.ground_truth_pose().x
    _drive(robot, 3)
    assert abs(robot.ground_truth_pose().x - x0) < 1e-3  # nothing arrived at the motors yet
    _drive(robot, 7)
    _drive(base, 7)  # the faulted robot is where the nominal one was 3 control periods earlier
    assert abs(robot.ground_truth_pose().x - base.ground_truth_pose().x) < 2e-3
    assert robot.ground_truth_pose().x - x0 > 0.1


def test_dead_band_swallows_slow_commands(make_robot):
    robot = _faulted(make_robot, "dead_band=0.2")
    x0 = robot.ground_truth_pose().x
    _drive(robot, 8, Action(0.01, 0.0, 0.0))  # 0.1 m/s < 0.2 m/s threshold
    assert abs(robot.ground_truth_pose().x - x0) < 2e-3 and robot.faults.stats.dead_band_steps > 0


def test_wheel_saturation_caps_measured_wheel_speed(make_robot, spec):
    robot = _faulted(make_robot, "wheel_saturation=0.4")
    _drive(robot, 15, Action(1.0, 0.0, 0.0))  # far over the limit: limiter sends wheel_speed_max
    assert robot.max_wheel_target > 0.95 * spec.wheel_speed_max  # the limiter still asks for full speed
    assert robot.max_wheel_measured < 0.42 * spec.wheel_speed_max


@pytest.mark.parametrize("text", ["weak_wheel=0.3", "stuck_wheel=0"])
def test_weak_or_stuck_left_wheel_curves_left(make_robot, text):
    robot = _faulted(make_robot, text)
    _drive(robot, 10)
    assert robot.ground_truth_pose().yaw > 0.2  # the slow left side makes a straight command turn CCW


# ------------------------------------------------------------------------------------------------ world/time
def test_late_obstacle_appears_ahead_and_is_seen(make_robot):
    robot = _faulted(make_robot, "late_obstacle=3")
    before = robot.observe().depth
    _drive(robot, 2, Action(0.0, 0.0, 0.0))
    assert robot.faults.stats.obstacles_spawned == 0
    robot.apply(Action(0.0, 0.0, 0.0))
    assert robot.faults.stats.obstacles_spawned == 1
    after = robot.observe().depth
    lower = slice(before.shape[0] // 2 + 10, None)  # the box (0.8 m) is below the camera (0.9 m)
    assert float(np.median(after[lower][after[lower] > 0])) < float(
        np.median(before[lower][before[lower] > 0])
    )
    _drive(robot, 25)  # drive into it: it is a real collision body
    assert "late_obstacle" in [name for _, name in robot.collision_events]
    robot.reset(seed=3)  # the obstacle belongs to one episode
    assert np.allclose(robot.observe().depth, before)


def test_timing_jitter_varies_executed_step(make_robot):
    robot = _faulted(make_robot, "timing_jitter=0.3")
    stamps = [robot.observe().stamp]
    for _ in range(10):
        robot.apply(FWD)
        stamps.append(robot.observe().stamp)
    dts = np.diff(stamps)
    assert dts.std() > 0.01 and np.all(dts >= 0.05 - 1e-9) and np.all(dts <= 0.2 + 1e-9)


def test_faults_are_seeded(make_robot):
    runs = []
    for _ in range(2):
        robot = _faulted(make_robot, "frame_drop=0.5,slip_burst=5")
        oks = []
        for _ in range(8):
            robot.apply(FWD)
            oks.append(robot.observe().frame_ok)
        runs.append((oks, robot.odometry_error()))
    assert runs[0] == runs[1] and 0 < sum(runs[0][0]) < 8


# ------------------------------------------------------------------------------------------------ guarantee
@pytest.mark.parametrize("name", FAULT_NAMES)
def test_no_command_leaves_the_limiter_outside_the_limits(make_robot, spec, name):
    info = next(f for f in FAULTS if f.name == name)
    level = info.hi if info.hi <= 20 else 2.0  # the strongest level (steps: early)
    robot = make_robot(SimConfig.noiseless(faults=(FaultSpec(name, level),)))
    robot.reset(seed=1)
    limits = LimiterLimits.from_spec(spec)
    n = 0
    for action in random_actions(25, spec, robot.config.control_dt, seed=7):
        profile = robot.apply(action)
        assert not violation_mask(profile, limits).any(), name
        n += profile.n
        if robot.faults.has("frame_drop"):
            robot.observe()
    assert n > 0 and robot.wheel_clamps == 0


def test_docs_table_matches_the_registry():
    from robot_nav.paths import repo_root

    doc = repo_root() / "docs" / "reliability.md"
    if not doc.is_file():
        pytest.skip("docs/reliability.md missing")
    assert fault_table_markdown() in doc.read_text(), "regenerate the table: fault_table_markdown()"
