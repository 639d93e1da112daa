"""Loading a `RobotSpec` into PyBullet so that it drives without skidding, and measuring that it does.

    python -m robot_nav.robot.pybullet_setup            # skid/tracking measurement of our robot (JSON)
    python -m robot_nav.robot.pybullet_setup \
        --robot ../shared/robots/turtlebot3_description/urdf/turtlebot3_waffle_pi.urdf

What the simulator must do (the SIM engineer calls these, nothing else):

1. `body = load_robot(client, spec, pose)`: loads `spec.sim_urdf_path` with `URDF_USE_INERTIA_FROM_FILE`
   (PyBullet otherwise recomputes every inertia from the collision shapes and ignores the URDF's), and places
   `base_link` at `pose` on the ground.
2. `wheels = apply_wheel_dynamics(client, body, spec)`: high-grip wheels, near-frictionless passive contacts
   (casters, body), all other joint motors released; returns the wheel joint indices.
3. Each physics step of a control step: `set_wheel_speeds(client, body, spec, wheels, w_left, w_right)` with
   the limiter's wheel speeds [rad/s] (forward positive; the URDF axis sign is applied here).
4. `base_link_pose(client, body, spec)` is the pose of `base_link` (PyBullet's base pose is the root link's
   centre of mass, not its frame); `reset_base_pose(client, body, spec, pose)` is its inverse.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from dataclasses import asdict, dataclass, field

import numpy as np

from robot_nav.robot.spec import RobotSpec, load_robot_spec
from robot_nav.robot.types import Pose2D


@dataclass(frozen=True)
class WheelDynamics:
    """Contact and motor settings that make a diff-drive URDF track its wheel speeds in PyBullet."""

    wheel_lateral_friction: float = (
        1.0  # [-] tyre/floor Coulomb friction (PyBullet multiplies by the floor's)
    )
    wheel_spinning_friction: float = 0.0  # [m] torsional friction of the tyre contact
    wheel_rolling_friction: float = 0.0  # [m] rolling resistance of the tyre
    wheel_friction_anchor: bool = False  # Bullet friction anchors; measured to add slip in turns
    passive_lateral_friction: float = 0.0  # [-] casters / body: ideal ball casters, slide along walls
    passive_spinning_friction: float = 0.0  # [m]
    passive_rolling_friction: float = 0.0  # [m]
    default_effort_g: float = 1.0  # [g] if the URDF has no wheel effort: torque to accelerate mass at this
    #   many g with both wheels, i.e. effort = default_effort_g * 9.81 * mass * r / 2

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if isinstance(value, bool):
                continue
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"WheelDynamics.{name} must be finite and >= 0, got {value!r}")


def import_pybullet():
    """`import pybullet` without the build banner its C extension prints on stderr at first import
    (fd 2 is pointed at /dev/null for the import only). Every robot_nav module that needs pybullet at
    import time goes through here first (robot_nav.sim's package init)."""
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, 2)
            import pybullet
        finally:
            os.dup2(saved, 2)
            os.close(devnull)
    finally:
        os.close(saved)
    return pybullet


def load_robot(client: int, spec: RobotSpec, pose: Pose2D | None = None) -> int:
    """Load `spec.sim_urdf_path` (inertia from the file) with base_link at `pose` (default origin)."""
    import pybullet as p

    body = p.loadURDF(
        str(spec.sim_urdf_path),
        basePosition=[0.0, 0.0, 0.0],
        flags=p.URDF_USE_INERTIA_FROM_FILE,
        physicsClientId=client,
    )
    reset_base_pose(client, body, spec, pose or Pose2D(0.0, 0.0, 0.0))
    return body


def _root_T_com(client: int, body: int) -> np.ndarray:
    import pybullet as p

    info = p.getDynamicsInfo(body, -1, physicsClientId=client)
    T = np.eye(4)
    T[:3, :3] = np.asarray(p.getMatrixFromQuaternion(info[4]), dtype=float).reshape(3, 3)
    T[:3, 3] = info[3]
    return T


def base_link_pose(client: int, body: int, spec: RobotSpec) -> Pose2D:
    """Planar pose of spec.base_frame in the world (PyBullet's base pose is the root's centre of mass)."""
    import pybullet as p

    pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=client)
    T_w_com = np.eye(4)
    T_w_com[:3, :3] = np.asarray(p.getMatrixFromQuaternion(orn), dtype=float).reshape(3, 3)
    T_w_com[:3, 3] = pos
    T = T_w_com @ np.linalg.inv(_root_T_com(client, body)) @ spec.T_root_base
    return Pose2D(float(T[0, 3]), float(T[1, 3]), float(math.atan2(T[1, 0], T[0, 0])))


