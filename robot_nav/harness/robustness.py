"""`robot-nav robustness`: the robustness table -- every fault at two levels against the nominal run.

    robot-nav robustness --split val_unseen --variants vlfm --task r2r --episodes 8 --workers 2 \\
        --out benchmarks/results/reliability/robustness/val_unseen_r2r

One condition is the nominal simulator (no fault); every other is one fault of `robot_nav.sim.faults.FAULTS`
at one of its two table levels (`FaultInfo.table_levels`: mild, severe). Each condition is an ordinary
`robot-nav eval` directory under `--out` (`nominal/`, `frame_drop=0.1/`, ...: resumable, crash-safe, with its
own summary.json and results.md), and all conditions' pending episodes run in ONE worker pool, so no worker
idles at a condition's tail. Per-episode seeds do not depend on the condition: the faulted and the nominal
run of an (episode, variant) pair see the same odometry noise, and every fault effect is paired.

`robustness.json` / `robustness.md` in `--out`: per variant and condition, SR, SPL, collisions, the limiter
output samples outside the robot's limits (must be 0 under every fault), mean [95% bootstrap CI], and the
paired difference to the nominal run of the same variant on the episodes both finished.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from robot_nav.errors import ConfigError
from robot_nav.harness.evaluate import (
    EvalConfig,
    EvalPlan,
    ResultWriter,
    execute_jobs,
    finish_eval,
    format_stat,
    plan_eval,
)
from robot_nav.harness.progress import progress_bar, tick
from robot_nav.harness.results import finite_or_none
from robot_nav.outputs import dumps_strict
from robot_nav.sim.faults import FAULT_NAMES, FaultSpec, fault_info
from robot_nav.tasks.metrics import EpisodeMetrics, aggregate, compare_paired

NOMINAL = "nominal"  # name of the no-fault condition
JSON_FILE = "robustness.json"
TABLE_FILE = "robustness.md"
LEVELS: tuple[str, ...] = ("mild", "severe")  # FaultInfo.table_levels[0], [1]
# (column title, EpisodeMetrics field) of the robustness table
ROBUSTNESS_METRICS: tuple[tuple[str, str], ...] = (
    ("SR", "success"),
    ("SPL", "spl"),
    ("collisions", "collisions"),
)


@dataclass(frozen=True)
class Condition:
    """One row block of the table: a named set of faults (empty = nominal)."""

    name: str  # "nominal" or "NAME=LEVEL"
    level: str  # "nominal" | "mild" | "severe"
    faults: tuple[FaultSpec, ...]


@dataclass(frozen=True)
class RobustnessConfig:
    eval: EvalConfig  # split, variants, episodes, workers, seed, robot, base sim (without faults)
    faults: tuple[str, ...] = FAULT_NAMES  # [-] fault names to sweep
    levels: tuple[str, ...] = LEVELS  # [-] which table levels of each fault

    def __post_init__(self) -> None:
        if not isinstance(self.eval, EvalConfig):
            raise ConfigError(f"RobustnessConfig.eval must be an EvalConfig, got {type(self.eval).__name__}")
        if self.eval.sim.faults:
            raise ConfigError("RobustnessConfig.eval.sim must have no faults: the sweep adds them")
        if self.eval.summary_only and not Path(self.eval.out_dir).is_dir():
            raise ConfigError(f"{self.eval.out_dir} has no robustness results to summarise")
        for name in self.faults:
            fault_info(name)  # ConfigError listing the valid names
        if len(set(self.faults)) != len(self.faults):
            raise ConfigError(f"--faults has duplicates: {','.join(self.faults)}")
        for lv in self.levels:
            if lv not in LEVELS:
                raise ConfigError(f"unknown level {lv!r}; valid levels: {', '.join(LEVELS)}")
        if not self.levels:
            raise ConfigError("--levels needs at least one of: " + ", ".join(LEVELS))


@dataclass(frozen=True)
class RobustnessResult:
    out_dir: Path
    n_conditions: int  # [-] incl. nominal
    n_run: int  # [-] (condition, episode, variant) triples run now
    n_failed: int  # [-] recorded with an error, all conditions
    summary: dict[str, Any]
    wall_time_s: float  # [s]


def conditions(config: RobustnessConfig) -> tuple[Condition, ...]:
    """Nominal first, then every fault at every requested level (in FAULTS order, mild before severe)."""
    out = [Condition(NOMINAL, NOMINAL, ())]
    for name in config.faults:
        info = fault_info(name)
        for lv in LEVELS:
            if lv in config.levels:
                spec = FaultSpec(name, info.table_levels[LEVELS.index(lv)])
                out.append(Condition(str(spec), lv, (spec,)))
    return tuple(out)


def _condition_eval(config: RobustnessConfig, cond: Condition) -> EvalConfig:
    e = config.eval
    return dataclasses.replace(
        e, out_dir=Path(e.out_dir) / cond.name, sim=dataclasses.replace(e.sim, faults=cond.faults)
    )


def run_robustness(config: RobustnessConfig) -> RobustnessResult:
    """Plan every condition, run all pending pairs in one pool, then write each condition's summary and
    the robustness table."""
    t0 = time.perf_counter()
    out = Path(config.eval.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    conds = conditions(config)
    plans: dict[str, EvalPlan] = {c.name: plan_eval(_condition_eval(config, c)) for c in conds}
    # one pool for all conditions: tag every job with its condition (jobs differ by their sim faults)
    jobs = []
    owner: dict[int, str] = {}
    for c in conds:
        for job in plans[c.name].jobs:
            owner[id(job)] = c.name
            jobs.append(job)
    writers = {c.name: ResultWriter(plans[c.name].results_path) for c in conds}
    bar = progress_bar(len(jobs), config.eval.progress)
    n_run = 0
    try:
        for job, rec in execute_jobs(jobs, config.eval, out):
            writers[owner[id(job)]].write(rec)
            n_run += 1
            tick(bar, rec)
    finally:
        bar.close()
        for w in writers.values():
            w.close()
    for c in conds:
        finish_eval(plans[c.name], 0, t0)
    summary = summarize_robustness(config, conds, plans)
    (out / JSON_FILE).write_text(dumps_strict(summary, indent=2) + "\n")
    (out / TABLE_FILE).write_text(robustness_table(summary))
    n_failed = sum(
        sum(e["n_failed"] for e in row["variants"].values()) for row in summary["conditions"].values()
    )
    return RobustnessResult(out, len(conds), n_run, n_failed, summary, time.perf_counter() - t0)


def summarize_robustness(
    config: RobustnessConfig, conds: tuple[Condition, ...], plans: dict[str, EvalPlan]
) -> dict[str, Any]:
    """Per condition and variant: metrics with CIs, limit violations, fault activity, and the paired
    difference to the nominal condition of the same variant."""
    selected = {c.name: plans[c.name].selected_records() for c in conds}  # read each results.jsonl once
    ok_by: dict[tuple[str, str], dict[str, dict[str, Any]]] = {}
    for c in conds:
        for v in config.eval.variants:
            ok_by[(c.name, v)] = {
                r["episode_id"]: r for r in selected[c.name] if r["variant"] == v and r.get("status") == "ok"
            }
    names = [f for _, f in ROBUSTNESS_METRICS]
    rows: dict[str, Any] = {}
    for c in conds:
        per_variant: dict[str, Any] = {}
        for v in config.eval.variants:
            recs = [r for r in selected[c.name] if r["variant"] == v]
            ok = ok_by[(c.name, v)]
            ms = [EpisodeMetrics(**r["metrics"]) for r in ok.values()]
            agg = aggregate(ms).to_dict()["metrics"] if ms else {}
            entry: dict[str, Any] = {
                "n_episodes": len(recs),
                "n_ok": len(ok),
                "n_failed": len(recs) - len(ok),
                "errors": sorted(
                    {f"{r['error']['type']}: {r['error']['message']}"[:200] for r in recs if r.get("error")}
                ),
                "metrics": {k: agg[k] for k in names if k in agg},
                "limit_violations": int(sum(int(r.get("limit_violations") or 0) for r in ok.values())),
                "commands": int(sum(int(r.get("commands") or 0) for r in ok.values())),
                "stop_reasons": dict(
                    sorted(
                        {
                            s: sum(1 for r in ok.values() if r.get("stop_reason") == s)
                            for s in {str(r.get("stop_reason")) for r in ok.values()}
                        }.items()
                    )
                ),
                "fault_stats": _sum_stats([r.get("fault_stats") for r in ok.values()]),
                "paired_vs_nominal": None,
            }
            if c.name != NOMINAL:
                base = ok_by[(NOMINAL, v)]
                common = sorted(set(base) & set(ok))
                if common:
                    a = [EpisodeMetrics(**base[i]["metrics"]) for i in common]
                    b = [EpisodeMetrics(**ok[i]["metrics"]) for i in common]
                    entry["paired_vs_nominal"] = {
                        "n": len(common),
                        "diff": {
                            d.name: {
                                "mean_diff": finite_or_none(d.mean_diff),
                                "ci_low": finite_or_none(d.ci_low),
                                "ci_high": finite_or_none(d.ci_high),
                            }
                            for d in compare_paired(a, b, names=names)
                        },
                    }
            per_variant[v] = entry
        rows[c.name] = {"level": c.level, "faults": [str(f) for f in c.faults], "variants": per_variant}
    return {
        "config": {
            "split": config.eval.split,
            "variants": list(config.eval.variants),
            "episodes": config.eval.episodes,
            "task": config.eval.task,
            "seed": config.eval.seed,
            "max_steps": config.eval.max_steps,
            "guard": config.eval.guard,
            "faults": list(config.faults),
            "levels": list(config.levels),
        },
        "code_sha": sorted({str(r.get("code_sha")) for recs in selected.values() for r in recs}),
        "conditions": rows,
    }


def _sum_stats(stats: list[dict[str, Any] | None]) -> dict[str, float] | None:
    """Sum the fields of the episodes' FaultStats (what the faults did, e.g. frames dropped; a flag such as
    wheel_seized counts the episodes it was set in)."""
    present = [s for s in stats if s]
    if not present:
        return None
    out: dict[str, float] = {}
    for s in present:
        for k, val in s.items():
            if isinstance(val, (int, float)):
                out[k] = out.get(k, 0.0) + float(val)
    return {k: (int(v) if float(v).is_integer() else round(v, 4)) for k, v in sorted(out.items()) if v != 0}


def _fmt_diff(d: dict[str, Any] | None, n: int) -> str:
    if not d or d.get("mean_diff") is None:
        return "–"
    lo, hi = d.get("ci_low"), d.get("ci_high")
    if lo is None or hi is None:
        return f"{d['mean_diff']:+.2f}"
    mark = " *" if n >= 2 and (lo > 0 or hi < 0) else ""  # a bootstrap over one pair decides nothing
    return f"{d['mean_diff']:+.2f} [{lo:+.2f}, {hi:+.2f}]{mark}"


def robustness_table(summary: dict[str, Any]) -> str:
    """robustness.md: one table per variant, a row per condition."""
    cfg = summary["config"]
    lines = [
        f"# Robustness: split `{cfg['split']}`, {cfg['episodes']} episodes"
        + (f" ({cfg['task']})" if cfg["task"] else "")
        + f", variants {', '.join(cfg['variants'])}",
        "",
        f"Base seed {cfg['seed']}, max {cfg['max_steps']} steps, guard {'on' if cfg['guard'] else 'off'}. "
        "Mean [95% bootstrap CI]; Δ = paired difference to the nominal run of the same variant on the same "
        "episodes and seeds (* = CI excludes 0, n >= 2). Violations = limiter output samples outside the "
        "robot's limits (expected 0).",
        "",
    ]
    for v in cfg["variants"]:
        lines += [f"## {v}", ""]
        head = ["condition", "level", "n", *[t for t, _ in ROBUSTNESS_METRICS]]
        head += [f"Δ {t}" for t, _ in ROBUSTNESS_METRICS] + ["violations / commands", "failed"]
        lines.append("| " + " | ".join(head) + " |")
        lines.append("|" + "---|" * len(head))
        for name, row in summary["conditions"].items():
            e = row["variants"].get(v)
            if e is None:
                continue
            cells = [f"`{name}`", row["level"], str(e["n_ok"])]
            cells += [format_stat(e["metrics"].get(f)) for _, f in ROBUSTNESS_METRICS]
            p = e.get("paired_vs_nominal")
            cells += [_fmt_diff(p["diff"].get(f), p["n"]) if p else "–" for _, f in ROBUSTNESS_METRICS]
            cells += [f"{e['limit_violations']} / {e['commands']}", str(e["n_failed"])]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines) + "\n"


__all__ = [
    "LEVELS",
    "NOMINAL",
    "Condition",
    "RobustnessConfig",
    "RobustnessResult",
    "conditions",
    "robustness_table",
    "run_robustness",
    "summarize_robustness",
]
