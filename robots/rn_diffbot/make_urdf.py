"""Generate `rn_diffbot.urdf` (robot_nav's own differential-drive robot) from its dimensions.

    python robots/rn_diffbot/make_urdf.py          # rewrites robots/rn_diffbot/rn_diffbot.urdf

Primitives only. Every inertia tensor is computed from the link's shape and mass (solid cylinder, box,
sphere), about the link's centre of mass, so the numbers in the URDF are reproducible from this file.
Frames follow REP-103/105: `base_link` sits on the ground plane below the midpoint of the wheel axle
(x forward, y left, z up); `camera_optical_frame` is x right, y down, z forward.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Dims:
    wheel_radius: float = 0.075  # [m]
    wheel_width: float = 0.04  # [m]
    wheel_mass: float = 0.6  # [kg] tyre + hub
    track_width: float = 0.38  # [m] distance between the wheel centres
    wheel_velocity_limit: float = 8.0  # [rad/s] motor no-load speed at the wheel (-> 0.6 m/s)
    wheel_effort_limit: float = 6.0  # [N m] motor stall torque at the wheel
    chassis_radius: float = 0.16  # [m] round body between the wheels
    chassis_height: float = 0.18  # [m]
    chassis_clearance: float = 0.035  # [m] ground clearance of the body
    chassis_mass: float = 9.0  # [kg] body incl. battery
    battery_mass: float = 3.0  # [kg] low, centred battery block (part of the base link inertia)
    caster_radius: float = 0.03  # [m] ball casters: a loaded one at the back, an anti-tip one in front
    caster_x: float = 0.125  # [m] |x| of the casters
    anti_tip_clearance: float = 0.006  # [m] the front caster only touches when the robot pitches forward
    battery_x: float = -0.06  # [m] battery block behind the axle: the centre of mass sits between the
    #   axle and the back caster, so the robot rests on three points (2 wheels + back caster)
    caster_mass: float = 0.05  # [kg]
    mast_radius: float = 0.02  # [m]
    mast_top: float = 0.87  # [m] height of the mast's upper end
    mast_mass: float = 0.8  # [kg]
    head_size: tuple[float, float, float] = (0.05, 0.14, 0.04)  # [m] RGB-D camera housing (x, y, z)
    head_mass: float = 0.35  # [kg]
    camera_x: float = 0.045  # [m] optical centre ahead of the axle
    camera_z: float = 0.90  # [m] optical centre above the ground


def cyl_inertia(m: float, r: float, h: float) -> tuple[float, float, float]:
    """Solid cylinder, axis z: (Ixx, Iyy, Izz) about the centre of mass."""
    ixx = m * (3.0 * r * r + h * h) / 12.0
    return ixx, ixx, 0.5 * m * r * r


def box_inertia(m: float, sx: float, sy: float, sz: float) -> tuple[float, float, float]:
    return m * (sy * sy + sz * sz) / 12.0, m * (sx * sx + sz * sz) / 12.0, m * (sx * sx + sy * sy) / 12.0


def sphere_inertia(m: float, r: float) -> tuple[float, float, float]:
    i = 0.4 * m * r * r
    return i, i, i


def _inertial(m: float, xyz: tuple[float, float, float], inertia: tuple[float, ...]) -> str:
    if len(inertia) == 3:
        ixx, iyy, izz = inertia
        ixy = ixz = iyz = 0.0
    else:
        ixx, iyy, izz, ixy, ixz, iyz = inertia
    return (
        f'    <inertial>\n      <origin xyz="{xyz[0]:.6g} {xyz[1]:.6g} {xyz[2]:.6g}" rpy="0 0 0"/>\n'
        f'      <mass value="{m:.6g}"/>\n'
        f'      <inertia ixx="{ixx:.6g}" ixy="{ixy:.6g}" ixz="{ixz:.6g}" iyy="{iyy:.6g}" iyz="{iyz:.6g}"'
        f' izz="{izz:.6g}"/>\n    </inertial>\n'
    )


def base_inertial(d: Dims) -> str:
    """Chassis cylinder + battery box, combined about their joint centre of mass (parallel axis)."""
    zc = d.chassis_clearance + d.chassis_height / 2.0
    bat = (0.20, 0.16, 0.06)
    zb = d.chassis_clearance + bat[2] / 2.0 + 0.005
    m = d.chassis_mass + d.battery_mass
    zcom = (d.chassis_mass * zc + d.battery_mass * zb) / m
    xcom = d.battery_mass * d.battery_x / m
    ic = cyl_inertia(d.chassis_mass - 0.0, d.chassis_radius, d.chassis_height)
    ib = box_inertia(d.battery_mass, *bat)
    dzc, dzb = zc - zcom, zb - zcom
    ixx = ic[0] + d.chassis_mass * dzc**2 + ib[0] + d.battery_mass * dzb**2
    iyy = ic[1] + d.chassis_mass * dzc**2 + ib[1] + d.battery_mass * dzb**2
    iyy += d.chassis_mass * xcom**2 + d.battery_mass * (d.battery_x - xcom) ** 2
    izz = ic[2] + ib[2] + d.chassis_mass * xcom**2 + d.battery_mass * (d.battery_x - xcom) ** 2
    ixz = -(d.chassis_mass * (0 - xcom) * dzc + d.battery_mass * (d.battery_x - xcom) * dzb)
    return _inertial(m, (xcom, 0.0, zcom), (ixx, iyy, izz, 0.0, ixz, 0.0))


def make_urdf(d: Dims = Dims()) -> str:
    r, w = d.wheel_radius, d.wheel_width
    zc = d.chassis_clearance + d.chassis_height / 2.0
    chassis_top = d.chassis_clearance + d.chassis_height
    mast_len = d.mast_top - chassis_top
    hx, hy, hz = d.head_size
    wheel_i = cyl_inertia(d.wheel_mass, r, w)  # axis z of the cylinder; the link rotates it onto y
    wheel_i_link = (wheel_i[0], wheel_i[2], wheel_i[1])  # axle along the link's y axis
    out = [
        '<?xml version="1.0"?>\n',
        "<!-- Generated by robots/rn_diffbot/make_urdf.py; edit the dimensions there, not here. -->\n",
        '<robot name="rn_diffbot">\n',
        '  <material name="body"><color rgba="0.85 0.85 0.88 1"/></material>\n',
        '  <material name="rubber"><color rgba="0.08 0.08 0.08 1"/></material>\n',
        '  <material name="metal"><color rgba="0.55 0.55 0.6 1"/></material>\n',
        '  <material name="sensor"><color rgba="0.1 0.2 0.6 1"/></material>\n\n',
        "  <!-- base_link: on the ground, below the midpoint of the wheel axle (REP-105 footprint). -->\n",
        '  <link name="base_link">\n',
        f'    <visual>\n      <origin xyz="0 0 {zc:.6g}" rpy="0 0 0"/>\n'
        f'      <geometry><cylinder radius="{d.chassis_radius}" length="{d.chassis_height}"/></geometry>\n'
        '      <material name="body"/>\n    </visual>\n',
        f'    <collision>\n      <origin xyz="0 0 {zc:.6g}" rpy="0 0 0"/>\n'
        f'      <geometry><cylinder radius="{d.chassis_radius}" length="{d.chassis_height}"/></geometry>\n'
        "    </collision>\n",
        base_inertial(d),
        "  </link>\n\n",
    ]
    for side, sign in (("left", 1.0), ("right", -1.0)):
        out += [
            f'  <joint name="wheel_{side}_joint" type="continuous">\n'
            '    <parent link="base_link"/>\n'
            f'    <child link="wheel_{side}_link"/>\n'
            f'    <origin xyz="0 {sign * d.track_width / 2.0:.6g} {r:.6g}" rpy="0 0 0"/>\n'
            '    <axis xyz="0 1 0"/>\n'
            f'    <limit velocity="{d.wheel_velocity_limit}" effort="{d.wheel_effort_limit}"/>\n'
            '    <dynamics damping="0.01" friction="0.0"/>\n'
            "  </joint>\n",
            f'  <link name="wheel_{side}_link">\n',
            f'    <visual>\n      <origin xyz="0 0 0" rpy="{math.pi / 2:.9f} 0 0"/>\n'
            f'      <geometry><cylinder radius="{r}" length="{w}"/></geometry>\n'
            '      <material name="rubber"/>\n    </visual>\n',
            # Collision is a sphere of the tyre radius: a single rolling contact point. A (convex-hull)
            # cylinder in Bullet touches with its two rims, which scrub in turns (3-8 % twist error measured
            # by robot_nav.robot.pybullet_setup); the sphere tracks commanded twists within 0.2 %.
            f'    <collision>\n      <origin xyz="0 0 0" rpy="0 0 0"/>\n'
            f'      <geometry><sphere radius="{r}"/></geometry>\n'
            "    </collision>\n",
            _inertial(d.wheel_mass, (0.0, 0.0, 0.0), wheel_i_link),
            "  </link>\n\n",
        ]
    for name, sx, lift in (("front", 1.0, d.anti_tip_clearance), ("back", -1.0, 0.0)):
        out += [
            f"  <!-- passive ball caster ({name}); apply_wheel_dynamics makes it near frictionless -->\n",
            f'  <joint name="caster_{name}_joint" type="fixed">\n'
            '    <parent link="base_link"/>\n'
            f'    <child link="caster_{name}_link"/>\n'
            f'    <origin xyz="{sx * d.caster_x:.6g} 0 {d.caster_radius + lift:.6g}" rpy="0 0 0"/>\n'
            "  </joint>\n",
            f'  <link name="caster_{name}_link">\n',
            f'    <visual>\n      <origin xyz="0 0 0" rpy="0 0 0"/>\n'
            f'      <geometry><sphere radius="{d.caster_radius}"/></geometry>\n'
            '      <material name="metal"/>\n    </visual>\n',
            f'    <collision>\n      <origin xyz="0 0 0" rpy="0 0 0"/>\n'
            f'      <geometry><sphere radius="{d.caster_radius}"/></geometry>\n'
            "    </collision>\n",
            _inertial(d.caster_mass, (0.0, 0.0, 0.0), sphere_inertia(d.caster_mass, d.caster_radius)),
            "  </link>\n\n",
        ]
    mast_i = cyl_inertia(d.mast_mass, d.mast_radius, mast_len)
    head_i = box_inertia(d.head_mass, hx, hy, hz)
    head_x = d.camera_x - hx / 2.0  # housing centre; the lens sits on its front face
    out += [
        '  <joint name="mast_joint" type="fixed">\n'
        '    <parent link="base_link"/>\n    <child link="mast_link"/>\n'
        f'    <origin xyz="0 0 {chassis_top:.6g}" rpy="0 0 0"/>\n'
        "  </joint>\n",
        '  <link name="mast_link">\n',
        f'    <visual>\n      <origin xyz="0 0 {mast_len / 2:.6g}" rpy="0 0 0"/>\n'
        f'      <geometry><cylinder radius="{d.mast_radius}" length="{mast_len:.6g}"/></geometry>\n'
        '      <material name="metal"/>\n    </visual>\n',
        f'    <collision>\n      <origin xyz="0 0 {mast_len / 2:.6g}" rpy="0 0 0"/>\n'
        f'      <geometry><cylinder radius="{d.mast_radius}" length="{mast_len:.6g}"/></geometry>\n'
        "    </collision>\n",
        _inertial(d.mast_mass, (0.0, 0.0, mast_len / 2), mast_i),
        "  </link>\n\n",
        "  <!-- RGB-D camera: camera_link is x forward / z up at the optical centre. -->\n",
        '  <joint name="camera_joint" type="fixed">\n'
        '    <parent link="base_link"/>\n    <child link="camera_link"/>\n'
        f'    <origin xyz="{d.camera_x:.6g} 0 {d.camera_z:.6g}" rpy="0 0 0"/>\n'
        "  </joint>\n",
        '  <link name="camera_link">\n',
        f'    <visual>\n      <origin xyz="{head_x - d.camera_x:.6g} 0 0" rpy="0 0 0"/>\n'
        f'      <geometry><box size="{hx} {hy} {hz}"/></geometry>\n'
        '      <material name="sensor"/>\n    </visual>\n',
        f'    <collision>\n      <origin xyz="{head_x - d.camera_x:.6g} 0 0" rpy="0 0 0"/>\n'
        f'      <geometry><box size="{hx} {hy} {hz}"/></geometry>\n'
        "    </collision>\n",
        _inertial(d.head_mass, (head_x - d.camera_x, 0.0, 0.0), head_i),
        "  </link>\n\n",
        "  <!-- REP-103 optical frame: z forward, x right, y down. -->\n",
        '  <joint name="camera_optical_joint" type="fixed">\n'
        '    <parent link="camera_link"/>\n    <child link="camera_optical_frame"/>\n'
        f'    <origin xyz="0 0 0" rpy="{-math.pi / 2:.9f} 0 {-math.pi / 2:.9f}"/>\n'
        "  </joint>\n",
        "  <!-- a massless frame; the tiny inertial keeps PyBullet from defaulting it to 1 kg -->\n",
        '  <link name="camera_optical_frame">\n',
        _inertial(1e-4, (0.0, 0.0, 0.0), sphere_inertia(1e-4, 0.005)),
        "  </link>\n",
        "</robot>\n",
    ]
    return "".join(out)


if __name__ == "__main__":
    path = Path(__file__).with_name("rn_diffbot.urdf")
    path.write_text(make_urdf())
    print(f"wrote {path}")
