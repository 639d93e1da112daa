"""Why episodes fail, by category, from an eval's `results.jsonl` (issue 6 item 6).

Categories per finished (episode, variant) record:
  success         STOP inside the goal radius
  false_stop      stopped by the goal-grounding rule (or value concentration) outside the radius
  no_frontier     stopped because no reachable frontier was left, outside the radius
  step_limit      ran out of decisions
  passed_goal     any failure whose trajectory came within the radius (OSR = 1) — counted in addition
  error           the episode raised (recorded with its error)

For imagination variants (records with `imagination`, since session 9) a second table: imagined decisions,
the gate's fallback rate, and how often the imagination term changed the chosen candidate (and of those,
how often to another target rather than another heading offset towards the same one).

    python benchmarks/closed_loop/failure_breakdown.py [--md] \\
        benchmarks/results/closed_loop/ablation/val_unseen_r2r/results.jsonl
"""

from __future__ import annotations

import argparse
import json
from collections import Counter, defaultdict
from pathlib import Path

CATEGORIES = ("success", "false_stop", "no_frontier", "step_limit", "other", "error")
IMAGINATION_KEYS = ("decisions", "candidates", "gated", "changed_choice", "changed_target")


def categorise(rec: dict) -> str:
    if rec.get("status") != "ok" or not rec.get("metrics"):
        return "error"
    if rec["metrics"].get("success", 0.0) >= 1.0:
        return "success"
    reason = str(rec.get("stop_reason") or "")
    if reason in ("goal_grounded", "value_concentrated"):
        return "false_stop"
    if reason in ("no_frontier", "step_limit"):
        return reason
    return "other"


def breakdown(path: Path) -> dict[str, dict[str, dict[str, int]]]:
    """{task: {variant: {category: count, "passed_goal": n, "n": n}}} (last record per pair wins)."""
    last: dict[tuple[str, str], dict] = {}
    for line in path.read_text().splitlines():
        if line.strip():
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue  # a torn last line of an interrupted run
            last[(rec["episode_id"], rec["variant"])] = rec
    out: dict[str, dict[str, Counter]] = defaultdict(lambda: defaultdict(Counter))
    for rec in last.values():
        c = out[rec.get("task", "?")][rec["variant"]]
        cat = categorise(rec)
        c[cat] += 1
        c["n"] += 1
        if cat != "success" and rec.get("metrics") and rec["metrics"].get("osr", 0.0) >= 1.0:
            c["passed_goal"] += 1
        img = rec.get("imagination") or {}
        for key in IMAGINATION_KEYS:
            c[f"img_{key}"] += int(img.get(key) or 0)
    return {t: {v: dict(c) for v, c in vs.items()} for t, vs in out.items()}


def markdown(bd: dict[str, dict[str, dict[str, int]]]) -> str:
    lines = []
    for task, vs in sorted(bd.items()):
        lines += [
            f"### {task}",
            "",
            "| variant | n | " + " | ".join(CATEGORIES) + " | failed but passed the goal |",
        ]
        lines.append("|---" * (len(CATEGORIES) + 3) + "|")
        for v, c in sorted(vs.items()):
            cells = " | ".join(str(c.get(k, 0)) for k in CATEGORIES)
            lines.append(f"| {v} | {c['n']} | {cells} | {c.get('passed_goal', 0)} |")
        lines.append("")
        img = {v: c for v, c in sorted(vs.items()) if c.get("img_decisions")}
        if img:
            lines += [
                "| variant | imagined decisions | fallback rate | choice changed by the term | of those, "
                "another target |",
                "|---|---|---|---|---|",
            ]
            for v, c in img.items():
                d, n = c["img_decisions"], c["img_candidates"]
                changed = c["img_changed_choice"]
                fallback = f"{c['img_gated'] / n:.2f}" if n else "-"
                other = f"{c['img_changed_target'] / changed:.2f}" if changed else "-"
                lines.append(f"| {v} | {d} | {fallback} | {changed / d:.2f} | {other} |")
            lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("results", type=Path, help="results.jsonl of `robot-nav eval`")
    p.add_argument("--md", action="store_true", help="Markdown table instead of JSON")
    a = p.parse_args(argv)
    bd = breakdown(a.results)
    print(markdown(bd) if a.md else json.dumps(bd, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
