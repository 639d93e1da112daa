"""Agent-config overrides (`robot_nav.harness.overrides`, `--set SECTION.FIELD=VALUE` of `robot-nav run` /
`eval`): parsed to the field's type, refused with the item named, a resume key of eval, named in every record.

    python -m pytest tests/harness/test_overrides.py -q
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from robot_nav.agent.agent import EscapeConfig, variant_config
from robot_nav.errors import ConfigError
from robot_nav.harness.config import RunConfig
from robot_nav.harness.evaluate import RESULTS_FILE, EvalConfig, plan_eval, run_eval
from robot_nav.harness.overrides import ON, apply_overrides, overrides_record, parse_overrides
from tests.harness.test_eval import _cfg, fresh_episodes

STEPS = 3  # [decisions] per episode


@pytest.fixture(scope="module")
def episodes():
    """Episodes generated now on the smallest procedural val_unseen scene (never stale)."""
    return fresh_episodes(n_r2r=1, n_obj=0)


def _applied(*items: str, variant: str = "vlfm"):
    return apply_overrides(variant_config(variant), parse_overrides(items))


# ============================================================================================== parsing
def test_values_are_parsed_to_the_fields_type() -> None:
    cfg = _applied(
        "planner.horizon=7",  # int
        "planner.clearance_margin=0.04",  # float
        "planner.kappa=1",  # an int text for a float field is the float
        "planner.trail_exempt=False",  # bool (any case)
        "stall_guard=true",  # top-level bool
        "planner.squeeze_margin=None",  # float | None
        "stop.value_mass_threshold=0.5",  # float | None, set
        "planner.branch_offsets=(0.0, 0.4)",  # tuple[float, ...]
    )
    assert cfg.planner.horizon == 7 and isinstance(cfg.planner.horizon, int)
    assert cfg.planner.clearance_margin == 0.04
    assert cfg.planner.kappa == 1.0 and isinstance(cfg.planner.kappa, float)
    assert cfg.planner.trail_exempt is False and cfg.stall_guard is True
    assert cfg.planner.squeeze_margin is None and cfg.stop.value_mass_threshold == 0.5
    assert cfg.planner.branch_offsets == (0.0, 0.4)
    base = variant_config("vlfm")
    assert cfg.planner.beam_width == base.planner.beam_width and cfg.mapper == base.mapper  # the rest kept
    assert _applied("planner.branch_offsets=0.1,-0.2,0.3").planner.branch_offsets == (0.1, -0.2, 0.3)
    assert parse_overrides(["planner.branch_offsets=[]"])[0].value == ()  # (the planner refuses it)
    assert _applied("planner.start_support=1").planner.start_support is True


def test_optional_sections_switch_on_at_their_defaults_or_off_in_any_item_order() -> None:
    on = _applied("escape.margin=0.1", "escape=on", variant="frontier")  # the section first, whatever order
    assert on.escape == EscapeConfig(margin=0.1) and variant_config("frontier").escape is None
    assert _applied("escape=on", variant="frontier").escape == EscapeConfig()
    assert _applied("prior=None").prior is None and _applied("route=off", variant="vlfm_route").route is None
    kept = _applied("route=on", "route.w_turn=2.5", variant="vlfm_route")  # on already: the variant's own
    assert kept.route is not None and kept.route.w_turn == 2.5
    parsed = parse_overrides(["planner.squeeze_margin=None", "escape=on", "planner.branch_offsets=0,0.4"])
    assert parsed[0].key == "escape" and parsed[0].value == ON
    assert overrides_record(parsed) == {
        "escape": "on",
        "planner.branch_offsets": [0.0, 0.4],
        "planner.squeeze_margin": None,
    }


@pytest.mark.parametrize(
    "items, needle",
    [
        (["nosuch.field=1"], r"nosuch\.field=1: AgentConfig has no field 'nosuch'"),  # unknown section
        (["planner.nosuch=1"], r"planner\.nosuch=1: section 'planner' \(PlannerConfig\) has no field"),
        (["stall_guards=true"], "no field 'stall_guards'"),  # unknown top-level field
        (["planner.horizon=1.5"], r"planner\.horizon=1\.5: '1\.5' is not of type int"),
        (["planner.horizon=None"], "is not of type int"),  # not optional: None is a bad value
        (["planner.kappa=fast"], "'fast' is not of type float"),
        (["planner.trail_exempt=maybe"], "'maybe' is not of type bool"),
        (["planner.branch_offsets=0.1,x"], "'x' is not of type float"),
        (["planner.horizon"], "needs SECTION.FIELD=VALUE"),  # no value
        (["=3"], "needs SECTION.FIELD=VALUE"),
        (["planner..horizon=3"], "needs SECTION.FIELD=VALUE"),
        (["planner=on"], "not optional: set its fields"),
        (["escape=yes"], "an optional section takes 'on' or 'None'"),
        (["planner.horizon.x=1"], "'planner.horizon' is not a section"),
        (["variant=vlfm"], "set with --variant"),
        (["localization=None"], "set with --localization"),
        (["planner.horizon=3", "planner.horizon=4"], "given twice"),
        (["escape=None", "escape.margin=0.1"], "switched off by --set escape=None"),
        ("planner.horizon=3", "a sequence"),  # a bare string, not one item per override
    ],
)
def test_bad_items_are_refused_naming_them(items, needle: str) -> None:
    with pytest.raises(ConfigError, match=needle):
        parse_overrides(items)


@pytest.mark.parametrize(
    "items, variant, needle",
    [
        # a field of a section the variant has off: switch it on first
        (["escape.margin=0.1"], "frontier", r"'escape' is off \(None\) in variant 'frontier'.*escape=on"),
        (["prior.l2=2"], "frontier", "'prior' is off"),
        # the config's own checks: a value of the right type out of range
        (["stop.max_steps=0"], "vlfm", r"stop\.max_steps=0: StopConfig\.max_steps must be an int >= 1"),
        (["spin_rate=2.0"], "vlfm", r"spin_rate=2\.0: AgentConfig\.spin_rate must be in"),
    ],
)
def test_values_the_variants_config_refuses_are_config_errors_naming_the_item(items, variant, needle) -> None:
    parsed = parse_overrides(items)  # the types are fine
    with pytest.raises(ConfigError, match=needle):
        apply_overrides(variant_config(variant), parsed)


def test_run_and_eval_configs_check_their_overrides_when_built() -> None:
    assert RunConfig(overrides=["planner.horizon=7"]).overrides == ("planner.horizon=7",)  # a list: a tuple
    RunConfig(overrides=("prior.l2=2",))  # variant not known yet (best available): the types only
    with pytest.raises(ConfigError, match="'prior' is off"):
        RunConfig(variant="frontier", overrides=("prior.l2=2",))
    with pytest.raises(ConfigError, match=r"planner\.nosuch"):
        RunConfig(overrides=("planner.nosuch=1",))
    with pytest.raises(ConfigError, match=r"RunConfig\.overrides must be a tuple"):
        RunConfig(overrides="planner.horizon=7")
    with pytest.raises(ConfigError, match=r"'prior' is off \(None\) in variant 'frontier'"):
        EvalConfig(variants=("vlfm", "frontier"), overrides=("prior.l2=2",))  # every variant must take it
    with pytest.raises(ConfigError, match="'localization' is off"):  # raw odometry: no scan matcher to tune
        EvalConfig(localization="odometry", overrides=("localization.sigma=0.1",))
    assert EvalConfig(overrides=("localization.sigma=0.1",)).overrides == ("localization.sigma=0.1",)


# ============================================================================================== eval
def test_overrides_are_a_resume_key_compared_parsed(tmp_path: Path, episodes) -> None:
    plan_eval(_cfg(tmp_path, episodes, overrides=("planner.clearance_margin=0.10",)))
    resolved = json.loads((tmp_path / "eval_config.json").read_text())
    assert resolved["overrides"] == {"planner.clearance_margin": 0.1}
    plan_eval(_cfg(tmp_path, episodes, overrides=("planner.clearance_margin=0.1",)))  # the same value
    with pytest.raises(
        ConfigError, match=r"overrides: recorded \{'planner.clearance_margin': 0.1\}, now \{\}"
    ):
        plan_eval(_cfg(tmp_path, episodes))
    with pytest.raises(ConfigError, match="overrides"):
        plan_eval(_cfg(tmp_path, episodes, overrides=("planner.clearance_margin=0.2",)))
    with pytest.raises(ConfigError, match="overrides"):
        plan_eval(_cfg(tmp_path, episodes, overrides=("planner.clearance_margin=0.1", "stall_guard=true")))
    # a directory written before the key existed holds the variants' own configs
    cfg_path = tmp_path / "eval_config.json"
    old = json.loads(cfg_path.read_text())
    del old["overrides"]
    cfg_path.write_text(json.dumps(old))
    plan_eval(_cfg(tmp_path, episodes))
    with pytest.raises(ConfigError, match="overrides"):
        plan_eval(_cfg(tmp_path, episodes, overrides=("planner.clearance_margin=0.1",)))


def test_an_override_reaches_the_agent_and_is_named_in_the_record(tmp_path: Path, episodes) -> None:
    # the stop rule's own step limit at 1 decision: the agent stops before the run's limit of STEPS
    res = run_eval(_cfg(tmp_path / "ov", episodes, overrides=("stop.max_steps=1", "planner.horizon=7")))
    (rec,) = [json.loads(x) for x in (tmp_path / "ov" / RESULTS_FILE).read_text().splitlines()]
    assert res.n_failed == 0 and rec["status"] == "ok"
    assert rec["overrides"] == {"planner.horizon": 7, "stop.max_steps": 1}
    assert rec["steps"] < STEPS and rec["stopped"] and rec["stop_reason"] == "step_limit"
    assert res.summary["config"]["overrides"] == rec["overrides"]


# ============================================================================================== CLI
def test_set_is_a_repeatable_flag_of_run_and_eval() -> None:
    from robot_nav.cli import build_parser
    from robot_nav.harness.cli import _eval_config, _run_config
    from robot_nav.sim.config import SimConfig

    parser = build_parser()
    items = ["planner.clearance_margin=0.04", "escape=on"]
    run = parser.parse_args(["run", "--variant", "frontier", "--set", items[0], "--set", items[1]])
    assert _run_config(run).overrides == tuple(items)
    assert _run_config(parser.parse_args(["run"])).overrides == ()
    ev = parser.parse_args(
        [
            "eval",
            "--variants",
            "frontier",
            "--episodes",
            "1",
            "--out",
            "x",
            "--set",
            items[0],
            "--set",
            items[1],
        ]
    )
    assert _eval_config(ev, SimConfig()).overrides == tuple(items)
    ev = parser.parse_args(["eval", "--variants", "frontier", "--episodes", "1", "--out", "x"])
    assert _eval_config(ev, SimConfig()).overrides == ()


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "--variant", "frontier", "--max-steps", "1", "--set", "planner.nosuch=1"],
        ["eval", "--variants", "frontier", "--episodes", "1", "--out", "x", "--set", "planner.horizon=wide"],
    ],
)
def test_a_bad_set_exits_2_with_one_line_naming_it(argv, capsys: pytest.CaptureFixture[str]) -> None:
    from robot_nav.cli import main

    assert main(argv) == 2
    err = [line for line in capsys.readouterr().err.strip().splitlines() if line.startswith("robot-nav")]
    assert len(err) == 1 and argv[-1] in err[0]
