"""Spec extraction on generated diff-drive URDFs: any radius, track, axis convention, root, mesh wheels."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robot_nav.robot import Limiter, load_robot_spec, violation_mask
from robot_nav.robot.kinematics import wheel_speeds


def make_urdf(
    radius: float,
    track: float,
    style: str,
    footprint: bool,
    wheel_geom: str | None = None,
    limit: float | None = 10.0,
) -> str:
    """style 'y': axis 0 1 0; 'tb3': rpy -pi/2 with axis z (TurtleBot3); 'neg': right axis 0 -1 0."""
    lim = f'<limit velocity="{limit}" effort="2"/>' if limit else ""
    geom = wheel_geom or f'<cylinder radius="{radius}" length="0.03"/>'
    joints = []
    for side, sy in (("left", 1), ("right", -1)):
        if style == "tb3":
            origin = f'<origin xyz="0 {sy * track / 2} {radius}" rpy="-1.5707963 0 0"/>'
            axis = '<axis xyz="0 0 1"/>'
            col_rpy = "0 0 0"
        else:
            origin = f'<origin xyz="0 {sy * track / 2} {radius}" rpy="0 0 0"/>'
            axis = '<axis xyz="0 -1 0"/>' if (style == "neg" and sy < 0) else '<axis xyz="0 1 0"/>'
            col_rpy = "1.5707963 0 0"
        joints.append(
            f'<joint name="{side}_drive" type="continuous"><parent link="base_link"/>'
            f'<child link="{side}_w"/>{origin}{axis}{lim}</joint>'
            f'<link name="{side}_w"><collision><origin xyz="0 0 0" rpy="{col_rpy}"/>'
            f"<geometry>{geom}</geometry>"
            '</collision><inertial><mass value="0.2"/>'
            '<inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0"'
            ' iyz="0"/></inertial></link>'
        )
    root = ""
    if footprint:
        root = (
            '<link name="base_footprint"/><joint name="fp" type="fixed"><parent link="base_footprint"/>'
            '<child link="base_link"/><origin xyz="0 0 0.01"/></joint>'
        )
    z = -0.01 if footprint else 0.0
    return (
        f'<?xml version="1.0"?><robot name="gen">{root}'
        '<link name="base_link"><collision><origin xyz="0 0 0.1"/>'
        '<geometry><box size="0.3 0.2 0.1"/></geometry></collision><inertial><mass value="3"/>'
        '<inertia ixx="0.02" iyy="0.02" izz="0.02" ixy="0" ixz="0" iyz="0"/>'
        "</inertial></link>"
        + "".join(joints).replace(f' {radius}" rpy', f' {radius + z}" rpy')
        + '<joint name="cam" type="fixed"><parent link="base_link"/><child link="cam_optical_frame"/>'
        '<origin xyz="0.1 0 0.5" rpy="-1.5707963 0 -1.5707963"/></joint><link name="cam_optical_frame"/>'
        "</robot>"
    )


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    st.floats(0.02, 0.2),
    st.floats(0.1, 0.8),
    st.sampled_from(["y", "tb3", "neg"]),
    st.booleans(),
)
def test_generated_urdfs(tmp_path_factory, radius, track, style, footprint):
    path = tmp_path_factory.mktemp("gen") / "gen.urdf"
    path.write_text(make_urdf(radius, track, style, footprint))
    spec = load_robot_spec(path)
    assert spec.wheel_joints == ("left_drive", "right_drive")
    assert spec.wheel_radius == pytest.approx(radius, rel=1e-4)
    assert spec.track_width == pytest.approx(track, rel=1e-6)
    assert spec.v_max == pytest.approx(10.0 * radius, rel=1e-4)
    assert spec.camera_frame == "cam_optical_frame"
    assert spec.camera_height == pytest.approx(0.5, abs=1e-6)  # camera joint is on base_link in both cases
    assert spec.wheel_axis_signs == ((1.0, -1.0) if style == "neg" else (1.0, 1.0))
    assert spec.root_link == ("base_footprint" if footprint else "base_link")
    limiter = Limiter(spec)
    for i in range(20):
        p = limiter.step_raw((-1) ** i * 1e3, 0.0, 1e3, 1.0)
        assert not violation_mask(p, limiter.limits).any()


def test_mesh_wheel_radius(tmp_path):
    import trimesh

    mesh = trimesh.creation.cylinder(radius=50.0, height=20.0, sections=64)  # millimetres, axis z
    mesh.export(tmp_path / "tyre.stl")
    geom = '<mesh filename="tyre.stl" scale="0.001 0.001 0.001"/>'
    path = tmp_path / "m.urdf"
    path.write_text(make_urdf(0.05, 0.3, "y", False, wheel_geom=geom))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        spec = load_robot_spec(path)
    assert spec.wheel_radius == pytest.approx(0.05, rel=1e-3)
    assert (
        str(tmp_path / "tyre.stl") in Path(spec.sim_urdf_path).read_text()
        or "sphere" in Path(spec.sim_urdf_path).read_text()
    )


def test_generated_urdf_drives_in_pybullet(tmp_path):
    """A URDF whose right wheel axis is -y still drives straight (axis sign applied)."""
    from robot_nav.robot.pybullet_setup import measure_tracking

    path = tmp_path / "neg.urdf"
    path.write_text(make_urdf(0.05, 0.3, "neg", True))
    spec = load_robot_spec(path)
    report = measure_tracking(spec, [(0.3, 0.0), (0.0, 1.0)], settle_s=0.5, measure_s=0.5)
    assert report.max_rel_err_v < 0.05 and report.max_rel_err_omega < 0.05
    wl, wr = wheel_speeds(0.3, 0.0, spec)
    assert math.isclose(wl, wr)
