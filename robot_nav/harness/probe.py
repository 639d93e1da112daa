"""Decision probes: eval episodes with a callback after every decision that records a row of its own.

A decision-level benchmark asks a question at every decision of ordinary eval episodes (same episodes,
seeds and results.jsonl records as `robot-nav eval`, resumable) and keeps one row per probed decision:

    def make_probe(job: EvalJob) -> Probe:                      # module level: pickled to the workers
        def on_decision(step: ProbeStep) -> dict[str, Any] | None:
            pose = step.context.sim.ground_truth_pose()         # ground truth: a probe is a diagnostic
            d = step.goal_distance(np.array([[pose.x, pose.y]]))[0]
            return {"step": step.info.step, "d_goal_m": float(d)}  # None: nothing to record here
        return Probe(on_decision)

    run_probe_eval(EvalConfig(...), make_probe, out / "probes.jsonl")

`run_probed_job(job, make_probe)` is one episode: the eval record and the rows. `run_probe_eval` runs every
pair `plan_eval` has left (local backend, one episode per task) and appends, per episode, one line
`{"episode_id", "task", "decisions": rows}` to the probes file before the episode's record goes to
results.jsonl (a pair is skipped on a rerun only once both exist), then writes the eval's summary. With
`rows_key` the rows are also (or, without a probes file, only) a field of the episode's record
(`run_probe_eval(config, make_probe, None, rows_key="collision_log")`); `shard=(k, n)` runs every n-th pair
of the eval from the k-th (one directory per shard; a shard writes no summary); `describe` words the
per-episode log line. The agent-config overrides of a probed eval are `EvalConfig.overrides`.

`Probe.extra_terms` adds score terms to the agent before the first decision, to be probed beside the
agent's own (e.g. a second imagination term on true frames); they must not change the decisions (a zero
weight), or the episode is no longer the eval's. `Probe.on_start` sees the run before the first decision
(e.g. the simulator's counters the rows are differences of).
"""

from __future__ import annotations

import functools
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from robot_nav.agent.agent import StepInfo
from robot_nav.agent.interfaces import ScoreTerm
from robot_nav.errors import ConfigError
from robot_nav.harness.evaluate import (
    EvalConfig,
    EvalJob,
    EvalPlan,
    EvalResult,
    ResultWriter,
    execute_jobs,
    finish_eval,
    plan_eval,
    run_job,
)
from robot_nav.harness.run import RunContext, RunHooks
from robot_nav.tasks.metrics import DistanceToGoal, goal_distance_fn, metric_grid


@dataclass(frozen=True)
class ProbeStep:
    """What a probe sees after one decision's action was executed."""

    context: RunContext  # the run: agent, robot (`last_obs`), simulator (ground truth), episode
    info: StepInfo  # the decision
    goal_distance: DistanceToGoal  # (N, 2) world xy [m] -> (N,) geodesic to the nearest goal [m] (inf: none)


@dataclass(frozen=True)
class Probe:
    """One episode's probe: `on_decision` returns the decision's row (JSON-serialisable) or None (no row);
    `extra_terms` (optional) returns score terms appended to the agent's before the first decision;
    `on_start` (optional) is called after them, before the first decision."""

    on_decision: Callable[[ProbeStep], dict[str, Any] | None]
    extra_terms: Callable[[RunContext], Sequence[ScoreTerm]] | None = None
    on_start: Callable[[RunContext], None] | None = None


class _GoalDistance:
    """The episode's DistanceToGoal, built on its first call (inside the run: a scene that fails to load is
    the record's error; a probe that never asks costs nothing)."""

    def __init__(self, job: EvalJob) -> None:
        self.job = job
        self.fn: DistanceToGoal | None = None

    def __call__(self, xy: np.ndarray) -> np.ndarray:
        if self.fn is None:
            episode = self.job.episode
            self.fn = goal_distance_fn(metric_grid(episode.scene_id), episode.goals_xy())
        return self.fn(xy)


# EvalJob -> that episode's Probe; called in the worker, so it must be picklable (a module-level function
# or a functools.partial of one)
ProbeFactory = Callable[[EvalJob], Probe]


