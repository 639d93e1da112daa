"""Gating sweep of vistav2: SR, SPL and fallback rate against the gate percentile theta (issue 6, item 3).

    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/vista_theta_sweep.py --split val_seen --episodes 30 \\
        --thetas 0.2 0.4 0.6 0.8 1.0 --json benchmarks/vista_theta_val_seen.json \\
        --png benchmarks/vista_theta_val_seen.png
    (the same with --split val_unseen for the report; tune theta on val_seen only)

For every theta the shipped vistav2 term (`build_score_term`, `FusionConfig(theta=...)`) runs the first
`--episodes` episodes of the split (evenly spread over its sorted episode ids, same seeds for every theta)
closed loop through `robot_nav.agent.runner.execute_run`. Fallback rate = share of imagined candidates
whose imagination term the gate dropped. SR / SPL get a 95 % normal-approximation CI over episodes.
The PNG is drawn with OpenCV (no matplotlib here). Runs one process, sequentially: expect
episodes x thetas x ~1-3 min on the loaded 2-core machine.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from pathlib import Path

import cv2
import numpy as np


def _ci(values: list[float]) -> tuple[float, float]:
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        return math.nan, math.nan
    half = 1.96 * float(v.std(ddof=1)) / math.sqrt(v.size) if v.size > 1 else math.nan
    return float(v.mean()), half


def run_theta(theta: float, episodes: list, args: argparse.Namespace) -> dict:
    from robot_nav.agent import runner
    from robot_nav.imagination.agent_term import ImaginationTermConfig, build_score_term
    from robot_nav.value.fusion import FusionConfig

    cfg = ImaginationTermConfig(
        variant="vistav2", fusion=FusionConfig(theta=theta), threads=args.threads, weights=args.weights
    )
    term = build_score_term("vistav2", cfg)
    counts = {"imagined": 0, "gated": 0}
    orig = term.score

    def score(candidates, context):
        out = orig(candidates, context)
        d = term.last_debug
        if d is not None and d.step == context.step and len(d.candidates) and d.candidates[0] in candidates:
            counts["imagined"] += len(d.keep)
            counts["gated"] += int((~d.keep).sum())
        return out

    term.score = score  # type: ignore[method-assign]
    runner._component_cache[("imagination", "vistav2")] = term
    rows = []
    for ep in episodes:
        t = time.perf_counter()
        config = runner.RunConfig(
            split=args.split,
            episode_id=ep.episode_id,
            variant="vistav2",
            max_steps=args.max_steps,
            seed=args.seed,
        )
        res = runner.execute_run(config, ep, runner.split_scene_hash(args.split, ep.scene_id))
        m = res.metrics
        rows.append(
            {
                "episode_id": ep.episode_id,
                "success": float(m.success) if m else math.nan,
                "spl": float(m.spl) if m else math.nan,
                "steps": res.steps,
                "wall_s": round(time.perf_counter() - t, 1),
            }
        )
        print(
            f"theta {theta}: {ep.episode_id} success {rows[-1]['success']} spl {rows[-1]['spl']:.2f}",
            flush=True,
        )
    sr, sr_ci = _ci([r["success"] for r in rows])
    spl, spl_ci = _ci([r["spl"] for r in rows])
    fallback = counts["gated"] / counts["imagined"] if counts["imagined"] else math.nan
    return {
        "theta": theta,
        "sr": sr,
        "sr_ci95": sr_ci,
        "spl": spl,
        "spl_ci95": spl_ci,
        "fallback_rate": fallback,
        "imagined_candidates": counts["imagined"],
        "episodes": rows,
    }


def plot(results: list[dict], path: Path, title: str) -> None:
    W, H, m = 720, 420, 60
    img = np.full((H, W, 3), 255, np.uint8)
    cv2.rectangle(img, (m, m // 2), (W - m, H - m), (0, 0, 0), 1)
    thetas = [r["theta"] for r in results]
    lo, hi = min(thetas), max(thetas)
    span = hi - lo if hi > lo else 1.0

    def pt(x: float, y: float) -> tuple[int, int]:
        return (
            int(m + (x - lo) / span * (W - 2 * m)),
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
        pts = [pt(r["theta"], r[key]) for r in results if math.isfinite(r[key])]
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
    ap.add_argument("--thetas", type=float, nargs="+", default=[0.2, 0.4, 0.6, 0.8, 1.0])
    ap.add_argument("--max-steps", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--weights", default=None, help="world-model checkpoint (default weights/wm_student.pt)")
    ap.add_argument("--json", default="vista_theta_sweep.json")
    ap.add_argument("--png", default="vista_theta_sweep.png")
    args = ap.parse_args(argv)
    from robot_nav.agent.runner import load_split_episodes

    eps = sorted(load_split_episodes(args.split), key=lambda e: e.episode_id)
    if not eps:
        print(f"split {args.split} has no available episodes", file=sys.stderr)
        return 2
    idx = np.linspace(0, len(eps) - 1, min(args.episodes, len(eps))).round().astype(int)
    chosen = [eps[i] for i in dict.fromkeys(idx.tolist())]
    results = [run_theta(t, chosen, args) for t in args.thetas]
    out = {
        "split": args.split,
        "episodes": [e.episode_id for e in chosen],
        "max_steps": args.max_steps,
        "seed": args.seed,
        "command": " ".join(sys.argv),
        "results": results,
    }
    Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    plot(results, Path(args.png), f"vistav2 gate sweep, {args.split}, {len(chosen)} episodes")
    print(f"wrote {args.json} and {args.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
