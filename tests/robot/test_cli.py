"""`robot-nav limits` and the shared robot flags."""

from __future__ import annotations

import argparse
import json

import pytest

from robot_nav.errors import ConfigError, URDFError
from robot_nav.robot import cli
from robot_nav.robot.cli import LimitsConfig, add_robot_args, robot_config_from_args, run_limits


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="robot-nav")
    cli.register(parser.add_subparsers(dest="command"))
    return parser


def test_limits_json(tmp_path):
    out = tmp_path / "limits.json"
    args = _parser().parse_args(["limits", "--samples", "300", "--sim-steps", "5", "--json", str(out)])
    assert args.func(args) == 0
    data = json.loads(out.read_text())
    assert data["robot"] == "rn_diffbot" and data["samples"] == 300 and data["violations"] == 0
    for key in ("v_max", "omega_max", "a_max", "j_max", "wheel_speed_max"):
        assert data["max"][key] <= data["limits"][key] * (1 + 1e-6) + 1e-9
    assert data["max"]["j_max"] > 0.5 * data["limits"]["j_max"]  # the sweep does push the limits
    assert data["tracking_error"]["action_vs_arc_position_m"]["max"] >= 0
    assert data["limit_notes"]
    assert data["sim_rollout"]["status"] in ("ok",) or data["sim_rollout"]["status"].startswith("skipped")


def test_limits_turtlebot(tmp_path):
    from tests.robot.conftest import tb3_urdf

    result = run_limits(LimitsConfig(urdf=tb3_urdf("waffle_pi"), samples=200, sim_steps=0))
    assert result["violations"] == 0 and result["limits"]["v_max"] == 0.26


def test_robot_flags():
    parser = argparse.ArgumentParser()
    add_robot_args(parser)
    cfg = robot_config_from_args(
        parser.parse_args(["--wheel-joints", "l, r", "--v-max", "0.3", "--camera-frame", "c"])
    )
    assert cfg.wheel_joints == ("l", "r") and cfg.v_max == 0.3 and cfg.camera_frame == "c"
    with pytest.raises(ConfigError):
        robot_config_from_args(parser.parse_args(["--wheel-joints", "only_one"]))
    with pytest.raises(SystemExit):
        parser.parse_args(["--v-max", "nan"])


def test_bad_input_errors(tmp_path):
    with pytest.raises(URDFError):
        run_limits(LimitsConfig(urdf=tmp_path / "missing.urdf", samples=10, sim_steps=0))
    with pytest.raises(ConfigError):
        LimitsConfig(samples=0)