def run_probed_job(job: EvalJob, probe: ProbeFactory) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Run one pair as `run_job` does (never raises for a failing episode) with `probe(job)` called after
    every decision; (the eval record, the rows it returned in decision order)."""
    rows: list[dict[str, Any]] = []
    p = probe(job)
    extra_terms = p.extra_terms
    goal_distance = _GoalDistance(job)

    def on_start(ctx: RunContext) -> None:
        if extra_terms is not None:
            ctx.agent.terms = (*ctx.agent.terms, *extra_terms(ctx))
        if p.on_start is not None:
            p.on_start(ctx)

    def on_step(ctx: RunContext, info: StepInfo) -> None:
        row = p.on_decision(ProbeStep(ctx, info, goal_distance))
        if row is not None:
            rows.append(row)

    record = run_job(job, RunHooks(on_start=on_start, on_step=on_step))
    return record, rows


def print_line(text: str) -> None:
    """The default log of `run_probe_eval`: the line on stdout, flushed (a long run shows its progress)."""
    print(text, flush=True)


def default_describe(job: EvalJob, record: dict[str, Any], rows: list[dict[str, Any]]) -> str:
    """The default log line of an episode: "<episode>: <status> <n> decisions"."""
    return f"{job.episode.episode_id}: {record.get('status')} {len(rows)} decisions"


# (job, its record, its rows) -> the line logged when the episode finished
Describe = Callable[[EvalJob, dict[str, Any], list[dict[str, Any]]], str]


def _shard_pairs(plan: EvalPlan, shard: tuple[int, int]) -> set[tuple[str, str]]:
    """The (episode_id, variant) pairs of shard (k, n): every n-th pair of the eval, from the k-th, in the
    plan's (episode, variant) order (the whole selection, not the pending pairs: a resumed shard keeps its
    pairs)."""
    k, n = shard
    if isinstance(k, bool) or isinstance(n, bool) or not (isinstance(k, int) and isinstance(n, int)):
        raise ConfigError(f"shard must be (k, n) ints, got {shard!r}")
    if not (n >= 1 and 0 <= k < n):
        raise ConfigError(f"shard k/n needs n >= 1 and 0 <= k < n, got {k}/{n}")
    pairs = [(e.episode_id, v) for e in plan.episodes for v in plan.config.variants]
    return set(pairs[k::n])


def run_probe_eval(
    config: EvalConfig,
    probe: ProbeFactory,
    probes_path: Path | None,
    log: Callable[[str], None] | None = print_line,
    *,
    rows_key: str | None = None,
    describe: Describe = default_describe,
    shard: tuple[int, int] | None = None,
) -> EvalResult:
    """Run every pair of `config` that has no record yet with `probe`, append each episode's rows to
    `probes_path` and its record to results.jsonl (in that order), then write summary.json / results.md.

    `probes_path` None: no probes file (then give `rows_key`); `rows_key`: the rows are also the record's
    field of that name (one the record does not have). `log`: one line per finished episode, worded by
    `describe` (default "<episode>: <status> <n> decisions"; log None: quiet). `shard` (k, n): only every
    n-th pair of the eval from the k-th; a shard writes no summary (its result's `summary` is empty)."""
    if probes_path is None and rows_key is None:
        raise ConfigError("run_probe_eval needs a probes file or a rows_key (where the rows go)")
    plan = plan_eval(config)
    jobs = list(plan.jobs)  # pairs without a record (their rows, if any, are superseded by the new ones)
    mine = _shard_pairs(plan, shard) if shard is not None else None
    if mine is not None:
        jobs = [j for j in jobs if (j.episode.episode_id, j.variant) in mine]
    if probes_path is not None:
        probes_path = Path(probes_path)
        probes_path.parent.mkdir(parents=True, exist_ok=True)
    writer = ResultWriter(plan.results_path)
    t0 = time.perf_counter()
    worker = functools.partial(run_probed_job, probe=probe)
    try:
        for job, (record, rows) in execute_jobs(jobs, config, plan.results_path, worker=worker):
            if probes_path is not None:
                line = {"episode_id": job.episode.episode_id, "task": job.episode.task, "decisions": rows}
                with probes_path.open("a") as f:
                    f.write(json.dumps(line) + "\n")
            if rows_key is not None:
                if rows_key in record:
                    raise ConfigError(f"rows_key {rows_key!r} is a field of the eval record already")
                record = {**record, rows_key: rows}
            writer.write(record)
            if log is not None:
                log(describe(job, record, rows))
    finally:
        writer.close()
    if mine is None:
        return finish_eval(plan, len(jobs), t0)
    ours = [r for r in plan.selected_records() if (r["episode_id"], r["variant"]) in mine]
    n_failed = sum(1 for r in ours if r.get("status") != "ok")
    n_run = len(jobs)
    return EvalResult(
        plan.out_dir, len(mine), n_run, len(mine) - n_run, n_failed, {}, time.perf_counter() - t0
    )


__all__ = [
    "Describe",
    "Probe",
    "ProbeFactory",
    "ProbeStep",
    "default_describe",
    "print_line",
    "run_probe_eval",
    "run_probed_job",
]
