"""The driver contract: checks every implementation of `Robot` must pass (simulator, replay, real drivers).

A driver author runs it in one line, or subclasses the pytest base class:

    from robot_nav.robot.contract import run_contract
    report = run_contract(lambda: MyDriver(...), spec)          # raises ContractError naming the failed check

    # tests/test_my_driver.py
    from robot_nav.robot.contract import RobotContract
    class TestMyDriver(RobotContract):
        def make_robot(self): return MyDriver(...)
        def robot_spec(self): return load_robot_spec("my_robot.urdf")

What is checked (each a public `check_*` function, usable on its own):

- observations: types, dtypes, shapes (rgb (H, W, 3) uint8, depth (H, W) float32), depth metric, finite and
  >= 0 (0 = no return) and <= intrinsics.far, intrinsics consistent with the image size, finite odometry;
- frames: `T_base_camera` is a rigid transform (orthonormal rotation, det +1, last row 0 0 0 1) in the
  optical convention: the camera z axis (forward) points roughly along base_link +x, y (down) along -z;
- timestamps: finite and non-decreasing over reset/observe/apply, strictly increasing across an apply;
- `apply` returns a `VelocityProfile` within the robot's limits (`violation_mask` of the spec's limits) for
  feasible and adversarial actions (50x over the limits, reversing, sideways, sign flips, tiny/huge kappa);
- STOP decelerates: after full forward speed, STOP profiles do not speed up and reach standstill;
- `close()` is clean and idempotent, the context manager connects and closes, and `observe` / `apply` after
  close raise a `RobotNavError` (a clear message, not a segfault or a silent reconnect).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robot_nav.errors import RobotNavError
from robot_nav.robot.interface import Robot
from robot_nav.robot.limiter import LimiterLimits, violation_mask
from robot_nav.robot.types import Action, CameraIntrinsics, Observation, Pose2D, VelocityProfile


class ContractError(RobotNavError, AssertionError):
    """A robot implementation broke the driver contract; the message names the check and the value."""


def _require(ok: bool, check: str, detail: str) -> None:
    if not ok:
        raise ContractError(f"driver contract: {check}: {detail}")


# ------------------------------------------------------------------------------------------------ checks
def check_intrinsics(intr: object, height: int, width: int) -> None:
    _require(isinstance(intr, CameraIntrinsics), "intrinsics", f"not CameraIntrinsics: {type(intr).__name__}")
    assert isinstance(intr, CameraIntrinsics)
    _require(
        (intr.width, intr.height) == (width, height),
        "intrinsics",
        f"size {intr.width}x{intr.height} != image {width}x{height}",
    )
    for name in ("fx", "fy", "cx", "cy", "near", "far"):
        v = getattr(intr, name)
        _require(math.isfinite(v), "intrinsics", f"{name} = {v!r} is not finite")
    _require(intr.fx > 0 and intr.fy > 0, "intrinsics", f"focal lengths must be > 0: {intr.fx}, {intr.fy}")
    _require(
        -0.5 <= intr.cx <= width - 0.5 and -0.5 <= intr.cy <= height - 0.5,
        "intrinsics",
        f"principal point ({intr.cx}, {intr.cy}) outside the {width}x{height} image",
    )
    _require(0 < intr.near < intr.far, "intrinsics", f"need 0 < near < far, got {intr.near}, {intr.far}")


def check_camera_frame(T: object, forward_min_cos: float = 0.5) -> None:
    """Rigid transform with the optical convention for a forward camera (z forward, y down, x right)."""
    _require(isinstance(T, np.ndarray), "T_base_camera", f"not an ndarray: {type(T).__name__}")
    assert isinstance(T, np.ndarray)
    _require(T.shape == (4, 4), "T_base_camera", f"shape {T.shape} != (4, 4)")
    _require(bool(np.all(np.isfinite(T))), "T_base_camera", "has non-finite entries")
    R = T[:3, :3]
    _require(np.allclose(R.T @ R, np.eye(3), atol=1e-6), "T_base_camera", "rotation is not orthonormal")
    _require(abs(np.linalg.det(R) - 1.0) < 1e-6, "T_base_camera", f"det(R) = {np.linalg.det(R):.6f} != +1")
    _require(np.allclose(T[3], [0, 0, 0, 1]), "T_base_camera", f"last row {T[3]} != [0 0 0 1]")
    z_axis, y_axis = R[:, 2], R[:, 1]
    _require(
        z_axis[0] >= forward_min_cos,
        "T_base_camera",
        f"optical z axis {np.round(z_axis, 3)} does not point forward (+x of base_link): not the optical "
        "convention (x right, y down, z forward) or not a forward camera",
    )
    _require(y_axis[2] < 0.0, "T_base_camera", f"optical y axis {np.round(y_axis, 3)} does not point down")


def check_observation(obs: object, spec: Any | None = None) -> None:
    """Types, dtypes, shapes, units of one observation (and agreement with the spec's camera if given)."""
    _require(isinstance(obs, Observation), "observation", f"not an Observation: {type(obs).__name__}")
    assert isinstance(obs, Observation)
    _require(isinstance(obs.rgb, np.ndarray), "rgb", f"not an ndarray: {type(obs.rgb).__name__}")
    _require(isinstance(obs.depth, np.ndarray), "depth", f"not an ndarray: {type(obs.depth).__name__}")
    _require(obs.rgb.ndim == 3 and obs.rgb.shape[2] == 3, "rgb", f"shape {obs.rgb.shape} is not (H, W, 3)")
    _require(obs.rgb.dtype == np.uint8, "rgb", f"dtype {obs.rgb.dtype} != uint8")
    h, w = obs.rgb.shape[:2]
    _require(obs.depth.shape == (h, w), "depth", f"shape {obs.depth.shape} != rgb's {(h, w)}")
    _require(obs.depth.dtype == np.float32, "depth", f"dtype {obs.depth.dtype} != float32")
    _require(bool(np.all(np.isfinite(obs.depth))), "depth", "has NaN/inf (no return must be 0)")
    _require(float(obs.depth.min(initial=0.0)) >= 0.0, "depth", f"negative values (min {obs.depth.min()})")
    check_intrinsics(obs.intrinsics, h, w)
    far = obs.intrinsics.far
    _require(
        float(obs.depth.max(initial=0.0)) <= far * 1.01,
        "depth",
        f"max {obs.depth.max():.3f} m beyond the sensor range {far} m (not metric?)",
    )
    check_camera_frame(obs.T_base_camera)
    _require(isinstance(obs.odom, Pose2D), "odom", f"not a Pose2D: {type(obs.odom).__name__}")
    for name, v in (("x", obs.odom.x), ("y", obs.odom.y), ("yaw", obs.odom.yaw)):
        _require(math.isfinite(v), "odom", f"{name} = {v!r} is not finite")
    _require(
        -math.pi - 1e-9 <= obs.odom.yaw <= math.pi + 1e-9, "odom", f"yaw {obs.odom.yaw} not in [-pi, pi]"
    )
    for name in ("odom_v", "odom_omega", "stamp"):
        v = getattr(obs, name)
        _require(isinstance(v, (int, float)) and math.isfinite(v), name, f"{v!r} is not a finite number")
    _require(isinstance(obs.frame_ok, bool), "frame_ok", f"not a bool: {obs.frame_ok!r}")
    if spec is not None:
        _require(
            (w, h) == (spec.intrinsics.width, spec.intrinsics.height),
            "observation",
            f"image {w}x{h} != the spec's camera {spec.intrinsics.width}x{spec.intrinsics.height}",
        )


def check_profile(profile: object, spec: Any, action: Action | None = None) -> None:
    """`apply`'s return: a VelocityProfile, consistent arrays, every sample inside the spec's limits."""
    _require(
        isinstance(profile, VelocityProfile),
        "apply",
        f"returned {type(profile).__name__}, not VelocityProfile",
    )
    assert isinstance(profile, VelocityProfile)
    _require(profile.n >= 1 and profile.dt > 0, "apply", f"empty profile (n={profile.n}, dt={profile.dt})")
    for name in ("v", "omega", "accel", "alpha", "jerk", "jerk_omega", "wheel_left", "wheel_right"):
        arr = np.asarray(getattr(profile, name))
        _require(arr.shape == (profile.n,), "apply", f"profile.{name} shape {arr.shape} != ({profile.n},)")
    bad = violation_mask(profile, LimiterLimits.from_spec(spec))
    _require(
        not bad.any(),
        "apply",
        f"{int(bad.sum())} of {profile.n} samples outside the limits for {action} "
        f"(max |v| {np.abs(profile.v).max():.4f} of {spec.v_max}, "
        f"max |wheel| {max(np.abs(profile.wheel_left).max(), np.abs(profile.wheel_right).max()):.4f} "
        f"of {spec.wheel_speed_max})",
    )


def check_stamps(stamps: list[float]) -> None:
    for a, b in itertools.pairwise(stamps):
        _require(math.isfinite(b) and b >= a, "timestamps", f"not monotonic: {a} then {b}")


def adversarial_actions(spec: Any, control_dt: float) -> list[Action]:
    """Feasible and hostile actions: over the limits, reversing, sideways, sign flips, tiny/huge kappa."""
    d, t = spec.v_max * control_dt, spec.omega_max * control_dt
    return [
        Action(0.5 * d, 0.0, 0.0),
        Action(50 * d, 0.0, 0.0),
        Action(50 * d, 0.0, 50 * t),
        Action(-50 * d, 0.0, -50 * t),
        Action(0.0, 0.0, 50 * t),
        Action(0.0, 0.0, -50 * t),
        Action(0.5 * d, 5 * d, 0.0),
        Action(1e6, -1e6, 1e6, 0.5),
        Action(d, 0.0, 0.0, 1e-6),
        Action(d, 0.0, t, 3.0),
        Action.make_stop(),
    ]


def check_stop_decelerates(robot: Robot, spec: Any, control_dt: float, max_stops: int = 30) -> int:
    """Drive at full speed, then STOP until standstill; returns the number of STOP steps needed."""
    for _ in range(10):
        check_profile(robot.apply(Action(spec.v_max * control_dt, 0.0, 0.0)), spec)
    last = None
    for k in range(1, max_stops + 1):
        p = robot.apply(Action.make_stop())
        check_profile(p, spec)
        v = np.abs(np.asarray(p.v))
        _require(bool(np.all(np.diff(v) <= 1e-9)), "STOP", f"speed increases during STOP step {k}")
        if last is not None:
            _require(v[0] <= last + 1e-9, "STOP", f"STOP step {k} starts faster ({v[0]}) than the last ended")
        last = float(v[-1])
        if last <= 1e-6 and abs(float(np.asarray(p.omega)[-1])) <= 1e-6:
            return k
    raise ContractError(f"driver contract: STOP: still moving at {last} m/s after {max_stops} STOP steps")


def check_use_after_close(robot: Robot) -> None:
    robot.close()
    robot.close()  # idempotent
    _require(not robot.is_connected, "close", "is_connected is still True after close()")
    for what, call in (("observe", robot.observe), ("apply", lambda: robot.apply(Action(0.0, 0.0, 0.0)))):
        try:
            call()
        except RobotNavError:
            continue
        except Exception as exc:  # a raw library error is not a clear error
            raise ContractError(
                f"driver contract: close: {what} after close raised {type(exc).__name__}: {exc} "
                "(expected a RobotNavError)"
            ) from exc
        raise ContractError(f"driver contract: close: {what} after close() did not raise")


# ------------------------------------------------------------------------------------------------ suite
@dataclass
class ContractReport:
    """What `run_contract` checked (all passed: a failure raises ContractError)."""

    checks: list[str] = field(default_factory=list)
    observations: int = 0  # [-] observations checked
    profiles: int = 0  # [-] apply() results checked
    samples: int = 0  # [-] profile samples checked against the limits
    stop_steps: int = 0  # [-] STOP steps to standstill from full speed


def run_contract(
    make_robot: Callable[[], Robot], spec: Any, control_dt: float = 0.1, steps: int = 5
) -> ContractReport:
    """Run the whole contract on fresh robots from `make_robot` (each is closed); raises ContractError."""
    rep = ContractReport()
    # 1. lifecycle: context manager, observations, stamps, profiles
    with make_robot() as robot:
        _require(robot.is_connected, "context manager", "not connected inside `with`")
        obs = robot.reset()
        check_observation(obs, spec)
        stamps = [obs.stamp, robot.observe().stamp]
        rep.observations += 2
        for action in [*adversarial_actions(spec, control_dt)[:steps], Action(0.0, 0.0, 0.0)]:
            before = robot.observe().stamp
            profile = robot.apply(action)
            check_profile(profile, spec, action)
            rep.profiles += 1
            rep.samples += profile.n
            obs = robot.observe()
            check_observation(obs, spec)
            rep.observations += 1
            if action.kappa * control_dt >= 0.05:  # shorter steps may fall inside one physics step
                _require(
                    obs.stamp > before, "timestamps", f"no progress across apply: {before} -> {obs.stamp}"
                )
            stamps += [before, obs.stamp]
        check_stamps(stamps)
        rep.checks += ["context manager", "observation", "frames", "timestamps", "apply within limits"]
    _require(not robot.is_connected, "context manager", "still connected after leaving `with`")
    # 2. adversarial stream (every hostile action)
    robot = make_robot()
    try:
        robot.connect()
        robot.reset()
        for action in adversarial_actions(spec, control_dt):
            profile = robot.apply(action)
            check_profile(profile, spec, action)
            rep.profiles += 1
            rep.samples += profile.n
        rep.checks.append("adversarial actions")
    finally:
        robot.close()
    # 3. STOP decelerates
    robot = make_robot()
    try:
        robot.connect()
        robot.reset()
        rep.stop_steps = check_stop_decelerates(robot, spec, control_dt)
        rep.checks.append("STOP decelerates")
    finally:
        robot.close()
    # 4. close: idempotent, use after close is a clear error
    robot = make_robot()
    robot.connect()
    robot.reset()
    check_use_after_close(robot)
    rep.checks.append("close")
    return rep


class RobotContract:
    """pytest base class: subclass as `TestX(RobotContract)` and define `make_robot()` and `robot_spec()`.

    Optionally override `control_dt` (the driver's control period [s], default 0.1).
    """

    control_dt: float = 0.1  # [s]

    def make_robot(self) -> Robot:  # pragma: no cover - the subclass provides it
        raise NotImplementedError

    def robot_spec(self) -> Any:  # pragma: no cover
        raise NotImplementedError

    def test_observation_types_units_and_frames(self) -> None:
        with self.make_robot() as robot:
            check_observation(robot.reset(), self.robot_spec())
            check_observation(robot.observe(), self.robot_spec())

    def test_timestamps_monotonic(self) -> None:
        with self.make_robot() as robot:
            stamps = [robot.reset().stamp]
            for _ in range(3):
                robot.apply(Action(0.0, 0.0, 0.0))
                stamps.append(robot.observe().stamp)
            check_stamps(stamps)
            _require(stamps[-1] > stamps[0], "timestamps", f"no progress over 3 steps: {stamps}")

    def test_apply_returns_limited_profile_for_adversarial_actions(self) -> None:
        spec = self.robot_spec()
        with self.make_robot() as robot:
            robot.reset()
            for action in adversarial_actions(spec, self.control_dt):
                check_profile(robot.apply(action), spec, action)

    def test_stop_decelerates(self) -> None:
        with self.make_robot() as robot:
            robot.reset()
            check_stop_decelerates(robot, self.robot_spec(), self.control_dt)

    def test_close_idempotent_and_use_after_close_raises(self) -> None:
        robot = self.make_robot()
        with robot:
            robot.reset()
        _require(not robot.is_connected, "context manager", "still connected after leaving `with`")
        robot = self.make_robot()
        robot.connect()
        robot.reset()
        check_use_after_close(robot)

    def test_run_contract(self) -> None:
        rep = run_contract(self.make_robot, self.robot_spec(), self.control_dt)
        assert rep.samples > 0 and rep.stop_steps >= 1


__all__ = [
    "ContractError",
    "ContractReport",
    "RobotContract",
    "adversarial_actions",
    "check_camera_frame",
    "check_intrinsics",
    "check_observation",
    "check_profile",
    "check_stamps",
    "check_stop_decelerates",
    "check_use_after_close",
    "run_contract",
]
