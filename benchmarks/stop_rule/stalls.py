"""Count stalls on decision traces: windows of `--window` plan decisions in which the robot (ground truth)
stayed within `--distance` of where the window began — the pattern `AgentConfig.stall_guard` gives up on.

    python benchmarks/stop_rule/stalls.py /tmp/stoptrace/frontier.jsonl /tmp/stoptrace/vlfm.jsonl

Input: JSONL from `benchmarks/stop_rule/diagnose_stops.py --out` (any split; one row per decision with
`mode` and `robot_xy`). Windows are counted greedily and do not overlap; a decision is "stalled" if it lies
in one.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import defaultdict
from pathlib import Path


def stall_windows(xy: list[tuple[float, float]], window: int, distance: float) -> list[int]:
    """Start indices of non-overlapping windows of `window` + 1 positions that stay within `distance` [m]
    of the window's first position (greedy from the start); each window holds `window` stalled decisions."""
    starts: list[int] = []
    i = 0
    while i + window < len(xy):
        first = xy[i]
        if max(math.dist(first, p) for p in xy[i : i + window + 1]) < distance:
            starts.append(i)
            i += window
        else:
            i += 1
    return starts


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("traces", type=Path, nargs="+")
    ap.add_argument("--window", type=int, default=25, help="[decisions] (AgentConfig.stuck_window)")
    ap.add_argument("--distance", type=float, default=0.25, help="[m] (AgentConfig.stuck_progress)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    rows: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for p in args.traces:
        for line in p.read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                rows[(r["variant"], r["episode"])].append(r)
    out: dict[str, dict] = {}
    for (variant, episode), rs in sorted(rows.items()):
        rs.sort(key=lambda r: r["step"])
        plan = [r for r in rs if r["mode"] == "plan"]
        starts = stall_windows([tuple(r["robot_xy"]) for r in plan], args.window, args.distance)
        # a no-stop trace parks at a grounded goal it may not stop at: count those stalls apart
        near = sum(plan[i]["robot_goal_dist"] < plan[i].get("radius", math.inf) for i in starts)
        zero = {"decisions": 0, "plan_decisions": 0, "stalled": 0, "stalled_near_goal": 0, "episodes": {}}
        v = out.setdefault(variant, zero)
        n = len(starts) * args.window
        v["decisions"] += len(rs)
        v["plan_decisions"] += len(plan)
        v["stalled"] += n
        v["stalled_near_goal"] += near * args.window
        v["episodes"][episode] = {"decisions": len(rs), "stalled": n, "stalled_near_goal": near * args.window}
    for variant, v in out.items():
        share = v["stalled"] / max(v["decisions"], 1)
        print(
            f"{variant}: {len(v['episodes'])} episodes, {v['decisions']} decisions, "
            f"{v['stalled']} stalled ({share:.0%}; window {args.window}, < {args.distance} m), "
            f"{v['stalled_near_goal']} of them within the success radius"
        )
    if args.json is not None:
        payload = {"window": args.window, "distance_m": args.distance, **out}
        args.json.write_text(json.dumps(payload, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