def reset_base_pose(client: int, body: int, spec: RobotSpec, pose: Pose2D) -> None:
    """Put spec.base_frame at `pose` with the root link frame on the ground plane (z = 0), zero velocity."""
    import pybullet as p

    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    T_w_base = np.array([[c, -s, 0, pose.x], [s, c, 0, pose.y], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
    T_w_root = T_w_base @ np.linalg.inv(spec.T_root_base)
    T_w_root[2, 3] = 0.0  # the URDF root (base_footprint / our base_link) sits on the floor
    T_w_com = T_w_root @ _root_T_com(client, body)
    quat = p.getQuaternionFromEuler([0.0, 0.0, math.atan2(T_w_com[1, 0], T_w_com[0, 0])])
    p.resetBasePositionAndOrientation(body, T_w_com[:3, 3].tolist(), quat, physicsClientId=client)
    p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=client)
    for j in range(p.getNumJoints(body, physicsClientId=client)):
        p.resetJointState(body, j, 0.0, 0.0, physicsClientId=client)


def wheel_joint_indices(client: int, body: int, spec: RobotSpec) -> tuple[int, int]:
    import pybullet as p

    names = {
        p.getJointInfo(body, j, physicsClientId=client)[1].decode(): j
        for j in range(p.getNumJoints(body, physicsClientId=client))
    }
    missing = [n for n in spec.wheel_joints if n not in names]
    if missing:
        raise RuntimeError(f"PyBullet body has no joints {missing} (joints: {sorted(names)})")
    return names[spec.wheel_joints[0]], names[spec.wheel_joints[1]]


def wheel_effort(spec: RobotSpec, dynamics: WheelDynamics | None = None) -> float:
    """[N m] motor torque limit per wheel: the URDF's `<limit effort>`, else from the robot's mass."""
    dynamics = dynamics or WheelDynamics()
    if spec.wheel_effort_max is not None:
        return float(spec.wheel_effort_max)
    return float(dynamics.default_effort_g * 9.81 * max(spec.mass, 0.1) * spec.wheel_radius / 2.0)


def apply_wheel_dynamics(
    client: int, body: int, spec: RobotSpec, dynamics: WheelDynamics | None = None
) -> tuple[int, int]:
    """Set tyre/caster contact dynamics and release every joint motor; returns (left, right) joint indices.

    Wheels get high lateral friction and no spinning/rolling friction; every other link (casters, chassis)
    gets `passive_*` friction, which turns fixed caster spheres/boxes into ideal ball casters. Default
    PyBullet velocity motors (which brake every joint) are disabled; the wheels start at 0 rad/s.
    """
    import pybullet as p

    dynamics = dynamics or WheelDynamics()
    left, right = wheel_joint_indices(client, body, spec)
    n = p.getNumJoints(body, physicsClientId=client)
    p.changeDynamics(
        body,
        -1,
        lateralFriction=dynamics.passive_lateral_friction,
        spinningFriction=dynamics.passive_spinning_friction,
        rollingFriction=dynamics.passive_rolling_friction,
        physicsClientId=client,
    )
    for j in range(n):
        if j in (left, right):
            p.changeDynamics(
                body,
                j,
                lateralFriction=dynamics.wheel_lateral_friction,
                spinningFriction=dynamics.wheel_spinning_friction,
                rollingFriction=dynamics.wheel_rolling_friction,
                frictionAnchor=int(dynamics.wheel_friction_anchor),
                physicsClientId=client,
            )
        else:
            p.changeDynamics(
                body,
                j,
                lateralFriction=dynamics.passive_lateral_friction,
                spinningFriction=dynamics.passive_spinning_friction,
                rollingFriction=dynamics.passive_rolling_friction,
                physicsClientId=client,
            )
        p.setJointMotorControl2(
            body, j, p.VELOCITY_CONTROL, targetVelocity=0.0, force=0.0, physicsClientId=client
        )
    set_wheel_speeds(client, body, spec, (left, right), 0.0, 0.0, dynamics)
    return left, right


def set_wheel_speeds(
    client: int,
    body: int,
    spec: RobotSpec,
    wheels: tuple[int, int],
    w_left: float,
    w_right: float,
    dynamics: WheelDynamics | None = None,
) -> None:
    """Command forward wheel speeds [rad/s] (VELOCITY_CONTROL, torque capped at `wheel_effort`)."""
    import pybullet as p

    effort = wheel_effort(spec, dynamics)
    sl, sr = spec.wheel_axis_signs
    p.setJointMotorControlArray(
        body,
        list(wheels),
        p.VELOCITY_CONTROL,
        targetVelocities=[sl * float(w_left), sr * float(w_right)],
        forces=[effort, effort],
        physicsClientId=client,
    )


# ----------------------------------------------------------------------------------------------------------
# Measurement: does a commanded (v, omega) get achieved?
# ----------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrackingSample:
    v_cmd: float  # [m/s]
    omega_cmd: float  # [rad/s]
    v: float  # [m/s] achieved (mean over the measurement window, from base_link displacement)
    omega: float  # [rad/s] achieved
    rel_err_v: float  # [-] |v - v_cmd| / max(|v_cmd|, 0.1 v_max)
    rel_err_omega: float  # [-] |omega - omega_cmd| / max(|omega_cmd|, 0.1 omega_max)


@dataclass(frozen=True)
class TrackingReport:
    robot: str
    physics_hz: float  # [Hz]
    dynamics: WheelDynamics
    samples: tuple[TrackingSample, ...] = field(default=())

    @property
    def max_rel_err_v(self) -> float:
        return max((s.rel_err_v for s in self.samples), default=0.0)

    @property
    def max_rel_err_omega(self) -> float:
        return max((s.rel_err_omega for s in self.samples), default=0.0)

    def as_dict(self) -> dict[str, object]:
        return {
            "robot": self.robot,
            "physics_hz": self.physics_hz,
            "dynamics": asdict(self.dynamics),
            "max_rel_err_v": self.max_rel_err_v,
            "max_rel_err_omega": self.max_rel_err_omega,
            "samples": [asdict(s) for s in self.samples],
        }


def default_test_commands(spec: RobotSpec) -> list[tuple[float, float]]:
    """Steady (v, omega) commands spanning the wheel-speed diamond (each wheel <= 90 % of its limit)."""
    out = []
    for fv, fw in [
        (0.5, 0),
        (0.9, 0),
        (-0.5, 0),
        (0, 0.5),
        (0, -0.9),
        (0.45, 0.45),
        (-0.3, 0.3),
        (0.6, -0.3),
    ]:
        out.append((fv * spec.v_max, fw * spec.omega_max))
    return out


def measure_tracking(
    spec: RobotSpec,
    commands: list[tuple[float, float]] | None = None,
    dynamics: WheelDynamics | None = None,
    physics_hz: float = 240.0,
    settle_s: float = 1.0,
    measure_s: float = 2.0,
) -> TrackingReport:
    """Drive `spec` on a flat `pybullet_data` plane with constant wheel speeds for each command; compare the
    achieved body twist (from base_link displacement after `settle_s`) with the commanded one."""
    import pybullet as p
    import pybullet_data

    from robot_nav.robot.kinematics import wheel_speeds

    dynamics = dynamics or WheelDynamics()
    commands = commands if commands is not None else default_test_commands(spec)
    client = p.connect(p.DIRECT)
    try:
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=client)
        p.setGravity(0, 0, -9.81, physicsClientId=client)
        p.setTimeStep(1.0 / physics_hz, physicsClientId=client)
        p.loadURDF("plane.urdf", physicsClientId=client)
        body = load_robot(client, spec)
        wheels = apply_wheel_dynamics(client, body, spec, dynamics)
        for _ in range(int(0.5 * physics_hz)):
            p.stepSimulation(physicsClientId=client)
        samples = []
        for v_cmd, w_cmd in commands:
            wl, wr = wheel_speeds(v_cmd, w_cmd, spec)
            set_wheel_speeds(client, body, spec, wheels, wl, wr, dynamics)
            for _ in range(int(settle_s * physics_hz)):
                p.stepSimulation(physicsClientId=client)
            start = base_link_pose(client, body, spec)
            n = int(measure_s * physics_hz)
            dist = 0.0
            yaw_total = 0.0
            prev = start
            for _ in range(n):
                p.stepSimulation(physicsClientId=client)
                cur = base_link_pose(client, body, spec)
                d = cur.relative_to(prev)
                dist += d.x  # forward displacement in the body frame
                yaw_total += d.yaw
                prev = cur
            T = n / physics_hz
            v, w = dist / T, yaw_total / T
            samples.append(
                TrackingSample(
                    v_cmd,
                    w_cmd,
                    v,
                    w,
                    abs(v - v_cmd) / max(abs(v_cmd), 0.1 * spec.v_max),
                    abs(w - w_cmd) / max(abs(w_cmd), 0.1 * spec.omega_max),
                )
            )
        return TrackingReport(spec.name, physics_hz, dynamics, tuple(samples))
    finally:
        p.disconnect(physicsClientId=client)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default=None, help="URDF (default: robots/rn_diffbot/rn_diffbot.urdf)")
    parser.add_argument("--physics-hz", type=float, default=240.0)
    args = parser.parse_args(argv)
    report = measure_tracking(load_robot_spec(args.robot), physics_hz=args.physics_hz)
    json.dump(report.as_dict(), sys.stdout, indent=1)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
