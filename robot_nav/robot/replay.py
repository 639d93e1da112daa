"""Run logs and the replay driver: record any `Robot`'s run, play it back as a `Robot`.

    robot-nav drive --random 50 --log runs/drive1            # write a log while driving the simulator
    python -c "from robot_nav.robot.replay import ReplayRobot; r = ReplayRobot('runs/drive1'); \
print(r.reset().stamp, len(r))"

Log format (a directory, `format` 1), crash-safe: every line is flushed when written, so a killed run leaves
a log that replays up to its last complete step.

- `run.jsonl`: JSON Lines. Line 1 is the header `{"type": "header", "format": 1, "robot": name,
  "urdf": path or null (null = our default robot), "control_dt": [s], "intrinsics": {...},
  "T_base_camera": 4x4}`. Then, in order, `{"type": "obs", "i": k, "stamp": [s], "odom": [x, y, yaw],
  "odom_v": [m/s], "odom_omega": [rad/s], "frame_ok": bool, "file": "obs/00000k.npz"}` and
  `{"type": "cmd", "i": k, "action": {dx, dy, dtheta, kappa, stop}, "dt": [s], "n": samples,
  "commanded_v", "commanded_omega", "stop", "file": "cmd/00000k.npz"}` (the profile that was sent after the
  k-th observation).
- `obs/*.npz`: `rgb` (H, W, 3) uint8, `depth` (H, W) float32 [m] (np.savez_compressed).
- `cmd/*.npz`: the sent profile's arrays (v, omega, accel, alpha, jerk, jerk_omega, wheel_left, wheel_right).

`ReplayRobot(log_dir, spec)` returns the logged observations in order (`reset` -> observation 0, each
`apply` advances by one) and *re-limits* every new command with its own `Limiter`, so an agent driven on
logged (e.g. real-robot) data gets a limited, jerk-feasible profile back, exactly as from a live driver. The
logged profile of the same step is available as `logged_profile(k)` for comparison. Past the last logged
observation `apply` raises `ReplayEndError`.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from types import TracebackType
from typing import Any, TextIO

import numpy as np

from robot_nav.errors import ConfigError, RobotNavError
from robot_nav.robot.interface import Robot
from robot_nav.robot.types import Action, CameraIntrinsics, Observation, Pose2D, VelocityProfile

LOG_FORMAT = 1
_PROFILE_ARRAYS = ("v", "omega", "accel", "alpha", "jerk", "jerk_omega", "wheel_left", "wheel_right")


class ReplayEndError(RobotNavError):
    """The replay log has no observation left for this step."""


class RunLogger:
    """Writes the run log described in the module docstring (use as a context manager or call close())."""

    def __init__(self, log_dir: str | Path, spec: Any, control_dt: float = 0.1) -> None:
        self.dir = Path(log_dir)
        (self.dir / "obs").mkdir(parents=True, exist_ok=True)
        (self.dir / "cmd").mkdir(parents=True, exist_ok=True)
        self._fh: TextIO | None = open(self.dir / "run.jsonl", "w", encoding="utf-8")
        self._n_obs = 0
        self._n_cmd = 0
        urdf = getattr(spec, "urdf_path", None)
        from robot_nav.paths import default_robot_urdf

        default = Path(default_robot_urdf()).resolve()
        urdf_text = None if urdf is None or Path(urdf).resolve() == default else str(Path(urdf).resolve())
        self._write(
            {
                "type": "header",
                "format": LOG_FORMAT,
                "robot": str(getattr(spec, "name", "robot")),
                "urdf": urdf_text,
                "control_dt": float(control_dt),
                "intrinsics": asdict(spec.intrinsics),
                "T_base_camera": np.asarray(spec.T_base_camera, dtype=np.float64).tolist(),
            }
        )

    def _write(self, record: dict[str, Any]) -> None:
        if self._fh is None:
            raise RobotNavError(f"RunLogger {self.dir} is closed")
        self._fh.write(json.dumps(record) + "\n")
        self._fh.flush()

    def log_observation(self, obs: Observation) -> None:
        k = self._n_obs
        name = f"obs/{k:06d}.npz"
        np.savez_compressed(self.dir / name, rgb=obs.rgb, depth=obs.depth)
        o = obs.odom
        self._write(
            {
                "type": "obs",
                "i": k,
                "stamp": float(obs.stamp),
                "odom": [o.x, o.y, o.yaw],
                "odom_v": float(obs.odom_v),
                "odom_omega": float(obs.odom_omega),
                "frame_ok": bool(obs.frame_ok),
                "file": name,
            }
        )
        self._n_obs += 1

    def log_command(self, action: Action, profile: VelocityProfile) -> None:
        k = self._n_cmd
        name = f"cmd/{k:06d}.npz"
        np.savez_compressed(self.dir / name, **{a: np.asarray(getattr(profile, a)) for a in _PROFILE_ARRAYS})
        self._write(
            {
                "type": "cmd",
                "i": k,
                "action": {
                    "dx": float(action.dx),
                    "dy": float(action.dy),
                    "dtheta": float(action.dtheta),
                    "kappa": float(action.kappa),
                    "stop": bool(action.stop),
                },
                "dt": float(profile.dt),
                "n": int(profile.n),
                "commanded_v": float(profile.commanded_v),
                "commanded_omega": float(profile.commanded_omega),
                "stop": bool(profile.stop),
                "file": name,
            }
        )
        self._n_cmd += 1

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self) -> RunLogger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class LoggedRobot(Robot):
    """Wraps any `Robot` and logs what it observed and sent: reset's observation, then after every `apply`
    the sent profile and the next observation (one render per step)."""

    def __init__(self, robot: Robot, logger: RunLogger) -> None:
        self.robot = robot
        self.logger = logger

    @property
    def is_connected(self) -> bool:
        return self.robot.is_connected

    def connect(self) -> None:
        self.robot.connect()

    def reset(self, pose: Pose2D | None = None, seed: int | None = None) -> Observation:
        obs = self.robot.reset(pose, seed)
        self.logger.log_observation(obs)
        return obs

    def observe(self) -> Observation:
        return self.robot.observe()

    def apply(self, action: Action) -> VelocityProfile:
        profile = self.robot.apply(action)
        self.logger.log_command(action, profile)
        self.logger.log_observation(self.robot.observe())
        return profile

    def close(self) -> None:
        self.robot.close()
        self.logger.close()

    def __getattr__(self, name: str) -> Any:  # sim-only extras pass through
        if name in ("robot", "logger"):
            raise AttributeError(name)
        return getattr(self.robot, name)


def record_run(
    robot: Robot,
    actions: list[Action],
    log_dir: str | Path,
    spec: Any,
    control_dt: float = 0.1,
    pose: Pose2D | None = None,
    seed: int | None = None,
) -> Path:
    """Reset `robot`, apply `actions`, log everything to `log_dir`; returns the log directory."""
    with RunLogger(log_dir, spec, control_dt) as logger:
        logged = LoggedRobot(robot, logger)
        logged.reset(pose, seed)
        for action in actions:
            logged.apply(action)
    return Path(log_dir)


def _read_log(log_dir: Path) -> tuple[dict[str, Any], list[dict[str, Any]], list[dict[str, Any]]]:
    path = log_dir / "run.jsonl"
    if not path.is_file():
        raise ConfigError(f"replay log {log_dir} has no run.jsonl")
    header: dict[str, Any] | None = None
    obs: list[dict[str, Any]] = []
    cmds: list[dict[str, Any]] = []
    lines = path.read_text(encoding="utf-8").splitlines()
    for n, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as exc:
            if n == len(lines):  # a torn last line of a killed run: replay up to the line before
                break
            raise ConfigError(f"replay log {path} line {n}: not valid JSON ({exc.msg})") from None
        kind = rec.get("type") if isinstance(rec, dict) else None
        if n == 1:
            if kind != "header" or rec.get("format") != LOG_FORMAT:
                raise ConfigError(f"replay log {path}: line 1 is not a format-{LOG_FORMAT} header")
            header = rec
        elif kind == "obs":
            obs.append(rec)
        elif kind == "cmd":
            cmds.append(rec)
        else:
            raise ConfigError(f"replay log {path} line {n}: unknown record type {kind!r}")
    if header is None or not obs:
        raise ConfigError(f"replay log {path} has no header or no observation")
    return header, obs, cmds


class ReplayRobot(Robot):
    """Plays a run log back through the `Robot` interface; new commands are re-limited (see module doc)."""

    def __init__(self, log_dir: str | Path, spec: Any | None = None, control_dt: float | None = None) -> None:
        self.log_dir = Path(log_dir)
        self.header, self._obs_rec, self._cmd_rec = _read_log(self.log_dir)
        if spec is None:
            from robot_nav.robot.spec import load_robot_spec

            urdf = self.header.get("urdf")
            if urdf is not None and not Path(urdf).is_file():
                raise ConfigError(
                    f"replay log {self.log_dir} was recorded with {urdf}, which is missing: pass its spec"
                )
            spec = load_robot_spec(urdf)
        self.spec = spec
        self.control_dt = float(control_dt if control_dt is not None else self.header["control_dt"])
        h = self.header["intrinsics"]
        try:
            self.intrinsics = CameraIntrinsics(**h)
            self.T_base_camera = np.asarray(self.header["T_base_camera"], dtype=np.float64).reshape(4, 4)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"replay log {self.log_dir}: bad camera header: {exc}") from None
        self._limiter: Any | None = None
        self._index = -1
        self._connected = False
        self._closed = False

    def __len__(self) -> int:
        """Number of logged observations."""
        return len(self._obs_rec)

    @property
    def index(self) -> int:
        """Index of the current observation (-1 before reset)."""
        return self._index

    @property
    def is_connected(self) -> bool:
        return self._connected

    def _check_open(self, what: str) -> None:
        if self._closed:
            raise RobotNavError(f"ReplayRobot.{what} after close()")

    def connect(self) -> None:
        self._check_open("connect")
        if self._limiter is None:
            from robot_nav.robot.limiter import Limiter

            self._limiter = Limiter(self.spec, control_dt=self.control_dt)
        self._connected = True

    def reset(self, pose: Pose2D | None = None, seed: int | None = None) -> Observation:
        """Back to the first logged observation (pose and seed cannot change a recording: ignored)."""
        self._check_open("reset")
        if not self._connected:
            self.connect()
        assert self._limiter is not None
        self._limiter.reset(0.0, 0.0)
        self._index = 0
        return self.observe()

    def observe(self) -> Observation:
        self._check_open("observe")
        if self._index < 0:
            raise RobotNavError("ReplayRobot.observe before reset()")
        rec = self._obs_rec[self._index]
        try:
            with np.load(self.log_dir / rec["file"]) as data:
                rgb = np.asarray(data["rgb"], dtype=np.uint8)
                depth = np.asarray(data["depth"], dtype=np.float32)
            odom = Pose2D(*(float(v) for v in rec["odom"]))
        except (OSError, KeyError, ValueError, TypeError) as exc:
            raise ConfigError(
                f"replay log {self.log_dir}: observation {self._index} unreadable: {exc}"
            ) from None
        return Observation(
            stamp=float(rec["stamp"]),
            rgb=rgb,
            depth=depth,
            odom=odom,
            odom_v=float(rec["odom_v"]),
            odom_omega=float(rec["odom_omega"]),
            intrinsics=self.intrinsics,
            T_base_camera=self.T_base_camera.copy(),
            frame_ok=bool(rec.get("frame_ok", True)),
        )

    def apply(self, action: Action) -> VelocityProfile:
        """Re-limit `action` (the command that would be sent) and advance to the next logged observation."""
        self._check_open("apply")
        if self._index < 0 or self._limiter is None:
            raise RobotNavError("ReplayRobot.apply before reset()")
        if self._index + 1 >= len(self._obs_rec):
            raise ReplayEndError(f"replay log {self.log_dir} ends after {len(self._obs_rec)} observations")
        profile = self._limiter.step(action)
        self._index += 1
        return profile

    def logged_action(self, k: int) -> Action:
        a = self._cmd_rec[k]["action"]
        return Action(a["dx"], a["dy"], a["dtheta"], a["kappa"], stop=a["stop"])

    def logged_profile(self, k: int) -> VelocityProfile:
        """The profile the recorded robot sent after observation k."""
        rec = self._cmd_rec[k]
        with np.load(self.log_dir / rec["file"]) as data:
            arrays = {a: np.asarray(data[a], dtype=np.float64) for a in _PROFILE_ARRAYS}
        return VelocityProfile(
            dt=float(rec["dt"]),
            commanded_v=float(rec["commanded_v"]),
            commanded_omega=float(rec["commanded_omega"]),
            stop=bool(rec["stop"]),
            **arrays,
        )

    def close(self) -> None:
        self._closed = True
        self._connected = False

    def __enter__(self) -> ReplayRobot:
        super().__enter__()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


__all__ = ["LOG_FORMAT", "LoggedRobot", "ReplayEndError", "ReplayRobot", "RunLogger", "record_run"]
