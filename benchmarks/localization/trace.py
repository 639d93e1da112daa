"""Per-decision trace of the agent's pose estimate vs raw odometry vs ground truth, for one episode.

Runs the episode through `robot_nav.harness.run.execute_run` (what `robot-nav eval` runs, same seed as the
eval's for --variant) and prints, every --every decisions and at every jump of the estimate's heading
error, the ground-truth pose, the position/heading error of raw odometry and of the estimate, the scan
matcher's decision (reason, score of the best pose and of the prediction, points) and the collisions.

    python benchmarks/localization/trace.py --split val_seen --episode val_seen_proc_00000_r2r_000 \
        --variant vlfm --every 20 [--json /tmp/trace.json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path


def _err(a, b) -> tuple[float, float]:
    return math.hypot(a.x - b.x, a.y - b.y), abs(math.atan2(math.sin(a.yaw - b.yaw), math.cos(a.yaw - b.yaw)))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--split", default="val_seen")
    ap.add_argument("--episode", required=True)
    ap.add_argument("--variant", default="vlfm")
    ap.add_argument("--localization", default="scan_match", choices=("scan_match", "odometry"))
    ap.add_argument("--max-steps", type=int, default=500)
    ap.add_argument("--every", type=int, default=25, help="print every n-th decision")
    ap.add_argument("--jump", type=float, default=0.1, help="[rad] also print heading-error jumps")
    ap.add_argument("--json", type=Path, default=None, help="write all rows here")
    args = ap.parse_args(argv)

    from robot_nav.harness.config import RunConfig
    from robot_nav.harness.evaluate import episode_seed
    from robot_nav.harness.run import RunHooks, execute_run
    from robot_nav.tasks.splits import split_episodes

    ep = next((e for e in split_episodes(args.split) if e.episode_id == args.episode), None)
    if ep is None:
        print(f"episode {args.episode!r} not in split {args.split!r}", file=sys.stderr)
        return 2
    rows: list[dict] = []
    before: dict = {}

    def hook(sim, agent, info) -> None:
        # called after the decision's action was executed: compare the pose the agent mapped this
        # observation with against the truth and raw odometry at observation time (the previous call's,
        # or the reset pose)
        gt, raw = before.get("gt", sim.odom_origin), before.get("raw", sim.odom_origin)
        before.update(gt=sim.ground_truth_pose(), raw=sim.odometry_in_map())
        est = sim.odom_origin.compose(info.map_state.pose)
        m = agent.localizer.last if agent.localizer is not None else None
        rows.append(
            {
                "step": info.step,
                "mode": info.mode.value,
                "gt": [gt.x, gt.y, gt.yaw],
                "est_err": list(_err(est, gt)),
                "odom_err": list(_err(raw, gt)),
                "match": None
                if m is None
                else {"reason": m.reason, "score": m.score, "pred": m.predicted_score, "n": m.n_points},
                "collisions": int(sim.collisions),
            }
        )

    cfg = RunConfig(
        episode_id=ep.episode_id,
        split=args.split,
        variant=args.variant,
        seed=episode_seed(args.split, ep.episode_id, args.variant, 0),
        max_steps=args.max_steps,
        localization=args.localization,
    )
    res = execute_run(cfg, ep, hooks=RunHooks(on_step=lambda ctx, info: hook(ctx.sim, ctx.agent, info)))
    last_yaw = 0.0
    for r in rows:
        jumped = abs(r["est_err"][1] - last_yaw) >= args.jump
        if r["step"] % args.every == 0 or jumped:
            m = r["match"] or {}
            print(
                f"{r['step']:4d} {r['mode']:6s} est {r['est_err'][0]:5.2f} m {r['est_err'][1]:5.2f} rad | "
                f"odom {r['odom_err'][0]:5.2f} m {r['odom_err'][1]:5.2f} rad | {m.get('reason', '-'):13s} "
                f"score {m.get('score', 0):.2f} pred {m.get('pred', 0):.2f} n {m.get('n', 0):3d} | "
                f"coll {r['collisions']}" + ("  <- jump" if jumped else "")
            )
            last_yaw = r["est_err"][1]
    m = res.metrics
    print(f"{res.episode_id}: stop={res.stop_reason} steps={res.steps} ne={m.ne if m else float('nan'):.2f}")
    if args.json is not None:
        args.json.write_text(json.dumps(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
