"""Does instruction progress ask for the right direction? At every decision where the route tracker has a
pending turn, the wanted heading against the direction of the episode's reference path (ground truth).

    python benchmarks/route/route_agreement.py --split val_seen --episodes 12 --max-steps 150 --json F

Runs `vlfm_route` (`robot_nav.agent.route`) on the eval's selection of R2R episodes with the eval's
per-episode seeds. Per decision with a wanted heading: the reference direction is the direction from the
reference-path point nearest the robot's true position to the point `--look` metres farther along it
(world frame; the wanted heading is mapped through the odometry origin). Reported per episode and
pooled: cos(wanted - reference) (1 = the instruction's turn points along the true route), the same for
the heading the chosen candidate drove (what the agent did), the share of decisions with cos > 0.7, and
each route step's advance reason (landmark / turned / distance) with where along the reference path
(fraction of its length) the robot was when it advanced.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import torch

from robot_nav.agent.agent import StepInfo
from robot_nav.agent.route import path_heading
from robot_nav.harness.evaluate import EvalConfig, plan_eval, run_job
from robot_nav.harness.run import RunContext, RunHooks


def _along(path: np.ndarray, xy: np.ndarray) -> tuple[float, np.ndarray]:
    """(arc length of the path point nearest xy, cumulative arc lengths)."""
    seg = np.hypot(*np.diff(path, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    k = int(np.argmin(np.hypot(path[:, 0] - xy[0], path[:, 1] - xy[1])))
    return float(cum[k]), cum


def _point_at(path: np.ndarray, cum: np.ndarray, s: float) -> np.ndarray:
    s = min(max(s, 0.0), float(cum[-1]))
    return np.array([np.interp(s, cum, path[:, 0]), np.interp(s, cum, path[:, 1])])


class AgreementLog:
    def __init__(self, reference: np.ndarray, look: float) -> None:
        self.reference = reference
        self.look = look
        self.rows: list[dict[str, Any]] = []
        self.advances: list[dict[str, Any]] = []
        self._index = 0

    def on_step(self, ctx: RunContext, info: StepInfo) -> None:
        route = info.route
        if route is None:
            return
        gt = ctx.sim.ground_truth_pose()
        origin = ctx.sim.odom_origin
        xy = np.array([gt.x, gt.y])
        s, cum = _along(self.reference, xy)
        frac = s / max(float(cum[-1]), 1e-9)
        if route.index != self._index:
            self.advances.append({"step": info.step, "by": route.advanced_by, "along": frac})
            self._index = route.index
        if route.wanted_heading is None or s >= cum[-1] - 0.2:
            return
        ahead = _point_at(self.reference, cum, s + self.look)
        ref = math.atan2(ahead[1] - xy[1], ahead[0] - xy[0])
        wanted = route.wanted_heading + origin.yaw
        row = {"step": info.step, "cos_wanted": math.cos(wanted - ref), "along": frac}
        chosen = info.chosen
        if chosen is not None:
            h = path_heading(chosen, info.map_state.pose, 1.5)
            if h is not None:
                row["cos_chosen"] = math.cos(h + origin.yaw - ref)
        self.rows.append(row)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--split", default="val_seen")
    ap.add_argument("--episodes", type=int, default=12)
    ap.add_argument("--max-steps", type=int, default=150)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--look", type=float, default=1.5, help="[m] along the reference path")
    ap.add_argument("--variant", default="vlfm_route")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    import tempfile

    config = EvalConfig(
        split=args.split,
        variants=(args.variant,),
        episodes=args.episodes,
        out_dir=Path(tempfile.mkdtemp(prefix="route_agreement_")),
        workers=0,
        seed=args.seed,
        max_steps=args.max_steps,
        task="r2r",
        progress=False,
    )
    plan = plan_eval(config)
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    episodes = []
    for job in plan.jobs:
        ref = np.asarray(job.episode.reference_path_array(), dtype=np.float64)[:, :2]
        log = AgreementLog(ref, args.look)
        rec = run_job(job, hooks=RunHooks(on_step=log.on_step))
        cw = [r["cos_wanted"] for r in log.rows]
        cc = [r["cos_chosen"] for r in log.rows if "cos_chosen" in r]
        ep = {
            "episode_id": job.episode.episode_id,
            "instruction": job.episode.instruction.instruction_text,
            "status": rec.get("status"),
            "success": (rec.get("metrics") or {}).get("success"),
            "turn_decisions": len(cw),
            "cos_wanted_mean": float(np.mean(cw)) if cw else None,
            "cos_chosen_mean": float(np.mean(cc)) if cc else None,
            "advances": log.advances,
        }
        episodes.append(ep)
        adv = [(a["by"], round(a["along"], 2)) for a in log.advances]
        print(
            f"{ep['episode_id']}: {len(cw)} turn decisions, cos wanted {ep['cos_wanted_mean']}, "
            f"chosen {ep['cos_chosen_mean']}, advances {adv}",
            flush=True,
        )
    pooled_w = [r for e in episodes if e["cos_wanted_mean"] is not None for r in [e["cos_wanted_mean"]]]
    pooled_c = [r for e in episodes if e["cos_chosen_mean"] is not None for r in [e["cos_chosen_mean"]]]
    by = Counter(a["by"] for e in episodes for a in e["advances"])
    summary = {
        "split": args.split,
        "episodes": len(episodes),
        "max_steps": args.max_steps,
        "look_m": args.look,
        "variant": args.variant,
        "episodes_with_turns": len(pooled_w),
        "cos_wanted_episode_mean": float(np.mean(pooled_w)) if pooled_w else None,
        "cos_chosen_episode_mean": float(np.mean(pooled_c)) if pooled_c else None,
        "share_episodes_cos_wanted_gt_0.7": float(np.mean(np.array(pooled_w) > 0.7)) if pooled_w else None,
        "advances_by": dict(by),
        "wall_s": time.perf_counter() - t0,
        "episodes_detail": episodes,
    }
    text = json.dumps(summary, indent=2)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    print(json.dumps({k: v for k, v in summary.items() if k != "episodes_detail"}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
