"""Per-decision trace of one episode around its collisions: mode, map clearance at the pose estimate, the
commanded speeds, the chosen candidate's smallest clearance and the collision count.

    python benchmarks/collisions/trace.py --split val_seen --episode ID --variant vlfm --from 95 --to 130 \
        --set planner.clearance_margin=0.04

Same seed as `robot-nav eval --seed 0` (or `--seed`); `--set` as `robot-nav run --set`.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from robot_nav.harness.config import RunConfig
from robot_nav.harness.evaluate import episode_seed
from robot_nav.harness.run import RunHooks, execute_run
from robot_nav.tasks.splits import find_episode


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", default="val_seen")
    ap.add_argument("--episode", required=True)
    ap.add_argument("--variant", default="vlfm")
    ap.add_argument("--seed", type=int, default=0, help="eval base seed")
    ap.add_argument("--from", dest="first", type=int, default=0)
    ap.add_argument("--to", dest="last", type=int, default=300)
    ap.add_argument("--set", action="append", metavar="SECTION.FIELD=VALUE")
    args = ap.parse_args(argv)
    episode = find_episode(args.split, args.episode)

    def on_step(ctx, info) -> None:
        if not args.first <= info.step <= args.last:
            return
        ms = info.map_state
        here = float(ms.sample(ms.clearance, np.array([[ms.pose.x, ms.pose.y]]), fill=np.nan)[0])
        a = info.action
        T = a.kappa * ctx.config.sim.control_dt
        chosen = info.chosen
        plan = math.nan
        if chosen is not None:
            plan = float(ms.sample(ms.clearance, chosen.poses[:, :2], fill=np.nan).min())
        print(
            f"{info.step:4d} {info.mode.value:7s} clearance {here:.2f} m  v {math.hypot(a.dx, a.dy) / T:.2f} "
            f"w {a.dtheta / T:+.2f}  plan min {plan:.2f} m  collisions {ctx.sim.collisions}"
        )

    seed = episode_seed(args.split, args.episode, args.variant, args.seed)
    config = RunConfig(
        split=args.split,
        episode_id=args.episode,
        variant=args.variant,
        max_steps=args.last + 1,
        seed=seed,
        overrides=tuple(args.set or ()),  # robot_nav.harness.overrides, as `robot-nav run --set`
    )
    execute_run(config, episode, hooks=RunHooks(on_step=on_step))
    return 0


if __name__ == "__main__":
    sys.exit(main())
