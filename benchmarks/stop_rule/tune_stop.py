"""Tune the shared stop rule offline: replay `StopRule` over no-stop decision traces of real episodes.

A trace from `benchmarks/stop_rule/diagnose_stops.py --no-stop --out F.jsonl` holds, per decision, everything
`StopRule.check` sees (goal signal, candidates, odometry path length, clause count) and the ground-truth
position the decision was taken at. The grounding stop cannot fire while tracing, and nothing else in the
agent reads the stop rule, so up to the first decision at which a given `StopConfig` stops, the traced run
IS the run with that config: replaying the real `StopRule` gives that config's stop decision, and the
ground-truth positions up to it give its SR / SPL / NE exactly (as `robot-nav eval` computes them).

    python benchmarks/stop_rule/diagnose_stops.py --split val_seen --episodes 24 --task r2r --variant vlfm \
        --no-stop --quiet --out /tmp/stoptrace/vlfm.jsonl        # (and --variant frontier)
    python benchmarks/stop_rule/tune_stop.py /tmp/stoptrace/frontier.jsonl /tmp/stoptrace/vlfm.jsonl \
        --json benchmarks/results/stop_rule/tune_val_seen.json

It prints the default config's replayed metrics, the best configs of the grid by mean SR (pooled over the
traces' variants; ties by SPL) and the per-variant metrics of each. Tune on train / val_seen traces only.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import sys
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robot_nav.agent.stop import GoalSignal, StopConfig, StopInputs, first_stop
from robot_nav.tasks.metrics import spl

GRID: dict[str, tuple] = {
    "confidence_threshold": (0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8),
    "stop_distance": (1.0, 1.5, 2.0, 2.5, 3.0),
    "confirm_steps": (1, 2, 3),
    "min_views": (1, 2, 3),
    "travel_per_clause": (0.0, 0.75, 1.5),
}


@dataclass(frozen=True)
class Trace:
    """One traced episode: per-decision stop-rule inputs and ground-truth geodesic distance to the goal."""

    variant: str
    episode: str
    radius: float  # [m] success radius
    geodesic_start: float  # [m]
    clauses: int
    inputs: tuple[StopInputs, ...]  # what StopRule.check saw at each decision
    goal_distance: np.ndarray  # (n,) [m] geodesic distance to the nearest goal at each decision
    path: np.ndarray  # (n,) [m] ground-truth path length up to each decision
    last_stop: str  # how the traced run ended ("no_frontier", "step_limit", or "none" if cut short)


@dataclass(frozen=True)
class Outcome:
    step: int
    reason: str
    success: float
    spl: float
    ne: float


def load_traces(paths: list[Path]) -> list[Trace]:
    from robot_nav.tasks.metrics import goal_distance_fn, metric_grid
    from robot_nav.tasks.splits import split_episodes

    rows: dict[tuple[str, str], list[dict]] = defaultdict(list)
    split = None
    for p in paths:
        for line in p.read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                if "goal_views" not in r:
                    raise SystemExit(f"{p}: rows lack the replay fields; re-trace with diagnose_stops.py")
                split = split or r["split"]
                rows[(r["variant"], r["episode"])].append(r)
    if split in ("val_unseen", "test"):
        raise SystemExit(f"refusing to tune the stop rule on held-out split {split!r}")
    episodes = {ep.episode_id: ep for ep in split_episodes(split)} if split else {}
    traces = []
    for (variant, eid), rs in sorted(rows.items()):
        rs.sort(key=lambda r: r["step"])
        if [r["step"] for r in rs] != list(range(len(rs))):
            raise SystemExit(f"{variant} {eid}: trace steps are not 0..n-1")
        ep = episodes[eid]
        xy = np.array([r["robot_xy"] for r in rs], dtype=float)
        d = np.asarray(goal_distance_fn(metric_grid(ep.scene_id), ep.goals_xy())(xy), dtype=float)
        seg = np.r_[0.0, np.linalg.norm(np.diff(xy, axis=0), axis=1)]  # metrics.path_length, per prefix
        inputs = tuple(
            StopInputs(
                GoalSignal(
                    r["conf"],
                    math.inf if r["dist"] is None else float(r["dist"]),
                    None if r["goal_xy"] is None else tuple(r["goal_xy"]),
                    r["goal_views"],
                ),
                bool(r["has_candidates"]),
                travelled=float(r["travelled"]),
            )
            for r in rs
        )
        traces.append(
            Trace(
                variant=variant,
                episode=eid,
                radius=float(rs[0]["radius"]),
                geodesic_start=float(d[0]),
                clauses=int(rs[0]["clauses"]),
                inputs=inputs,
                goal_distance=d,
                path=np.cumsum(seg),
                last_stop=rs[-1]["stop"],
            )
        )
    return traces


def replay(trace: Trace, config: StopConfig) -> Outcome:
    """The stop decision and metrics of `config` on `trace` (exact up to the traced run's own end)."""
    k, reason = first_stop(config, trace.inputs, trace.clauses)
    label = trace.last_stop if reason.value == "none" else reason.value  # the traced run's own end
    ne = float(trace.goal_distance[k])
    success = float(ne < trace.radius)
    return Outcome(k, label, success, spl(success, trace.geodesic_start, float(trace.path[k])), ne)


def evaluate(traces: list[Trace], config: StopConfig) -> dict[str, dict[str, float]]:
    by_variant: dict[str, list[Outcome]] = defaultdict(list)
    reached: dict[str, list[bool]] = defaultdict(list)
    for t in traces:
        by_variant[t.variant].append(replay(t, config))
        reached[t.variant].append(bool((t.goal_distance < t.radius).any()))
    out = {}
    for v, outs in sorted(by_variant.items()):
        reasons = [o.reason for o in outs]
        goal_stops = [o for o in outs if o.reason == "goal_grounded"]
        came = [o for o, r in zip(outs, reached[v], strict=True) if r]
        out[v] = {
            "n": len(outs),
            "sr": float(np.mean([o.success for o in outs])),
            "spl": float(np.mean([o.spl for o in outs])),
            "ne": float(np.mean([o.ne for o in outs])),
            "goal_stops": reasons.count("goal_grounded"),
            "false_goal_stops": sum(o.reason == "goal_grounded" and not o.success for o in outs),
            "step_limit": reasons.count("step_limit"),
            "no_frontier": reasons.count("no_frontier"),
            "cut_short": reasons.count("none"),  # traces that ended (max steps) before any stop
            # stop precision: goal stops inside the success radius / goal stops; recall: successes among
            # the episodes whose traced run came within the success radius at some decision
            "stop_precision": sum(o.success for o in goal_stops) / len(goal_stops)
            if goal_stops
            else math.nan,
            "reached_radius": len(came),
            "stop_recall": sum(o.success for o in came) / len(came) if came else math.nan,
        }
    return out


def _auc(score: np.ndarray, positive: np.ndarray) -> float:
    """P(score of a positive > score of a negative), ties half (Mann-Whitney U / (n+ n-))."""
    pos, neg = score[positive], score[~positive]
    if not len(pos) or not len(neg):
        return math.nan
    order = np.argsort(np.r_[pos, neg], kind="mergesort")
    ranks = np.empty(len(order))
    allv = np.r_[pos, neg][order]
    ranks[order] = np.arange(1, len(order) + 1)
    for v in np.unique(allv[np.r_[False, np.diff(allv) == 0]]):  # average ranks of ties
        tied = np.r_[pos, neg] == v
        ranks[tied] = ranks[tied].mean()
    return float((ranks[: len(pos)].sum() - len(pos) * (len(pos) + 1) / 2) / (len(pos) * len(neg)))


def signal_quality(traces: list[Trace]) -> dict[str, float]:
    """How well the goal confidence separates decisions within the success radius from the others."""
    conf = np.concatenate([[x.goal.confidence for x in t.inputs] for t in traces])
    near = np.concatenate([t.goal_distance < t.radius for t in traces])
    return {
        "decisions": len(conf),
        "within_radius": int(near.sum()),
        "auc_confidence_within_radius": _auc(conf, near),
        "median_confidence_within_radius": float(np.median(conf[near])) if near.any() else math.nan,
        "median_confidence_outside": float(np.median(conf[~near])) if (~near).any() else math.nan,
    }


def _fmt(res: dict[str, dict[str, float]]) -> str:
    return "  ".join(
        f"{v}: SR {m['sr']:.3f} SPL {m['spl']:.3f} NE {m['ne']:.2f} goal stops {m['goal_stops']} "
        f"(false {m['false_goal_stops']}) step_limit {m['step_limit']} stop precision "
        f"{m['stop_precision']:.2f} recall {m['stop_recall']:.2f} "
        f"({m['reached_radius']} within the radius once)"
        for v, m in res.items()
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("traces", type=Path, nargs="+", help="JSONL from diagnose_stops.py --no-stop --out")
    ap.add_argument("--top", type=int, default=15)
    ap.add_argument("--json", type=Path, default=None, help="write the default, the grid and its ranking")
    ap.add_argument("--keep", type=int, default=50, help="configs of the ranking written to --json")
    args = ap.parse_args(argv)
    traces = load_traces(args.traces)
    oracle = {
        v: float(np.mean([np.any(t.goal_distance < t.radius) for t in traces if t.variant == v]))
        for v in sorted({t.variant for t in traces})
    }
    print(f"{len(traces)} traces; oracle (some decision within the radius): {oracle}")
    quality = signal_quality(traces)
    print("goal signal:", json.dumps(quality))
    default = StopConfig()
    base = evaluate(traces, default)
    print("default:", _fmt(base))
    results = []
    keys = list(GRID)
    for values in itertools.product(*(GRID[k] for k in keys)):
        cfg = dataclasses.replace(default, **dict(zip(keys, values, strict=True)))
        res = evaluate(traces, cfg)
        sr = float(np.mean([m["sr"] for m in res.values()]))
        sp = float(np.mean([m["spl"] for m in res.values()]))
        results.append(
            {"config": dict(zip(keys, values, strict=True)), "sr": sr, "spl": sp, "by_variant": res}
        )
    results.sort(key=lambda r: (-r["sr"], -r["spl"]))
    print(f"best {args.top} of {len(results)} configs (mean over variants):")
    for r in results[: args.top]:
        print(f"  SR {r['sr']:.3f} SPL {r['spl']:.3f} {r['config']}\n      {_fmt(r['by_variant'])}")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        payload = {
            "traces": [str(p) for p in args.traces],
            "oracle_osr": oracle,
            "signal": quality,
            "default": {"config": dataclasses.asdict(default), "by_variant": base},
            "grid": {k: list(v) for k, v in GRID.items()},
            "ranking": results[: args.keep],
        }
        args.json.write_text(json.dumps(payload, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
