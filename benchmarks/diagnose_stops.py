"""Diagnose goal-grounding stops: per-decision GoalSignal vs the ground truth, on real episodes.

Runs episodes closed loop through `robot_nav.agent.runner.execute_run` (the same code `robot-nav eval`
runs) and records, per decision, the reasoner's grounding (confidence, distance, odom xy, distinct views)
next to the robot's ground-truth distance to the episode's goals and the ground-truth distance of the
grounded point to the goals. A stop is a FALSE stop when the robot is outside the success radius.

    python benchmarks/diagnose_stops.py --split val_seen --episodes 5 --variant vlfm
    python benchmarks/diagnose_stops.py --split val_seen --episodes 5 --variant vlfm --no-stop --max-steps 150
    python benchmarks/diagnose_stops.py --single-views --scenes 10   # one-frame goal signal, train scenes

`--no-stop` disables the grounding stop (distance threshold ~0) so the whole signal trace can be used to
pick a stop threshold by precision: it prints, per candidate threshold, how many decisions would be
grounded while the robot is within / outside the success radius. Episode selection is the eval's.
Only use train / val_seen splits for tuning.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np


def single_views(scenes: int, goals: tuple[str, ...]) -> int:
    """One-frame goal grounding on train scenes, facing the goal (0.9-1.5 m) vs facing away.

    Prints the 'ratio' (p_goal / max p) and 'margin' (p_goal vs best rival) confidences, so that a stop
    threshold can be read off."""
    import dataclasses as dc

    from robot_nav.language.grounding_check import single_views as held_views
    from robot_nav.language.prior import LanguageReasoner, PriorConfig
    from robot_nav.scenes.registry import list_scenes

    base = LanguageReasoner.from_weights()
    reasoners = {
        m: LanguageReasoner(base.scorer, dc.replace(PriorConfig(), goal_signal=m))
        for m in ("ratio", "margin")
    }
    rows = []
    infos = list_scenes("train")
    names = [info.name for info in infos[:: max(1, len(infos) // scenes)][:scenes]]
    for view in held_views(names, goals):
        row = {"goal": view.goal, "facing": view.facing}
        for m, r in reasoners.items():
            r.reset(view.text)
            sig = r.goal_confidence(view.text, view.obs, view.map_state)
            row[m] = (sig.confidence, sig.distance)
        rows.append(row)
    for m in ("ratio", "margin"):
        print(f"goal signal {m!r}: one frame, distance <= 1.5 m")
        for thr in (0.5, 0.55, 0.6, 0.65, 0.7, 0.8):
            fac = [r for r in rows if r["facing"]]
            awy = [r for r in rows if not r["facing"]]
            f = sum(r[m][0] >= thr and r[m][1] <= 1.5 for r in fac)
            a = sum(r[m][0] >= thr and r[m][1] <= 1.5 for r in awy)
            print(f"  thr {thr:.2f}: facing {f}/{len(fac)}  away {a}/{len(awy)}")
    for r in rows:
        print(
            f"  {r['goal']:10s} facing={r['facing']!s:5s} ratio={r['ratio'][0]:.2f} "
            f"margin={r['margin'][0]:.2f}"
        )
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--split", default="val_seen")
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--skip", type=int, default=0, help="skip the first N selected episodes")
    ap.add_argument("--task", default="r2r")
    ap.add_argument("--variant", default="vlfm")
    ap.add_argument("--max-steps", type=int, default=500)
    ap.add_argument("--no-stop", action="store_true", help="disable the grounding stop")
    ap.add_argument("--out", type=Path, default=None, help="write per-step records (JSONL)")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--single-views", action="store_true", help="one-frame check on train scenes instead")
    ap.add_argument("--scenes", type=int, default=10)
    ap.add_argument("--goals", default="bed,sofa,toilet,fridge,sink,chair,tv")
    args = ap.parse_args(argv)
    if args.single_views:
        return single_views(args.scenes, tuple(args.goals.split(",")))
    if args.split in ("val_unseen", "test"):
        print("refusing to diagnose/tune on held-out splits (val_unseen, test)", file=sys.stderr)
        return 2

    from robot_nav.agent import runner
    from robot_nav.agent.evaluate import episode_seed, select_episodes

    episodes = select_episodes(runner.load_split_episodes(args.split), args.episodes + args.skip, args.task)
    episodes = episodes[args.skip :]
    orig_variant_config = runner.variant_config
    if args.no_stop:

        def patched(name: str):
            cfg = orig_variant_config(name)
            return dataclasses.replace(cfg, stop=dataclasses.replace(cfg.stop, stop_distance=1e-6))

        runner.variant_config = patched  # type: ignore[assignment]

    rows: list[dict] = []
    orig_run_episode = runner.run_episode

    for ep in episodes:
        goals = ep.goals_xy()
        radius = ep.success_radius
        ep_rows: list[dict] = []

        def run_episode(robot, agent, max_steps, on_step=None, _rows=ep_rows, _goals=goals):
            def hook(info, profile):
                sim = robot.sim
                gt = robot.gt_positions[-1]
                g = info.goal
                origin = sim.odom_origin
                gxy_world = None
                gdist = math.inf
                if g.xy is not None:
                    p = origin.compose(type(origin)(g.xy[0], g.xy[1], 0.0))
                    gxy_world = (p.x, p.y)
                    gdist = float(np.min(np.hypot(*(_goals - np.array(gxy_world)).T)))
                last = getattr(agent.reasoner, "last", None)
                extra = {}
                if last is not None:
                    gr = last.grounding
                    extra = {
                        "frame_conf": gr.frame_confidence,
                        "frame_dist": gr.frame_distance,
                        "views": getattr(gr, "views", None),
                        "raw": getattr(gr, "raw_confidence", None),
                    }
                plan = info.plan
                if plan is not None and len(plan.candidates) > 1 and info.term_scores.size:
                    base = np.asarray(plan.base_scores, dtype=float)
                    terms = info.term_scores.sum(axis=0)
                    targets = {c.target for c in plan.candidates}
                    extra.update(
                        base_spread=float(base.max() - base.min()),
                        term_spread=float(terms.max() - terms.min()),
                        term_flips=bool(int(np.argmax(base)) != 0),  # the terms overruled S_base
                        n_targets=len(targets),
                    )
                _rows.append(
                    {
                        "step": info.step,
                        "mode": info.mode.value,
                        "conf": g.confidence,
                        "dist": g.distance,
                        "robot_goal_dist": float(np.min(np.hypot(*(_goals - np.array(gt)).T))),
                        "grounded_goal_dist": gdist,
                        "stop": info.stop.reason.value,
                        **extra,
                    }
                )
                if on_step is not None:
                    on_step(info, profile)

            return orig_run_episode(robot, agent, max_steps, on_step=hook)

        runner.run_episode = run_episode  # type: ignore[assignment]
        cfg = runner.RunConfig(
            episode_id=ep.episode_id,
            split=args.split,
            variant=args.variant,
            seed=episode_seed(args.split, ep.episode_id, args.variant, 0),
            max_steps=args.max_steps,
        )
        res = runner.execute_run(cfg, ep)
        runner.run_episode = orig_run_episode  # type: ignore[assignment]
        m = res.metrics
        print(
            f"{ep.episode_id}: stop={res.stop_reason} steps={res.steps} success={m.success if m else None} "
            f"ne={m.ne if m else float('nan'):.2f} goal='{ep.instruction.instruction_text[-70:]}'"
        )
        if not args.quiet:
            for r in ep_rows:
                if r["conf"] >= 0.3 or r["stop"] != "none":
                    print(
                        f"   t={r['step']:3d} {r['mode']:6s} conf={r['conf']:.2f} d={r['dist']:.2f} "
                        f"views={r['views']} raw={r['raw']} robot->goal={r['robot_goal_dist']:.2f} "
                        f"grounded->goal={r['grounded_goal_dist']:.2f} frame={r['frame_conf']:.2f}"
                    )
        for r in ep_rows:
            r.update(episode=ep.episode_id, radius=radius)
        rows.extend(ep_rows)

    if args.no_stop and rows:
        conf = np.array([r["conf"] for r in rows])
        dist = np.array([r["dist"] for r in rows])
        near = np.array([r["robot_goal_dist"] <= r["radius"] for r in rows])
        print(f"{len(rows)} decisions, {near.sum()} within the success radius")
        for thr in (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9):
            for dmax in (1.0, 1.5):
                hit = (conf >= thr) & (dist <= dmax)
                print(
                    f"  conf>={thr:.1f} d<={dmax}: grounded {hit.sum():4d}  near {np.sum(hit & near):4d}  "
                    f"far {np.sum(hit & ~near):4d}"
                )
    spread = [r for r in rows if "term_spread" in r and r["n_targets"] > 1]
    if spread:
        print(
            f"score terms over {len(spread)} decisions with >1 target: median S_base spread "
            f"{np.median([r['base_spread'] for r in spread]):.2f}, median term spread "
            f"{np.median([r['term_spread'] for r in spread]):.2f}, terms overruled S_base's best in "
            f"{sum(r['term_flips'] for r in spread)}"
        )
    if args.out is not None:
        args.out.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
