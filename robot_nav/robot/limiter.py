"""Jerk-limited (v, omega) profiles with Ruckig that provably stay inside the robot's limits.

    python benchmarks/latency/limiter_cost.py                 # microseconds per step
    robot-nav limits --json limits.json               # random + adversarial sweep, 0 violations expected

Design (docs/robot.md has the argument in full):

1. `action_to_twist` turns the action into a target twist; the target is scaled (uniformly, so the arc's
   curvature is kept) into the wheel-speed box |w_l|, |w_r| <= W_eff, where
   W_eff = min(wheel_speed_max, v_max / r, omega_max * track / (2 r)). That box implies |v| <= v_max,
   |omega| <= omega_max and the wheel-speed diamond |v|/r + |omega| track / (2 r) <= wheel_speed_max.
2. Ruckig (velocity interface, 2 DoF = the two wheel speeds) plans from the current state (w, dw/dt) to the
   target with zero acceleration, wheel acceleration <= A_w = min(a_max / r, alpha_max track / (2 r)) and
   wheel jerk <= J_w = min(j_max / r, jerk_omega_max track / (2 r)); those per-wheel bounds imply the body
   bounds |a| <= a_max, |alpha| <= alpha_max, |jerk| <= j_max, |d alpha/dt| <= jerk_omega_max.
   `Synchronization.Phase` makes both wheels arrive together, i.e. a straight segment in (v, omega).
3. Velocity safety: Ruckig does not bound velocity in this interface, but a time-optimal 1-DoF profile
   from (w0, a0) to a target w_t never leaves [min(w0, w_t), max(w_t, w_b)] with w_b = w0 + a0|a0| / (2 J_w)
   (the "braking velocity"), and every state along it has its braking velocity between w_b and w_t. Since
   every target is inside the box, the braking velocity stays inside the box by induction, hence so does
   every velocity. Phase/time synchronisation stretches profiles and loses this argument, so every sample
   is verified; on any violation the step is re-planned with `Synchronization.No` (per-wheel time-optimal,
   covered by the argument) and counted in `LimiterStats.fallbacks`.
4. Output samples are what a consumer sees: v, omega, accel, alpha at t = dt, 2 dt, ..., N dt
   (N dt = kappa control_dt, dt <= sample_dt) are the planned profile's exact values; jerk[k] =
   (accel[k] - accel[k-1]) / dt is the mean jerk over the sample period (|.| <= j_max since the
   acceleration is j_max-Lipschitz), with accel[-1] the state carried over from the previous step. The
   finite differences (v[k] - v[k-1]) / dt are means of the acceleration and are checked against a_max
   too. Every sample of every step is checked.
5. Invalid input never passes: `Action` rejects NaN/inf at construction; `step_raw` maps any invalid
   number to STOP (a jerk-limited deceleration) and counts it in `LimiterStats.invalid_inputs`.
6. Nothing escapes: limits the limiter cannot honour (not finite, or so small that a full reversal would
   outlast `MAX_PROFILE_DURATION`, or so far apart that Ruckig's arithmetic breaks) are refused at
   construction with a `ConfigError` naming the flag. If Ruckig still fails at run time (an error result, a
   `RuckigError`, an unknown result code) or neither plan passes the sample check, the step falls back to
   the safe braking profile: each wheel decelerates to standstill on its own closed-form time-optimal
   jerk-limited profile (no Ruckig involved), counted in `LimiterStats.braking_fallbacks`. An accepted state
   always has its braking velocity inside the wheel-speed box (checked with every plan), so that braking
   profile never leaves the limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from ruckig import ControlInterface, InputParameter, Result, Ruckig, Synchronization, Trajectory

from robot_nav.errors import ConfigError
from robot_nav.robot.kinematics import action_to_twist
from robot_nav.robot.spec import MAX_PROFILE_DURATION, MIN_TIME_SCALE, RobotSpec, wheel_limits_problem
from robot_nav.robot.types import Action, InvalidActionError, VelocityProfile

__all__ = [
    "MAX_PROFILE_DURATION",
    "MIN_TIME_SCALE",
    "Limiter",
    "LimiterLimits",
    "LimiterStats",
    "violation_mask",
    "wheel_limits_problem",
]

_REL_TOL = 1e-6  # relative tolerance of the sample checks (floating point of Ruckig's polynomials)


@dataclass(frozen=True)
class LimiterLimits:
    """The limits every output sample is checked against (body and wheel space)."""

    v_max: float  # [m/s]
    omega_max: float  # [rad/s]
    a_max: float  # [m/s^2]
    alpha_max: float  # [rad/s^2]
    j_max: float  # [m/s^3]
    jerk_omega_max: float  # [rad/s^3]
    wheel_speed_max: float  # [rad/s]

    @classmethod
    def from_spec(cls, spec: RobotSpec) -> LimiterLimits:
        return cls(
            spec.v_max,
            spec.omega_max,
            spec.a_max,
            spec.alpha_max,
            spec.j_max,
            spec.jerk_omega_max,
            spec.wheel_speed_max,
        )


@dataclass
class LimiterStats:
    """Counters since construction (mutable; read through `Limiter.stats`)."""

    steps: int = 0
    samples: int = 0
    fallbacks: int = 0  # steps re-planned with per-wheel (unsynchronised) profiles after a failed check
    invalid_inputs: int = 0  # step_raw inputs that were not finite / kappa <= 0, mapped to STOP
    kappa_clamped: int = 0  # steps outside [min_step_duration, max_step_duration], clamped into it
    ruckig_errors: int = 0  # Ruckig calculation results other than Working/Finished, or exceptions
    braking_fallbacks: int = 0  # steps replaced by the closed-form braking profile (Ruckig failed)
    violations: int = 0  # samples that still broke a limit after the fallback (should stay 0)


@dataclass(frozen=True)
class _State:
    wl: float = 0.0  # [rad/s] forward wheel speeds
    wr: float = 0.0
    al: float = 0.0  # [rad/s^2] wheel accelerations (exact, from the trajectory)
    ar: float = 0.0
    v: float = 0.0  # [m/s] last output sample
    omega: float = 0.0


class Limiter:
    """Stateful Ruckig limiter: `step(action)` -> the jerk-limited profile actually to be sent.

    control_dt [s] is the length of kappa = 1; sample_dt [s] the output sample period (default 0.01 s);
    max_step_duration [s] caps kappa * control_dt (huge kappa would otherwise mean hours of samples);
    min_step_duration [s] floors it (below ~1 ms no physics step can execute it and the finite-difference
    jerk of a 1e-13 s sample is floating-point noise). Both clamps are counted in `stats.kappa_clamped`.
    """

    def __init__(
        self,
        spec: RobotSpec,
        control_dt: float = 0.1,
        sample_dt: float | None = None,
        max_step_duration: float = 10.0,
        heading_weight: float | None = None,
        min_step_duration: float = 1e-3,
    ) -> None:
        sample_dt = 0.01 if sample_dt is None else sample_dt
        checks = (
            ("control_dt", control_dt),
            ("sample_dt", sample_dt),
            ("max_step_duration", max_step_duration),
            ("min_step_duration", min_step_duration),
        )
        for name, value in checks:
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"Limiter {name} must be finite and > 0, got {value!r}")
        if sample_dt > control_dt:
            raise ConfigError(f"Limiter sample_dt ({sample_dt}) must not exceed control_dt ({control_dt})")
        self.spec = spec
        self.control_dt = float(control_dt)
        self.sample_dt = float(sample_dt)
        self.max_step_duration = float(max_step_duration)
        self.min_step_duration = float(min(min_step_duration, sample_dt))
        self.heading_weight = heading_weight
        self.limits = LimiterLimits.from_spec(spec)
        r, b = spec.wheel_radius, spec.track_width
        self._r, self._b = r, b
        self.wheel_speed_eff = min(
            spec.wheel_speed_max, spec.v_max / r, spec.omega_max * b / (2.0 * r)
        )  # [rad/s]
        self.wheel_accel_max = min(spec.a_max / r, spec.alpha_max * b / (2.0 * r))  # [rad/s^2]
        self.wheel_jerk_max = min(spec.j_max / r, spec.jerk_omega_max * b / (2.0 * r))  # [rad/s^3]
        problem = wheel_limits_problem(self.wheel_speed_eff, self.wheel_accel_max, self.wheel_jerk_max)
        if problem is not None:
            raise ConfigError(f"{spec.name}: the limiter cannot honour these limits: {problem}")
        self._otg = Ruckig(2)
        self._inp = InputParameter(2)
        self._inp.control_interface = ControlInterface.Velocity
        self._inp.current_position = [0.0, 0.0]
        self._inp.target_acceleration = [0.0, 0.0]
        self._inp.max_velocity = [self.wheel_speed_eff, self.wheel_speed_eff]  # unused by the interface
        self._inp.max_acceleration = [self.wheel_accel_max, self.wheel_accel_max]
        self._inp.max_jerk = [self.wheel_jerk_max, self.wheel_jerk_max]
        self._traj = Trajectory(2)
        self.stats = LimiterStats()
        self._state = _State()

    # ------------------------------------------------------------------ state
    def reset(self, v: float = 0.0, omega: float = 0.0) -> None:
        """Start from a steady twist (zero acceleration); it must be within the limits."""
        for name, value in (("v", v), ("omega", omega)):
            if not math.isfinite(value):
                raise ConfigError(f"Limiter.reset {name} must be finite, got {value!r}")
        wl, wr = self._wheels(v, omega)
        if max(abs(wl), abs(wr)) > self.wheel_speed_eff * (1 + _REL_TOL):
            raise ConfigError(f"Limiter.reset({v}, {omega}) is outside the wheel-speed limits")
        v, omega = self._body(wl, wr)
        self._state = _State(wl, wr, 0.0, 0.0, v, omega)

    @property
    def velocity(self) -> tuple[float, float]:
        """Current (v [m/s], omega [rad/s])."""
        return self._state.v, self._state.omega

    def _wheels(self, v: float, omega: float) -> tuple[float, float]:
        half = 0.5 * self._b * omega
        return (v - half) / self._r, (v + half) / self._r

    def _body(self, wl: float, wr: float) -> tuple[float, float]:
        return 0.5 * self._r * (wl + wr), self._r * (wr - wl) / self._b

    def clamp_twist(self, v: float, omega: float) -> tuple[float, float]:
        """Scale (v, omega) uniformly (same curvature) into the feasible wheel-speed box."""
        wl, wr = self._wheels(v, omega)
        peak = max(abs(wl), abs(wr))
        if peak > self.wheel_speed_eff:
            scale = self.wheel_speed_eff / peak
            return v * scale, omega * scale
        return v, omega

    # ------------------------------------------------------------------ stepping
    def step(self, action: Action) -> VelocityProfile:
        """Limit one action into a profile covering kappa * control_dt (STOP: decelerate towards zero)."""
        duration = self._duration(float(action.kappa))
        if action.stop:
            v_cmd, w_cmd = 0.0, 0.0
        else:
            try:
                v_cmd, w_cmd = action_to_twist(action, self.spec, self.control_dt, self.heading_weight)
            except (ArithmeticError, ValueError):  # overflow of a huge action: treated as invalid
                v_cmd, w_cmd = math.nan, math.nan
        return self._plan(v_cmd, w_cmd, duration, stop=action.stop)

    def _duration(self, kappa: float) -> float:
        """kappa * control_dt clamped to [min_step_duration, max_step_duration] (clamps are counted)."""
        duration = kappa * self.control_dt
        if duration > self.max_step_duration or duration < self.min_step_duration:
            self.stats.kappa_clamped += 1
            duration = min(max(duration, self.min_step_duration), self.max_step_duration)
        return duration

    def step_raw(self, dx: float, dy: float, dtheta: float, kappa: float = 1.0) -> VelocityProfile:
        """Like `step` but for untrusted numbers: anything invalid becomes a counted STOP."""
        try:
            action = Action(dx, dy, dtheta, kappa)
        except InvalidActionError:
            self.stats.invalid_inputs += 1
            k = (
                float(kappa)
                if isinstance(kappa, (int, float)) and math.isfinite(kappa) and kappa > 0
                else 1.0
            )
            return self._plan(0.0, 0.0, self._duration(k), stop=True)
        return self.step(action)

    def stop_profile(self) -> VelocityProfile:
        """Decelerate to standstill within the limits; the profile lasts until v = omega = 0 exactly."""
        self._setup(0.0, 0.0, Synchronization.Phase)
        ok = self._calculate()
        duration = self._traj.duration if ok else self._braking_duration()
        duration = max(duration, self.sample_dt) if math.isfinite(duration) else self.max_step_duration
        duration = min(duration, MAX_PROFILE_DURATION)
        n = max(1, math.ceil(duration / self.sample_dt - 1e-9))
        return self._plan(0.0, 0.0, n * self.sample_dt, stop=True)

    def _setup(self, wl_t: float, wr_t: float, sync: Synchronization) -> None:
        s = self._state
        self._inp.synchronization = sync
        self._inp.current_velocity = [s.wl, s.wr]
        self._inp.current_acceleration = [s.al, s.ar]
        self._inp.target_velocity = [wl_t, wr_t]

    def _plan(self, v_cmd: float, w_cmd: float, duration: float, stop: bool) -> VelocityProfile:
        if not (math.isfinite(v_cmd) and math.isfinite(w_cmd)):  # never pass a non-finite target on
            self.stats.invalid_inputs += 1
            v_cmd, w_cmd, stop = 0.0, 0.0, True
        v_t, w_t = self.clamp_twist(v_cmd, w_cmd)
        wl_t, wr_t = self._wheels(v_t, w_t)
        cap = self.wheel_speed_eff
        wl_t, wr_t = max(-cap, min(cap, wl_t)), max(-cap, min(cap, wr_t))
        n = max(1, math.ceil(duration / self.sample_dt - 1e-9))
        dt = duration / n
        times = dt * np.arange(1, n + 1)
        profile = None
        ok = False
        for sync in (Synchronization.Phase, Synchronization.No):
            self._setup(wl_t, wr_t, sync)
            if not self._calculate():
                continue
            try:
                profile, end, ok = self._sample(times, dt, v_cmd, w_cmd, stop)
            except Exception:  # a sampling failure is a failed plan: the braking fallback below
                profile, ok = None, False
            if ok:
                break
            if sync == Synchronization.Phase:
                self.stats.fallbacks += 1
        if not ok:  # Ruckig failed or neither plan passed the checks: the closed-form braking profile
            self.stats.braking_fallbacks += 1
            profile, end = self._braking(times, dt, v_cmd, w_cmd)
            self.stats.violations += self._count_violations(profile)
        assert profile is not None
        self._state = end
        self.stats.steps += 1
        self.stats.samples += profile.n
        return profile

    def _calculate(self) -> bool:
        """Run Ruckig on the current input; False (counted) on an error result or any exception."""
        try:
            res = self._otg.calculate(self._inp, self._traj)
        except Exception:  # RuckigError, ValueError on result codes the enum lacks, ...: a failed plan
            self.stats.ruckig_errors += 1
            return False
        if res not in (Result.Working, Result.Finished) or not math.isfinite(self._traj.duration):
            self.stats.ruckig_errors += 1
            return False
        return True

    def _braking_duration(self) -> float:
        """[s] time the closed-form braking profile needs to bring both wheels to standstill."""
        s = self._state
        return max(
            _brake_time(w, a, self.wheel_accel_max, self.wheel_jerk_max)
            for w, a in ((s.wl, s.al), (s.wr, s.ar))
        )

    def _braking(
        self, times: np.ndarray, dt: float, v_cmd: float, w_cmd: float
    ) -> tuple[VelocityProfile, _State]:
        """The safe braking profile: each wheel decelerates to 0 on its own time-optimal jerk-limited
        profile."""
        s = self._state
        A, J = self.wheel_accel_max, self.wheel_jerk_max
        wl, al = _brake_samples(s.wl, s.al, A, J, times)
        wr, ar = _brake_samples(s.wr, s.ar, A, J, times)
        return self._profile(times, dt, wl, wr, al, ar, v_cmd, w_cmd, True)[:2]

    def _sample(
        self, times: np.ndarray, dt: float, v_cmd: float, w_cmd: float, stop: bool
    ) -> tuple[VelocityProfile, _State, bool]:
        n = len(times)
        wl = np.empty(n)
        wr = np.empty(n)
        al = np.empty(n)
        ar = np.empty(n)
        at = self._traj.at_time
        for k, t in enumerate(times):
            _, vel, acc = at(float(t))
            wl[k], wr[k] = vel
            al[k], ar[k] = acc
        return self._profile(times, dt, wl, wr, al, ar, v_cmd, w_cmd, stop)

    def _profile(
        self,
        times: np.ndarray,
        dt: float,
        wl: np.ndarray,
        wr: np.ndarray,
        al: np.ndarray,
        ar: np.ndarray,
        v_cmd: float,
        w_cmd: float,
        stop: bool,
    ) -> tuple[VelocityProfile, _State, bool]:
        """Body-space profile of sampled wheel states, its end state and whether every check passed."""
        r, b = self._r, self._b
        v = 0.5 * r * (wl + wr)
        omega = r * (wr - wl) / b
        accel = 0.5 * r * (al + ar)  # exact accelerations of the planned profile at the sample times
        alpha = r * (ar - al) / b
        s = self._state
        acc_prev = np.concatenate([[0.5 * r * (s.al + s.ar)], accel[:-1]])
        alp_prev = np.concatenate([[r * (s.ar - s.al) / b], alpha[:-1]])
        jerk = (accel - acc_prev) / dt  # mean jerk over each sample period: |.| <= j_max (Lipschitz)
        jerk_omega = (alpha - alp_prev) / dt
        v_prev = np.concatenate([[s.v], v[:-1]])
        fd_ok = bool(np.all(np.abs(v - v_prev) <= self.limits.a_max * dt * (1 + _REL_TOL) + 1e-12))
        w_prev = np.concatenate([[s.omega], omega[:-1]])
        fd_ok &= bool(np.all(np.abs(omega - w_prev) <= self.limits.alpha_max * dt * (1 + _REL_TOL) + 1e-12))
        profile = VelocityProfile(
            dt=dt,
            v=v,
            omega=omega,
            accel=accel,
            alpha=alpha,
            jerk=jerk,
            jerk_omega=jerk_omega,
            wheel_left=wl,
            wheel_right=wr,
            commanded_v=float(v_cmd),
            commanded_omega=float(w_cmd),
            stop=stop,
        )
        ok = fd_ok and self._count_violations(profile) == 0 and self._exact_ok(wl, wr, al, ar)
        end = _State(
            float(wl[-1]),
            float(wr[-1]),
            float(al[-1]),
            float(ar[-1]),
            float(v[-1]),
            float(omega[-1]),
        )
        return profile, end, ok

    def _exact_ok(self, wl: np.ndarray, wr: np.ndarray, al: np.ndarray, ar: np.ndarray) -> bool:
        """Exact wheel states inside the box, and the end state's braking velocity too (so that the
        closed-form braking profile from it stays inside the limits)."""
        tol = 1.0 + _REL_TOL
        cap, acap, J = (
            self.wheel_speed_eff * tol + 1e-12,
            self.wheel_accel_max * tol + 1e-12,
            self.wheel_jerk_max,
        )
        brake_l = wl[-1] + al[-1] * abs(al[-1]) / (2.0 * J)
        brake_r = wr[-1] + ar[-1] * abs(ar[-1]) / (2.0 * J)
        return bool(
            np.all(np.abs(wl) <= cap)
            and np.all(np.abs(wr) <= cap)
            and np.all(np.abs(al) <= acap)
            and np.all(np.abs(ar) <= acap)
            and abs(brake_l) <= cap
            and abs(brake_r) <= cap
        )

    def _count_violations(self, p: VelocityProfile) -> int:
        return int(np.count_nonzero(violation_mask(p, self.limits)))


def _brake_phases(w0: float, a0: float, A: float, J: float) -> tuple[float, float, float, float, float]:
    """Closed-form time-optimal jerk-limited 1-DoF profile from (w0, a0) to (0, 0).

    Returns (d, a0', ap, t1, t2) in the frame mirrored so that the profile accelerates (d = +1 or -1):
    jerk +J for t1 (a0' -> ap), hold ap for t2, jerk -J for ap / J (ap -> 0).
    """
    a0 = min(max(a0, -A), A)
    brake = w0 + a0 * abs(a0) / (2.0 * J)
    d = 1.0 if brake <= 0.0 else -1.0
    w0, a0 = d * w0, d * a0  # mirrored: the target 0 is at or above the braking velocity
    ap = math.sqrt(max(0.0, 0.5 * a0 * a0 - J * w0))
    t2 = 0.0
    if ap > A:
        ap = A
        t2 = max(0.0, (-w0 - (2.0 * A * A - a0 * a0) / (2.0 * J)) / A)
    t1 = max(0.0, (ap - a0) / J)
    return d, a0, ap, t1, t2


def _brake_time(w0: float, a0: float, A: float, J: float) -> float:
    _d, _a0, ap, t1, t2 = _brake_phases(w0, a0, A, J)
    return t1 + t2 + ap / J


def _brake_samples(
    w0: float, a0: float, A: float, J: float, times: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(velocity, acceleration) of the braking profile at `times` (held at standstill once it ends)."""
    d, a0m, ap, t1, t2 = _brake_phases(w0, a0, A, J)
    w0m = d * w0
    t3 = ap / J
    w1 = w0m + a0m * t1 + 0.5 * J * t1 * t1
    w2 = w1 + ap * t2
    t = np.asarray(times, dtype=float)
    vel = np.zeros_like(t)
    acc = np.zeros_like(t)
    p1 = t <= t1
    vel[p1] = w0m + a0m * t[p1] + 0.5 * J * t[p1] ** 2
    acc[p1] = a0m + J * t[p1]
    p2 = (t > t1) & (t <= t1 + t2)
    vel[p2] = w1 + ap * (t[p2] - t1)
    acc[p2] = ap
    p3 = (t > t1 + t2) & (t < t1 + t2 + t3)
    u = t[p3] - t1 - t2
    vel[p3] = w2 + ap * u - 0.5 * J * u * u
    acc[p3] = ap - J * u
    # after the profile: standstill (vel, acc stay 0)
    return d * vel, d * acc


def violation_mask(p: VelocityProfile, limits: LimiterLimits, rel_tol: float = _REL_TOL) -> np.ndarray:
    """Per-sample boolean: does any quantity of `p` exceed `limits` (relative tolerance `rel_tol`)?"""
    tol = 1.0 + rel_tol
    eps = 1e-9
    bad = np.zeros(p.n, dtype=bool)
    for arr, lim in (
        (p.v, limits.v_max),
        (p.omega, limits.omega_max),
        (p.accel, limits.a_max),
        (p.alpha, limits.alpha_max),
        (p.jerk, limits.j_max),
        (p.jerk_omega, limits.jerk_omega_max),
        (p.wheel_left, limits.wheel_speed_max),
        (p.wheel_right, limits.wheel_speed_max),
    ):
        bad |= ~np.isfinite(arr) | (np.abs(arr) > lim * tol + eps)
    return bad
