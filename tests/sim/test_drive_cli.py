"""`robot-nav drive` end to end: JSON result, a readable .rrd, bad input exits 2 with a one-line reason."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from robot_nav.cli import main
from robot_nav.errors import ConfigError
from robot_nav.sim.cli import DriveConfig, read_actions, run_drive

RERUN = shutil.which("rerun") or next(
    (str(p) for p in [Path(sys.executable).parent / "rerun"] if p.is_file()), None
)  # the rerun-sdk CLI, also when the venv is not activated


@pytest.fixture(autouse=True)
def _only_drive_command(monkeypatch):
    """Dispatch through the real `robot-nav` main, with only this room's sub-command registered (so another
    room's CLI cannot break these tests)."""
    import robot_nav.cli

    monkeypatch.setattr(robot_nav.cli, "_COMMAND_MODULES", ("robot_nav.sim.cli",))


def _write_actions(path, lines):
    path.write_text("\n".join(lines) + "\n")
    return path


def test_drive_random_writes_json_and_rrd(tmp_path):
    out_json, out_rrd = tmp_path / "drive.json", tmp_path / "drive.rrd"
    rc = main(["drive", "--random", "12", "--seed", "3", "--json", str(out_json), "--rrd", str(out_rrd)])
    assert rc == 0
    result = json.loads(out_json.read_text())
    assert result["steps"] == 12
    for key in ("collisions", "odometry_error_m", "max", "limits", "violations", "config"):
        assert key in result
    assert result["violations"] == 0 and result["wheel_clamps"] == 0
    for key in ("v", "omega", "a", "jerk", "wheel_speed"):
        assert 0.0 <= result["max"][key] <= result["limits"][key] * (1 + 1e-6)
    assert result["max"]["v"] > 0.0
    assert result["config"]["random_steps"] == 12 and result["config"]["sim"]["physics_hz"] == 240
    assert 0.0 <= result["odometry_error_m"] < 1.0
    assert out_rrd.stat().st_size > 10_000
    if RERUN is None:
        pytest.skip("rerun CLI not on PATH: cannot read the recording back")
    verify = subprocess.run(
        [RERUN, "rrd", "verify", str(out_rrd)], capture_output=True, text=True, timeout=60
    )
    assert verify.returncode == 0, verify.stderr
    printed = subprocess.run(
        [RERUN, "rrd", "print", str(out_rrd)], capture_output=True, text=True, timeout=60
    )
    text = printed.stdout + printed.stderr
    for entity in (
        "/world/robot/camera/rgb",
        "/world/robot/camera/depth",
        "/world/robot/camera/segmentation",
        "/world/trajectory/ground_truth",
        "/world/trajectory/odometry",
        "/control/v/commanded",
        "/control/v/limited",
        "/control/omega/limited",
        "/world/scene/wall_partition",
        "/config/resolved",
        "/events",
    ):
        assert entity in text, entity


def test_drive_actions_file(tmp_path):
    actions = _write_actions(
        tmp_path / "a.jsonl", ['{"dx": 0.04, "dy": 0, "dtheta": 0, "kappa": 1}'] * 8 + [""]
    )
    result = run_drive(DriveConfig(actions_path=actions, json_path=tmp_path / "r.json"))
    assert result.steps == 8
    assert result.final_pose.x > 1.5 + 0.1  # moved forward from the test room's start hint
    assert json.loads((tmp_path / "r.json").read_text())["steps"] == 8


@pytest.mark.parametrize(
    "bad_line, reason",
    [
        ("{not json", "not valid JSON"),
        ('{"dx": 0.1, "dy": 0}', "missing keys"),
        ('{"dx": 0.1, "dy": 0, "dtheta": 0, "speed": 2}', "unknown keys"),
        ('{"dx": NaN, "dy": 0, "dtheta": 0}', "finite"),
        ('{"dx": 0.1, "dy": 0, "dtheta": 0, "kappa": 0}', "kappa"),
        ("[1, 2, 3]", "expected an object"),
    ],
)
def test_bad_actions_line_exits_2_naming_the_line(tmp_path, capsys, bad_line, reason):
    good = '{"dx": 0.01, "dy": 0, "dtheta": 0, "kappa": 1}'
    actions = _write_actions(tmp_path / "bad.jsonl", [good, good, bad_line])
    assert main(["drive", "--actions", str(actions)]) == 2
    err = capsys.readouterr().err.strip()
    assert "line 3" in err and reason in err and "\n" not in err
    with pytest.raises(ConfigError, match="line 3"):
        read_actions(actions)


def test_drive_bad_input_exits_2(tmp_path, capsys):
    assert main(["drive", "--actions", str(tmp_path / "missing.jsonl")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["drive", "--random", "0"]) == 2
    with pytest.raises(SystemExit) as exc:  # argparse: exactly one command source
        main(["drive", "--random", "3", "--actions", "x.jsonl"])
    assert exc.value.code == 2
    assert main(["drive", "--random", "2", "--scene", "no_such_scene_xyz"]) == 2
