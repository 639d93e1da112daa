"""`robot-nav drive`: run a command stream open loop through the limiter in the PyBullet sim.

    robot-nav drive --random 200 --seed 1 --rrd drive.rrd --json drive.json
    robot-nav drive --robot ../shared/robots/turtlebot3_description/urdf/turtlebot3_waffle_pi.urdf \
        --actions actions.jsonl --json drive.json

Actions file: JSON Lines, one object per line `{"dx": .., "dy": .., "dtheta": .., "kappa": ..}` (robot frame,
[m], [m], [rad], [-]; kappa defaults to 1, optional `"stop": true`); blank lines are skipped. A malformed line
is an error naming its line number (exit 2). The JSON result has `steps`, `collisions`, `odometry_error_m`
(final |odometry - ground truth| in position), `max` (observed), `limits`, `violations` and the resolved
`config`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robot_nav.errors import ConfigError, RobotNavError, SceneError
from robot_nav.robot.guard import GuardConfig
from robot_nav.robot.spec import RobotConfig
from robot_nav.robot.types import Action, InvalidActionError, Pose2D, VelocityProfile
from robot_nav.scenes.types import BuiltScene
from robot_nav.sim.config import SimConfig
from robot_nav.sim.faults import FAULT_NAMES, parse_faults
from robot_nav.viz.jsonable import to_jsonable

_LIMIT_TOL = 1e-6  # [-] relative tolerance of the violation count


@dataclass(frozen=True)
class DriveConfig:
    robot_urdf: Path | None = None  # URDF of the robot; None = our robot (robots/rn_diffbot)
    robot: RobotConfig = field(default_factory=RobotConfig)  # overrides of what the URDF gives (units inside)
    scene: str = "test_room"  # "test_room" or a name/path robot_nav.scenes.resolve_scene understands
    actions_path: Path | None = None  # JSONL command stream (exclusive with random_steps)
    random_steps: int | None = None  # [steps] length of a seeded random command stream
    seed: int = 0  # [-] seed of the random stream and of the odometry noise
    start: tuple[float, float, float] | None = None  # ([m], [m], [rad]) start pose in map; None = scene hint
    sim: SimConfig = field(default_factory=SimConfig)
    rrd_path: Path | None = None  # Rerun recording to write
    json_path: Path | None = None  # result JSON to write
    guard: bool = False  # run the depth safety guard (robot_nav.robot.guard) below the command stream
    guard_config: GuardConfig = field(default_factory=GuardConfig)  # zones [m], ttc [s], ...
    log_dir: Path | None = None  # write a replayable run log (robot_nav.robot.replay) here

    def __post_init__(self) -> None:
        if (self.actions_path is None) == (self.random_steps is None):
            raise ConfigError("drive needs exactly one of --actions FILE.jsonl or --random N")
        if self.random_steps is not None and (
            isinstance(self.random_steps, bool)
            or not isinstance(self.random_steps, int)
            or self.random_steps < 1
        ):
            raise ConfigError(f"--random N must be an int >= 1, got {self.random_steps!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise ConfigError(f"--seed must be an int, got {self.seed!r}")
        if self.start is not None and (len(self.start) != 3 or not all(math.isfinite(v) for v in self.start)):
            raise ConfigError(f"--start must be three finite numbers x,y,yaw, got {self.start!r}")
        if not isinstance(self.robot, RobotConfig):
            raise ConfigError(f"DriveConfig.robot must be a RobotConfig, got {type(self.robot).__name__}")
        if not isinstance(self.guard, bool):
            raise ConfigError(f"DriveConfig.guard must be a bool, got {self.guard!r}")
        if not isinstance(self.guard_config, GuardConfig):
            raise ConfigError(f"DriveConfig.guard_config must be a GuardConfig, got {self.guard_config!r}")
        if not isinstance(self.scene, str) or not self.scene:
            raise ConfigError(f"--scene must be a scene name or path, got {self.scene!r}")


@dataclass(frozen=True)
class MotionStats:
    """Largest magnitudes of one quantity set (observed) or the robot's limits."""

    v: float  # [m/s]
    omega: float  # [rad/s]
    a: float  # [m/s^2]
    alpha: float  # [rad/s^2]
    jerk: float  # [m/s^3]
    jerk_omega: float  # [rad/s^3]
    wheel_speed: float  # [rad/s] wheel velocity targets sent
    wheel_speed_measured: float | None = None  # [rad/s] measured wheel joint speed (observed only)


