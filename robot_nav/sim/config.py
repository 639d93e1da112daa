"""`SimConfig`: every knob of the PyBullet simulator, with units, validated at construction.

The odometry noise model (see docs/sim.md) has three independent, seeded parts, all zero when the robot
does not move (a real wheel encoder does not drift at standstill):

- slip: each wheel's encoder-measured rolling distance `d` in one physics step gets an error
  `N(0, odom_slip_std^2 |d|)` -- variance proportional to distance, so each wheel's error is a random walk
  of std `odom_slip_std * sqrt(distance)` whatever the physics rate;
- per-episode wheel-radius (scale) error: each wheel's distance is scaled by `1 + b`,
  `b ~ N(0, odom_scale_std)` drawn at `reset` (a systematic error that grows linearly with distance);
- heading drift: a per-episode heading drift rate `d ~ N(0, odom_yaw_drift_std)` [rad per metre of wheel
  travel] plus a heading random walk of `odom_yaw_walk_std` [rad / sqrt(m)].

On top, encoder quantisation (`encoder_ticks_per_rev`) turns joint angles into integer ticks as a real
incremental encoder does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from robot_nav.errors import ConfigError
from robot_nav.sim.faults import FaultSpec, validate_faults


def _check_finite(name: str, value: float, *, lo: float | None = None, lo_open: bool = False) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"SimConfig.{name} must be a finite number, got {value!r}")
    if lo is not None and (value < lo or (lo_open and value == lo)):
        op = ">" if lo_open else ">="
        raise ConfigError(f"SimConfig.{name} must be {op} {lo}, got {value!r}")


@dataclass(frozen=True)
class SimConfig:
    physics_hz: int = 240  # [Hz] fixed physics rate (PyBullet time step = 1 / physics_hz)
    control_dt: float = 0.1  # [s] duration of one control step (an Action with kappa = 1)
    solver_iterations: int = 50  # [-] PyBullet constraint-solver iterations per physics step
    gravity: float = 9.81  # [m/s^2]
    settle_time: float = 0.1  # [s] physics time run at reset (wheels held) so the robot rests on the floor
    # --- odometry noise (see module docstring) ---
    odom_slip_std: float = 0.005  # [sqrt(m)] per-wheel slip random walk: std after 1 m of rolling [m]
    odom_scale_std: float = 0.005  # [-] std of the per-episode relative wheel-radius error, per wheel
    odom_yaw_drift_std: float = 0.005  # [rad/m] std of the per-episode heading drift rate per metre of travel
    odom_yaw_walk_std: float = 0.002  # [rad/sqrt(m)] heading random walk per sqrt(metre) of wheel travel
    encoder_ticks_per_rev: int = 4096  # [ticks/rev] wheel encoder resolution; 0 = ideal (no quantisation)
    # --- rendering ---
    render_segmentation: bool = True  # render the sim-only instance segmentation (ground truth)
    # --- contacts ---
    non_collision_categories: tuple[str, ...] = ("floor",)  # [-] categories whose contacts don't count
    collision_release_time: float = 0.2  # [s] out of contact this long before a new event counts
    contact_distance: float = 0.001  # [m] contact points closer than this count as touching
    seed: int = 0  # [-] seed of the odometry noise (reset(seed=...) overrides it per episode)
    # --- fault injection (robot_nav.sim.faults; docs/reliability.md) ---
    faults: tuple[FaultSpec, ...] = ()  # [-] injected faults, at most one per name, seeded with the noise

    def __post_init__(self) -> None:
        if isinstance(self.physics_hz, bool) or not isinstance(self.physics_hz, int) or self.physics_hz < 10:
            raise ConfigError(f"SimConfig.physics_hz must be an int >= 10 [Hz], got {self.physics_hz!r}")
        _check_finite("control_dt", self.control_dt, lo=0.0, lo_open=True)
        if self.control_dt * self.physics_hz < 1.0:
            raise ConfigError(
                f"SimConfig.control_dt={self.control_dt} s is shorter than one physics step at "
                f"physics_hz={self.physics_hz}"
            )
        if isinstance(self.solver_iterations, bool) or not isinstance(self.solver_iterations, int):
            raise ConfigError(f"SimConfig.solver_iterations must be an int, got {self.solver_iterations!r}")
        if self.solver_iterations < 1:
            raise ConfigError(f"SimConfig.solver_iterations must be >= 1, got {self.solver_iterations!r}")
        _check_finite("gravity", self.gravity, lo=0.0)
        _check_finite("settle_time", self.settle_time, lo=0.0)
        _check_finite("collision_release_time", self.collision_release_time, lo=0.0)
        _check_finite("contact_distance", self.contact_distance, lo=0.0)
        for name in ("odom_slip_std", "odom_scale_std", "odom_yaw_drift_std", "odom_yaw_walk_std"):
            _check_finite(name, getattr(self, name), lo=0.0)
        if (
            isinstance(self.encoder_ticks_per_rev, bool)
            or not isinstance(self.encoder_ticks_per_rev, int)
            or self.encoder_ticks_per_rev < 0
        ):
            raise ConfigError(
                f"SimConfig.encoder_ticks_per_rev must be an int >= 0, got {self.encoder_ticks_per_rev!r}"
            )
        if not isinstance(self.non_collision_categories, tuple) or not all(
            isinstance(c, str) for c in self.non_collision_categories
        ):
            raise ConfigError(
                "SimConfig.non_collision_categories must be a tuple of str, "
                f"got {self.non_collision_categories!r}"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise ConfigError(f"SimConfig.seed must be an int, got {self.seed!r}")
        validate_faults(self.faults)

    @property
    def physics_dt(self) -> float:  # [s]
        return 1.0 / self.physics_hz

    @classmethod
    def noiseless(cls, **overrides: object) -> SimConfig:
        """A config with every odometry noise term off and ideal encoders (physics slip remains)."""
        base = dict(
            odom_slip_std=0.0,
            odom_scale_std=0.0,
            odom_yaw_drift_std=0.0,
            odom_yaw_walk_std=0.0,
            encoder_ticks_per_rev=0,
        )
        base.update(overrides)
        return cls(**base)  # type: ignore[arg-type]
