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
results.jsonl (a pair is skipped on a rerun only once both exist), then writes the eval's summary.

`Probe.extra_terms` adds score terms to the agent before the first decision, to be probed beside the
agent's own (e.g. a second imagination term on true frames); they must not change the decisions (a zero
weight), or the episode is no longer the eval's.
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
from robot_nav.harness.evaluate import (
    EvalConfig,
    EvalJob,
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
    `extra_terms` (optional) returns score terms appended to the agent's before the first decision."""

    on_decision: Callable[[ProbeStep], dict[str, Any] | None]
    extra_terms: Callable[[RunContext], Sequence[ScoreTerm]] | None = None


def _no_goal_distance(xy: np.ndarray) -> np.ndarray:
    raise RuntimeError("the goal distance is set when the run starts, before the first decision")


# EvalJob -> that episode's Probe; called in the worker, so it must be picklable (a module-level function
# or a functools.partial of one)
ProbeFactory = Callable[[EvalJob], Probe]


def run_probed_job(job: EvalJob, probe: ProbeFactory) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Run one pair as `run_job` does (never raises for a failing episode) with `probe(job)` called after
    every decision; (the eval record, the rows it returned in decision order)."""
    rows: list[dict[str, Any]] = []
    p = probe(job)
    extra_terms = p.extra_terms
    goal_distance: DistanceToGoal = _no_goal_distance

    def on_start(ctx: RunContext) -> None:
        nonlocal goal_distance  # here, not before the run: a scene that fails to load is the record's error
        goal_distance = goal_distance_fn(metric_grid(job.episode.scene_id), job.episode.goals_xy())
        if extra_terms is not None:
            ctx.agent.terms = (*ctx.agent.terms, *extra_terms(ctx))

    def on_step(ctx: RunContext, info: StepInfo) -> None:
        row = p.on_decision(ProbeStep(ctx, info, goal_distance))
        if row is not None:
            rows.append(row)

    record = run_job(job, RunHooks(on_start=on_start, on_step=on_step))
    return record, rows


def print_line(text: str) -> None:
    """The default log of `run_probe_eval`: the line on stdout, flushed (a long run shows its progress)."""
    print(text, flush=True)


def run_probe_eval(
    config: EvalConfig,
    probe: ProbeFactory,
    probes_path: Path,
    log: Callable[[str], None] | None = print_line,
) -> EvalResult:
    """Run every pair of `config` that has no record yet with `probe`, append each episode's rows to
    `probes_path` and its record to results.jsonl (in that order), then write summary.json / results.md.
    `log`: one line per finished episode ("<episode>: <status> <n> decisions"; None: quiet)."""
    plan = plan_eval(config)
    jobs = list(plan.jobs)  # pairs without a record (their rows, if any, are superseded by the new ones)
    probes_path = Path(probes_path)
    probes_path.parent.mkdir(parents=True, exist_ok=True)
    writer = ResultWriter(plan.results_path)
    t0 = time.perf_counter()
    worker = functools.partial(run_probed_job, probe=probe)
    try:
        for job, (record, rows) in execute_jobs(jobs, config, plan.results_path, worker=worker):
            line = {"episode_id": job.episode.episode_id, "task": job.episode.task, "decisions": rows}
            with probes_path.open("a") as f:
                f.write(json.dumps(line) + "\n")
            writer.write(record)
            if log is not None:
                log(f"{job.episode.episode_id}: {record.get('status')} {len(rows)} decisions")
    finally:
        writer.close()
    return finish_eval(plan, len(jobs), t0)


__all__ = ["Probe", "ProbeFactory", "ProbeStep", "print_line", "run_probe_eval", "run_probed_job"]
