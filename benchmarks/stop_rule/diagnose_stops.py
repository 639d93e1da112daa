"""Diagnose goal-grounding stops: per-decision GoalSignal vs the ground truth, on real episodes.

Runs episodes closed loop through `robot_nav.harness.run.execute_run` (the same code `robot-nav eval`
runs) and records, per decision, the reasoner's grounding (confidence, distance, odom xy, distinct views)
next to the robot's ground-truth distance to the episode's goals and the ground-truth distance of the
grounded point to the goals. A stop is a FALSE stop when the robot is outside the success radius.

    python benchmarks/stop_rule/diagnose_stops.py --split val_seen --episodes 5 --variant vlfm
    python benchmarks/stop_rule/diagnose_stops.py --split val_seen --episodes 5 --variant vlfm --no-stop \\
        --max-steps 150
    python benchmarks/stop_rule/diagnose_stops.py --single-views --scenes 10  # one-frame goal signal, train
    python benchmarks/stop_rule/diagnose_stops.py --split val_seen --episodes 30 --variant frontier --quiet \
        --maps /tmp/maps --only-episodes ID1,ID2     # why "no_frontier" stops: final-map analysis + PNGs

`--maps DIR` analyses the final map of every episode that ends with a "no_frontier" stop (frontier
components dropped as small, frontiers unreachable with the planner's inflation but reachable when squeezed
to the bare footprint, targets blocked by give-ups, seeds whose rollouts all collide, the ground-truth goal's
state in the agent's map, ground-truth free area never explored) and renders it to DIR/<episode>.png
(white navigable, light grey explored-not-navigable, black obstacle, dark grey unexplored, green frontiers,
magenta ground-truth free but unexplored, red goal, blue robot, orange blocked targets).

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


def _squeeze_navigable(state, radius: float):
    """explored, not obstacle, farther than `radius` from obstacles (navigable at another radius)."""
    import cv2

    r = max(math.ceil(radius / state.resolution - 1e-9), 0)
    disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    inflated = cv2.dilate(state.obstacle.astype(np.uint8), disk).astype(bool)
    return state.explored & ~state.obstacle & ~inflated


def _reach(nav: np.ndarray, start_cell: tuple[int, int]) -> np.ndarray:
    """8-connected component of `nav` containing the navigable cell nearest `start_cell` (bool grid)."""
    import cv2

    ys, xs = np.nonzero(nav)
    if len(ys) == 0:
        return np.zeros_like(nav)
    k = int(np.argmin((ys - start_cell[0]) ** 2 + (xs - start_cell[1]) ** 2))
    _, labels = cv2.connectedComponents(nav.astype(np.uint8), connectivity=8)
    return labels == labels[ys[k], xs[k]]


def no_frontier_analysis(agent, info, goal_odom: np.ndarray, gt_free_odom: np.ndarray, history: list) -> dict:
    """Why the map ran out of targets: counts on the final MapState (see the module docstring)."""
    import cv2

    state = info.map_state
    mcfg = agent.mapper.config
    res = state.resolution
    pose = state.pose
    start = tuple(int(v) for v in state.world_to_cell(np.array([pose.x, pose.y])))
    unknown = (~state.explored).astype(np.uint8)
    near_unknown = cv2.dilate(unknown, np.ones((3, 3), np.uint8)).astype(bool)

    def frontier_stats(nav: np.ndarray) -> tuple[int, int, int]:
        """(components >= min size, of them reachable from the robot, components dropped as small)."""
        mask = nav & near_unknown
        n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
        reach = _reach(nav, start)
        big = [i for i in range(1, n) if stats[i, cv2.CC_STAT_AREA] >= mcfg.min_frontier_cells]
        small = n - 1 - len(big)
        reachable = sum(bool(np.any(reach[labels == i])) for i in big)
        return len(big), reachable, small

    nav_default = state.navigable
    big, reachable, small = frontier_stats(nav_default)
    sq_big, sq_reachable, _ = frontier_stats(_squeeze_navigable(state, mcfg.robot_radius))
    found = agent.planner.shortest_paths(state, (pose.x, pose.y))
    blocked = list(info.blocked)
    n_blocked_frontiers = 0
    for f in state.frontiers:
        if blocked and min(math.dist(f.target, b) for b in blocked) <= agent.planner.config.blocked_radius:
            n_blocked_frontiers += 1
    # ground truth: free cells (of the episode's metric grid) in the odom frame
    gt_cells = state.world_to_cell(gt_free_odom)
    inside = state.in_bounds(gt_cells)
    gt_in = gt_cells[inside]
    gt_unexplored = ~state.explored[gt_in[:, 0], gt_in[:, 1]]
    gt_obstacle = state.obstacle[gt_in[:, 0], gt_in[:, 1]]
    gcell = state.world_to_cell(goal_odom)
    g_in = bool(state.in_bounds(gcell))
    reach = _reach(nav_default, start)
    goal_state = "outside_window"
    if g_in:
        gy, gx = int(gcell[0]), int(gcell[1])
        y0, y1, x0, x1 = max(gy - 6, 0), gy + 7, max(gx - 6, 0), gx + 7  # ~0.3 m around the goal
        if not state.explored[gy, gx]:
            goal_state = "unexplored"
        elif reach[y0:y1, x0:x1].any():
            goal_state = "explored_reachable"
        elif nav_default[y0:y1, x0:x1].any():
            goal_state = "explored_navigable_unreachable"
        else:
            goal_state = "explored_not_navigable"
    last = history[-12:]
    return {
        "frontiers_kept": big,
        "frontiers_reachable": reachable,
        "frontiers_dropped_small": small,
        "squeeze_frontiers": sq_big,
        "squeeze_frontiers_reachable": sq_reachable,
        "start_snap_failed": found is None,
        "blocked_targets": len(blocked),
        "frontiers_blocked": n_blocked_frontiers,
        "seeds_but_all_collided": sum(1 for n_seeds, n_cand in last if n_seeds > 0 and n_cand == 0),
        "goal_state": goal_state,
        "gt_free_m2": float(inside.sum()) * res * res,
        "gt_free_unexplored_m2": float(gt_unexplored.sum()) * res * res,
        "gt_free_marked_obstacle_m2": float(gt_obstacle.sum()) * res * res,
        "explored_m2": state.explored_area,
    }


def render_map(path: Path, agent, info, goal_odom: np.ndarray, gt_free_odom: np.ndarray) -> None:
    """The final map as a PNG (colours in the module docstring), north up (+y up), 4 px per cell."""
    import cv2

    state = info.map_state
    img = np.full((*state.shape, 3), 60, np.uint8)  # unexplored
    img[state.explored] = (200, 200, 200)
    img[state.navigable] = (255, 255, 255)
    gt_cells = state.world_to_cell(gt_free_odom)
    gt_cells = gt_cells[state.in_bounds(gt_cells)]
    un = ~state.explored[gt_cells[:, 0], gt_cells[:, 1]]
    img[gt_cells[un, 0], gt_cells[un, 1]] = (150, 60, 150)
    img[state.obstacle] = (0, 0, 0)
    for f in state.frontiers:
        img[f.cells[:, 0], f.cells[:, 1]] = (0, 180, 0)
    ys, xs = np.nonzero(state.explored | state.obstacle)
    pad = 20
    y0, y1 = max(ys.min() - pad, 0), min(ys.max() + pad, state.shape[0])
    x0, x1 = max(xs.min() - pad, 0), min(xs.max() + pad, state.shape[1])
    crop = np.ascontiguousarray(img[y0:y1, x0:x1])
    scale = 4
    crop = cv2.resize(crop, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)

    def px(xy) -> tuple[int, int]:
        c = state.world_to_cell(np.asarray(xy, dtype=float))
        return (int((c[1] - x0) * scale + scale // 2), int((c[0] - y0) * scale + scale // 2))

    for b in info.blocked:
        cv2.circle(crop, px(b), 3 * scale, (255, 140, 0), 2)
    cv2.circle(crop, px(goal_odom), 3 * scale, (255, 0, 0), -1)
    cv2.circle(crop, px((state.pose.x, state.pose.y)), 3 * scale, (0, 0, 255), -1)
    crop = np.ascontiguousarray(crop[::-1])  # +y up
    cv2.imwrite(str(path), cv2.cvtColor(crop, cv2.COLOR_RGB2BGR))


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
    ap.add_argument("--maps", type=Path, default=None, help="analyse no_frontier stops, write PNGs here")
    ap.add_argument("--only-episodes", default="", help="comma-separated episode ids (of the selection)")
    args = ap.parse_args(argv)
    if args.single_views:
        return single_views(args.scenes, tuple(args.goals.split(",")))
    if args.split in ("val_unseen", "test"):
        print("refusing to diagnose/tune on held-out splits (val_unseen, test)", file=sys.stderr)
        return 2

    from robot_nav.harness.config import RunConfig
    from robot_nav.harness.evaluate import episode_seed, select_episodes
    from robot_nav.harness.run import RunHooks, execute_run
    from robot_nav.tasks.metrics import metric_grid
    from robot_nav.tasks.splits import split_episodes

    episodes = select_episodes(split_episodes(args.split), args.episodes + args.skip, args.task)
    episodes = episodes[args.skip :]
    if args.only_episodes:
        wanted = set(args.only_episodes.split(","))
        episodes = [ep for ep in episodes if ep.episode_id in wanted]
    if args.maps is not None:
        args.maps.mkdir(parents=True, exist_ok=True)
    analyses: list[dict] = []
    agent_config = None
    if args.no_stop:

        def agent_config(cfg):
            return dataclasses.replace(cfg, stop=dataclasses.replace(cfg.stop, stop_distance=1e-6))

    rows: list[dict] = []
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text("")  # rows are appended per finished episode: a crash keeps the earlier ones

    for ep in episodes:
        goals = ep.goals_xy()
        radius = ep.success_radius
        ep_rows: list[dict] = []
        final: dict = {"history": []}

        def hook(ctx, info, _rows=ep_rows, _goals=goals, _final=final) -> None:
            sim, agent = ctx.sim, ctx.agent
            # called after the decision's action was executed; the position the decision was taken at is
            # the previous call's ground truth (or the reset pose)
            origin = sim.odom_origin
            before = _final.get("after", sim.odom_origin)
            after = sim.ground_truth_pose()
            _final.update(agent=agent, info=info, origin=origin, after=after)
            if info.plan is not None:
                _final["history"].append((info.plan.n_seeds, len(info.plan.candidates)))
            gt = (before.x, before.y)
            g = info.goal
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
            parsed = getattr(agent.reasoner, "parsed", None)
            _rows.append(
                {
                    "step": info.step,
                    "mode": info.mode.value,
                    "conf": g.confidence,
                    "dist": g.distance,
                    # what StopRule.check saw, for an exact offline replay (benchmarks/stop_rule/tune_stop.py)
                    "goal_xy": None if g.xy is None else [float(g.xy[0]), float(g.xy[1])],
                    "goal_views": g.views,
                    "has_candidates": info.mode.value == "spin" or bool(plan is not None and plan.candidates),
                    "travelled": float(agent.travelled),
                    "clauses": max(1, len(getattr(parsed, "sub_instructions", ()) or ())),
                    "robot_goal_dist": float(np.min(np.hypot(*(_goals - np.array(gt)).T))),
                    "robot_xy": [float(gt[0]), float(gt[1])],
                    "grounded_goal_dist": gdist,
                    "stop": info.stop.reason.value,
                    **extra,
                }
            )

        cfg = RunConfig(
            episode_id=ep.episode_id,
            split=args.split,
            variant=args.variant,
            seed=episode_seed(args.split, ep.episode_id, args.variant, 0),
            max_steps=args.max_steps,
        )
        res = execute_run(cfg, ep, hooks=RunHooks(agent_config=agent_config, on_step=hook))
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
        if args.maps is not None and res.stop_reason == "no_frontier" and "info" in final:
            from robot_nav.robot.types import Pose2D

            origin = final["origin"]
            gt_xy = np.asarray(final.get("gt", (0.0, 0.0)))
            grid = metric_grid(ep.scene_id)
            fy, fx = np.nonzero(grid.free)
            free_world = grid.cell_to_world(np.stack([fx, fy], axis=-1))  # (N, 2)
            c, s_ = math.cos(origin.yaw), math.sin(origin.yaw)
            d = free_world - np.array([origin.x, origin.y])
            free_odom = np.stack([c * d[:, 0] + s_ * d[:, 1], -s_ * d[:, 0] + c * d[:, 1]], axis=-1)
            robot_xy = np.array(ep_rows[-1]["robot_xy"]) if ep_rows else gt_xy
            g = goals[int(np.argmin(np.hypot(*(goals - robot_xy).T)))]
            gp = Pose2D(float(g[0]), float(g[1]), 0.0).relative_to(origin)
            goal_odom = np.array([gp.x, gp.y])
            a = no_frontier_analysis(final["agent"], final["info"], goal_odom, free_odom, final["history"])
            a.update(episode=ep.episode_id, ne=m.ne if m else float("nan"))
            analyses.append(a)
            png = args.maps / f"{ep.episode_id}.png"
            render_map(png, final["agent"], final["info"], goal_odom, free_odom)
            print("   no_frontier:", json.dumps({k: v for k, v in a.items() if k != "episode"}))
        for r in ep_rows:
            r.update(episode=ep.episode_id, radius=radius, variant=args.variant, split=args.split)
        rows.extend(ep_rows)
        if args.out is not None:
            with args.out.open("a") as f:
                f.write("".join(json.dumps(r) + "\n" for r in ep_rows))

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
    if analyses:
        print(f"{len(analyses)} no_frontier stops:")
        keys = [k for k in analyses[0] if k not in ("episode", "goal_state", "ne")]
        for k in keys:
            vals = [a[k] for a in analyses]
            print(f"  {k:32s} episodes>0: {sum(bool(v) for v in vals):3d}  median {np.median(vals):.2f}")
        states = [a["goal_state"] for a in analyses]
        print("  goal state:", {s_: states.count(s_) for s_ in sorted(set(states))})
        if args.maps is not None:
            (args.maps / "no_frontier.jsonl").write_text("".join(json.dumps(a) + "\n" for a in analyses))
    return 0


if __name__ == "__main__":
    sys.exit(main())
