"""Safety guard: depth-based collision monitor below the planner (in the spirit of Nav2's collision monitor).

    robot-nav drive --actions at_wall.jsonl --guard --json d.json      # `guard_interventions` in the JSON

`SafetyGuard.filter(action, obs)` looks at the current depth image only (no map): every valid depth pixel
(subsampled by `stride`) is back-projected with the intrinsics and moved into base_link with
`T_base_camera`; points in the robot's height band (`min_height`..`max_height` above the floor) that lie in
the forward corridor |y| <= footprint_radius + lateral_margin give the free distance ahead
`clearance = min x - footprint_radius` (from the front of the footprint to the nearest obstacle point).

Zones and rules (the binding one is reported in `GuardDecision.reason`):

- **stop zone**: clearance <= `stop_distance` -> forward motion is zeroed (dx = dy = 0; turning in place is
  kept, so the planner can turn away). The limiter then brakes time-optimally within a_max / j_max.
- **braking rule**: the forward speed is capped at the largest v whose stopping distance
  v * (control_dt + a_max / j_max) + v^2 / (2 a_max) (one control period of reaction, the jerk ramp, then
  constant deceleration) fits in `clearance - stop_distance`.
- **slowdown zone**: clearance <= `slowdown_distance` -> speed scaled linearly from 1 at the zone's edge down
  to `slowdown_min_scale` at the stop zone.
- **time to collision**: clearance / v_cmd < `ttc_min` -> v capped at clearance / ttc_min.

The guard produces a *velocity target* (a scaled `Action`) BEFORE the limiter, so what is sent stays limited
and jerk-feasible; a STOP is the limiter's own maximum braking within the limits. Reversing (dx < 0) is not
guarded: a forward camera sees nothing behind. Because a low obstacle leaves the view as the robot closes
in, the last measured clearance is carried forward through the odometry (minus the distance driven) while
the heading changes by less than `memory_max_turn`; a dropped frame (`frame_ok=False`) uses only that memory.

`GuardedRobot(robot, spec)` applies the guard to any `Robot` (simulator or real driver) and counts
interventions in `GuardStats`; with a `RunRecorder` it logs each intervention as a text event.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robot_nav.errors import ConfigError
from robot_nav.robot.interface import Robot
from robot_nav.robot.types import Action, Observation, Pose2D, VelocityProfile


@dataclass(frozen=True)
class GuardConfig:
    stop_distance: float = (
        0.15  # [m] clearance (footprint front to obstacle) at/below which forward motion stops
    )
    slowdown_distance: float = 0.8  # [m] clearance below which the speed is scaled down
    slowdown_min_scale: float = 0.25  # [-] speed scale at the inner edge of the slowdown zone
    ttc_min: float = 1.5  # [s] smallest allowed time to collision at the commanded speed
    lateral_margin: float = 0.05  # [m] corridor half-width = footprint_radius + this
    min_height: float = 0.04  # [m] points lower than this above the floor are floor (ignored)
    max_height: float = 1.2  # [m] points higher than this clear the robot (ignored)
    min_points: int = 3  # [-] points needed in the corridor before it counts as an obstacle (speckle)
    stride: int = 2  # [px] depth subsampling
    max_range: float = 4.0  # [m] points farther than this are ignored
    memory_max_turn: float = 0.35  # [rad] heading change after which the remembered clearance is dropped
    enabled: bool = True  # False: pass every action through unchanged (stats still count steps)

    def __post_init__(self) -> None:
        for name in (
            "stop_distance",
            "slowdown_distance",
            "slowdown_min_scale",
            "ttc_min",
            "lateral_margin",
            "min_height",
            "max_height",
            "max_range",
            "memory_max_turn",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ConfigError(f"GuardConfig.{name} must be a finite number >= 0, got {v!r}")
        if self.slowdown_distance < self.stop_distance:
            raise ConfigError(
                f"GuardConfig.slowdown_distance ({self.slowdown_distance}) must be >= stop_distance "
                f"({self.stop_distance})"
            )
        if not self.slowdown_min_scale <= 1.0:
            raise ConfigError(
                f"GuardConfig.slowdown_min_scale must be in [0, 1], got {self.slowdown_min_scale}"
            )
        if self.max_height <= self.min_height:
            raise ConfigError(
                f"GuardConfig.max_height ({self.max_height}) must be > min_height ({self.min_height})"
            )
        for name in ("min_points", "stride"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"GuardConfig.{name} must be an int >= 1, got {v!r}")


@dataclass(frozen=True)
class GuardDecision:
    """What the guard did to one action."""

    action: Action  # the action passed on to the limiter
    scale: float  # [-] factor applied to the forward motion (1 = untouched, 0 = stopped)
    clearance: float  # [m] free distance ahead of the footprint (inf = nothing seen)
    ttc: float  # [s] time to collision at the commanded speed (inf = not approaching)
    reason: str  # "clear", "slowdown", "braking", "ttc", "stop" (the binding rule)
    measured: bool  # the clearance came from this frame (False: odometry-propagated memory)

    @property
    def intervened(self) -> bool:
        return self.scale < 1.0 - 1e-9


@dataclass
class GuardStats:
    """Counters since construction (mutable)."""

    steps: int = 0  # [-] actions seen
    interventions: int = 0  # [-] actions whose forward motion was reduced
    stops: int = 0  # [-] of those, forward motion zeroed
    slowdowns: int = 0  # [-] of those, scaled (slowdown, braking or ttc rule)
    min_clearance: float = math.inf  # [m] smallest clearance seen
    by_reason: dict[str, int] = field(default_factory=dict)  # reason -> count of interventions


class SafetyGuard:
    """Stateful depth-based collision monitor (state: the remembered clearance and where it was seen)."""

    def __init__(
        self,
        footprint_radius: float,
        a_max: float,
        j_max: float,
        control_dt: float = 0.1,
        config: GuardConfig | None = None,
    ) -> None:
        for name, v in (("footprint_radius", footprint_radius), ("a_max", a_max), ("j_max", j_max)):
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"SafetyGuard {name} must be > 0, got {v!r}")
        if not (math.isfinite(control_dt) and control_dt > 0):
            raise ConfigError(f"SafetyGuard control_dt must be > 0, got {control_dt!r}")
        self.footprint_radius = float(footprint_radius)  # [m]
        self.a_max = float(a_max)  # [m/s^2]
        self.j_max = float(j_max)  # [m/s^3]
        self.control_dt = float(control_dt)  # [s]
        self.config = config or GuardConfig()
        self.stats = GuardStats()
        self._memory: tuple[float, Pose2D] | None = None  # (clearance [m], odom pose when measured)

    @classmethod
    def for_spec(cls, spec: Any, control_dt: float = 0.1, config: GuardConfig | None = None) -> SafetyGuard:
        return cls(spec.footprint_radius, spec.a_max, spec.j_max, control_dt, config)

    def reset(self) -> None:
        self._memory = None

    # ------------------------------------------------------------------ perception
    def corridor_points(self, obs: Observation) -> np.ndarray:
        """(N, 3) base_link points [m] in the height band inside the forward corridor."""
        cfg = self.config
        s = cfg.stride
        depth = np.asarray(obs.depth, dtype=np.float64)[::s, ::s]
        intr = obs.intrinsics
        v_idx, u_idx = np.mgrid[0 : obs.depth.shape[0] : s, 0 : obs.depth.shape[1] : s]
        ok = np.isfinite(depth) & (depth > 0.0) & (depth <= cfg.max_range)
        z = depth[ok]
        x = (u_idx[ok] - intr.cx) * z / intr.fx
        y = (v_idx[ok] - intr.cy) * z / intr.fy
        pts_cam = np.stack([x, y, z], axis=1)  # (N, 3) optical frame
        T = np.asarray(obs.T_base_camera, dtype=np.float64)
        pts = pts_cam @ T[:3, :3].T + T[:3, 3]  # (N, 3) base_link
        half = self.footprint_radius + cfg.lateral_margin
        keep = (
            (pts[:, 2] >= cfg.min_height)
            & (pts[:, 2] <= cfg.max_height)
            & (np.abs(pts[:, 1]) <= half)
            & (pts[:, 0] > 0.0)
        )
        return pts[keep]

    def measure_clearance(self, obs: Observation) -> float:
        """[m] free distance from the footprint's front to the nearest corridor point (inf: none)."""
        pts = self.corridor_points(obs)
        if len(pts) < self.config.min_points:
            return math.inf
        xs = np.sort(pts[:, 0])
        return max(0.0, float(xs[self.config.min_points - 1]) - self.footprint_radius)

    def _clearance(self, obs: Observation) -> tuple[float, bool]:
        remembered = math.inf
        if self._memory is not None:
            c0, pose0 = self._memory
            rel = obs.odom.relative_to(pose0)
            if abs(rel.yaw) <= self.config.memory_max_turn and math.isfinite(c0):
                remembered = max(0.0, c0 - rel.x)
            else:
                self._memory = None
        if not obs.frame_ok:
            return remembered, False
        measured = self.measure_clearance(obs)
        if measured <= remembered or self._memory is None:
            self._memory = (measured, obs.odom)
            return measured, True
        return remembered, False

    # ------------------------------------------------------------------ decision
    def safe_speed(self, clearance: float) -> float:
        """[m/s] largest forward speed that can stop before the stop zone (see module docstring)."""
        room = clearance - self.config.stop_distance
        if room <= 0.0:
            return 0.0
        if not math.isfinite(room):
            return math.inf
        a, b = 1.0 / (2.0 * self.a_max), self.control_dt + self.a_max / self.j_max
        return (-b + math.sqrt(b * b + 4.0 * a * room)) / (2.0 * a)

    def filter(self, action: Action, obs: Observation) -> GuardDecision:
        """Scale the forward motion of `action` for the obstacles in `obs` (STOP actions pass unchanged)."""
        cfg = self.config
        self.stats.steps += 1
        clearance, measured = self._clearance(obs)
        self.stats.min_clearance = min(self.stats.min_clearance, clearance)
        duration = float(action.kappa) * self.control_dt
        v_cmd = math.hypot(action.dx, action.dy) / duration if action.dx > 0 else 0.0
        ttc = clearance / v_cmd if v_cmd > 0 and math.isfinite(clearance) else math.inf
        if not cfg.enabled or action.stop or v_cmd <= 0.0:
            return GuardDecision(action, 1.0, clearance, ttc, "clear", measured)
        scale, reason = 1.0, "clear"
        if clearance <= cfg.stop_distance:
            scale, reason = 0.0, "stop"
        else:
            candidates = [(1.0, "clear")]
            if clearance <= cfg.slowdown_distance:
                span = max(cfg.slowdown_distance - cfg.stop_distance, 1e-9)
                frac = (clearance - cfg.stop_distance) / span
                candidates.append(
                    (cfg.slowdown_min_scale + (1.0 - cfg.slowdown_min_scale) * frac, "slowdown")
                )
            candidates.append((self.safe_speed(clearance) / v_cmd, "braking"))
            if ttc < cfg.ttc_min:
                candidates.append((clearance / cfg.ttc_min / v_cmd, "ttc"))
            scale, reason = min(candidates, key=lambda c: c[0])
            scale = max(0.0, min(1.0, scale))
        if scale >= 1.0:
            return GuardDecision(action, 1.0, clearance, ttc, "clear", measured)
        out = Action(action.dx * scale, action.dy * scale, action.dtheta, action.kappa, stop=False)
        self.stats.interventions += 1
        self.stats.by_reason[reason] = self.stats.by_reason.get(reason, 0) + 1
        if scale == 0.0:
            self.stats.stops += 1
        else:
            self.stats.slowdowns += 1
        return GuardDecision(out, scale, clearance, ttc, reason, measured)


