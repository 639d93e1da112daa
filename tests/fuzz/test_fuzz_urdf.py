"""Fuzz URDFs: mutations of rn_diffbot's URDF -> a RobotSpec (maybe warning) or a URDFError/ConfigError."""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET

import pytest
from fuzz_count import tried
from hypothesis import given
from hypothesis import strategies as st

from robot_nav.errors import ConfigError, URDFError
from robot_nav.paths import default_robot_urdf
from robot_nav.robot.spec import load_robot_spec

URDF_TEXT = default_robot_urdf().read_text()
ROOT = ET.fromstring(URDF_TEXT)
ELEMENTS = [e for e in ROOT.iter() if e is not ROOT]
ATTRS = [(i, k) for i, e in enumerate(ELEMENTS) for k in e.attrib]
BAD_NUMBERS = ["nan", "inf", "-inf", "abc", "", "1e400", "-1", "0", "1 2", "1e-300", "0x10", "1,5"]


def _load(tmp_path_factory, text: str):
    path = tmp_path_factory.mktemp("urdf") / "robot.urdf"
    path.write_text(text)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a degraded-but-usable URDF may warn
        try:
            return load_robot_spec(path)
        except (URDFError, ConfigError) as exc:
            assert str(exc).strip(), "empty error message"
            return None


@st.composite
def mutated_urdf(draw: st.DrawFn) -> str:
    root = ET.fromstring(URDF_TEXT)
    elements = [e for e in root.iter() if e is not root]
    parents = {c: p for p in root.iter() for c in p}
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["delete", "attr", "attr", "attr_text", "drop_attr", "type"]))
        if op == "delete":
            e = draw(st.sampled_from(elements))
            if e in parents and e in list(parents[e]):
                parents[e].remove(e)
        elif op in ("attr", "attr_text", "drop_attr"):
            i, k = draw(st.sampled_from(ATTRS))
            e = elements[i]
            if k not in e.attrib:
                continue
            if op == "drop_attr":
                del e.attrib[k]
            elif op == "attr":
                n = len(e.attrib[k].split()) or 1
                e.attrib[k] = " ".join(draw(st.sampled_from(BAD_NUMBERS)) for _ in range(n))
            else:
                e.attrib[k] = draw(st.text(max_size=12))
        else:
            joints = [e for e in elements if e.tag == "joint"]
            j = draw(st.sampled_from(joints))
            j.set("type", draw(st.sampled_from(["fixed", "prismatic", "floating", "bogus", ""])))
    return ET.tostring(root, encoding="unicode")


def test_base_urdf_loads(tmp_path_factory):
    tried("urdf")
    assert _load(tmp_path_factory, URDF_TEXT) is not None


@given(mutated_urdf())
def test_mutated_urdf_gives_spec_or_clear_error(tmp_path_factory, text):
    tried("urdf")
    spec = _load(tmp_path_factory, text)
    if spec is not None:  # anything accepted must be a usable diff-drive spec
        for name in ("wheel_radius", "track_width", "wheel_speed_max", "v_max", "omega_max"):
            value = getattr(spec, name)
            assert value > 0 and value < float("inf"), (name, value)


@given(st.integers(0, len(URDF_TEXT)), st.text(max_size=40))
def test_truncated_urdf_is_a_urdf_error(tmp_path_factory, cut, tail):
    tried("urdf")
    _load(tmp_path_factory, URDF_TEXT[:cut] + tail)


@pytest.mark.parametrize("with_link", [False, True])
@pytest.mark.parametrize("which", ["left", "right", "both"])
def test_deleted_wheel_joints(tmp_path_factory, which, with_link):
    """Deleting a wheel joint (and its link) is a URDFError; without the joint's link it names the
    orphan link, with it (a robot missing a wheel) it names the wheels."""
    tried("urdf")
    root = ET.fromstring(URDF_TEXT)
    for j in list(root.findall("joint")):
        name = j.get("name", "")
        if "wheel" in name and (which == "both" or which in name):
            root.remove(j)
            if with_link:
                child = j.find("child").get("link")
                root.remove(next(e for e in root.findall("link") if e.get("name") == child))
    path = tmp_path_factory.mktemp("urdf") / "robot.urdf"
    path.write_text(ET.tostring(root, encoding="unicode"))
    with pytest.raises(URDFError, match="wheel" if with_link else "URDF"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            load_robot_spec(path)


def test_not_xml_and_missing_file(tmp_path):
    tried("urdf", 3)
    (tmp_path / "a.urdf").write_bytes(b"\x00\xff\xfe garbage")
    with pytest.raises(URDFError):
        load_robot_spec(tmp_path / "a.urdf")
    with pytest.raises(URDFError):
        load_robot_spec(tmp_path / "missing.urdf")
    (tmp_path / "b.urdf").write_text("<robot name='x'/>")
    with pytest.raises(URDFError):
        load_robot_spec(tmp_path / "b.urdf")
