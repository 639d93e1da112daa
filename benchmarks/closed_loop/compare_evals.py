"""Paired comparison of two `robot-nav eval` directories run under different configs (e.g. --goal-signal).

`robot-nav eval` pairs variants inside one directory; a config switch that is a resume key (goal signal,
guard, faults) needs its own directory. The per-episode seeds depend on (split, episode, variant, base seed)
only, so the same (episode, variant) in both directories saw the same odometry noise and the difference is
the config's alone. Prints, per task and variant, mean A, mean B and B - A with a paired bootstrap CI over
the episodes both finished, plus how many episodes differ at all.

    python benchmarks/closed_loop/compare_evals.py /tmp/vs_margin /tmp/vs_typed --json cmp.json

`--variant-a NAME` pairs A's NAME records with every variant of B on the same episodes instead (e.g. vlfm
in an ablation directory against vistav2 run with `--sample-steps 2` elsewhere); the seeds then differ by
variant, as in `robot-nav eval`'s own paired differences against its first variant. `--episodes-of DIR`
pairs only the episodes DIR finished (three directories compared on one subset).
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path
from typing import Any

from robot_nav.harness.evaluate import RESULTS_FILE, latest_by_key, pose_error_medians, read_results
from robot_nav.tasks.metrics import EpisodeMetrics, compare_paired

NAMES = ("success", "spl", "ne", "tl", "osr", "ndtw", "success_1m", "collisions")


def ok_records(out_dir: Path) -> dict[tuple[str, str], dict[str, Any]]:
    """(episode_id, variant) -> the latest successful record of an eval directory."""
    recs = latest_by_key(read_results(Path(out_dir) / RESULTS_FILE))
    return {k: r for k, r in recs.items() if r.get("status") == "ok" and r.get("metrics")}


def compare_dirs(
    a_dir: Path, b_dir: Path, variant_a: str | None = None, episodes_of: Path | None = None
) -> list[dict[str, Any]]:
    """One row per (task, variant of B): n, episodes that differ, stop reasons and paired B - A per metric.
    A's record of a pair is the same (episode, variant), or with `variant_a` A's (episode, variant_a);
    with `episodes_of` only the episodes that directory finished (any variant) are paired."""
    a, b = ok_records(a_dir), ok_records(b_dir)
    if episodes_of is not None:
        keep = {episode for episode, _ in ok_records(episodes_of)}
        b = {k: r for k, r in b.items() if k[0] in keep}
    groups: dict[tuple[str, str], list[tuple[str, str]]] = defaultdict(list)
    pair: dict[tuple[str, str], tuple[str, str]] = {}  # B key -> A key
    for key in sorted(b):
        akey = key if variant_a is None else (key[0], variant_a)
        if akey not in a or a[akey].get("episode_sha") != b[key].get("episode_sha"):
            continue  # not run in A, or different versions of the episode: not a pair
        pair[key] = akey
        groups[(str(a[akey].get("task")), key[1])].append(key)
    rows = []
    for (task, variant), keys in sorted(groups.items()):
        ra, rb = [a[pair[k]] for k in keys], [b[k] for k in keys]
        ma = [EpisodeMetrics(**r["metrics"]) for r in ra]
        mb = [EpisodeMetrics(**r["metrics"]) for r in rb]
        diffs = compare_paired(ma, mb, names=NAMES)
        changed = [k[0] for k, x, y in zip(keys, ra, rb, strict=True) if x["metrics"] != y["metrics"]]
        rows.append(
            {
                "task": task,
                "variant": variant,
                "variant_a": variant if variant_a is None else variant_a,
                "n": len(keys),
                "episodes_changed": changed,
                "stop_reasons_a": _count(r["stop_reason"] for r in ra),
                "stop_reasons_b": _count(r["stop_reason"] for r in rb),
                # median final error of the pose the agent mapped with [m], [rad] (raw odometry before
                # --localization existed)
                "pose_error_a": pose_error_medians(ra),
                "pose_error_b": pose_error_medians(rb),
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
    p.add_argument(
        "--variant-a", default=None, metavar="NAME", help="pair A's NAME records with every variant of B"
    )
    p.add_argument(
        "--episodes-of",
        type=Path,
        default=None,
        metavar="DIR",
        help="pair only the episodes this eval directory finished (e.g. a partial run's subset)",
    )
    p.add_argument(
        "--labels",
        nargs=2,
        default=None,
        metavar=("A", "B"),
        help="column names of A and B in the table (default: the directories' names)",
    )
    args = p.parse_args(argv)
    rows = compare_dirs(args.a, args.b, args.variant_a, args.episodes_of)
    if not rows:
        raise SystemExit(f"no (episode, variant) pair finished in both {args.a} and {args.b}")
    labels = args.labels or (args.a.name, args.b.name)
    print(markdown(rows, *labels))
    for r in rows:
        print(f"{r['task']}/{r['variant']}: stop reasons A {r['stop_reasons_a']}, B {r['stop_reasons_b']}")
        print(f"{r['task']}/{r['variant']}: pose error A {r['pose_error_a']}, B {r['pose_error_b']}")
    if args.json is not None:
        out = {"a": str(args.a), "b": str(args.b), "variant_a": args.variant_a, "rows": rows}
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