class GuardedRobot(Robot):
    """Wraps any `Robot`: every `apply` first passes the action through a `SafetyGuard` fed by `observe()`.

    The wrapped robot still limits the (guarded) action, so `apply` returns the command actually sent.
    `last_decision` holds the guard's latest decision; `stats` its counters.
    """

    def __init__(
        self,
        robot: Robot,
        spec: Any,
        config: GuardConfig | None = None,
        control_dt: float = 0.1,
        recorder: Any | None = None,
    ) -> None:
        self.robot = robot
        self.guard = SafetyGuard.for_spec(spec, control_dt, config)
        self.recorder = recorder
        self.last_decision: GuardDecision | None = None
        self._obs: Observation | None = None

    @property
    def stats(self) -> GuardStats:
        return self.guard.stats

    @property
    def is_connected(self) -> bool:
        return self.robot.is_connected

    def connect(self) -> None:
        self.robot.connect()

    def reset(self, pose: Pose2D | None = None, seed: int | None = None) -> Observation:
        self.guard.reset()
        self._obs = self.robot.reset(pose, seed)
        return self._obs

    def observe(self) -> Observation:
        self._obs = self.robot.observe()
        return self._obs

    def apply(self, action: Action) -> VelocityProfile:
        obs = self.robot.observe()  # the freshest frame (a simulator caches it per physics step)
        decision = self.guard.filter(action, obs)
        self.last_decision = decision
        if decision.intervened and self.recorder is not None:
            level = "WARN" if decision.reason == "stop" else "INFO"
            self.recorder.log_event(
                f"guard {decision.reason}: forward x{decision.scale:.2f}, "
                f"clearance {decision.clearance:.2f} m, ttc {decision.ttc:.2f} s",
                level=level,
            )
        return self.robot.apply(decision.action)

    def close(self) -> None:
        self.robot.close()

    def __getattr__(self, name: str) -> Any:  # sim-only extras (ground_truth, collisions, ...) pass through
        if name == "robot":
            raise AttributeError(name)
        return getattr(self.robot, name)


__all__ = ["GuardConfig", "GuardDecision", "GuardStats", "GuardedRobot", "SafetyGuard"]
