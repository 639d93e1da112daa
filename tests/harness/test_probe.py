"""Decision probes (`robot_nav.harness.probe`): a row per decision from the run's ground truth,
observation-only score terms beside the agent's, and an eval that writes rows next to its records and resumes.

    python -m pytest tests/harness/test_probe.py -q
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from robot_nav.harness.evaluate import RESULTS_FILE, SUMMARY_FILE, EvalJob, plan_eval
from robot_nav.harness.probe import Probe, ProbeStep, run_probe_eval, run_probed_job
from robot_nav.harness.run import RunContext
from tests.harness.test_eval import _cfg, fresh_episodes

STEPS = 3  # [decisions] per episode


@pytest.fixture(scope="module")
def episodes():
    """Two episodes generated now on the smallest procedural val_unseen scene (never stale)."""
    return fresh_episodes(n_r2r=2, n_obj=0)


def ground_truth_probe(job: EvalJob) -> Probe:
    """Every decision but the second: its step, the true position and its geodesic to the goal."""

    def on_decision(step: ProbeStep) -> dict[str, Any] | None:
        if step.info.step == 1:
            return None  # no row for this decision
        pose = step.context.sim.ground_truth_pose()
        d = float(step.goal_distance(np.array([[pose.x, pose.y]]))[0])
        return {"episode": job.episode.episode_id, "step": step.info.step, "d_goal_m": d}

    return Probe(on_decision)


class ZeroTerm:
    """An observation-only score term: scores every candidate 0."""

    name = "zero_probe"

    def __init__(self) -> None:
        self.instruction = ""

    def reset(self, instruction: str) -> None:
        self.instruction = instruction

    def score(self, candidates: Sequence[Any], context: Any) -> np.ndarray:
        return np.zeros(len(candidates))


def test_probed_job_returns_the_record_and_one_row_per_probed_decision(tmp_path: Path, episodes) -> None:
    (job, _) = plan_eval(_cfg(tmp_path, episodes)).jobs
    record, rows = run_probed_job(job, ground_truth_probe)
    assert record["status"] == "ok" and record["steps"] == STEPS
    assert [r["step"] for r in rows] == [0, 2] and {r["episode"] for r in rows} == {job.episode.episode_id}
    # after the last decision's action the robot is where the episode ended: the probe's geodesic is NE
    assert rows[-1]["d_goal_m"] == pytest.approx(record["metrics"]["ne"], abs=1e-6)


def test_extra_terms_are_scored_beside_the_agents_own(tmp_path: Path, episodes) -> None:
    (job, _) = plan_eval(_cfg(tmp_path, episodes)).jobs
    term = ZeroTerm()
    seen: list[tuple[str, ...]] = []

    def extra(ctx: RunContext) -> list[ZeroTerm]:
        term.reset(ctx.agent.instruction)
        return [term]

    def probe(job: EvalJob) -> Probe:
        return Probe(lambda step: seen.append(step.info.term_names), extra_terms=extra)

    record, rows = run_probed_job(job, probe)
    assert record["status"] == "ok" and rows == []  # on_decision returned None every time
    assert len(seen) == STEPS and all(names[-1] == "zero_probe" for names in seen)
    assert term.instruction == job.episode.instruction.instruction_text  # (3 decisions: the initial spin)


def test_probe_eval_writes_rows_before_records_and_resumes(tmp_path: Path, episodes) -> None:
    out, lines = tmp_path / "probe", []
    probes = out / "probes.jsonl"
    res = run_probe_eval(_cfg(out, episodes), ground_truth_probe, probes, log=lines.append)
    assert (res.n_run, res.n_failed) == (2, 0) and (out / SUMMARY_FILE).is_file()
    written = [json.loads(x) for x in probes.read_text().splitlines()]
    records = [json.loads(x) for x in (out / RESULTS_FILE).read_text().splitlines()]
    ids = [e.episode_id for e in episodes]
    assert [w["episode_id"] for w in written] == ids == [r["episode_id"] for r in records]
    assert all(w["task"] == "r2r" and [d["step"] for d in w["decisions"]] == [0, 2] for w in written)
    assert lines == [f"{i}: ok 2 decisions" for i in ids]
    again = run_probe_eval(_cfg(out, episodes), ground_truth_probe, probes, log=None)
    assert (again.n_run, again.n_skipped) == (0, 2) and len(probes.read_text().splitlines()) == 2


def test_a_failing_episode_is_its_error_record_with_no_rows(tmp_path: Path, episodes) -> None:
    import dataclasses

    bogus = dataclasses.replace(episodes[0], episode_id="bogus_episode", scene_id="no_such_scene")
    (job,) = plan_eval(_cfg(tmp_path, (bogus,))).jobs
    record, rows = run_probed_job(job, ground_truth_probe)
    assert record["status"] == "error" and record["error"]["type"] == "SceneError" and rows == []


def counting_probe(job: EvalJob) -> Probe:
    """A row per decision with the simulator's collision count at the start (`on_start`) beside it."""
    start: dict[str, int] = {}

    def on_start(ctx: RunContext) -> None:
        start["collisions"] = int(ctx.sim.collisions)

    def on_decision(step: ProbeStep) -> dict[str, Any]:
        return {"step": step.info.step, "start_collisions": start["collisions"]}

    return Probe(on_decision, on_start=on_start)


def test_rows_can_be_a_record_field_of_one_shard_without_a_probes_file(tmp_path: Path, episodes) -> None:
    from robot_nav.errors import ConfigError

    out, lines = tmp_path / "shard", []

    def describe(job: EvalJob, record: dict[str, Any], rows: list[dict[str, Any]]) -> str:
        return f"{job.episode.episode_id} {record['steps']} steps"

    res = run_probe_eval(
        _cfg(out, episodes),
        counting_probe,
        None,
        lines.append,
        rows_key="log",
        describe=describe,
        shard=(1, 2),
    )
    (rec,) = [json.loads(x) for x in (out / RESULTS_FILE).read_text().splitlines()]
    assert rec["episode_id"] == episodes[1].episode_id  # every 2nd pair from the 2nd: the second episode
    assert [r["step"] for r in rec["log"]] == list(range(STEPS)) and rec["log"][0]["start_collisions"] == 0
    assert lines == [f"{episodes[1].episode_id} {STEPS} steps"]
    assert (res.n_pairs, res.n_run, res.n_skipped, res.n_failed) == (1, 1, 0, 0) and res.summary == {}
    assert not (out / SUMMARY_FILE).exists() and sorted(p.name for p in out.iterdir()) == [
        "eval_config.json",
        RESULTS_FILE,
    ]
    # resumed, the shard is the same pairs (of the eval, not of what is left): nothing to run
    again = run_probe_eval(_cfg(out, episodes), counting_probe, None, None, rows_key="log", shard=(1, 2))
    assert (again.n_run, again.n_skipped) == (0, 1)
    with pytest.raises(ConfigError, match="0 <= k < n"):
        run_probe_eval(_cfg(out, episodes), counting_probe, None, None, rows_key="log", shard=(2, 2))
    with pytest.raises(ConfigError, match="probes file or a rows_key"):
        run_probe_eval(_cfg(out, episodes), counting_probe, None, None)
