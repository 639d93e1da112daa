"""Paired comparison of two `robot-nav eval` directories run under different configs (e.g. --goal-signal).

`robot-nav eval` pairs variants inside one directory; a config switch that is a resume key (goal signal,
guard, faults) needs its own directory. The per-episode seeds depend on (split, episode, variant, base seed)
only, so the same (episode, variant) in both directories saw the same odometry noise and the difference is
the config's alone. Prints, per task and variant, mean A, mean B and B - A with a paired bootstrap CI over
the episodes both finished, plus how many episodes differ at all.

    python benchmarks/compare_evals.py /tmp/vs_margin /tmp/vs_typed --json cmp.json
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path
from typing import Any

from robot_nav.agent.evaluate import RESULTS_FILE, latest_by_key, pose_error_medians, read_results
from robot_nav.tasks.metrics import EpisodeMetrics, compare_paired

NAMES = ("success", "spl", "ne", "tl", "osr", "ndtw", "success_1m", "collisions")


def ok_records(out_dir: Path) -> dict[tuple[str, str], dict[str, Any]]:
    """(episode_id, variant) -> the latest successful record of an eval directory."""
    recs = latest_by_key(read_results(Path(out_dir) / RESULTS_FILE))
    return {k: r for k, r in recs.items() if r.get("status") == "ok" and r.get("metrics")}


def compare_dirs(a_dir: Path, b_dir: Path) -> list[dict[str, Any]]:
    """One row per (task, variant): n, episodes that differ, stop reasons and paired B - A per metric."""
    a, b = ok_records(a_dir), ok_records(b_dir)
    groups: dict[tuple[str, str], list[tuple[str, str]]] = defaultdict(list)
    for key in sorted(set(a) & set(b)):
        if a[key].get("episode_sha") != b[key].get("episode_sha"):
            continue  # different versions of the episode: not a pair
        groups[(str(a[key].get("task")), key[1])].append(key)
    rows = []
    for (task, variant), keys in sorted(groups.items()):
        ma = [EpisodeMetrics(**a[k]["metrics"]) for k in keys]
        mb = [EpisodeMetrics(**b[k]["metrics"]) for k in keys]
        diffs = compare_paired(ma, mb, names=NAMES)
        changed = [k[0] for k in keys if a[k]["metrics"] != b[k]["metrics"]]
        rows.append(
            {
                "task": task,
                "variant": variant,
                "n": len(keys),
                "episodes_changed": changed,
                "stop_reasons_a": _count(a[k]["stop_reason"] for k in keys),
                "stop_reasons_b": _count(b[k]["stop_reason"] for k in keys),
                # median final error of the pose the agent mapped with [m], [rad] (raw odometry before
                # --localization existed)
                "pose_error_a": pose_error_medians([a[k] for k in keys]),
                "pose_error_b": pose_error_medians([b[k] for k in keys]),
                "paired": {
                    d.name: {
                        "mean_a": d.mean_a,
                        "mean_b": d.mean_b,
                        "diff": d.mean_diff,
                        "ci_low": d.ci_low,
                        "ci_high": d.ci_high,
                        "n": d.n,
                    }
                    for d in diffs
                },
            }
        )
    return rows


def _count(items: Any) -> dict[str, int]:
    out: dict[str, int] = defaultdict(int)
    for x in items:
        out[str(x)] += 1
    return dict(sorted(out.items()))


def markdown(rows: list[dict[str, Any]], a_name: str, b_name: str) -> str:
    head = f"| task | variant | n | changed | metric | {a_name} | {b_name} | {b_name} − {a_name} [95% CI] |"
    lines = [head, "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        for name, d in r["paired"].items():
            lines.append(
                f"| {r['task']} | {r['variant']} | {r['n']} | {len(r['episodes_changed'])} | {name} | "
                f"{d['mean_a']:.3f} | {d['mean_b']:.3f} | {d['diff']:+.3f} [{d['ci_low']:+.3f}, "
                f"{d['ci_high']:+.3f}] |"
            )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("a", type=Path, help="eval directory A (the reference)")
    p.add_argument("b", type=Path, help="eval directory B")
    p.add_argument("--json", type=Path, default=None, help="write the rows here")
    args = p.parse_args(argv)
    rows = compare_dirs(args.a, args.b)
    if not rows:
        raise SystemExit(f"no (episode, variant) pair finished in both {args.a} and {args.b}")
    print(markdown(rows, args.a.name, args.b.name))
    for r in rows:
        print(f"{r['task']}/{r['variant']}: stop reasons A {r['stop_reasons_a']}, B {r['stop_reasons_b']}")
        print(f"{r['task']}/{r['variant']}: pose error A {r['pose_error_a']}, B {r['pose_error_b']}")
    if args.json is not None:
        args.json.write_text(json.dumps({"a": str(args.a), "b": str(args.b), "rows": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
