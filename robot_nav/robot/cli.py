"""`robot-nav limits`: sweep random and adversarial commands through the limiter (and a short sim rollout).

    robot-nav limits --json limits.json
    robot-nav limits --json tb3.json \
        --robot ../shared/robots/turtlebot3_description/urdf/turtlebot3_waffle_pi.urdf

Writes {"robot", "samples", "violations", "limits", "max", "tracking_error", "limit_notes", ...}. Also holds
the shared robot flags (`add_robot_args`, `robot_config_from_args`) that `drive` / `run` reuse.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robot_nav.errors import ConfigError
from robot_nav.outputs import dumps_strict, write_text_atomic
from robot_nav.robot.kinematics import action_to_twist, arc_endpoint, pose_error
from robot_nav.robot.limiter import Limiter, violation_mask
from robot_nav.robot.spec import RobotConfig, RobotSpec, load_robot_spec
from robot_nav.robot.types import Action, VelocityProfile

# ---------------------------------------------------------------------------------------------- shared flags


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be finite and > 0, got {text!r}")
    return value


def add_robot_args(parser: argparse.ArgumentParser) -> None:
    """The robot flags every command shares (--robot, --wheel-joints, --camera-frame, limit overrides)."""
    g = parser.add_argument_group("robot")
    g.add_argument(
        "--robot", type=Path, default=None, help="robot URDF (default: robots/rn_diffbot/rn_diffbot.urdf)"
    )
    g.add_argument(
        "--wheel-joints", default=None, metavar="LEFT,RIGHT", help="wheel joint names (default: auto)"
    )
    g.add_argument("--camera-frame", default=None, metavar="NAME", help="camera frame (default: auto)")
    g.add_argument(
        "--wheel-radius",
        type=_positive_float,
        default=None,
        help="[m] override (default: collision geometry)",
    )
    g.add_argument("--v-max", type=_positive_float, default=None, help="[m/s] override")
    g.add_argument("--omega-max", type=_positive_float, default=None, help="[rad/s] override")
    g.add_argument("--wheel-speed-max", type=_positive_float, default=None, help="[rad/s] override")
    g.add_argument("--a-max", type=_positive_float, default=None, help="[m/s^2] override")
    g.add_argument("--j-max", type=_positive_float, default=None, help="[m/s^3] override")


def robot_config_from_args(args: argparse.Namespace) -> RobotConfig:
    """RobotConfig from the flags of `add_robot_args` (ConfigError on bad values)."""
    joints = None
    if getattr(args, "wheel_joints", None):
        parts = [s.strip() for s in str(args.wheel_joints).split(",")]
        if len(parts) != 2 or not all(parts):
            raise ConfigError(f"--wheel-joints needs LEFT,RIGHT, got {args.wheel_joints!r}")
        joints = (parts[0], parts[1])
    kwargs: dict[str, Any] = {}
    for flag in ("a_max", "j_max"):
        if getattr(args, flag, None) is not None:
            kwargs[flag] = getattr(args, flag)
    return RobotConfig(
        wheel_joints=joints,
        wheel_radius=getattr(args, "wheel_radius", None),
        camera_frame=getattr(args, "camera_frame", None),
        v_max=getattr(args, "v_max", None),
        omega_max=getattr(args, "omega_max", None),
        wheel_speed_max=getattr(args, "wheel_speed_max", None),
        **kwargs,
    )


# ---------------------------------------------------------------------------------------------- limits


@dataclass(frozen=True)
class LimitsConfig:
    urdf: Path | None = None  # None = our robot
    robot: RobotConfig = field(default_factory=RobotConfig)
    samples: int = 2000  # [-] limiter steps of the sweep
    seed: int = 0  # [-]
    control_dt: float = 0.1  # [s]
    sim_steps: int = 40  # [-] control steps of the sim rollout (0 = skip)
    json_out: Path | None = None

    def __post_init__(self) -> None:
        if (
            isinstance(self.samples, bool)
            or not isinstance(self.samples, int)
            or not (1 <= self.samples <= 10**7)
        ):
            raise ConfigError(f"--samples must be an int in [1, 1e7], got {self.samples!r}")
        if not isinstance(self.sim_steps, int) or self.sim_steps < 0:
            raise ConfigError(f"sim_steps must be an int >= 0, got {self.sim_steps!r}")
        if not (math.isfinite(self.control_dt) and self.control_dt > 0):
            raise ConfigError(f"control_dt must be > 0, got {self.control_dt!r}")


def _feasible_action(rng: np.random.Generator, spec: RobotSpec, dt: float, kappa: float = 1.0) -> Action:
    T = kappa * dt
    rad = spec.v_max * T * math.sqrt(rng.uniform())
    ang = rng.uniform(-math.pi, math.pi)
    return Action(rad * math.cos(ang), rad * math.sin(ang), rng.uniform(-1, 1) * spec.omega_max * T, kappa)


def _adversarial(
    rng: np.random.Generator, spec: RobotSpec, dt: float, i: int
) -> tuple[float, float, float, float]:
    kind = i % 6
    big = spec.v_max * dt
    if kind == 0:  # huge values
        dx, dy, dth = rng.choice([-1, 1], size=3) * 10.0 ** rng.uniform(0, 12, size=3)
        return float(dx), float(dy), float(dth), 1.0
    if kind == 1:  # full-scale sign flip every step
        s = 1.0 if (i // 6) % 2 else -1.0
        return s * big, -s * big, s * spec.omega_max * dt, 1.0
    if kind == 2:  # invalid numbers
        bad = [float("nan"), float("inf"), float("-inf")]
        vals = [rng.normal(), rng.normal(), rng.normal(), 1.0]
        vals[int(rng.integers(0, 4))] = bad[int(rng.integers(0, 3))]
        return vals[0], vals[1], vals[2], vals[3]
    if kind == 3:  # tiny / huge / non-positive kappa
        return big, 0.0, 0.0, float(rng.choice([1e-9, 1e-4, 0.05, 50.0, 1e9, 0.0, -1.0]))
    if kind == 4:  # max rotation one way then the other
        return 0.0, 0.0, (1 if (i // 6) % 2 else -1) * 1e3, 1.0
    return 0.0, 0.0, 0.0, 1.0  # plain STOP-like zero


def _stats(values: list[float]) -> dict[str, float]:
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return {"mean": 0.0, "p95": 0.0, "max": 0.0}
    return {"mean": float(a.mean()), "p95": float(np.percentile(a, 95)), "max": float(a.max())}


def _integrate(profile: VelocityProfile) -> tuple[float, float, float]:
    """(dx, dy, dtheta) of a sampled profile (each sample held for dt), in the start frame."""
    x = y = th = 0.0
    for v, w in zip(profile.v, profile.omega, strict=True):
        dx, dy, dth = arc_endpoint(float(v), float(w), profile.dt)
        c, s = math.cos(th), math.sin(th)
        x, y, th = x + c * dx - s * dy, y + s * dx + c * dy, th + dth
    return x, y, th


def _sim_rollout(spec: RobotSpec, config: LimitsConfig, rng: np.random.Generator) -> dict[str, Any]:
    """Short rollout through robot_nav.sim.SimRobot in the built-in test room: achieved vs limited motion."""
    try:
        from robot_nav.scenes.test_room import build_test_room
        from robot_nav.sim import SimRobot  # type: ignore[attr-defined]
        from robot_nav.sim.config import SimConfig
    except ImportError as exc:
        return {"status": f"skipped: robot_nav.sim not available ({exc})"}
    sim_cfg = SimConfig(control_dt=config.control_dt, render_segmentation=False)
    pos_err: list[float] = []
    head_err: list[float] = []
    violations = 0
    limits = Limiter(spec, control_dt=config.control_dt).limits
    with SimRobot(spec, build_test_room(), sim_cfg) as robot:
        robot.reset(seed=config.seed)
        prev = robot.ground_truth().pose
        for _ in range(config.sim_steps):
            action = _feasible_action(rng, spec, config.control_dt)
            action = Action(abs(action.dx) * 0.6, action.dy * 0.3, action.dtheta * 0.5)  # stay mostly forward
            profile = robot.apply(action)
            violations += int(violation_mask(profile, limits).sum())
            cur = robot.ground_truth().pose
            achieved = cur.relative_to(prev)
            p_err, h_err = pose_error(_integrate(profile), (achieved.x, achieved.y, achieved.yaw))
            pos_err.append(p_err)
            head_err.append(h_err)
            prev = cur
        collisions = int(robot.collisions)
    return {
        "status": "ok",
        "scene": "test_room",
        "steps": config.sim_steps,
        "collisions": collisions,
        "violations": violations,
        "achieved_vs_limited_position_m": _stats(pos_err),
        "achieved_vs_limited_heading_rad": _stats(head_err),
    }


def run_limits(config: LimitsConfig) -> dict[str, Any]:
    """The sweep behind `robot-nav limits`; returns the JSON-ready result (and writes it if json_out)."""
    spec = load_robot_spec(config.urdf, config.robot)
    rng = np.random.default_rng(config.seed)
    dt = config.control_dt
    limiter = Limiter(spec, control_dt=dt)
    keys = ("v_max", "omega_max", "a_max", "alpha_max", "j_max", "jerk_omega_max", "wheel_speed_max")
    observed = dict.fromkeys(keys, 0.0)
    violations = 0
    n_samples = 0
    limited_pos: list[float] = []
    limited_head: list[float] = []
    for i in range(config.samples):
        if i % 200 < 30:  # sustained full-scale arcs: the limits are actually reached
            sign = 1.0 if (i // 200) % 2 == 0 else -1.0
            profile = limiter.step_raw(sign * spec.v_max * dt, 0.0, sign * 0.3 * spec.omega_max * dt, 1.0)
        elif i % 2 == 0:
            action = _feasible_action(rng, spec, dt, kappa=float(rng.choice([1.0, 1.0, 0.5, 2.0])))
            profile = limiter.step(action)
            target = action_to_twist(action, spec, dt)
            planned = arc_endpoint(target[0], target[1], float(action.kappa) * dt)
            p_err, h_err = pose_error(planned, _integrate(profile))
            limited_pos.append(p_err)
            limited_head.append(h_err)
        else:
            profile = limiter.step_raw(*_adversarial(rng, spec, dt, i))
        violations += int(violation_mask(profile, limiter.limits).sum())
        n_samples += profile.n
        for key, arr in zip(
            keys,
            (
                profile.v,
                profile.omega,
                profile.accel,
                profile.alpha,
                profile.jerk,
                profile.jerk_omega,
                np.maximum(np.abs(profile.wheel_left), np.abs(profile.wheel_right)),
            ),
            strict=True,
        ):
            observed[key] = max(observed[key], float(np.max(np.abs(arr))))
    stop = limiter.stop_profile()
    violations += int(violation_mask(stop, limiter.limits).sum())

    # kinematic tracking error of the dy execution: random feasible actions, ideal (unlimited) arc
    arc_pos: list[float] = []
    arc_head: list[float] = []
    for _ in range(min(config.samples, 5000)):
        action = _feasible_action(rng, spec, dt)
        v, w = action_to_twist(action, spec, dt)
        p_err, h_err = pose_error((action.dx, action.dy, action.dtheta), arc_endpoint(v, w, dt))
        arc_pos.append(p_err)
        arc_head.append(h_err)

    limits = {k: float(getattr(spec, k)) for k in keys}
    result: dict[str, Any] = {
        "robot": spec.name,
        "urdf": str(spec.urdf_path),
        "samples": config.samples,
        "profile_samples": n_samples,
        "violations": violations + limiter.stats.violations,
        "limits": limits,
        "max": observed,
        "tracking_error": {
            "action_vs_arc_position_m": _stats(arc_pos),
            "action_vs_arc_heading_rad": _stats(arc_head),
            "arc_vs_limited_position_m": _stats(limited_pos),
            "arc_vs_limited_heading_rad": _stats(limited_head),
            "note": (
                "action_vs_arc: random feasible (dx, dy, dtheta) vs the single arc that executes it "
                "(non-holonomic residual); arc_vs_limited: that arc vs the jerk-limited profile actually "
                "sent, inside a random stream (acceleration lag)"
            ),
        },
        "limiter": asdict(limiter.stats),
        "limit_notes": list(spec.limit_notes),
        "config": {
            "seed": config.seed,
            "control_dt": dt,
            "sample_dt": limiter.sample_dt,
            "robot": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(config.robot).items()},
        },
    }
    result["sim_rollout"] = _sim_rollout(spec, config, rng) if config.sim_steps > 0 else {"status": "skipped"}
    if isinstance(result["sim_rollout"], dict):
        result["violations"] += int(result["sim_rollout"].get("violations", 0))
    if config.json_out is not None:
        write_text_atomic(config.json_out, dumps_strict(result, indent=1))
    return result


def _cmd_limits(args: argparse.Namespace) -> int:
    config = LimitsConfig(
        urdf=args.robot,
        robot=robot_config_from_args(args),
        samples=args.samples,
        seed=args.seed,
        sim_steps=args.sim_steps,
        json_out=args.json,
    )
    result = run_limits(config)
    print(
        f"{result['robot']}: {result['samples']} commands ({result['profile_samples']} samples), "
        f"{result['violations']} violations, sim rollout: {result['sim_rollout']['status']} -> {args.json}"
    )
    return 0 if result["violations"] == 0 else 1


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "limits",
        help="sweep random + adversarial commands through the limiter; report limits, maxima, violations",
        description=__doc__.splitlines()[0],
    )
    add_robot_args(parser)
    parser.add_argument("--samples", type=int, default=2000, help="number of commands in the sweep")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--sim-steps", type=int, default=40, help="control steps of the sim rollout (0: skip)"
    )
    parser.add_argument("--json", type=Path, required=True, metavar="OUT", help="where to write the result")
    parser.set_defaults(func=_cmd_limits)
