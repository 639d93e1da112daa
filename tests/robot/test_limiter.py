"""Ruckig limiter: every sample of random and adversarial command streams stays inside the limits."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from ruckig import Result, RuckigError

from robot_nav.errors import ConfigError
from robot_nav.robot import Action, Limiter, action_to_twist, arc_endpoint, violation_mask

finite = st.floats(-1e9, 1e9, allow_nan=False, allow_infinity=False)
wild = st.one_of(
    finite,
    st.floats(-0.2, 0.2),
    st.sampled_from([0.0, -0.0, 1e-300, -1e-300, 1e300, -1e300, float("nan"), float("inf"), float("-inf")]),
)
kappas = st.one_of(
    st.floats(0.1, 3.0),
    st.sampled_from([1e-12, 1e-6, 1e-3, 1e3, 1e12, 0.0, -1.0, float("nan"), float("inf")]),
)
commands = st.lists(st.tuples(wild, wild, wild, kappas), min_size=1, max_size=40)


def _check(limiter: Limiter, profile) -> None:
    assert profile.n >= 1
    assert not violation_mask(profile, limiter.limits).any()
    for arr in (profile.v, profile.omega, profile.wheel_left, profile.wheel_right):
        assert np.all(np.isfinite(arr))


def _run(spec, stream, sign_flip: bool = False) -> Limiter:
    limiter = Limiter(spec)
    prev_v = 0.0
    prev_a = 0.0
    for i, (dx, dy, dth, k) in enumerate(stream):
        if sign_flip and i % 2:
            dx, dy, dth = -dx, -dy, -dth
        p = limiter.step_raw(dx, dy, dth, k)
        _check(limiter, p)
        # consumer-visible consistency across steps: finite differences of the samples
        v = np.concatenate([[prev_v], p.v])
        a = np.concatenate([[prev_a], p.accel])
        assert np.all(np.abs(np.diff(v)) <= limiter.limits.a_max * p.dt * (1 + 1e-6) + 1e-12)
        assert np.all(np.abs(np.diff(a)) <= limiter.limits.j_max * p.dt * (1 + 1e-6) + 1e-9)
        prev_v, prev_a = float(p.v[-1]), float(p.accel[-1])
    assert limiter.stats.violations == 0
    return limiter


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(commands, st.booleans())
def test_random_and_adversarial_streams(spec, stream, flip):
    _run(spec, stream, sign_flip=flip)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(commands)
def test_streams_turtlebot(waffle_spec, stream):
    _run(waffle_spec, stream, sign_flip=True)


def test_bang_bang_sign_flips(spec):
    """Full-speed reversals every step, the classic overshoot provocation."""
    big = spec.v_max * 0.1
    stream = [(big if i % 2 else -big, 0.0, spec.omega_max * 0.1 * (-1) ** (i // 3), 1.0) for i in range(200)]
    limiter = _run(spec, stream)
    assert limiter.stats.steps == 200


def test_invalid_maps_to_counted_stop(spec):
    limiter = Limiter(spec)
    for _ in range(30):
        limiter.step(Action(spec.v_max * 0.1, 0.0, 0.0))
    v_before = limiter.velocity[0]
    assert v_before == pytest.approx(spec.v_max, rel=1e-3)
    p = limiter.step_raw(float("nan"), 0.0, 0.0)
    assert p.stop and limiter.stats.invalid_inputs == 1
    assert p.v[-1] < v_before and p.commanded_v == 0.0
    p = limiter.step_raw(0.1, 0.0, 0.0, kappa=float("inf"))
    assert p.stop and limiter.stats.invalid_inputs == 2


def test_reaches_target_and_stops(spec):
    limiter = Limiter(spec)
    for _ in range(30):
        p = limiter.step(Action(0.03, 0.0, 0.0))
    assert p.v[-1] == pytest.approx(0.3, abs=1e-9)
    stop = limiter.stop_profile()
    assert stop.v[-1] == pytest.approx(0.0, abs=1e-9) and stop.omega[-1] == pytest.approx(0.0, abs=1e-9)
    assert not violation_mask(stop, limiter.limits).any()
    # time to stop is the jerk-limited minimum: v / a + a / j for a trapezoidal-acceleration profile
    a, j = spec.a_max, spec.j_max
    t_min = 0.3 / a + a / j if 0.3 >= a * a / j else 2 * math.sqrt(0.3 / j)
    assert stop.duration == pytest.approx(t_min, abs=0.011)


@pytest.mark.parametrize("kappa", [0.5, 1.0, 2.0])
def test_steady_state_matches_action(spec, kappa):
    """A repeated feasible action is executed exactly once the transient has passed (any kappa)."""
    T = kappa * 0.1
    action = Action(0.4 * spec.v_max * T, 0.0, 0.3 * spec.omega_max * T, kappa)
    limiter = Limiter(spec)
    for _ in range(60):
        p = limiter.step(action)
    v, w = action_to_twist(action, spec, 0.1)
    assert p.v[-1] == pytest.approx(v, abs=1e-9) and p.omega[-1] == pytest.approx(w, abs=1e-9)
    assert p.commanded_v == pytest.approx(v)
    x, _y, th = arc_endpoint(v, w, T)
    assert th == pytest.approx(action.dtheta, abs=0.01) and x == pytest.approx(action.dx, abs=0.005)


def test_curvature_kept_when_clamped(spec):
    limiter = Limiter(spec)
    v, w = limiter.clamp_twist(10.0, 10.0)
    assert w / v == pytest.approx(1.0)
    wl, wr = (
        (v - w * spec.track_width / 2) / spec.wheel_radius,
        (v + w * spec.track_width / 2) / spec.wheel_radius,
    )
    assert max(abs(wl), abs(wr)) == pytest.approx(spec.wheel_speed_max)


def test_samples_cover_kappa(spec):
    limiter = Limiter(spec)
    for kappa in (0.05, 1.0, 2.5, 0.01):
        p = limiter.step(Action(0.01, 0.0, 0.0, kappa))
        assert p.duration == pytest.approx(kappa * 0.1, rel=1e-9)
        assert p.dt <= 0.01 + 1e-12
    assert limiter.stats.kappa_clamped == 0
    p = limiter.step(Action(0.01, 0.0, 0.0, 1e9))
    assert p.duration == pytest.approx(limiter.max_step_duration) and limiter.stats.kappa_clamped == 1
    p = limiter.step(Action(0.01, 0.0, 0.0, 1e-9))
    assert p.duration == pytest.approx(limiter.min_step_duration) and limiter.stats.kappa_clamped == 2


def test_bad_limiter_config(spec):
    with pytest.raises(ConfigError):
        Limiter(spec, control_dt=0.0)
    with pytest.raises(ConfigError):
        Limiter(spec, sample_dt=1.0)
    with pytest.raises(ConfigError):
        Limiter(spec).reset(v=10.0)


def test_fallback_path_is_safe(spec):
    """If a synchronised plan fails the sample check, the unsynchronised re-plan is used and counted."""

    class Suspicious(Limiter):
        calls = 0

        def _exact_ok(self, *args):  # reject every first (Phase-synchronised) plan of a step
            Suspicious.calls += 1
            return Suspicious.calls % 2 == 0 and super()._exact_ok(*args)

    limiter = Suspicious(spec)
    for i in range(20):
        p = limiter.step(Action((-1) ** i * spec.v_max * 0.1, 0.0, spec.omega_max * 0.05))
        assert not violation_mask(p, limiter.limits).any()
    assert limiter.stats.fallbacks == 20 and limiter.stats.violations == 0


# ------------------------------------------------------------------------ a limiter that cannot fail
extreme = st.floats(1e-12, 1e12, allow_nan=False, allow_infinity=False)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(extreme, extreme, extreme, commands)
def test_any_limits_refused_or_safe(spec, w_scale, a_scale, j_scale, stream):
    """Whatever limits reach it, the limiter refuses them at construction (ConfigError) or runs any stream
    without an exception and without a violation."""
    s = replace(
        spec,
        wheel_speed_max=spec.wheel_speed_max * w_scale,
        v_max=spec.v_max * w_scale,
        omega_max=spec.omega_max * w_scale,
        a_max=spec.a_max * a_scale,
        alpha_max=spec.alpha_max * a_scale,
        j_max=spec.j_max * j_scale,
        jerk_omega_max=spec.jerk_omega_max * j_scale,
    )
    try:
        limiter = Limiter(s)
    except ConfigError as exc:
        assert "cannot honour" in str(exc)
        return
    for dx, dy, dth, k in stream:
        _check(limiter, limiter.step_raw(dx, dy, dth, k))
    _check(limiter, limiter.stop_profile())
    assert limiter.stats.violations == 0


@pytest.mark.parametrize(
    ("changes", "flag"),
    [
        ({"j_max": 1e-12, "jerk_omega_max": 1e-12}, "--j-max"),
        ({"a_max": 1e9, "alpha_max": 1e9}, "--a-max"),
        ({"wheel_speed_max": 1e9, "v_max": 1e8, "omega_max": 1e8}, "--wheel-speed-max"),
        ({"a_max": float("nan")}, "not finite"),
    ],
)
def test_unhonourable_limits_refused(spec, changes, flag):
    with pytest.raises(ConfigError, match=flag):
        Limiter(replace(spec, **changes))


class _FailingRuckig:
    """Stands in for ruckig.Ruckig: every calculate raises, or returns an error code."""

    def __init__(self, mode: str) -> None:
        self.mode = mode

    def calculate(self, inp, traj):
        if self.mode == "raise":
            raise RuckigError("[ruckig] error in step 1")
        if self.mode == "value":
            raise ValueError("-101 is not a valid Result")
        return Result.ErrorExecutionTimeCalculation


@pytest.mark.parametrize("mode", ["raise", "value", "result"])
def test_ruckig_failure_falls_back_to_braking(spec, mode):
    """Ruckig failing in every way it can: no exception escapes, every step is the safe braking profile
    (within the limits, continuous with the previous step) and the robot comes to rest."""
    limiter = Limiter(spec)
    for _ in range(20):
        limiter.step(Action(spec.v_max * 0.1, 0.0, spec.omega_max * 0.03))
    v0 = limiter.velocity[0]
    assert v0 > 0.5 * spec.v_max
    limiter._otg = _FailingRuckig(mode)  # the one way to make Ruckig fail on demand
    prev_v, prev_a = limiter.velocity[0], None
    for i in range(40):
        p = limiter.step_raw((-1) ** i * 1e9, 0.0, 1e9, 1.0)
        assert p.stop and not violation_mask(p, limiter.limits).any()
        assert abs(p.v[0] - prev_v) <= limiter.limits.a_max * p.dt * (1 + 1e-6) + 1e-12
        if prev_a is not None:
            assert abs(p.accel[0] - prev_a) <= limiter.limits.j_max * p.dt * (1 + 1e-6) + 1e-9
        prev_v, prev_a = float(p.v[-1]), float(p.accel[-1])
    stop = limiter.stop_profile()
    assert not violation_mask(stop, limiter.limits).any()
    assert limiter.velocity == (pytest.approx(0.0, abs=1e-9), pytest.approx(0.0, abs=1e-9))
    assert limiter.stats.braking_fallbacks == 41 and limiter.stats.violations == 0
    assert limiter.stats.ruckig_errors >= 80


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(commands, st.integers(0, 39))
def test_braking_from_any_reached_state(spec, stream, fail_at):
    """From any state a random stream leaves, the braking fallback stays inside the limits."""
    limiter = Limiter(spec)
    for i, (dx, dy, dth, k) in enumerate(stream):
        if i == fail_at:
            limiter._otg = _FailingRuckig("raise")
        _check(limiter, limiter.step_raw(dx, dy, dth, k))
    assert limiter.stats.violations == 0
