"""Where and why the robot collides: `robot-nav eval` pairs with planner / agent overrides and a record of
every collision event (the decision it happened in, what the map and the plan showed there).

    python benchmarks/collisions/collisions.py --split val_seen --variant vlfm --task r2r --episodes 12 \
        --max-steps 300 --set planner.squeeze_margin=None --out DIR
    python benchmarks/collisions/collisions.py --report DIR1 DIR2 ...       # per-directory tallies

`--episode-ids A,B` runs those episodes of the split instead. `--set SECTION.FIELD=VALUE` (repeatable) is
`robot-nav eval --set` (robot_nav.harness.overrides): it replaces one field of the variant's AgentConfig
(`planner.*`, `mapper.*`, `escape.*`, or a top-level field; `--set escape=on` turns the escape on at its
defaults, and must come with any `escape.*` of a variant that has it off); VALUE is parsed to the field's
type (None, 0.02, True, 0.0,0.4). The overrides are part of the eval's config (a directory is one
condition: resuming it with others is refused), are named in every record (`overrides`) and written to
DIR/overrides.json; results.jsonl / summary.json are the eval's own files (same selection and per-episode
seeds as `robot-nav eval` with the same split / episodes / seed / max-steps / --set), plus per record
`collision_log`: one entry per decision in which the collision count rose, with

- step, mode (spin / plan / search), hits (collision events), bodies (scene instances touched),
- the commanded forward speed of the decision's action and the peak speed the limiter let through,
- clear_map: map clearance [m] at the agent's pose estimate before and after the action (obstacle cells
  the map holds: what the planner kept its distance from), on_trail (the pose was on the driven path,
  where the planner's collision test is off),
- plan_min_clear: the smallest map clearance along the chosen candidate's poses, and collide_below (the
  clearance the planner demanded of it: the footprint radius, or less when the robot started closer),
- gt_xy: the ground-truth position after the action.

The language weights come from the checkout (`ROBOT_NAV_ROOT` points elsewhere for other weights).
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

from robot_nav.agent.agent import StepInfo
from robot_nav.errors import ConfigError
from robot_nav.harness.evaluate import EvalConfig, EvalJob, code_fingerprint
from robot_nav.harness.overrides import overrides_record, parse_overrides
from robot_nav.harness.probe import Probe, ProbeStep, run_probe_eval
from robot_nav.harness.run import RunContext

OVERRIDES_FILE = "overrides.json"  # the directory's condition: the parsed --set items (also in every record)


def write_overrides(out: Path, items: tuple[str, ...]) -> dict[str, Any]:
    """The parsed `items`, written to out/overrides.json unless it holds another condition (SystemExit: use
    a fresh --out; the eval's own resume check refuses it too, this keeps the file from being replaced)."""
    overrides = overrides_record(parse_overrides(items))
    out.mkdir(parents=True, exist_ok=True)
    path = out / OVERRIDES_FILE
    if path.is_file() and json.loads(path.read_text()) != overrides:
        raise SystemExit(f"{out} holds another condition ({path.read_text().strip()}); use a fresh --out")
    path.write_text(json.dumps(overrides, indent=2) + "\n")
    return overrides


class CollisionLog:
    """A probe: one entry per decision whose action raised the simulator's collision count."""

    def __init__(self) -> None:
        self.prev_count = 0
        self.prev_events = 0
        self.before_clear = math.nan
        self.before_trail = False

    def on_start(self, ctx: RunContext) -> None:
        self.prev_count = int(ctx.sim.collisions)
        self.prev_events = len(ctx.sim.collision_events)

    def on_decision(self, step: ProbeStep) -> dict[str, Any] | None:
        ctx, info = step.context, step.info
        entry = self.entry(ctx, info)
        self.prev_count = int(ctx.sim.collisions)
        self.prev_events = len(ctx.sim.collision_events)
        return entry

    def entry(self, ctx: RunContext, info: StepInfo) -> dict[str, Any] | None:
        ms = info.map_state
        pose = np.array([[ms.pose.x, ms.pose.y]])
        clear_now = float(ms.sample(ms.clearance, pose, fill=math.nan)[0])
        trail = ms.trail is not None and float(ms.sample(ms.trail, pose, fill=0.0)[0]) >= 0.5
        count = int(ctx.sim.collisions)
        entry = None
        if count > self.prev_count:
            events = ctx.sim.collision_events[self.prev_events :]
            chosen = info.chosen
            plan_min = math.nan
            if chosen is not None:
                plan_min = float(ms.sample(ms.clearance, chosen.poses[:, :2], fill=math.nan).min())
            a = info.action
            T = max(a.kappa * 0.1, 1e-9)
            gt = ctx.sim.ground_truth_pose()
            entry = {
                "step": info.step,
                "mode": info.mode.value,
                "hits": count - self.prev_count,
                "bodies": sorted({str(name) for _, name in events}),
                "v_cmd": math.hypot(a.dx, a.dy) / T,
                "w_cmd": a.dtheta / T,
                "clear_map_before": self.before_clear,
                "clear_map_after": clear_now,
                "on_trail": self.before_trail,
                "plan_min_clear": plan_min,
                "gt_xy": [float(gt.x), float(gt.y)],
            }
        self.before_clear, self.before_trail = clear_now, trail
        return entry


def make_probe(job: EvalJob) -> Probe:
    """An episode's collision log (its rows: the record's `collision_log`)."""
    log = CollisionLog()
    return Probe(log.on_decision, on_start=log.on_start)


def describe(job: EvalJob, rec: dict[str, Any], rows: list[dict[str, Any]]) -> str:
    m = rec.get("metrics") or {}
    return (
        f"{job.episode.episode_id}: {rec.get('steps')} steps, {rec.get('collisions')} collisions, "
        f"success {m.get('success')}, {rec.get('wall_time_s', 0):.0f} s"
    )


def run(args: argparse.Namespace) -> None:
    chosen = None
    if args.episode_ids:
        from robot_nav.tasks.splits import find_episode

        chosen = tuple(find_episode(args.split, e) for e in args.episode_ids.split(",") if e)
    try:
        config = EvalConfig(
            episode_list=chosen,
            split=args.split,
            variants=(args.variant,),
            episodes=len(chosen) if chosen else args.episodes,
            out_dir=Path(args.out),
            workers=0,
            seed=args.seed,
            max_steps=args.max_steps,
            task=args.task,
            progress=False,
            guard=args.guard,
            overrides=tuple(args.set or ()),
        )
        write_overrides(Path(args.out), config.overrides)
        code_fingerprint()  # of the sources imported now, as an eval worker records it
        torch.set_num_threads(1)  # one thread, as an eval worker
        run_probe_eval(config, make_probe, None, rows_key="collision_log", describe=describe)
    except ConfigError as exc:
        raise SystemExit(f"collisions: {exc}") from None


def report(dirs: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for d in dirs:
        recs = [json.loads(line) for line in (Path(d) / "results.jsonl").read_text().splitlines() if line]
        recs = [r for r in recs if r.get("status") == "ok"]
        log = [e for r in recs for e in r.get("collision_log", [])]
        n = len(recs)
        hits = sum(e["hits"] for e in log)
        clear = np.array([e["clear_map_before"] for e in log], dtype=float)
        after = np.array([e["clear_map_after"] for e in log], dtype=float)
        row = {
            "episodes": n,
            "collisions": sum(int(r["collisions"]) for r in recs),
            "per_episode": sum(int(r["collisions"]) for r in recs) / max(n, 1),
            "episodes_with_collision": sum(1 for r in recs if r["collisions"]),
            "sr": float(np.mean([r["metrics"]["success"] for r in recs])) if n else math.nan,
            "spl": float(np.mean([r["metrics"]["spl"] for r in recs])) if n else math.nan,
            "hits_by_mode": dict(Counter({e["mode"]: 0 for e in log}) + Counter()),
            "logged_hits": hits,
            "on_trail": sum(e["hits"] for e in log if e["on_trail"]),
            "map_clear_before_median": float(np.nanmedian(clear)) if len(clear) else math.nan,
            "map_clear_after_median": float(np.nanmedian(after)) if len(after) else math.nan,
            "map_clear_before_lt_footprint": int(np.sum(clear < 0.265)),
            "map_clear_before_inf_or_nan": int(np.sum(~np.isfinite(clear) | (clear > 5))),
            "reverse_or_turn": sum(e["hits"] for e in log if e["v_cmd"] < 0.02),
            "bodies": Counter(b.split("_")[0] for e in log for b in e["bodies"]).most_common(8),
        }
        modes: Counter = Counter()
        for e in log:
            modes[e["mode"]] += e["hits"]
        row["hits_by_mode"] = dict(modes)
        out[d] = row
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--split", default="val_seen")
    ap.add_argument("--variant", default="vlfm")
    ap.add_argument("--task", default="r2r")
    ap.add_argument("--episodes", type=int, default=12)
    ap.add_argument("--max-steps", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--guard", action="store_true")
    ap.add_argument("--episode-ids", help="comma-separated episodes of --split (not the first --episodes)")
    ap.add_argument("--set", action="append", metavar="SECTION.FIELD=VALUE")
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
