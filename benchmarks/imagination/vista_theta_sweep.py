"""Gating sweep of vistav2: SR, SPL and fallback rate against the gate percentile theta (issue 6, item 3).

    python benchmarks/imagination/vista_theta_sweep.py --split val_seen --episodes 30 --workers 2 \\
        --thetas 0.2 0.4 0.6 0.8 1.0 --out benchmarks/results/imagination/theta_sweep/val_seen
    (the same with --split val_unseen for the report; tune theta on val_seen only)
    python benchmarks/imagination/vista_theta_sweep.py --split val_unseen --episodes 8 --workers 2 \
        --reference-dir benchmarks/results/closed_loop/ablation/encoder_v3_val_unseen \\
        --out benchmarks/results/imagination/theta_sweep/val_unseen

Every theta is one `robot-nav eval` of vistav2 alone (`--gate-theta`, `ImaginationOptions.gate_theta`)
in `OUT/theta_<theta>/`: the same episodes and per-episode seeds for every theta, crash-safe and resumable
(rerun the same command: finished pairs are skipped, a failed episode is recorded and the sweep goes on),
parallel over `--workers`. Then, per theta, over all finished episodes of both tasks:

- SR and SPL with 95 % percentile-bootstrap CIs (`tasks.metrics.aggregate`),
- the paired difference against `--reference` (default 0.6, the shipped gate) on the episodes both have,
- fallback rate = share of imagined candidates whose imagination term the gate dropped, and the share of
  imagined decisions whose choice the imagination term changed (`RunResult.imagination`).

`--reference-dir DIR` reads the reference theta from an existing eval directory instead of running it:
vistav2 records of the shipped gate on the same split, seed and step limit (e.g. the ablation's
`benchmarks/results/closed_loop/ablation/encoder_v3_val_unseen`: the shipped gate is theta 0.6, and
per-episode seeds depend only on split, episode, variant and seed, so those records are what the sweep
would compute). Episodes are paired
by id; sweep episodes the directory lacks are simply not paired.

Writes `OUT/sweep.json` and `OUT/sweep.png` (OpenCV; SR / SPL with CI bars, fallback rate).
`--summary-only` re-reads the directories without running anything.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import cv2
import numpy as np


def theta_dir(out: Path, theta: float) -> Path:
    return out / f"theta_{theta:.2f}"


def _stat(summary: Any, name: str) -> dict[str, float | None]:
    s = summary.get(name)

    def f(x: float) -> float | None:
        return float(x) if math.isfinite(x) else None

    return {"mean": f(s.mean), "ci_low": f(s.ci_low), "ci_high": f(s.ci_high), "n": int(s.n)}


def vistav2_records(out_dir: Path, wanted: set[str] | None = None) -> tuple[dict[str, dict[str, Any]], int]:
    """(episode_id -> latest successful vistav2 record, failed vistav2 pairs) of an eval directory, over the
    episode ids in `wanted` (the sweep's selection; None = all). The filter matters for `--reference-dir`,
    which may hold other episodes and tasks than the sweep."""
    from robot_nav.harness.evaluate import RESULTS_FILE, latest_by_key, read_results

    path = out_dir / RESULTS_FILE
    if not path.is_file():
        return {}, 0

    def keep(episode_id: str, variant: str) -> bool:
        return variant == "vistav2" and (wanted is None or episode_id in wanted)

    latest = latest_by_key(read_results(path))
    failed = sum(1 for (e, v), r in latest.items() if keep(e, v) and r.get("status") != "ok")
    ok = {e: r for (e, v), r in latest.items() if keep(e, v) and r.get("status") == "ok" and r.get("metrics")}
    return ok, failed


def check_reference_dir(path: Path, split: str, seed: int, max_steps: int) -> None:
    """Raise ConfigError unless `path` is an eval directory of the shipped vistav2 on the same protocol."""
    from robot_nav.errors import ConfigError
    from robot_nav.harness.evaluate import CONFIG_FILE

    cfg_path = path / CONFIG_FILE
    if not cfg_path.is_file():
        raise ConfigError(f"--reference-dir {path}: no {CONFIG_FILE} (not an eval directory)")
    cfg = json.loads(cfg_path.read_text())
    want = {"split": split, "seed": seed, "max_steps": max_steps}
    bad = [f"{k} {cfg.get(k)!r} (sweep: {v!r})" for k, v in want.items() if cfg.get(k) != v]
    if "vistav2" not in cfg.get("variants", []):
        bad.append(f"variants {cfg.get('variants')} lack vistav2")
    options = cfg.get("imagination_options") or {}
    if any(v is not None for v in options.values()):
        bad.append(f"imagination_options {options} are not the shipped term")
    if bad:
        raise ConfigError(f"--reference-dir {path} does not match the sweep: {'; '.join(bad)}")


def summarise_theta(
    out_dir: Path,
    theta: float,
    reference: dict[str, Any] | None,
    wanted: set[str] | None = None,
    near_miss_m: float = 2.0,
) -> dict[str, Any]:
    """SR / SPL (CIs), paired differences against `reference` records, fallback and changed-choice rates,
    stop reasons, and near misses (failed grounded stops with NE <= `near_miss_m` [m])."""
    from robot_nav.tasks.metrics import EpisodeMetrics, aggregate, compare_paired

    ok, failed = vistav2_records(out_dir, wanted)
    row: dict[str, Any] = {"theta": theta, "dir": str(out_dir), "episodes": len(ok), "failed": failed}
    if not ok:
        return row
    metrics = [EpisodeMetrics(**r["metrics"]) for r in ok.values()]
    summary = aggregate(metrics)
    row["sr"], row["spl"] = _stat(summary, "success"), _stat(summary, "spl")
    img = [r.get("imagination") or {} for r in ok.values()]
    cand = sum(int(i.get("candidates") or 0) for i in img)
    gated = sum(int(i.get("gated") or 0) for i in img)
    dec = sum(int(i.get("decisions") or 0) for i in img)
    changed = sum(int(i.get("changed_choice") or 0) for i in img)
    row["fallback_rate"] = gated / cand if cand else None
    row["changed_choice_rate"] = changed / dec if dec else None
    row["imagined_decisions"] = dec
    row["stop_reasons"] = dict(sorted(Counter(str(r.get("stop_reason")) for r in ok.values()).items()))
    row["near_misses"] = sum(
        1
        for r in ok.values()
        if not r["metrics"]["success"]
        and r.get("stop_reason") == "goal_grounded"
        and r["metrics"].get("ne") is not None
        and r["metrics"]["ne"] <= near_miss_m
    )
    if reference is not None:
        common = sorted(set(ok) & set(reference))
        if common:
            a = [EpisodeMetrics(**reference[e]["metrics"]) for e in common]
            b = [EpisodeMetrics(**ok[e]["metrics"]) for e in common]
            row["paired_vs_reference"] = {
                d.name: {"diff": d.mean_diff, "ci_low": d.ci_low, "ci_high": d.ci_high, "n": d.n}
                for d in compare_paired(a, b, names=("success", "spl"))
            }
    return row


def plot(results: list[dict], path: Path, title: str) -> None:
    W, H, m = 720, 420, 60
    pad = 30  # [px] keeps the end thetas' points and CI bars off the frame
    img = np.full((H, W, 3), 255, np.uint8)
    cv2.rectangle(img, (m, m // 2), (W - m, H - m), (0, 0, 0), 1)
    thetas = [r["theta"] for r in results]
    lo, hi = min(thetas), max(thetas)
    span = hi - lo if hi > lo else 1.0

    def pt(x: float, y: float) -> tuple[int, int]:
        return (
            int(m + pad + (x - lo) / span * (W - 2 * m - 2 * pad)),
            int(H - m - np.clip(y, 0, 1) * (H - 1.5 * m)),
        )

    for k in range(6):
        y = k / 5
        cv2.putText(img, f"{y:.1f}", (8, pt(lo, y)[1] + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    for t in thetas:
        cv2.putText(
            img, f"{t:.2f}", (pt(t, 0)[0] - 14, H - m + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1
        )
    series = (
        ("sr", (40, 40, 220), "SR"),
        ("spl", (220, 120, 30), "SPL"),
        ("fallback_rate", (60, 160, 60), "fallback"),
    )
    for i, (key, color, name) in enumerate(series):
        pts = []
        for r in results:
            v = r.get(key)
            mean = v.get("mean") if isinstance(v, dict) else v
            if mean is None or not math.isfinite(mean):
                continue
            pts.append(pt(r["theta"], mean))
            if isinstance(v, dict) and v.get("ci_low") is not None and v.get("ci_high") is not None:
                dx = int(8 * (i - 0.5))  # SR / SPL bars side by side
                a, b = pt(r["theta"], v["ci_low"]), pt(r["theta"], v["ci_high"])
                x = a[0] + dx
                cv2.line(img, (x, a[1]), (x, b[1]), color, 2)
                for y in (a[1], b[1]):  # caps
                    cv2.line(img, (x - 4, y), (x + 4, y), color, 2)
        for a, b in itertools.pairwise(pts):
            cv2.line(img, a, b, color, 2)
        for p in pts:
            cv2.circle(img, p, 4, color, -1)
        cv2.putText(img, name, (W - m + 5, 40 + 20 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.45, color, 1)
    cv2.putText(img, title, (m, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
    cv2.putText(
        img, "theta (gate percentile)", (W // 2 - 80, H - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1
    )
    cv2.imwrite(str(path), img)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--split", default="val_seen")
    ap.add_argument("--episodes", type=int, default=30)
    ap.add_argument(
        "--task", choices=("r2r", "objectnav"), default=None, help="only this task (default both)"
    )
    ap.add_argument("--thetas", type=float, nargs="+", default=[0.2, 0.4, 0.6, 0.8, 1.0])
    ap.add_argument("--reference", type=float, default=0.6, help="theta the others are paired against")
    ap.add_argument(
        "--reference-dir",
        type=Path,
        default=None,
        help="eval directory whose vistav2 records (shipped gate) are the reference theta: not rerun",
    )
    ap.add_argument("--max-steps", type=int, default=500)
    ap.add_argument(
        "--near-miss-m",
        type=float,
        default=2.0,
        help="[m] NE of a failed grounded stop counted as a near miss",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, required=True, help="sweep directory (one eval directory per theta)")
    ap.add_argument("--summary-only", action="store_true", help="run nothing; summarise what is there")
    args = ap.parse_args(argv)
    from robot_nav.errors import ConfigError, RobotNavError
    from robot_nav.harness.config import ImaginationOptions
    from robot_nav.harness.evaluate import EvalConfig, run_eval, selected_episodes
    from robot_nav.value.fusion import FusionConfig

    thetas = sorted(dict.fromkeys(args.thetas))
    dirs = {t: theta_dir(args.out, t) for t in thetas}
    if args.reference_dir is not None:
        shipped = FusionConfig().theta
        if args.reference != shipped:
            print(
                f"error: --reference-dir holds the shipped gate {shipped}, not --reference {args.reference}",
                file=sys.stderr,
            )
            return 2
        try:
            check_reference_dir(args.reference_dir, args.split, args.seed, args.max_steps)
        except ConfigError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        dirs[args.reference] = args.reference_dir
    base = EvalConfig(  # every theta's eval differs from this only in out_dir and the gate
        split=args.split,
        variants=("vistav2",),
        episodes=args.episodes,
        out_dir=args.out,
        workers=args.workers,
        seed=args.seed,
        max_steps=args.max_steps,
        task=args.task,
        summary_only=args.summary_only,
        progress=False,
    )
    order = ([args.reference] if args.reference in thetas else []) + [
        t for t in thetas if t != args.reference
    ]
    for theta in order:  # the reference first: every later theta can be paired against it
        if dirs.get(theta) == args.reference_dir:
            continue
        try:
            run_eval(
                dataclasses.replace(
                    base,
                    out_dir=theta_dir(args.out, theta),
                    imagination_options=ImaginationOptions(gate_theta=theta),
                )
            )
        except RobotNavError as exc:  # e.g. nothing recorded yet with --summary-only: summarise the rest
            print(f"theta {theta}: {exc}", file=sys.stderr)
    wanted = {e.episode_id for e in selected_episodes(base)}
    ref_dir = dirs.get(args.reference, theta_dir(args.out, args.reference))
    reference = vistav2_records(ref_dir, wanted)[0] or None
    results = [summarise_theta(dirs[t], t, reference, wanted, args.near_miss_m) for t in thetas]
    out = {
        "split": args.split,
        "task": args.task,
        "episodes_requested": args.episodes,
        "max_steps": args.max_steps,
        "seed": args.seed,
        "reference_theta": args.reference,
        "command": " ".join(
            ["python", "benchmarks/imagination/vista_theta_sweep.py", *(argv or sys.argv[1:])]
        ),
        "results": results,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "sweep.json").write_text(json.dumps(out, indent=1) + "\n")
    n = min((r["episodes"] for r in results), default=0)
    plot(
        [r for r in results if r["episodes"]] or results,
        args.out / "sweep.png",
        f"vistav2 gate sweep, {args.split}, {args.task or 'r2r + objectnav'}, {n} episodes per theta",
    )
    for r in results:
        sr, spl = r.get("sr") or {}, r.get("spl") or {}
        print(
            f"theta {r['theta']:.2f}: n {r['episodes']} (failed {r['failed']}) SR {sr.get('mean')} "
            f"SPL {spl.get('mean')} fallback {r.get('fallback_rate')} changed {r.get('changed_choice_rate')} "
            f"stops {r.get('stop_reasons')} near misses {r.get('near_misses')}"
        )
    print(f"wrote {args.out / 'sweep.json'} and {args.out / 'sweep.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
