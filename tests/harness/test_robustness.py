"""`robot-nav robustness`: conditions from the fault registry, one eval directory per condition, paired
deltas against the nominal run, limit violations counted, resumable.

    python -m pytest tests/harness/test_robustness.py -q
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from robot_nav.errors import ConfigError
from robot_nav.harness.evaluate import RESULTS_FILE, EvalConfig
from robot_nav.harness.robustness import (
    JSON_FILE,
    NOMINAL,
    TABLE_FILE,
    RobustnessConfig,
    conditions,
    run_robustness,
)
from robot_nav.sim.config import SimConfig
from robot_nav.sim.faults import FAULTS, FaultSpec, fault_info, parse_faults
from tests.harness.test_eval import _cfg as eval_cfg
from tests.harness.test_eval import fresh_episodes

STEPS = 12  # [decisions] per episode: late_obstacle=10 (control steps) must have fired


@pytest.fixture(scope="module")
def episodes():
    return fresh_episodes(n_r2r=1, n_obj=0)


def _cfg(out: Path, episodes, **kw) -> RobustnessConfig:
    return RobustnessConfig(eval=eval_cfg(out, episodes, max_steps=STEPS), **kw)


def _refuse(token: str) -> None:
    raise ValueError(f"not strict JSON: {token}")


def test_every_fault_has_two_valid_table_levels() -> None:
    for info in FAULTS:
        assert len(info.table_levels) == 2, info.name
        for lv in info.table_levels:
            FaultSpec(info.name, lv)  # inside the fault's valid range (raises otherwise)
        assert info.table_levels[0] != info.table_levels[1], info.name


def test_conditions_are_nominal_then_each_fault_at_each_level(tmp_path: Path, episodes) -> None:
    conds = conditions(_cfg(tmp_path, episodes))
    assert conds[0].name == NOMINAL and conds[0].faults == ()
    assert len(conds) == 1 + 2 * len(FAULTS)
    names = [c.name for c in conds[1:]]
    assert len(set(names)) == len(names)
    only = conditions(_cfg(tmp_path, episodes, faults=("latency",), levels=("severe",)))
    assert [c.name for c in only] == [NOMINAL, f"latency={fault_info('latency').table_levels[1]:g}"]


def test_bad_config_is_refused(tmp_path: Path, episodes) -> None:
    with pytest.raises(ConfigError, match="unknown fault 'no_such'"):
        _cfg(tmp_path, episodes, faults=("no_such",))
    with pytest.raises(ConfigError, match="unknown level 'extreme'"):
        _cfg(tmp_path, episodes, levels=("extreme",))
    ev = EvalConfig(
        variants=("frontier",), episodes=1, out_dir=tmp_path, sim=SimConfig(faults=parse_faults("latency"))
    )
    with pytest.raises(ConfigError, match="no faults"):
        RobustnessConfig(eval=ev)


def test_robustness_runs_conditions_pairs_them_and_resumes(tmp_path: Path, episodes) -> None:
    out = tmp_path / "rob"
    cfg = _cfg(out, episodes, faults=("stuck_wheel", "late_obstacle"), levels=("severe",))
    res = run_robustness(cfg)
    assert res.n_conditions == 3 and res.n_run == 3 * len(episodes) and res.n_failed == 0
    for c in conditions(cfg):  # an ordinary eval directory per condition, faults recorded per episode
        recs = [json.loads(x) for x in (out / c.name / RESULTS_FILE).read_text().splitlines()]
        assert len(recs) == len(episodes)
        assert all(r["faults"] == [str(f) for f in c.faults] for r in recs)
        assert all(r["limit_violations"] == 0 and r["commands"] == STEPS for r in recs)
    summary = json.loads((out / JSON_FILE).read_text(), parse_constant=_refuse)  # strict JSON
    rows = summary["conditions"]
    assert list(rows) == [NOMINAL, "stuck_wheel=0", "late_obstacle=10"]
    assert rows[NOMINAL]["variants"]["frontier"]["paired_vs_nominal"] is None
    stuck = rows["stuck_wheel=0"]["variants"]["frontier"]
    assert stuck["paired_vs_nominal"]["n"] == len(episodes)
    assert stuck["limit_violations"] == 0 and stuck["fault_stats"]["wheel_seized"] == len(episodes)
    late = rows["late_obstacle=10"]["variants"]["frontier"]
    assert late["fault_stats"]["obstacles_spawned"] == len(episodes)
    assert rows[NOMINAL]["variants"]["frontier"]["fault_stats"] is None
    # the same seeds: a seized wheel changes where the robot goes, not the seed of the episode
    nominal_recs = [json.loads(x) for x in (out / NOMINAL / RESULTS_FILE).read_text().splitlines()]
    stuck_recs = [json.loads(x) for x in (out / "stuck_wheel=0" / RESULTS_FILE).read_text().splitlines()]
    assert sorted(r["seed"] for r in nominal_recs) == sorted(r["seed"] for r in stuck_recs)
    table = (out / TABLE_FILE).read_text()
    assert "| `stuck_wheel=0` | severe |" in table and "## frontier" in table
    again = run_robustness(cfg)  # nothing left to run
    assert again.n_run == 0 and json.loads((out / JSON_FILE).read_text())["conditions"] == rows
