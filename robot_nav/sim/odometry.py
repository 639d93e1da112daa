"""Wheel-encoder odometry with a seeded noise model (slip ∝ distance, wheel-radius error, heading drift).

The simulator feeds measured wheel joint angles (what an incremental encoder counts) into
`WheelOdometry.update`; the integrated pose lives in the `odom` frame, which starts at (0, 0, 0) at reset.
See `robot_nav.sim.config` for the meaning and units of every noise parameter.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from robot_nav.robot.types import Pose2D
from robot_nav.sim.config import SimConfig


class WheelOdometry:
    """Integrates noisy, quantised wheel encoder readings of a differential-drive base (midpoint rule)."""

    def __init__(self, wheel_radius: float, track_width: float, config: SimConfig) -> None:
        if not (wheel_radius > 0.0 and track_width > 0.0):
            raise ValueError(f"wheel_radius and track_width must be > 0, got {wheel_radius}, {track_width}")
        self.wheel_radius = float(wheel_radius)  # [m]
        self.track_width = float(track_width)  # [m]
        self.config = config
        self._rng = np.random.default_rng(config.seed)
        self._x = self._y = self._yaw = 0.0
        self._last_ticks: tuple[float, float] = (0.0, 0.0)
        self._scale = (1.0, 1.0)
        self._drift_rate = 0.0  # [rad/m]
        window = max(1, round(0.025 * config.physics_hz))  # velocity estimate over the last ~25 ms
        self._recent: deque[tuple[float, float, float]] = deque(maxlen=window)
        self.distance = 0.0  # [m] total wheel travel (mean of |left|, |right|) since reset

    def _quantise(self, angle: float) -> float:
        n = self.config.encoder_ticks_per_rev
        if n <= 0:
            return angle
        return math.floor(angle / (2.0 * math.pi) * n) * (2.0 * math.pi / n)

    def reset(self, angle_left: float, angle_right: float, seed: int | None = None) -> None:
        """Zero the odom pose at the current wheel angles [rad] and draw the per-episode error terms."""
        cfg = self.config
        self._rng = np.random.default_rng(cfg.seed if seed is None else seed)
        self._x = self._y = self._yaw = 0.0
        self._last_ticks = (self._quantise(angle_left), self._quantise(angle_right))
        b = self._rng.normal(0.0, cfg.odom_scale_std, size=2) if cfg.odom_scale_std > 0 else np.zeros(2)
        self._scale = (1.0 + float(b[0]), 1.0 + float(b[1]))
        self._drift_rate = (
            float(self._rng.normal(0.0, cfg.odom_yaw_drift_std)) if cfg.odom_yaw_drift_std else 0.0
        )
        self._recent.clear()
        self.distance = 0.0

    def update(self, angle_left: float, angle_right: float, dt: float) -> None:
        """Integrate the encoder readings [rad] taken `dt` [s] after the previous ones."""
        cfg = self.config
        ql, qr = self._quantise(angle_left), self._quantise(angle_right)
        dphi_l, dphi_r = ql - self._last_ticks[0], qr - self._last_ticks[1]
        self._last_ticks = (ql, qr)
        dl = self.wheel_radius * self._scale[0] * dphi_l
        dr = self.wheel_radius * self._scale[1] * dphi_r
        if cfg.odom_slip_std > 0.0 and (dl != 0.0 or dr != 0.0):
            e = self._rng.standard_normal(2)  # slip variance proportional to the distance rolled
            dl += cfg.odom_slip_std * math.sqrt(abs(dl)) * float(e[0])
            dr += cfg.odom_slip_std * math.sqrt(abs(dr)) * float(e[1])
        travel = 0.5 * (abs(dl) + abs(dr))
        d = 0.5 * (dl + dr)
        dth = (dr - dl) / self.track_width + self._drift_rate * travel
        if cfg.odom_yaw_walk_std > 0.0 and travel > 0.0:
            dth += float(self._rng.normal(0.0, cfg.odom_yaw_walk_std)) * math.sqrt(travel)
        mid = self._yaw + 0.5 * dth
        self._x += d * math.cos(mid)
        self._y += d * math.sin(mid)
        self._yaw = math.atan2(math.sin(self._yaw + dth), math.cos(self._yaw + dth))
        self.distance += travel
        self._recent.append((d, dth, dt))

    @property
    def pose(self) -> Pose2D:
        """Pose of base_link in the odom frame."""
        return Pose2D(self._x, self._y, self._yaw)

    @property
    def velocity(self) -> tuple[float, float]:
        """(v [m/s], omega [rad/s]) estimated from the encoder increments of the last ~25 ms."""
        t = sum(r[2] for r in self._recent)
        if t <= 0.0:
            return 0.0, 0.0
        return sum(r[0] for r in self._recent) / t, sum(r[1] for r in self._recent) / t
