"""Fault injection for sim-to-real rehearsal: sensor, odometry, actuation, world and timing faults.

    robot-nav drive --random 100 --fault frame_drop=0.3 --fault latency=2 --fault late_obstacle=20

A fault is a frozen `FaultSpec(name, level)`; `SimConfig.faults` holds any number of them (one per name).
`parse_faults(["frame_drop=0.3", "latency"])` parses `NAME[=LEVEL]` (a missing level is the fault's default;
unknown names and out-of-range levels raise `ConfigError` listing what is valid). `FAULTS` documents every
fault's physical meaning and level scale (docs/reliability.md has the same table).

Every fault acts on the *plant* (the motors, the wheels, the encoders, the camera, the world, the clock),
never on the command stream: the Ruckig limiter's output -- the profile `SimRobot.apply` returns -- stays
inside the robot's limits under every fault (tested with `violation_mask` for each one). The fault layer is
seeded per episode (`FaultInjector.reset(seed)`, from `SimRobot.reset`'s seed), so a faulted run is
reproducible.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from robot_nav.errors import ConfigError

if TYPE_CHECKING:
    from robot_nav.robot.spec import RobotSpec

OBSTACLE_AHEAD_M = 1.0  # [m] distance ahead of base_link at which `late_obstacle` drops its box
OBSTACLE_SIZE_M = (0.45, 0.45, 0.80)  # [m] chair-sized box (x, y, z extents)
SLIP_BURST_S = 0.5  # [s] duration of one slip burst
SLIP_BURST_EXTRA = 0.5  # [-] extra rotation the slipping wheel's encoder counts during a burst (+50 %)


@dataclass(frozen=True)
class FaultInfo:
    """Registry entry: what a fault stands for physically and how its level is read."""

    name: str
    meaning: str  # physical meaning
    level_unit: str  # unit / scale of the level
    default: float  # level used when `NAME` is given without `=LEVEL`
    lo: float  # smallest valid level (inclusive)
    hi: float  # largest valid level (inclusive)
    integer: bool = False  # the level must be a whole number
    table_levels: tuple[float, float] = (0.0, 0.0)  # (mild, severe) levels of the robustness table

    def __post_init__(self) -> None:
        for lv in self.table_levels:
            if not (self.lo <= lv <= self.hi):
                raise ConfigError(f"fault {self.name}: table level {lv!r} outside [{self.lo:g}, {self.hi:g}]")


FAULTS: tuple[FaultInfo, ...] = (
    FaultInfo(
        "frame_drop",
        "the camera drops a frame (USB/driver hiccup): Observation.frame_ok=False, last good RGB-D repeated",
        "probability per rendered frame [-]",
        0.2,
        0.0,
        1.0,
        table_levels=(0.1, 0.3),
    ),
    FaultInfo(
        "depth_noise",
        "structured-light/ToF range noise: z += N(0, (LEVEL * z^2)^2), as Kinect-type sensors (sigma ~ z^2)",
        "sigma coefficient [1/m] (sigma = LEVEL * z^2; 0.0028 ~ Kinect v1)",
        0.01,
        0.0,
        1.0,
        table_levels=(0.0028, 0.01),
    ),
    FaultInfo(
        "depth_holes",
        "depth dropouts (IR absorbing / specular surfaces, sunlight): valid pixels set to 0 (= no return)",
        "fraction of valid depth pixels dropped per frame [-]",
        0.1,
        0.0,
        1.0,
        table_levels=(0.05, 0.2),
    ),
    FaultInfo(
        "rgb_noise",
        "sensor read/shot noise: additive Gaussian noise on every RGB channel",
        "sigma [8-bit counts]",
        8.0,
        0.0,
        128.0,
        table_levels=(8.0, 24.0),
    ),
    FaultInfo(
        "rgb_blur",
        "motion blur / defocus: Gaussian blur of the RGB image (cv2.GaussianBlur)",
        "sigma [px]",
        1.5,
        0.0,
        20.0,
        table_levels=(1.5, 4.0),
    ),
    FaultInfo(
        "exposure",
        "auto-exposure error: RGB gain 2^LEVEL, clipped to 0..255 (over/under-exposure)",
        "exposure shift [EV stops] (+1 = twice as bright)",
        1.0,
        -8.0,
        8.0,
        table_levels=(1.0, 2.0),
    ),
    FaultInfo(
        "odom_drift",
        "systematic heading drift of the wheel odometry (uneven tyre wear / radius mismatch), random sign",
        "extra heading drift rate [rad per metre of wheel travel]",
        0.05,
        0.0,
        2.0,
        table_levels=(0.02, 0.1),
    ),
    FaultInfo(
        "slip_burst",
        f"wheel slip bursts (a slick patch): for {SLIP_BURST_S} s one wheel's encoder counts "
        f"{SLIP_BURST_EXTRA:.0%} more rotation than moved the base",
        "expected bursts per metre of wheel travel [1/m]",
        1.0,
        0.0,
        100.0,
        table_levels=(0.5, 2.0),
    ),
    FaultInfo(
        "latency",
        "actuation latency (bus + motor controller): the motors receive every command this much later",
        "delay [control periods] (x SimConfig.control_dt)",
        1.0,
        0.0,
        20.0,
        table_levels=(1.0, 3.0),
    ),
    FaultInfo(
        "dead_band",
        "motor dead-band (static friction, driver threshold): a wheel whose rim speed abs(w) * r is below "
        "the threshold does not turn",
        "rim-speed threshold [m/s]",
        0.05,
        0.0,
        1.0,
        table_levels=(0.02, 0.05),
    ),
    FaultInfo(
        "wheel_saturation",
        "weak battery / motor: the wheels reach only a fraction of the spec's wheel speed limit",
        "effective wheel speed limit as a fraction of spec.wheel_speed_max [-]",
        0.5,
        0.01,
        1.0,
        table_levels=(0.7, 0.4),
    ),
    FaultInfo(
        "weak_wheel",
        "one weak motor (the left one): it delivers LEVEL x the commanded speed and LEVEL x the torque",
        "speed and torque scale of the left wheel [-]",
        0.5,
        0.0,
        1.0,
        table_levels=(0.8, 0.5),
    ),
    FaultInfo(
        "stuck_wheel",
        "the left wheel seizes (brake engaged / bearing failure): held at 0 rad/s at full torque",
        "control steps after reset before it seizes [steps]",
        0.0,
        0.0,
        1e6,
        True,
        table_levels=(200.0, 0.0),
    ),
    FaultInfo(
        "late_obstacle",
        f"an obstacle no map had: a chair-sized box {OBSTACLE_SIZE_M} m is dropped "
        f"{OBSTACLE_AHEAD_M} m ahead of the robot",
        "control steps after reset before it appears [steps]",
        10.0,
        1.0,
        1e6,
        True,
        table_levels=(100.0, 10.0),
    ),
    FaultInfo(
        "timing_jitter",
        "control-loop timing jitter (OS scheduling): each step runs for kappa*dt*(1 + N(0, LEVEL^2)), "
        "clipped to [0.5, 2] x; the motors hold the last sample when a step runs long",
        "relative std of the executed step duration [-]",
        0.2,
        0.0,
        1.0,
        table_levels=(0.1, 0.3),
    ),
)
FAULT_NAMES: tuple[str, ...] = tuple(f.name for f in FAULTS)
_BY_NAME = {f.name: f for f in FAULTS}


def fault_info(name: str) -> FaultInfo:
    """The registry entry of `name`; unknown names raise ConfigError listing the valid ones."""
    try:
        return _BY_NAME[name]
    except (KeyError, TypeError):
        raise ConfigError(f"unknown fault {name!r}; valid faults: {', '.join(FAULT_NAMES)}") from None


@dataclass(frozen=True)
class FaultSpec:
    """One fault at one level (see `FAULTS` for each name's level scale)."""

    name: str  # one of FAULT_NAMES
    level: float  # scale depends on the fault (FaultInfo.level_unit)

    def __post_init__(self) -> None:
        info = fault_info(self.name)
        lv = self.level
        if isinstance(lv, bool) or not isinstance(lv, (int, float)) or not math.isfinite(lv):
            raise ConfigError(f"fault {self.name}: level must be a finite number, got {lv!r}")
        if not (info.lo <= lv <= info.hi):
            raise ConfigError(
                f"fault {self.name}: level {lv!r} outside [{info.lo:g}, {info.hi:g}] ({info.level_unit})"
            )
        if info.integer and float(lv) != int(lv):
            raise ConfigError(
                f"fault {self.name}: level must be a whole number ({info.level_unit}), got {lv!r}"
            )

    def __str__(self) -> str:
        return f"{self.name}={self.level:g}"


def parse_fault(text: str) -> FaultSpec:
    """`NAME` or `NAME=LEVEL` -> FaultSpec (ConfigError on an unknown name or a bad level)."""
    if not isinstance(text, str) or not text.strip():
        raise ConfigError(f"empty fault; expected NAME[=LEVEL] with NAME one of: {', '.join(FAULT_NAMES)}")
    name, sep, level_text = text.strip().partition("=")
    name = name.strip()
    info = fault_info(name)
    if not sep:
        return FaultSpec(name, info.default)
    try:
        level = float(level_text)
    except ValueError:
        raise ConfigError(f"fault {name}: level {level_text!r} is not a number ({info.level_unit})") from None
    return FaultSpec(name, level)


def parse_faults(texts: str | list[str] | tuple[str, ...]) -> tuple[FaultSpec, ...]:
    """Several `NAME[=LEVEL]` (a list, and/or comma-separated); a name given twice is a ConfigError."""
    items = [texts] if isinstance(texts, str) else list(texts)
    out: list[FaultSpec] = []
    for item in items:
        for part in str(item).split(","):
            if part.strip():
                out.append(parse_fault(part))
    return validate_faults(tuple(out))


def validate_faults(faults: object) -> tuple[FaultSpec, ...]:
    if not isinstance(faults, tuple) or not all(isinstance(f, FaultSpec) for f in faults):
        raise ConfigError(f"faults must be a tuple of FaultSpec, got {faults!r}")
    names = [f.name for f in faults]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(f"fault(s) given more than once: {', '.join(dup)}")
    return faults


@dataclass
class FaultStats:
    """Counters of what the faults did since reset (mutable; `SimRobot.faults.stats`)."""

    frames_dropped: int = 0  # [frames]
    frames: int = 0  # [frames] rendered frames the camera faults saw
    slip_bursts: int = 0  # [-] bursts started
    dead_band_steps: int = 0  # [physics steps] a wheel target was zeroed by the dead band
    saturated_steps: int = 0  # [physics steps] a wheel target was clipped by the saturation fault
    obstacles_spawned: int = 0  # [-]
    jittered_steps: int = 0  # [control steps] whose executed duration differed from the planned one
    extra_time_s: float = 0.0  # [s] executed minus planned control time (timing jitter)
    wheel_seized: bool = False


@dataclass
class _Burst:
    wheel: int = 0
    until: float = -1.0  # [s] sim time the current burst ends


class FaultInjector:
    """Applies a set of faults to the plant; SimRobot calls one hook per stage (see sim_robot.py).

    Hooks: `step_duration` (timing jitter), `motor` (latency, dead band, saturation, weak/stuck wheel: per
    physics step), `encoders` (odometry drift, slip bursts: per physics step), `camera` (frame drops, depth
    and RGB faults: per new frame), `obstacle_due` (late obstacle: per control step).
    """

    def __init__(self, faults: tuple[FaultSpec, ...], spec: RobotSpec, control_dt: float, physics_hz: int):
        self.faults = validate_faults(faults)
        self.levels: dict[str, float] = {f.name: float(f.level) for f in faults}
        self.r = float(spec.wheel_radius)
        self.track = float(spec.track_width)
        self.wheel_speed_max = float(spec.wheel_speed_max)
        self.physics_hz = int(physics_hz)
        self.control_dt = float(control_dt)
        self.delay_steps = round(self.levels.get("latency", 0.0) * control_dt * physics_hz)
        self.stats = FaultStats()
        self._rng = np.random.default_rng(0)
        self._queue: deque[tuple[float, float]] = deque()
        self._drift_sign = 1.0
        self._offset = [0.0, 0.0]  # [rad] encoder offsets (left, right) accumulated by odometry faults
        self._last_true: tuple[float, float] | None = None
        self._burst = _Burst()
        self._good: tuple[np.ndarray, np.ndarray] | None = None
        self._control_steps = 0
        self._spawned = False

    @property
    def active(self) -> bool:
        return bool(self.faults)

    def has(self, name: str) -> bool:
        return name in self.levels

    def reset(self, seed: int, wheel_angles: tuple[float, float] | None = None) -> None:
        """New episode: reseed, clear queues and offsets (the late obstacle is re-armed); `wheel_angles`
        [rad] are the true encoder angles at reset (the odometry faults count from there)."""
        self._rng = np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, 0xFA17]))
        self.stats = FaultStats()
        self._queue = deque([(0.0, 0.0)] * self.delay_steps)
        self._drift_sign = 1.0 if self._rng.random() < 0.5 else -1.0
        self._offset = [0.0, 0.0]
        self._last_true = None if wheel_angles is None else (float(wheel_angles[0]), float(wheel_angles[1]))
        self._burst = _Burst()
        self._good = None
        self._control_steps = 0
        self._spawned = False

    # ---------------------------------------------------------------- timing
    def step_duration(self, duration: float) -> float:
        """[s] executed duration of a control step planned to last `duration` (timing jitter)."""
        self._control_steps += 1
        sigma = self.levels.get("timing_jitter", 0.0)
        if sigma <= 0.0:
            return duration
        factor = float(np.clip(1.0 + sigma * self._rng.standard_normal(), 0.5, 2.0))
        self.stats.jittered_steps += 1
        self.stats.extra_time_s += duration * (factor - 1.0)
        return duration * factor

    # ---------------------------------------------------------------- actuation
    def motor(self, w_left: float, w_right: float) -> tuple[float, float, float, float]:
        """Wheel targets the limiter sent for this physics step [rad/s] -> what the motors do:
        (w_left, w_right [rad/s], effort scale left, effort scale right [-])."""
        if self.delay_steps > 0:
            self._queue.append((w_left, w_right))
            w_left, w_right = self._queue.popleft()
        lv = self.levels
        if "dead_band" in lv:
            thr = lv["dead_band"]
            if 0.0 < abs(w_left) * self.r < thr or 0.0 < abs(w_right) * self.r < thr:
                self.stats.dead_band_steps += 1
            w_left = 0.0 if abs(w_left) * self.r < thr else w_left
            w_right = 0.0 if abs(w_right) * self.r < thr else w_right
        if "wheel_saturation" in lv:
            cap = lv["wheel_saturation"] * self.wheel_speed_max
            if abs(w_left) > cap or abs(w_right) > cap:
                self.stats.saturated_steps += 1
            w_left = float(np.clip(w_left, -cap, cap))
            w_right = float(np.clip(w_right, -cap, cap))
        eff_l = 1.0
        if "weak_wheel" in lv:
            w_left *= lv["weak_wheel"]
            eff_l = lv["weak_wheel"]
        if "stuck_wheel" in lv and self._control_steps > lv["stuck_wheel"]:
            self.stats.wheel_seized = True
            w_left, eff_l = 0.0, 1.0
        return w_left, w_right, eff_l, 1.0

    # ---------------------------------------------------------------- odometry
    def encoders(self, angle_left: float, angle_right: float, now: float) -> tuple[float, float]:
        """True wheel angles [rad] -> what the encoders report (odometry drift, slip bursts)."""
        lv = self.levels
        if "odom_drift" not in lv and "slip_burst" not in lv:
            return angle_left, angle_right
        if self._last_true is None:
            self._last_true = (angle_left, angle_right)
        dl = angle_left - self._last_true[0]
        dr = angle_right - self._last_true[1]
        self._last_true = (angle_left, angle_right)
        travel = 0.5 * (abs(dl) + abs(dr)) * self.r  # [m]
        if "odom_drift" in lv and travel > 0.0:
            dth = self._drift_sign * lv["odom_drift"] * travel  # [rad] extra heading change
            dphi = dth * self.track / (2.0 * self.r)  # [rad] differential wheel angle giving dth
            self._offset[0] -= 0.5 * dphi
            self._offset[1] += 0.5 * dphi
        if "slip_burst" in lv:
            if now >= self._burst.until and travel > 0.0:
                if self._rng.random() < 1.0 - math.exp(-lv["slip_burst"] * travel):
                    self._burst = _Burst(int(self._rng.integers(2)), now + SLIP_BURST_S)
                    self.stats.slip_bursts += 1
            if now < self._burst.until:
                self._offset[self._burst.wheel] += SLIP_BURST_EXTRA * (dl, dr)[self._burst.wheel]
        return angle_left + self._offset[0], angle_right + self._offset[1]

    # ---------------------------------------------------------------- camera
    def camera(self, rgb: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        """A freshly rendered frame -> (rgb uint8, depth float32 [m], frame_ok) as the sensor delivers it."""
        lv = self.levels
        self.stats.frames += 1
        if "frame_drop" in lv and self._good is not None and self._rng.random() < lv["frame_drop"]:
            self.stats.frames_dropped += 1
            return self._good[0], self._good[1], False
        if "depth_noise" in lv or "depth_holes" in lv:
            depth = depth.astype(np.float32, copy=True)
            valid = depth > 0.0
            if lv.get("depth_noise", 0.0) > 0.0:
                sigma = lv["depth_noise"] * depth.astype(np.float64) ** 2
                noisy = depth + (sigma * self._rng.standard_normal(depth.shape)).astype(np.float32)
                depth = np.where(valid, np.maximum(noisy, 0.0), 0.0).astype(np.float32)
            if lv.get("depth_holes", 0.0) > 0.0:
                depth[valid & (self._rng.random(depth.shape) < lv["depth_holes"])] = 0.0
        if "rgb_noise" in lv or "rgb_blur" in lv or "exposure" in lv:
            img = rgb.astype(np.float32)
            if lv.get("rgb_blur", 0.0) > 0.0:
                import cv2

                img = cv2.GaussianBlur(img, (0, 0), sigmaX=lv["rgb_blur"])
            if "exposure" in lv:
                img = img * (2.0 ** lv["exposure"])
            if lv.get("rgb_noise", 0.0) > 0.0:
                img = img + lv["rgb_noise"] * self._rng.standard_normal(img.shape).astype(np.float32)
            rgb = np.clip(np.rint(img), 0, 255).astype(np.uint8)
        self._good = (rgb, depth)
        return rgb, depth, True

    # ---------------------------------------------------------------- world
    def obstacle_due(self) -> bool:
        """True exactly once: when the late obstacle's step count has passed."""
        n = self.levels.get("late_obstacle")
        if n is None or self._spawned or self._control_steps < n:
            return False
        self._spawned = True
        self.stats.obstacles_spawned += 1
        return True


def fault_table_markdown() -> str:
    """The registry as a Markdown table (docs/reliability.md embeds it)."""
    lines = ["| fault | physical meaning | level scale | default | valid |", "|---|---|---|---|---|"]
    for f in FAULTS:
        lines.append(f"| `{f.name}` | {f.meaning} | {f.level_unit} | {f.default:g} | [{f.lo:g}, {f.hi:g}] |")
    return "\n".join(lines)


__all__ = [
    "FAULTS",
    "FAULT_NAMES",
    "FaultInfo",
    "FaultInjector",
    "FaultSpec",
    "FaultStats",
    "fault_info",
    "fault_table_markdown",
    "parse_fault",
    "parse_faults",
    "validate_faults",
]
