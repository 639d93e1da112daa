"""Why episodes end with "no frontier": what the map and the planner showed at every decision without a
candidate, for `robot-nav eval` pairs (same selection and per-episode seeds), with optional agent overrides.

    python benchmarks/no_frontier/no_frontier.py --split val_seen --variant vlfm --task r2r --episodes 12 \
        --max-steps 300 --out DIR [--set planner.squeeze_margin=0.0 ...]
    python benchmarks/no_frontier/no_frontier.py --report DIR1 DIR2 ... [--json F]

`--shard K/N` runs every N-th pair of the eval from the K-th (one process per core, each with its own --out;
a shard writes no summary; report the shards as one condition with `--report DIR_A+DIR_B`).

Per record `search_log`: one entry per decision in SEARCH mode (the planner returned no candidate), with
`why`, the first that applies:

- `no_frontier`: the map has no frontier at all (everything seen is closed);
- `off_grid`: no navigable cell lies within `max_start_snap` of the pose estimate (the robot stands where
  the map says its footprint overlaps obstacles);
- `unreachable`: frontiers exist, but none of their cells, nor a navigable cell within
  `frontier_approach` of one, is connected to the start on the navigable grid (a gap the inflated
  obstacles close, typically a door);
- `blocked`: reachable frontiers exist, all within `blocked_radius` of targets the agent gave up;
- `rollouts`: reachable, unblocked frontiers exist but every rollout towards them came too close to an
  obstacle cell (the collision test, not the grid, said no);

plus the map clearance at the pose, the start snap distance, frontier counts, and the ground-truth
position. `--set SECTION.FIELD=VALUE` is `robot-nav eval --set`, as in benchmarks/collisions/collisions.py
(recorded in every record, `overrides`, and in DIR/overrides.json). The report tallies the
`why` of each episode's last search decision for the episodes that stopped with no_frontier, and SR / SPL.
Runs in this process (one worker, one torch thread).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "collisions"))
from collisions import write_overrides

from robot_nav.agent.agent import StepInfo, StepMode
from robot_nav.errors import ConfigError
from robot_nav.harness.evaluate import EvalConfig, EvalJob, code_fingerprint
from robot_nav.harness.probe import Probe, ProbeStep, run_probe_eval
from robot_nav.harness.run import RunContext


def classify(ctx: RunContext, info: StepInfo) -> dict[str, Any]:
    """Why the planner had no candidate at this decision (module docstring)."""
    ms = info.map_state
    planner = ctx.agent.planner
    cfg = planner.config
    xy = np.array([ms.pose.x, ms.pose.y])
    clear = float(ms.sample(ms.clearance, xy[None], fill=math.nan)[0])
    frontiers = list(ms.frontiers)
    entry: dict[str, Any] = {
        "step": info.step,
        "frontiers": len(frontiers),
        "clear_map": clear,
        "blocked_targets": len(info.blocked),
        "seeds": info.plan.n_seeds if info.plan is not None else None,  # targets the planner rolled out
        "gt_xy": [float(v) for v in (ctx.sim.ground_truth_pose().x, ctx.sim.ground_truth_pose().y)],
    }
    if not frontiers:
        return {**entry, "why": "no_frontier"}
    sp = planner.shortest_paths(ms, (float(xy[0]), float(xy[1])))
    if sp is None:
        return {**entry, "why": "off_grid"}
    dist, _, (y0, _, x0, _), _ = sp
    finite = np.isfinite(dist)
    ys, xs = np.nonzero(finite)
    reach_xy = ms.cell_to_world(np.column_stack([ys + y0, xs + x0])) if len(ys) else np.zeros((0, 2))
    reachable = []
    for f in frontiers:
        cells = ms.cell_to_world(np.asarray(f.cells))
        if len(reach_xy) == 0:
            break
        # nearest reachable cell to any member cell (subsampled members: a diagnostic, not the planner)
        sub = cells[:: max(1, len(cells) // 32)]
        d = np.min(np.hypot(sub[:, None, 0] - reach_xy[None, :, 0], sub[:, None, 1] - reach_xy[None, :, 1]))
        if d <= max(cfg.frontier_approach, ms.resolution * 1.5):
            reachable.append(f)
    entry["reachable_frontiers"] = len(reachable)
    if not reachable:
        return {**entry, "why": "unreachable"}
    free = [
        f for f in reachable if not any(math.dist(f.target, b) <= cfg.blocked_radius for b in info.blocked)
    ]
    entry["unblocked_frontiers"] = len(free)
    if not free:
        return {**entry, "why": "blocked"}
    return {**entry, "why": "rollouts"}


def search_entry(step: ProbeStep) -> dict[str, Any] | None:
    """A probe's row: the classified decision when the planner had no candidate (SEARCH mode, or a stop with
    an empty plan), else None."""
    info = step.info
    no_candidate = info.plan is not None and not info.plan.candidates
    if info.mode is StepMode.SEARCH or (info.action.stop and no_candidate):
        return classify(step.context, info)
    return None


def make_probe(job: EvalJob) -> Probe:
    """An episode's search log (its rows: the record's `search_log`)."""
    return Probe(search_entry)


def describe(job: EvalJob, rec: dict[str, Any], rows: list[dict[str, Any]]) -> str:
    m = rec.get("metrics") or {}
    last = rows[-1]["why"] if rows else "-"
    return (
        f"{job.episode.episode_id}: {rec.get('steps')} steps, stop {rec.get('stop_reason')}, "
        f"last search: {last}, success {m.get('success')}, {rec.get('wall_time_s', 0):.0f} s"
    )


def parse_shard(text: str | None) -> tuple[int, int] | None:
    if not text:
        return None
    try:
        k, n = (int(v) for v in text.split("/"))
    except ValueError:
        raise SystemExit(f"--shard needs K/N, got {text!r}") from None
    return k, n


def run(args: argparse.Namespace) -> None:
    try:
        config = EvalConfig(
            split=args.split,
            variants=(args.variant,),
            episodes=args.episodes,
            out_dir=Path(args.out),
            workers=0,
            seed=args.seed,
            max_steps=args.max_steps,
            task=args.task,
            progress=False,
            overrides=tuple(args.set or ()),
        )
        shard = parse_shard(args.shard)
        write_overrides(Path(args.out), config.overrides)
        code_fingerprint()
        torch.set_num_threads(1)
        run_probe_eval(config, make_probe, None, rows_key="search_log", describe=describe, shard=shard)
    except ConfigError as exc:
        raise SystemExit(f"no_frontier: {exc}") from None


def report(dirs: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for d in dirs:
        recs: dict[str, dict] = {}
        parts = [Path(part) / "results.jsonl" for part in d.split("+")]
        for line in (ln for p in parts for ln in p.read_text().splitlines()):
            if line:
                r = json.loads(line)
                if r.get("status") == "ok":
                    recs[r["episode_id"]] = r
        rs = list(recs.values())
        nf = [r for r in rs if r.get("stop_reason") == "no_frontier"]
        why = Counter(r["search_log"][-1]["why"] for r in nf if r.get("search_log"))
        n = len(rs)
        out[d] = {
            "episodes": n,
            "sr": float(np.mean([r["metrics"]["success"] for r in rs])) if n else math.nan,
            "spl": float(np.mean([r["metrics"]["spl"] for r in rs])) if n else math.nan,
            "osr": float(np.mean([r["metrics"]["osr"] for r in rs])) if n else math.nan,
            "ndtw": float(np.mean([r["metrics"]["ndtw"] for r in rs])) if n else math.nan,
            "collisions": float(np.mean([r["collisions"] for r in rs])) if n else math.nan,
            "stop_reasons": dict(Counter(r.get("stop_reason") for r in rs)),
            "no_frontier_stops": len(nf),
            "no_frontier_median_steps": float(np.median([r["steps"] for r in nf])) if nf else math.nan,
            "why_last_search": dict(why),
            "clear_map_at_stop_median": float(
                np.median([r["search_log"][-1]["clear_map"] for r in nf if r.get("search_log")])
            )
            if nf
            else math.nan,
        }
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--split", default="val_seen")
    ap.add_argument("--variant", default="vlfm")
    ap.add_argument("--task", default="r2r")
    ap.add_argument("--episodes", type=int, default=12)
    ap.add_argument("--max-steps", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--set", action="append", metavar="SECTION.FIELD=VALUE")
    ap.add_argument("--shard", help="K/N: run every N-th pair starting at K (one --out per shard)")
    ap.add_argument("--out")
    ap.add_argument("--report", nargs="+", metavar="DIR")
    ap.add_argument("--json", help="with --report: write the tallies here")
    args = ap.parse_args(argv)
    if args.report:
        rows = report(args.report)
        text = json.dumps(rows, indent=2)
        print(text)
        if args.json:
            Path(args.json).write_text(text + "\n")
        return 0
    if not args.out:
        ap.error("--out is required")
    run(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
