"""Paired variant comparison pooled over several `robot-nav eval` directories (e.g. val_unseen + test).

Each directory pairs its variants on the same episodes and seeds; episode ids are unique across splits,
so the pairs of several directories can be pooled into one paired bootstrap per task, and over all tasks
("all").

    python benchmarks/closed_loop/pool_splits.py --a frontier --b vlfm \\
        benchmarks/results/closed_loop/baselines/encoder_v3/val_unseen \\
        benchmarks/results/closed_loop/baselines/encoder_v3/test

`DIR_A+DIR_B` is one split whose records lie in two directories (e.g. variant a run in one eval, variant b
on the same episodes in another, as `compare_evals.py --variant-a` pairs them): their records are merged
before pairing (the later directory's record wins where both hold the same (episode, variant)).
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

from compare_evals import ok_records  # compare_evals.py beside this script (its folder is on sys.path)

from robot_nav.tasks.metrics import EpisodeMetrics, compare_paired

NAMES = ("success", "spl", "ne", "tl", "osr", "ndtw", "collisions")


def merged_records(spec: str | Path) -> dict[tuple[str, str], dict]:
    """The ok records of one split: a directory, or several joined by "+" (merged, later wins)."""
    out: dict[tuple[str, str], dict] = {}
    for part in str(spec).split("+"):
        out.update(ok_records(Path(part)))
    return out


def pooled(dirs: list[str | Path], a: str, b: str) -> dict[str, dict[str, dict[str, float]]]:
    """task (and "all") -> metric -> {n, mean_a, mean_b, diff, ci_low, ci_high} over the (a, b) pairs of
    all dirs (each a directory or `DIR_A+DIR_B`, `merged_records`)."""
    ma: dict[str, list[EpisodeMetrics]] = defaultdict(list)
    mb: dict[str, list[EpisodeMetrics]] = defaultdict(list)
    for d in dirs:
        ok = merged_records(d)
        for (episode, variant), r in sorted(ok.items()):
            if variant == a and (episode, b) in ok:
                for task in (r["task"], "all"):
                    ma[task].append(EpisodeMetrics(**r["metrics"]))
                    mb[task].append(EpisodeMetrics(**ok[(episode, b)]["metrics"]))
    return {
        task: {
            x.name: {
                "n": x.n,
                "mean_a": x.mean_a,
                "mean_b": x.mean_b,
                "diff": x.mean_diff,
                "ci_low": x.ci_low,
                "ci_high": x.ci_high,
            }
            for x in compare_paired(ma[task], mb[task], names=NAMES)
        }
        for task in sorted(ma, key=lambda t: (t == "all", t))
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", nargs="+", help="eval directories, one per split (DIR_A+DIR_B: merged)")
    ap.add_argument("--a", default="frontier")
    ap.add_argument("--b", default="vlfm")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    out = pooled(args.dirs, args.a, args.b)
    for task, rows in out.items():
        for name, r in rows.items():
            print(
                f"{task:10s} {name:10s} n={r['n']:3d}  {args.a} {r['mean_a']:.3f}  "
                f"{args.b} {r['mean_b']:.3f}  {args.b} - {args.a} {r['diff']:+.3f} "
                f"[{r['ci_low']:+.3f}, {r['ci_high']:+.3f}]"
            )
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
