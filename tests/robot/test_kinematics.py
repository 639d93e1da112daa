"""Diff-drive kinematics and the documented execution of (dx, dy, dtheta) as one arc."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robot_nav.robot import Action, action_to_twist, arc_endpoint, body_twist, wheel_speeds
from robot_nav.robot.kinematics import pose_error

DT = 0.1


def test_wheel_roundtrip(spec):
    wl, wr = wheel_speeds(0.3, 1.2, spec)
    assert wr > wl
    v, w = body_twist(wl, wr, spec)
    assert (v, w) == pytest.approx((0.3, 1.2))


@pytest.mark.parametrize(
    "dx,dy,dth",
    [
        (0.05, 0.0, 0.0),
        (0.0, 0.0, 0.25),
        (0.05, 0.0, 0.2),
        (-0.04, 0.0, 0.0),
        (0.05, 0.01, 2 * math.atan2(0.01, 0.05)),
    ],
)
def test_exact_cases(spec, dx, dy, dth):
    v, w = action_to_twist(Action(dx, dy, dth), spec, DT)
    reached = arc_endpoint(v, w, DT)
    if dy == 0.0 and dth != 0.0 and dx != 0.0:  # forward + turn: a small compromise
        pos, head = pose_error((dx, dy, dth), reached)
        assert head < 0.01 and pos < 0.01
    else:
        pos, head = pose_error((dx, dy, dth), reached)
        assert pos < 1e-6 and head < 1e-6


def test_behind_is_reverse(spec):
    v, _ = action_to_twist(Action(-0.05, 0.005, 2 * math.atan2(0.005, -0.05) - 2 * math.pi), spec, DT)
    assert v < 0


def test_sideways_is_not_faked(spec):
    """A purely sideways request cannot be met by one arc; the least-J arc does not move away from it."""
    v, w = action_to_twist(Action(0.0, 0.03, 0.0), spec, DT)
    x, y, _th = arc_endpoint(v, w, DT)
    assert y >= 0 and math.hypot(x, y - 0.03) <= 0.03 + 1e-12
    # with a larger target offset the arc does move towards it (turning left)
    v, w = action_to_twist(Action(0.02, 0.04, 0.0, 2.0), spec, DT)
    x, y, _th = arc_endpoint(v, w, 2 * DT)
    assert y > 0 and w > 0


def test_stop(spec):
    assert action_to_twist(Action.make_stop(), spec, DT) == (0.0, 0.0)


@settings(max_examples=200, deadline=None)
@given(
    st.floats(-1, 1),
    st.floats(-1, 1),
    st.floats(-1, 1),
    st.floats(0.1, 3.0),
)
def test_arc_never_worse_than_standing_still(spec, fx, fy, fth, kappa):
    """The chosen arc's pose cost J is <= the cost of doing nothing, and <= the position-exact arc's."""
    T = kappa * DT
    r = spec.v_max * T
    dx, dy, dth = fx * r / math.sqrt(2), fy * r / math.sqrt(2), fth * spec.omega_max * T
    v, w = (
        action_to_twist(Action(dx, dy, dth), spec, DT / 1.0 * 1.0, None)
        if kappa == 1.0
        else action_to_twist(Action(dx, dy, dth, kappa), spec, DT)
    )
    ell = spec.track_width / 2

    def cost(reached):
        pos, head = pose_error((dx, dy, dth), reached)
        return pos**2 + (ell * head) ** 2

    chosen = cost(arc_endpoint(v, w, T))
    assert chosen <= cost((0.0, 0.0, 0.0)) + 1e-12
    phi = math.atan2(math.sin(2 * math.atan2(dy, dx)), math.cos(2 * math.atan2(dy, dx)))
    c = math.hypot(dx, dy)
    s = c * (phi / 2) / math.sin(phi / 2) if abs(phi) > 1e-9 else dx
    s = math.copysign(abs(s), dx) if abs(dx) > 1e-12 else s
    assert chosen <= cost(arc_endpoint(s / T, phi / T, T)) + 1e-9
