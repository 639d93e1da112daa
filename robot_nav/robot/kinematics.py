"""Differential-drive kinematics and how an action (dx, dy, dtheta) becomes one body twist (v, omega).

    python -c "from robot_nav.robot import *; print(wheel_speeds(0.3, 1.0, load_robot_spec()))"

Wheel speeds are forward angular speeds [rad/s] (positive rolls the robot forward); the URDF axis sign is
applied only where joints are driven (`pybullet_setup.set_wheel_speeds`).

How a nonzero dy is executed (a diff-drive base cannot move sideways)
-----------------------------------------------------------------------
Over one step of T = kappa * control_dt the base executes ONE constant twist (v, omega): a circular arc
tangent to the current heading, of length s = v T and heading change phi = omega T, ending at

    p(s, phi) = s * (sin(phi) / phi, (1 - cos(phi)) / phi)        (-> (s, 0) as phi -> 0).

An action asks for three numbers (dx, dy, dtheta) but an arc has two, so `action_to_twist` picks the arc
that minimises the pose error

    J(s, phi) = |p(s, phi) - (dx, dy)|^2 + (l * (phi - dtheta))^2,     l = heading_weight [m/rad]
                                                                          (default: track_width / 2),

i.e. a heading error of 1 rad costs as much as a position error of l metres. For a fixed phi the best s is
linear least squares (s* = d.u / u.u with u = p(1, phi)); phi is found by a grid search over [-pi, pi]
refined by golden-section search. Consequences (tested in tests/robot/test_kinematics.py):

- consistent actions, i.e. those on an arc (dtheta = 2 atan2(dy, dx), like pure pursuit produces), pure
  forward and pure rotation actions are executed exactly (J = 0);
- "forward and turn" (dx, 0, dtheta) cannot be exact (any turning arc drifts sideways by ~dx dtheta / 2);
  the optimum splits the residual between a few mm of position and a few mrad of heading;
- an action behind the robot is driven in reverse (s < 0);
- a purely sideways request (0, dy, 0) cannot be met in one step: every arc towards (0, dy) costs more
  heading error than it saves, so the least-J arc is to stay put (the planner has to turn first). Mixed
  requests (dx, dy, dtheta) get the compromise arc; the residual is the price of the non-holonomic base and
  is reported by `robot-nav limits` as `tracking_error`.
"""

from __future__ import annotations

import math

import numpy as np

from robot_nav.robot.spec import RobotSpec
from robot_nav.robot.types import Action, Pose2D

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
_GRID = np.linspace(-math.pi, math.pi, 48)  # [rad] coarse search grid of the arc's heading change (no 0)
_GRID_UX = np.sin(_GRID) / _GRID  # p(1, phi) on the grid
_GRID_UY = (1.0 - np.cos(_GRID)) / _GRID
_GRID_UU = _GRID_UX**2 + _GRID_UY**2
_MAX_REQUEST = 1e6  # [m] longer requested displacements are shortened (same direction) before the search


def wheel_speeds(v: float, omega: float, spec: RobotSpec) -> tuple[float, float]:
    """(left, right) forward wheel speeds [rad/s] for a body twist (v [m/s], omega [rad/s])."""
    half = 0.5 * spec.track_width * omega
    return (v - half) / spec.wheel_radius, (v + half) / spec.wheel_radius


def body_twist(w_left: float, w_right: float, spec: RobotSpec) -> tuple[float, float]:
    """Body twist (v [m/s], omega [rad/s]) from forward wheel speeds [rad/s]."""
    r = spec.wheel_radius
    return 0.5 * r * (w_left + w_right), r * (w_right - w_left) / spec.track_width


def _arc_unit(phi: float) -> tuple[float, float]:
    """p(1, phi): endpoint of a unit-length arc with heading change phi (stable near phi = 0)."""
    if abs(phi) < 1e-6:
        return 1.0 - phi * phi / 6.0, 0.5 * phi
    return math.sin(phi) / phi, (1.0 - math.cos(phi)) / phi


def arc_endpoint(v: float, omega: float, duration: float) -> tuple[float, float, float]:
    """(dx, dy, dtheta) reached by holding (v, omega) for `duration` seconds from the origin."""
    phi = omega * duration
    ux, uy = _arc_unit(phi)
    s = v * duration
    return s * ux, s * uy, phi


def _best_s(dx: float, dy: float, phi: float) -> float:
    ux, uy = _arc_unit(phi)
    return (dx * ux + dy * uy) / (ux * ux + uy * uy)


def _cost(dx: float, dy: float, dtheta: float, phi: float, ell: float) -> float:
    s = _best_s(dx, dy, phi)
    ux, uy = _arc_unit(phi)
    ex, ey = s * ux - dx, s * uy - dy
    eh = ell * (phi - dtheta)
    return ex * ex + ey * ey + eh * eh