@dataclass(frozen=True)
class DriveResult:
    steps: int  # [-] actions executed
    collisions: int  # [-] collision events (rising edges of contact with non-floor scene bodies)
    collision_bodies: tuple[str, ...]  # scene bodies hit, in order
    odometry_error_m: float  # [m] final |odometry - ground truth| (position, in map)
    odometry_yaw_error_rad: float  # [rad] final |yaw_odom - yaw_gt|
    distance_m: float  # [m] wheel travel measured by the encoders
    final_pose: Pose2D  # ground truth base_link in map
    final_odometry: Pose2D  # odometry mapped into map through the pose at reset
    max: MotionStats
    limits: MotionStats
    violations: int  # [-] profile samples outside a limit (0 expected)
    wheel_clamps: int  # [-] samples whose wheel targets the sim had to clamp (0 expected)
    sim_time_s: float  # [s]
    wall_time_s: float  # [s]
    robot: str
    scene: str
    config: DriveConfig
    guard_interventions: int | None = None  # [-] actions the safety guard slowed/stopped (None: no guard)
    guard_stops: int | None = None  # [-] of those, forward motion zeroed
    faults: tuple[str, ...] = ()  # injected faults, NAME=LEVEL
    fault_stats: dict[str, Any] | None = None  # what the faults did (robot_nav.sim.faults.FaultStats)

    def to_json(self) -> dict[str, Any]:
        out = to_jsonable(self)
        out["max"].pop("wheel_speed_measured", None)
        out["max"]["wheel_speed_measured"] = self.max.wheel_speed_measured
        out["limits"].pop("wheel_speed_measured", None)
        return out


