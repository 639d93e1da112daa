"""Fuzz the door: extreme limit overrides, implausible URDF physics, scene geometry, non-finite
checkpoints, over-long instructions and bad output paths -> one clear error (or a correct result)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import warnings
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import pytest
import torch
from fuzz_count import tried
from hypothesis import given
from hypothesis import strategies as st

from robot_nav.cli import check_outputs
from robot_nav.errors import CheckpointError, ConfigError, EpisodeError, SceneError, URDFError
from robot_nav.imagination.checkpoint import config_json, load_vae, save_checkpoint
from robot_nav.imagination.vae import VAE, VAEConfig
from robot_nav.outputs import check_output, dumps_strict
from robot_nav.paths import default_robot_urdf, scenes_dir
from robot_nav.robot.limiter import Limiter
from robot_nav.robot.spec import RobotConfig, load_robot_spec
from robot_nav.scenes.spec import load_scene_spec, spec_from_dict
from robot_nav.tasks.episodes import MAX_INSTRUCTION_WORDS, Instruction

URDF_TEXT = default_robot_urdf().read_text()
SCENE = json.loads((scenes_dir() / "specs" / "apt_demo.json").read_text())
REPO = Path(__file__).resolve().parents[2]


# ------------------------------------------------------------------------------------------- limit overrides
LIMIT_VALUES = st.one_of(
    st.floats(1e-12, 1e12, allow_nan=False, allow_infinity=False),
    st.sampled_from([1e-300, 1e-12, 1e-6, 1e-3, 1e3, 1e6, 1e9, 1e300]),
)


@pytest.fixture(scope="module")
def spec():
    return load_robot_spec()


@given(
    st.dictionaries(
        st.sampled_from(
            ["wheel_speed_max", "v_max", "omega_max", "a_max", "j_max", "alpha_max", "jerk_omega_max"]
        ),
        LIMIT_VALUES,
        min_size=1,
        max_size=4,
    )
)
def test_limit_overrides_refused_or_honoured(spec, overrides):
    """Any positive override is refused at load (ConfigError) or yields a limiter that never raises and
    never breaks a limit on a short adversarial stream."""
    tried("limit_override")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # caps warn
        try:
            s = load_robot_spec(None, RobotConfig(**overrides))
        except ConfigError as exc:
            assert str(exc).strip() and "\n" not in str(exc)
            return
    assert s.wheel_speed_max <= spec.wheel_speed_max * (1 + 1e-9)  # capped by the URDF <limit velocity>
    limiter = Limiter(s)
    from robot_nav.robot import violation_mask

    for cmd in [
        (1e9, 0, 1e9, 1.0),
        (-1e9, 1, -1e9, 1.0),
        (math.nan, 0, 0, 1.0),
        (0.01, 0, 0, 1e9),
        (0, 0, 0, 1),
    ]:
        p = limiter.step_raw(*cmd)
        assert not violation_mask(p, limiter.limits).any()
    assert not violation_mask(limiter.stop_profile(), limiter.limits).any()


@given(LIMIT_VALUES, LIMIT_VALUES, LIMIT_VALUES)
def test_limiter_construction_on_any_spec(spec, w, a, j):
    """A spec built around the checks (dataclasses.replace) is refused by Limiter itself or works."""
    tried("limit_override")
    s = replace(spec, wheel_speed_max=w, v_max=w * spec.wheel_radius, a_max=a, j_max=j)
    try:
        limiter = Limiter(s)
    except ConfigError:
        return
    from robot_nav.robot import violation_mask

    for i in range(6):
        p = limiter.step_raw((-1) ** i * 1e6, 0.0, 1e6, 1.0)
        assert not violation_mask(p, limiter.limits).any()


# ------------------------------------------------------------------------------------------- URDF physics
def _urdf_with(tmp_path, mutate) -> Path:
    root = ET.fromstring(URDF_TEXT)
    mutate(root)
    path = tmp_path / "robot.urdf"
    path.write_text(ET.tostring(root, encoding="unicode"))
    return path


def _link(root, name):
    return next(link for link in root.iter("link") if link.get("name") == name)


@pytest.mark.parametrize("value", ["-12", "0", "nan", "inf", "abc"])
def test_implausible_base_mass_refused(tmp_path, value):
    tried("urdf_physics")

    def mutate(root):
        _link(root, "base_link").find("inertial/mass").set("value", value)

    with pytest.raises(URDFError, match="mass"):
        load_robot_spec(_urdf_with(tmp_path, mutate))


@pytest.mark.parametrize(
    "inertia",
    [
        {"ixx": "-0.1"},  # negative principal moment
        {"ixx": "1", "iyy": "0.01", "izz": "0.01"},  # triangle inequality broken
        {"ixy": "5"},  # not positive semi-definite
        {"izz": "nan"},
    ],
)
def test_implausible_inertia_refused(tmp_path, inertia):
    tried("urdf_physics")

    def mutate(root):
        it = _link(root, "wheel_left_link").find("inertial/inertia")
        for k, v in inertia.items():
            it.set(k, v)

    with pytest.raises(URDFError, match="inertia"):
        load_robot_spec(_urdf_with(tmp_path, mutate))


def _wheel_mesh(root, filename: str) -> None:
    """Give the left wheel a mesh collision geometry (replacing its cylinder)."""
    geom = _link(root, "wheel_left_link").find("collision/geometry")
    for child in list(geom):
        geom.remove(child)
    ET.SubElement(geom, "mesh", {"filename": filename})


def test_missing_wheel_mesh_needs_wheel_radius(tmp_path):
    tried("urdf_physics")
    path = _urdf_with(tmp_path, lambda root: _wheel_mesh(root, "missing_wheel.stl"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(URDFError, match="--wheel-radius"):
            load_robot_spec(path)
        s = load_robot_spec(path, RobotConfig(wheel_radius=0.075))
    assert s.wheel_radius == pytest.approx(0.075)
    assert any(n.startswith("wheel_radius 0.0750 m: override") for n in s.limit_notes)


# ------------------------------------------------------------------------------------------- scene geometry
def _scene(**changes):
    d = json.loads(json.dumps(SCENE))
    for key, value in changes.items():
        d[key] = value
    return d


def test_shipped_scene_passes():
    tried("scene_geometry")
    load_scene_spec(scenes_dir() / "specs" / "apt_demo.json")


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"rooms": [], "objects": []}, "at least one room"),
        ({"start_hint": [500.0, 500.0, 0.0]}, "outside the floor"),
        ({"start_hint": [1e6, 0.0, 0.0]}, "beyond"),
    ],
)
def test_scene_geometry_refused(change, match):
    tried("scene_geometry")
    with pytest.raises(SceneError, match=match):
        spec_from_dict(_scene(**change))


@given(st.floats(-1e4, 1e4), st.floats(-1e4, 1e4))
def test_object_outside_floor_refused(x, y):
    tried("scene_geometry")
    d = _scene()
    d["objects"][0]["position"] = [x, y, 0.0]
    try:
        spec = spec_from_dict(d)
    except SceneError as exc:
        assert "objects[0].position" in str(exc)
        return
    from robot_nav.scenes.spec import INSIDE_TOL

    xs = [p[0] for p in spec.floor.polygon]
    ys = [p[1] for p in spec.floor.polygon]
    assert (
        min(xs) - INSIDE_TOL <= x <= max(xs) + INSIDE_TOL
        and min(ys) - INSIDE_TOL <= y <= max(ys) + INSIDE_TOL
    )


def test_open_outline_refused():
    tried("scene_geometry")
    d = _scene()
    longest = max(
        range(len(d["walls"])), key=lambda i: math.dist(d["walls"][i]["start"], d["walls"][i]["end"])
    )
    del d["walls"][longest]
    with pytest.raises(SceneError, match="open"):
        spec_from_dict(d)


# ------------------------------------------------------------------------------------------- checkpoints
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_checkpoint_refused(tmp_path, bad):
    tried("checkpoint_finite")
    cfg = VAEConfig(base_channels=8, downsample=1)
    state = VAE(cfg).state_dict()
    key = next(k for k, v in state.items() if v.is_floating_point() and v.numel() > 1)
    state[key] = state[key].clone()
    state[key].view(-1)[0] = bad
    path = tmp_path / "vae.pt"
    save_checkpoint(path, {"kind": "vae", "step": 0, "model_config": config_json(cfg), "model": state})
    with pytest.raises(CheckpointError, match="non-finite"):
        load_vae(path)


def test_strict_json_has_no_nan_tokens():
    tried("checkpoint_finite")
    text = dumps_strict({"a": float("nan"), "b": [float("inf"), 1.0], "c": torch.tensor(1.5).numpy()[()]})
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {"a": None, "b": [None, 1.0], "c": 1.5}


# ------------------------------------------------------------------------------------------- instructions
@given(st.integers(MAX_INSTRUCTION_WORDS + 1, 20 * MAX_INSTRUCTION_WORDS))
def test_long_instruction_refused(n):
    tried("instruction_length")
    with pytest.raises(EpisodeError, match="words"):
        Instruction(" ".join(["go"] * n))


def test_long_instruction_refused_by_run_config():
    tried("instruction_length")
    from robot_nav.harness.config import RunConfig

    with pytest.raises(ConfigError, match="--instruction"):
        RunConfig(instruction="go " * 10_000)


# ------------------------------------------------------------------------------------------- output paths
@pytest.fixture()
def places(tmp_path):
    d = tmp_path / "dir"
    d.mkdir()
    f = tmp_path / "file.txt"
    f.write_text("x")
    return d, f


def test_output_paths(places):
    tried("output_path", 8)
    d, f = places
    check_output(d / "new" / "deeper" / "out.json", "--json")  # parents can be created
    check_output(d, "--out", kind="dir")
    check_output(d / "new_dir", "--out", kind="dir")
    for path, kind, match in [
        (d, "file", "is a directory"),
        (f, "dir", "not a directory"),
        (f / "x.json", "file", "not a directory"),
        (f / "sub", "dir", "not a directory"),
        ("", "file", "empty"),
        (str(d) + "/", "file", "is a directory"),
    ]:
        with pytest.raises(ConfigError, match=match):
            check_output(path, "--json", kind=kind)
    with pytest.raises(ConfigError, match=r"\.png"):
        check_output(d / "top.txt", "--png", suffixes=(".png",))


@given(st.text(min_size=1, max_size=40))
def test_output_path_text_never_raises_other(places, text):
    """Any path text is accepted or refused with ConfigError, nothing else."""
    tried("output_path")
    d, _f = places
    try:
        check_output(d / text, "--json")
    except ConfigError as exc:
        assert "\n" not in str(exc)
    except ValueError:  # pathlib refuses some names itself (only NUL, which check_output catches first)
        raise


def test_check_outputs_namespace(places):
    import argparse

    tried("output_path")
    d, f = places
    check_outputs(argparse.Namespace(json=True, out=str(d)))  # a boolean --json is not a path
    with pytest.raises(ConfigError, match="--out"):
        check_outputs(argparse.Namespace(out=f, output_kinds={"out": "dir"}))
    with pytest.raises(ConfigError, match="--rrd"):
        check_outputs(argparse.Namespace(rrd=d))


# ------------------------------------------------------------------------------------------- end to end
def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "robot_nav.cli", *args], capture_output=True, text=True, cwd=REPO, timeout=300
    )


def test_cli_bad_output_and_override_are_one_line(places):
    """Through the real CLI: exit 2, exactly one stderr line naming the problem (no PyBullet banner)."""
    d, f = places
    cases = [
        (("limits", "--samples", "5", "--sim-steps", "0", "--json", str(d)), str(d)),
        (
            ("limits", "--samples", "5", "--sim-steps", "0", "--j-max", "1e-12", "--json", str(d / "l.json")),
            "j-max",
        ),
        (("run", "--max-steps", "1", "--json", str(f / "r.json")), str(f)),
        (("scenes", "show", "apt_demo", "--png", str(d)), "--png"),
    ]
    for args, needle in cases:
        tried("cli_one_line")
        out = _cli(*args)
        lines = [line for line in out.stderr.splitlines() if line.strip()]
        assert out.returncode == 2, (args, out.stderr)
        assert len(lines) == 1 and needle in lines[0], (args, out.stderr)
        assert "pybullet build time" not in out.stderr


def test_cli_cap_warning_is_one_line(places):
    d, _f = places
    tried("cli_one_line")
    out = _cli(
        "limits",
        "--samples",
        "5",
        "--sim-steps",
        "0",
        "--wheel-speed-max",
        "1e9",
        "--json",
        str(d / "l.json"),
    )
    assert out.returncode == 0, out.stderr
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("robot-nav: warning:") and "capped" in lines[0], out.stderr
    assert json.loads((d / "l.json").read_text())["limits"]["wheel_speed_max"] == pytest.approx(8.0)
