"""`robot-nav serve-sim` and `run --driver`: bad input exits 2 with a one-line reason naming the value."""

from __future__ import annotations

import pytest

from robot_nav.cli import main


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["serve-sim", "--domain", "999"], "domain id must be an int in [0, 232], got 999"),
        (["serve-sim", "--camera-hz", "90", "--odom-hz", "50"], "camera_hz (90.0) must not exceed odom_hz"),
        (["run", "--driver", "ros2", "--ros2-domain", "-1", "--max-steps", "1"], "got -1"),
        (["run", "--driver", "ros2", "--ros2-connect-timeout", "0", "--max-steps", "1"], "connect_timeout"),
    ],
)
def test_bad_input_exits_2(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1, err