# ---------------------------------------------------------------------------------------------- inputs
def read_actions(path: Path) -> list[Action]:
    """Parse a JSONL actions file; any malformed line raises ConfigError naming the line number."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"actions file {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"actions file {path} cannot be read: {exc}") from None
    actions: list[Action] = []
    allowed = {"dx", "dy", "dtheta", "kappa", "stop"}
    for n, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        where = f"actions file {path} line {n}"
        try:
            obj = json.loads(line)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"{where}: not valid JSON ({exc.msg})") from None
        if not isinstance(obj, dict):
            raise ConfigError(
                f"{where}: expected an object {{dx, dy, dtheta, kappa}}, got {type(obj).__name__}"
            )
        unknown = set(obj) - allowed
        if unknown:
            raise ConfigError(
                f"{where}: unknown keys {sorted(unknown)} (allowed: dx, dy, dtheta, kappa, stop)"
            )
        missing = {"dx", "dy", "dtheta"} - set(obj)
        if missing:
            raise ConfigError(f"{where}: missing keys {sorted(missing)}")
        stop = obj.get("stop", False)
        if not isinstance(stop, bool):
            raise ConfigError(f"{where}: 'stop' must be true/false, got {stop!r}")
        try:
            actions.append(Action(obj["dx"], obj["dy"], obj["dtheta"], obj.get("kappa", 1.0), stop=stop))
        except InvalidActionError as exc:
            raise ConfigError(f"{where}: {exc}") from None
    if not actions:
        raise ConfigError(f"actions file {path} has no actions")
    return actions


def random_actions(n: int, spec: Any, control_dt: float, seed: int) -> list[Action]:
    """A seeded command stream: mostly feasible forward/turning steps, with infeasible (up to 2x the limits),
    sign-flipping, reversing, sideways (dy) and multi-period (kappa) steps mixed in."""
    rng = np.random.default_rng(seed)
    out: list[Action] = []
    sign = 1.0
    for _ in range(n):
        kappa = float(rng.choice([1.0, 1.0, 1.0, 2.0, 0.5]))
        dmax = spec.v_max * kappa * control_dt
        tmax = spec.omega_max * kappa * control_dt
        mode = rng.random()
        if mode < 0.1:
            sign = -sign
            out.append(Action(0.0, 0.0, sign * 2.0 * tmax, kappa))  # over the yaw limit, sign flip
        elif mode < 0.2:
            out.append(Action(2.0 * dmax, 0.0, 0.0, kappa))  # over the speed limit
        elif mode < 0.27:
            out.append(Action(-0.5 * dmax, 0.0, float(rng.uniform(-tmax, tmax)), kappa))  # reverse
        elif mode < 0.32:
            out.append(Action(0.5 * dmax, float(rng.uniform(-0.5, 0.5)) * dmax, 0.0, kappa))  # sideways
        else:
            out.append(
                Action(float(rng.uniform(0.3, 1.0)) * dmax, 0.0, float(rng.uniform(-1, 1)) * tmax, kappa)
            )
    return out


def resolve_drive_scene(name: str) -> BuiltScene:
    """'test_room' -> the built-in room; anything else through robot_nav.scenes.resolve_scene (lazily)."""
    if name == "test_room":
        from robot_nav.scenes.test_room import build_test_room

        return build_test_room()
    try:
        from robot_nav.scenes import resolve_scene  # type: ignore[attr-defined]
    except ImportError:
        try:
            from robot_nav.scenes.registry import resolve_scene  # type: ignore[no-redef]
        except ImportError:
            raise SceneError(
                f"unknown scene {name!r}: only 'test_room' is available (no scene registry)"
            ) from None
    return resolve_scene(name)


# ---------------------------------------------------------------------------------------------- run
def _profile_violations(profile: VelocityProfile, spec: Any) -> int:
    lim = [
        (profile.v, spec.v_max),
        (profile.omega, spec.omega_max),
        (profile.accel, spec.a_max),
        (profile.alpha, spec.alpha_max),
        (profile.jerk, spec.j_max),
        (profile.jerk_omega, spec.jerk_omega_max),
        (profile.wheel_left, spec.wheel_speed_max),
        (profile.wheel_right, spec.wheel_speed_max),
    ]
    bad = np.zeros(profile.n, dtype=bool)
    for arr, m in lim:
        a = np.asarray(arr, dtype=np.float64)
        bad |= ~np.isfinite(a) | (np.abs(a) > m * (1.0 + _LIMIT_TOL))
    return int(bad.sum())


def run_drive(config: DriveConfig, progress: bool = False) -> DriveResult:
    """Load the robot and scene, drive the command stream, optionally record; returns the result.
    `progress`: an action progress bar on stderr (actions, distance driven, ETA)."""
    from robot_nav.harness.progress import progress_bar
    from robot_nav.robot.spec import load_robot_spec
    from robot_nav.sim.sim_robot import SimRobot

    t_wall = time.perf_counter()
    spec = load_robot_spec(config.robot_urdf, config.robot)
    scene = resolve_drive_scene(config.scene)
    if config.actions_path is not None:
        actions = read_actions(config.actions_path)
    else:
        assert config.random_steps is not None
        actions = random_actions(config.random_steps, spec, config.sim.control_dt, config.seed)
    sim_config = dataclasses.replace(config.sim, seed=config.seed)
    start = Pose2D(*config.start) if config.start is not None else None

    recorder = None
    if config.rrd_path is not None:
        from robot_nav.viz import RunRecorder

        recorder = RunRecorder(
            config.rrd_path, recording_name=f"drive {spec.name} in {scene.name}", config=config
        )
        recorder.log_config(spec, name="robot_spec")
    peak = dict.fromkeys(("v", "omega", "a", "alpha", "jerk", "jerk_omega", "wheel_speed"), 0.0)
    violations = 0
    n_events = 0
    logger = None
    bar = None
    try:
        with SimRobot(spec, scene, sim_config) as sim:
            robot: Any = sim
            guarded = None
            if config.guard:
                from robot_nav.robot.guard import GuardedRobot

                robot = guarded = GuardedRobot(
                    sim, spec, config.guard_config, sim_config.control_dt, recorder
                )
            if config.log_dir is not None:
                from robot_nav.robot.replay import LoggedRobot, RunLogger

                logger = RunLogger(config.log_dir, spec, sim_config.control_dt)
                robot = LoggedRobot(robot, logger)
            robot.reset(start, seed=config.seed)
            if recorder is not None:
                recorder.log_scene(scene)
                recorder.log_camera(spec.intrinsics, spec.T_base_camera)
                _log_state(recorder, sim, 0)
                recorder.log_event(f"reset at {sim.odom_origin}; {len(actions)} actions")
            driven, pose0 = 0.0, sim.ground_truth_pose()  # [m] ground-truth path length, for the bar
            last_xy = (pose0.x, pose0.y)
            # the bar starts after reset, so bad input prints only its error
            bar = progress_bar(len(actions), progress, unit="action", desc="drive")
            for k, action in enumerate(actions, start=1):
                t0 = sim.sim_time
                profile = robot.apply(action)
                violations += _profile_violations(profile, spec)
                if profile.n:
                    for key, arr in (
                        ("v", profile.v),
                        ("omega", profile.omega),
                        ("a", profile.accel),
                        ("alpha", profile.alpha),
                        ("jerk", profile.jerk),
                        ("jerk_omega", profile.jerk_omega),
                        ("wheel_speed", np.concatenate([profile.wheel_left, profile.wheel_right])),
                    ):
                        peak[key] = max(peak[key], float(np.max(np.abs(arr))))
                if recorder is not None:
                    _log_state(recorder, sim, k, profile, t0)
                    for stamp, body in sim.collision_events[n_events:]:
                        recorder.log_event(f"collision with {body} at t={stamp:.2f} s", level="WARN")
                    n_events = len(sim.collision_events)
                bar.update(1)
                if progress:
                    pose = sim.ground_truth_pose()
                    driven += math.hypot(pose.x - last_xy[0], pose.y - last_xy[1])
                    last_xy = (pose.x, pose.y)
                    bar.set_postfix_str(f"{driven:.1f} m driven, {sim.collisions} collisions", refresh=False)
            gt = sim.ground_truth()
            odom_map = sim.odometry_in_map()
            dyaw = math.atan2(math.sin(odom_map.yaw - gt.pose.yaw), math.cos(odom_map.yaw - gt.pose.yaw))
            result = DriveResult(
                steps=len(actions),
                collisions=sim.collisions,
                collision_bodies=tuple(b for _, b in sim.collision_events),
                odometry_error_m=sim.odometry_error(),
                odometry_yaw_error_rad=abs(dyaw),
                distance_m=sim._odom.distance,
                final_pose=gt.pose,
                final_odometry=odom_map,
                max=MotionStats(**peak, wheel_speed_measured=sim.max_wheel_measured),
                limits=MotionStats(
                    spec.v_max,
                    spec.omega_max,
                    spec.a_max,
                    spec.alpha_max,
                    spec.j_max,
                    spec.jerk_omega_max,
                    spec.wheel_speed_max,
                ),
                violations=violations,
                wheel_clamps=sim.wheel_clamps,
                sim_time_s=sim.sim_time,
                wall_time_s=time.perf_counter() - t_wall,
                robot=spec.name,
                scene=scene.name,
                config=dataclasses.replace(config, sim=sim_config),
                guard_interventions=guarded.stats.interventions if guarded is not None else None,
                guard_stops=guarded.stats.stops if guarded is not None else None,
                faults=tuple(str(f) for f in sim_config.faults),
                fault_stats=dataclasses.asdict(sim.faults.stats) if sim_config.faults else None,
            )
            if recorder is not None:
                recorder.log_event(
                    f"done: {result.steps} steps, {result.collisions} collisions, "
                    f"odometry error {result.odometry_error_m:.3f} m"
                )
                recorder.log_config(result.to_json(), name="result")
    finally:
        if bar is not None:
            bar.close()
        if logger is not None:
            logger.close()
        if recorder is not None:
            recorder.close()
    if config.json_path is not None:
        from robot_nav.outputs import dumps_strict, write_text_atomic

        write_text_atomic(config.json_path, dumps_strict(result.to_json(), indent=2) + "\n")
    return result


def _log_state(
    recorder: Any, robot: Any, step: int, profile: VelocityProfile | None = None, t0: float | None = None
) -> None:
    recorder.log_step(
        step,
        robot.observe(),
        gt=robot.ground_truth(),
        base_pose_3d=robot.base_pose_3d(),
        odom_in_map=robot.odometry_in_map(),
        profile=profile,
        profile_t0=t0,
    )
    recorder.log_scalar("metrics/odometry_error_m", robot.odometry_error())


# ---------------------------------------------------------------------------------------------- CLI
def _parse_start(text: str) -> tuple[float, float, float]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected x,y,yaw numbers, got {text!r}") from None
    if len(vals) != 3:
        raise argparse.ArgumentTypeError(f"expected x,y,yaw (3 numbers), got {text!r}")
    return vals  # type: ignore[return-value]


def _add_robot_args(parser: argparse.ArgumentParser) -> Any:
    """The robot room's shared robot flags when present; otherwise the three the drive command needs."""
    try:
        from robot_nav.robot.cli import add_robot_args, robot_config_from_args  # type: ignore[attr-defined]
    except ImportError:
        add_robot_args = robot_config_from_args = None
    if add_robot_args is not None:
        add_robot_args(parser)
        return robot_config_from_args
    parser.add_argument("--robot", type=Path, default=None, help="robot URDF (default: robots/rn_diffbot)")
    parser.add_argument("--wheel-joints", default=None, help="LEFT,RIGHT wheel joint names")
    parser.add_argument("--camera-frame", default=None, help="URDF frame of the RGB-D camera")

    def from_args(args: argparse.Namespace) -> RobotConfig:
        joints = None
        if args.wheel_joints:
            parts = [s.strip() for s in args.wheel_joints.split(",")]
            if len(parts) != 2:
                raise ConfigError(f"--wheel-joints needs LEFT,RIGHT, got {args.wheel_joints!r}")
            joints = (parts[0], parts[1])
        return RobotConfig(wheel_joints=joints, camera_frame=args.camera_frame)

    return from_args


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "drive",
        help="run a command stream open loop through the limiter in the simulator",
        description=__doc__.split("\n\n")[0],
    )
    robot_config_from_args = _add_robot_args(parser)
    parser.add_argument("--scene", default="test_room", help="scene name or path (default: test_room)")
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--actions", type=Path, help="JSONL file, one {dx, dy, dtheta, kappa} per line")
    src.add_argument("--random", type=int, metavar="N", help="drive N seeded random actions")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random stream and odometry noise")
    parser.add_argument("--start", type=_parse_start, default=None, help="start pose x,y,yaw [m, m, rad]")
    parser.add_argument("--noiseless", action="store_true", help="turn the odometry noise model off")
    parser.add_argument("--rrd", type=Path, default=None, help="write a Rerun recording here")
    parser.add_argument("--json", type=Path, default=None, help="write the result JSON here")
    parser.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="NAME[=LEVEL]",
        help="inject a fault (repeatable; names and level scales: docs/reliability.md): "
        + ", ".join(FAULT_NAMES),
    )
    parser.add_argument(
        "--guard",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="run the depth safety guard below the command stream (default: off, open loop)",
    )
    parser.add_argument("--log", type=Path, default=None, help="write a replayable run log to this directory")
    parser.add_argument("--no-progress", action="store_true", help="no action progress bar on stderr")

    def run(args: argparse.Namespace) -> int:
        robot_cfg = robot_config_from_args(args)
        sim_cfg = SimConfig.noiseless() if args.noiseless else SimConfig()
        sim_cfg = dataclasses.replace(sim_cfg, faults=parse_faults(args.fault))
        cfg = DriveConfig(
            robot_urdf=getattr(args, "robot", None),
            robot=robot_cfg,
            scene=args.scene,
            actions_path=args.actions,
            random_steps=args.random,
            seed=args.seed,
            start=args.start,
            sim=sim_cfg,
            rrd_path=args.rrd,
            json_path=args.json,
            guard=args.guard,
            log_dir=args.log,
        )
        result = run_drive(cfg, progress=not args.no_progress)
        print(
            f"drive: {result.steps} steps, {result.collisions} collisions, odometry error "
            f"{result.odometry_error_m:.3f} m, {result.violations} limit violations"
            + (f", {result.guard_interventions} guard interventions" if cfg.guard else "")
            + (f"; wrote {cfg.json_path}" if cfg.json_path else "")
            + (f"; wrote {cfg.rrd_path}" if cfg.rrd_path else "")
        )
        return 0

    parser.set_defaults(func=run)


__all__ = [
    "DriveConfig",
    "DriveResult",
    "MotionStats",
    "RobotNavError",
    "read_actions",
    "register",
    "run_drive",
]