def displacement_to_arc(dx: float, dy: float, dtheta: float, heading_weight: float) -> tuple[float, float]:
    """The arc (s [m], phi [rad]) minimising J (module docstring) for a requested (dx, dy, dtheta)."""
    for name, value in (("dx", dx), ("dy", dy), ("dtheta", dtheta), ("heading_weight", heading_weight)):
        if not math.isfinite(value):
            raise ValueError(f"{name} must be finite, got {value!r}")
    ell = heading_weight
    dist = math.hypot(dx, dy)
    if dist > _MAX_REQUEST:  # keeps the squares below overflow; the limiter clamps the speed anyway
        dx, dy = dx * (_MAX_REQUEST / dist), dy * (_MAX_REQUEST / dist)
    dtheta = max(-math.pi, min(math.pi, dtheta))
    # exact solutions first: on-arc requests and pure rotations
    if abs(dx) < 1e-12 and abs(dy) < 1e-12:
        return 0.0, max(-math.pi, min(math.pi, dtheta))
    phi_arc = 2.0 * math.atan2(dy, dx)
    phi_arc = math.atan2(math.sin(phi_arc), math.cos(phi_arc))
    candidates = [phi_arc, max(-math.pi, min(math.pi, dtheta)), 0.0]
    grid = _GRID
    ux, uy, uu = _GRID_UX, _GRID_UY, _GRID_UU
    s_best = (dx * ux + dy * uy) / uu
    costs = (s_best * ux - dx) ** 2 + (s_best * uy - dy) ** 2 + (ell * (grid - dtheta)) ** 2
    k = int(np.argmin(costs))
    lo, hi = float(grid[max(k - 1, 0)]), float(grid[min(k + 1, len(grid) - 1)])
    a, b = lo, hi
    c, d = b - _GOLDEN * (b - a), a + _GOLDEN * (b - a)
    fc, fd = _cost(dx, dy, dtheta, c, ell), _cost(dx, dy, dtheta, d, ell)
    for _ in range(32):  # bracket 0.26 rad * 0.618^32 < 1e-7 rad
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - _GOLDEN * (b - a)
            fc = _cost(dx, dy, dtheta, c, ell)
        else:
            a, c, fc = c, d, fd
            d = a + _GOLDEN * (b - a)
            fd = _cost(dx, dy, dtheta, d, ell)
    candidates.append(0.5 * (a + b))
    phi = min(candidates, key=lambda g: _cost(dx, dy, dtheta, g, ell))
    return _best_s(dx, dy, phi), phi


def action_to_twist(
    action: Action, spec: RobotSpec, control_dt: float, heading_weight: float | None = None
) -> tuple[float, float]:
    """The constant twist (v [m/s], omega [rad/s]) whose arc over kappa * control_dt best executes `action`.

    Not limited: the `Limiter` clamps it into the robot's limits. STOP actions map to (0, 0).
    `heading_weight` [m/rad] trades heading against position error (default spec.track_width / 2).
    """
    if not (math.isfinite(control_dt) and control_dt > 0):
        raise ValueError(f"control_dt must be finite and > 0, got {control_dt!r}")
    if action.stop:
        return 0.0, 0.0
    ell = spec.track_width / 2.0 if heading_weight is None else float(heading_weight)
    if not (math.isfinite(ell) and ell > 0):
        raise ValueError(f"heading_weight must be finite and > 0, got {heading_weight!r}")
    duration = float(action.kappa) * control_dt
    s, phi = displacement_to_arc(float(action.dx), float(action.dy), float(action.dtheta), ell)
    return s / duration, phi / duration


def pose_error(
    target: tuple[float, float, float], reached: tuple[float, float, float]
) -> tuple[float, float]:
    """(position error [m], |heading error| [rad]) between two (dx, dy, dtheta) displacements."""
    dpos = math.hypot(reached[0] - target[0], reached[1] - target[1])
    dh = reached[2] - target[2]
    return dpos, abs(math.atan2(math.sin(dh), math.cos(dh)))


def relative_poses(poses: np.ndarray, ego: Pose2D) -> np.ndarray:
    """(..., 3) odom (x, y, yaw) -> the same poses in the egocentric frame of `ego` (odom pose)."""
    p = np.asarray(poses, dtype=np.float64)
    c, s = math.cos(ego.yaw), math.sin(ego.yaw)
    dx, dy = p[..., 0] - ego.x, p[..., 1] - ego.y
    yaw = np.arctan2(np.sin(p[..., 2] - ego.yaw), np.cos(p[..., 2] - ego.yaw))
    return np.stack([c * dx + s * dy, -s * dx + c * dy, yaw], axis=-1)
