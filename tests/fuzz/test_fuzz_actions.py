"""Fuzz `robot-nav drive --actions` files: a bad line -> ConfigError naming that line (CLI: exit 2)."""

from __future__ import annotations

import json

import pytest
from fuzz_count import tried
from hypothesis import given
from hypothesis import strategies as st

from robot_nav.errors import ConfigError
from robot_nav.sim.cli import read_actions

GOOD = json.dumps({"dx": 0.02, "dy": 0.0, "dtheta": 0.1, "kappa": 1.0})
BAD_LINES = st.one_of(
    st.text(min_size=1, max_size=60).filter(lambda s: s.strip() and "\n" not in s and "\r" not in s),
    st.sampled_from(
        [
            '{"dx": NaN, "dy": 0, "dtheta": 0}',
            '{"dx": Infinity, "dy": 0, "dtheta": 0}',
            '{"dx": 0.1, "dy": 0}',
            '{"dx": "0.1", "dy": 0, "dtheta": 0}',
            '{"dx": 0.1, "dy": 0, "dtheta": 0, "kappa": 0}',
            '{"dx": 0.1, "dy": 0, "dtheta": 0, "kappa": -1}',
            '{"dx": 0.1, "dy": 0, "dtheta": 0, "stop": "yes"}',
            '{"dx": 0.1, "dy": 0, "dtheta": 0, "speed": 3}',
            '{"dx": true, "dy": 0, "dtheta": 0}',
            "[0.1, 0, 0]",
            "null",
            '"dx"',
            '{"dx": 0.1, "dy": 0, "dtheta": 0',
            '{"dx": [0.1], "dy": 0, "dtheta": 0}',
        ]
    ),
)


@given(st.integers(0, 5), BAD_LINES, st.integers(0, 3))
def test_first_bad_line_is_named(tmp_path_factory, n_good, bad, n_after):
    tried("actions")
    path = tmp_path_factory.mktemp("act") / "a.jsonl"
    lines = [GOOD] * n_good + [bad] + [GOOD] * n_after
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    try:
        actions = read_actions(path)
    except ConfigError as exc:
        assert f"line {n_good + 1}" in str(exc), str(exc)
    else:  # the "bad" line happened to be a valid action
        assert len(actions) == n_good + 1 + n_after


@given(st.binary(max_size=200))
def test_binary_garbage_is_a_config_error(tmp_path_factory, raw):
    tried("actions")
    path = tmp_path_factory.mktemp("act") / "a.jsonl"
    path.write_bytes(raw)
    try:
        read_actions(path)
    except ConfigError:
        pass


@pytest.mark.parametrize(
    "content, line",
    [("\n\n" + GOOD + "\n{bad\n", 4), ('{"dx": NaN, "dy": 0, "dtheta": 0}\n', 1), ("", None)],
)
def test_cli_exits_2_with_the_line_number(tmp_path, capsys, monkeypatch, content, line):
    import robot_nav.cli
    from robot_nav.cli import main

    tried("actions")
    monkeypatch.setattr(robot_nav.cli, "_COMMAND_MODULES", ("robot_nav.sim.cli",))
    path = tmp_path / "a.jsonl"
    path.write_text(content)
    assert main(["drive", "--actions", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0]
    if line is not None:
        assert f"line {line}" in err[0]
