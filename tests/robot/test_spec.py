"""Robot spec extraction (Pinocchio) for our robot, TurtleBot3, and broken URDFs."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from robot_nav import paths
from robot_nav.errors import ConfigError, URDFError
from robot_nav.robot import RobotConfig, load_robot_spec
from robot_nav.robot.spec import resolve_mesh_uri
from tests.robot.conftest import tb3_urdf

OURS = paths.default_robot_urdf()


def test_our_robot(spec):
    assert spec.name == "rn_diffbot"
    assert spec.wheel_joints == ("wheel_left_joint", "wheel_right_joint")
    assert spec.wheel_radius == pytest.approx(0.075, abs=1e-6)
    assert spec.track_width == pytest.approx(0.38, abs=1e-9)
    assert spec.wheel_speed_max == 8.0
    assert spec.v_max == pytest.approx(0.075 * 8.0)
    assert spec.omega_max == pytest.approx(2 * 0.075 * 8.0 / 0.38)
    assert spec.camera_frame == "camera_optical_frame"
    assert spec.camera_height == pytest.approx(0.90, abs=1e-6)
    assert spec.wheel_effort_max == 6.0
    assert spec.sim_urdf_path.is_file() and spec.sim_urdf_path.is_relative_to(paths.cache_dir())
    assert 10.0 < spec.mass < 20.0
    assert spec.intrinsics.hfov == pytest.approx(math.radians(79.0))


def test_optical_frame_convention(spec):
    R = spec.T_base_camera[:3, :3]
    np.testing.assert_allclose(R[:, 2], [1, 0, 0], atol=1e-6)  # optical z = base forward
    np.testing.assert_allclose(R[:, 0], [0, -1, 0], atol=1e-6)  # optical x = base right
    np.testing.assert_allclose(R[:, 1], [0, 0, -1], atol=1e-6)  # optical y = base down
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_overrides(spec):
    s = load_robot_spec(None, RobotConfig(v_max=0.3, omega_max=1.0, a_max=0.5))
    assert (s.v_max, s.omega_max, s.a_max) == (0.3, 1.0, 0.5)
    assert s.alpha_max == pytest.approx(2 * 0.5 / 0.38)
    assert any("v_max 0.3 m/s: override" in n for n in s.limit_notes)
    with pytest.warns(UserWarning, match="capped"):
        s = load_robot_spec(None, RobotConfig(v_max=5.0))
    assert s.v_max == pytest.approx(0.6)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"v_max": -1.0},
        {"a_max": float("nan")},
        {"wheel_joints": ("a",)},
        {"wheel_joints": ("a", "a")},
        {"image_width": 0},
    ],
)
def test_bad_config(kwargs):
    with pytest.raises(ConfigError):
        RobotConfig(**kwargs)


def test_waffle_pi(waffle_spec):
    s = waffle_spec
    assert s.wheel_joints == ("wheel_left_joint", "wheel_right_joint")
    assert s.wheel_radius == pytest.approx(0.033)
    assert s.track_width == pytest.approx(0.288)
    assert (s.v_max, s.omega_max) == (0.26, 1.82)
    assert (
        "v_max 0.26 m/s: published TurtleBot3 Waffle Pi limit (URDF has no wheel velocity limit)"
        in s.limit_notes
    )
    assert s.camera_frame == "camera_rgb_optical_frame"
    assert 0.05 < s.camera_height < 0.15
    # mesh URIs resolved to absolute paths inside the shared package
    text = s.sim_urdf_path.read_text()
    assert "package://" not in text and "waffle_pi_base.stl" in text
    # links without inertial got a tiny one (PyBullet would give them 1 kg each)
    assert text.count("<inertial>") >= text.count("<link ") - 0


def test_burger(burger_spec):
    s = burger_spec
    assert (s.v_max, s.omega_max) == (0.22, 2.84)
    assert s.track_width == pytest.approx(0.16)
    assert s.camera_is_virtual


def test_tb3_without_presets_needs_override():
    with pytest.raises(URDFError, match="wheel_speed_max"):
        load_robot_spec(tb3_urdf("waffle_pi"), RobotConfig(use_presets=False))
    s = load_robot_spec(tb3_urdf("waffle_pi"), RobotConfig(use_presets=False, wheel_speed_max=6.0))
    assert s.v_max == pytest.approx(0.033 * 6.0)


def test_package_uri_resolution():
    urdf = tb3_urdf("waffle_pi")
    p = resolve_mesh_uri("package://turtlebot3_description/meshes/bases/waffle_pi_base.stl", urdf)
    assert p.is_file()


def _write(tmp_path: Path, text: str, name: str = "r.urdf") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_missing_mesh_warns_and_loads(tmp_path):
    text = OURS.read_text().replace(
        '<geometry><cylinder radius="0.16" length="0.18"/></geometry>\n    </collision>',
        '<geometry><mesh filename="package://rn_missing/meshes/body.stl"/></geometry>\n    </collision>',
    )
    assert "rn_missing" in text
    path = _write(tmp_path, text)
    with pytest.warns(UserWarning, match="body.stl"):
        s = load_robot_spec(path)
    assert s.mesh_warnings and "file not found" in s.mesh_warnings[0]
    assert "<box" in s.sim_urdf_path.read_text()
    assert s.wheel_radius == pytest.approx(0.075, abs=1e-6)


def test_broken_mesh_warns(tmp_path):
    (tmp_path / "broken.stl").write_bytes(b"solid x\nthis is not an stl\n")
    text = OURS.read_text().replace(
        '<geometry><cylinder radius="0.16" length="0.18"/></geometry>\n      <material name="body"/>',
        '<geometry><mesh filename="broken.stl"/></geometry>\n      <material name="body"/>',
    )
    assert "broken.stl" in text
    path = _write(tmp_path, text)
    with pytest.warns(UserWarning, match="broken.stl"):
        load_robot_spec(path)


def test_no_wheels(tmp_path):
    text = OURS.read_text().replace('type="continuous"', 'type="fixed"')
    with pytest.raises(URDFError, match="no wheel joints"):
        load_robot_spec(_write(tmp_path, text))


def test_bad_joint_name():
    with pytest.raises(URDFError, match="nope"):
        load_robot_spec(None, RobotConfig(wheel_joints=("nope", "wheel_right_joint")))
    with pytest.raises(URDFError, match="left of"):
        load_robot_spec(None, RobotConfig(wheel_joints=("wheel_right_joint", "wheel_left_joint")))


def test_bad_camera_frame():
    with pytest.raises(URDFError, match="camera frame 'nope'"):
        load_robot_spec(None, RobotConfig(camera_frame="nope"))
    s = load_robot_spec(None, RobotConfig(camera_frame="camera_link"))  # body-style frame -> rotated
    np.testing.assert_allclose(s.T_base_camera[:3, 2], [1, 0, 0], atol=1e-6)


def test_malformed_xml(tmp_path):
    with pytest.raises(URDFError, match="malformed XML"):
        load_robot_spec(_write(tmp_path, "<robot name='x'><link name='a'></robot>"))
    with pytest.raises(URDFError, match="not found"):
        load_robot_spec(tmp_path / "absent.urdf")


def test_no_velocity_limit_needs_override(tmp_path):
    text = (
        OURS.read_text()
        .replace('<limit velocity="8.0" effort="6.0"/>', "")
        .replace("rn_diffbot", "rn_nolimit")
    )
    path = _write(tmp_path, text)
    with pytest.raises(URDFError, match="wheel_speed_max"):
        load_robot_spec(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s = load_robot_spec(path, RobotConfig(v_max=0.4))
    assert s.wheel_speed_max == pytest.approx(0.4 / 0.075)


def test_ambiguous_wheels(tmp_path):
    extra = """
  <joint name="wheel_left2_joint" type="continuous">
    <parent link="base_link"/><child link="w2"/><origin xyz="0.1 0.19 0.075"/><axis xyz="0 1 0"/>
  </joint>
  <link name="w2"><collision><geometry><sphere radius="0.075"/></geometry></collision></link>
</robot>"""
    text = OURS.read_text().replace("</robot>", extra)
    with pytest.raises(URDFError, match="ambiguous"):
        load_robot_spec(_write(tmp_path, text))
    s = load_robot_spec(
        _write(tmp_path, text, "r2.urdf"), RobotConfig(wheel_joints=("wheel_left_joint", "wheel_right_joint"))
    )
    assert s.track_width == pytest.approx(0.38)
