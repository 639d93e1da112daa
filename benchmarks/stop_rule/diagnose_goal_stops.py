"""Why the agent passes the goal without stopping (issue 4): trace the stop rule's inputs, replay configs.

Trace mode runs episodes closed loop through `robot_nav.harness.run.execute_run` (the code `robot-nav eval`
runs) with every stop but the step limit disabled, and records per decision exactly what the stop rule was
given (GoalSignal confidence / distance / xy / views, has_candidates, odometry path length) next to ground
truth that only this diagnostic sees: the robot's geodesic distance to the goal (as the metrics compute it),
the ground-truth distance of the grounded point to the goal, the reasoner's goal phrase, the latest
frame's goal confidence. Until the first decision at which a stop rule would stop, the trajectory does not
depend on the stop rule, so replaying any `StopConfig` on the trace gives exactly the episode that
config would have produced: its stop step, stop reason, success, SPL. That turns the trace into a
calibration table (SR, SPL, false stops, step-limit ends) for stop configs, on val_seen only.
Unlike `robot-nav eval` (and `benchmarks/stop_rule/tune_stop.py`, which replays `diagnose_stops.py --no-stop`
traces with the eval's metrics), this replay counts an episode that ends on the step limit as not
stopped, so never a success.

    cd benchmarks/stop_rule
    python diagnose_goal_stops.py trace --split val_seen --episodes 15 --out /tmp/h2/trace.jsonl
    python diagnose_goal_stops.py report /tmp/h2/trace.jsonl               # near-goal blockers
    python diagnose_goal_stops.py replay /tmp/h2/trace.jsonl               # stop-config grid
    python diagnose_goal_stops.py trace ... --shadow typed                 # also record another goal signal
    python diagnose_goal_stops.py replay TRACE --signal alt                # ... and replay the stop on it
    python diagnose_goal_stops.py rooms --scenes 8 --views 10              # one-frame room-goal grounding

`report` prints, for decisions where the robot is within `--near` metres (geodesic) of the goal, the goal
phrase, confidence, grounded distance, views, grounded-point error, and which default-config condition
blocked the stop (confidence, distance, views, travel gate; consistency/confirmation when all passed).
Held-out splits (val_unseen, test) are refused: stop parameters are tuned on val_seen only.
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

import numpy as np
import torch

from robot_nav.agent.stop import (
    GoalSignal,
    StopConfig,
    StopDecision,
    StopInputs,
    StopReason,
    first_stop,
)


class ShadowReasoner:
    """The agent's reasoner, unchanged, plus a second one fed the same inputs (its goal signal is kept in
    `box["sig"]`, never given to the agent)."""

    def __init__(self, reasoner, shadow, box: dict) -> None:
        self.inner, self.shadow, self.box = reasoner, shadow, box

    def goal_confidence(self, instruction, obs, map_state):
        sig = self.inner.goal_confidence(instruction, obs, map_state)
        self.box["sig"] = self.shadow.goal_confidence(instruction, obs, map_state)
        return sig

    def __getattr__(self, name):  # everything else is the agent's own reasoner
        return getattr(self.inner, name)


class TracedStopRule:
    """A stop rule whose `check` is `check` (which calls the wrapped rule's own check); the rest delegates."""

    def __init__(self, rule, check) -> None:
        self.inner, self.check = rule, check

    def __getattr__(self, name):
        return getattr(self.inner, name)


def trace(
    split: str, episodes: int, skip: int, variant: str, max_steps: int, out: Path, shadow: str | None
) -> int:
    """Run episodes with only the step-limit stop active; write one JSON line per episode.

    `shadow`: a PriorConfig.goal_signal computed next to the agent's own (a second reasoner on the same
    observations and maps, never fed to the agent) and recorded as "alt_*": replaying the stop rule on it
    gives the episodes that signal would have produced where the agent does not plan towards it (a room
    goal's signal has no xy; for an object goal the planner's goal target would differ)."""
    from robot_nav.harness.config import RunConfig
    from robot_nav.harness.evaluate import episode_seed, select_episodes
    from robot_nav.harness.run import RunHooks, execute_run
    from robot_nav.tasks.metrics import goal_distance_fn, metric_grid
    from robot_nav.tasks.splits import split_episodes

    torch.set_num_threads(1)  # as the eval's workers
    eps = select_episodes(split_episodes(split), episodes + skip, "r2r")[skip:]
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w") as fh:
        for ep in eps:
            dist_fn = goal_distance_fn(metric_grid(ep.scene_id), ep.goals_xy())
            goals = ep.goals_xy()
            rows: list[dict] = []
            meta: dict = {}

            def on_start(ctx, _rows=rows, _meta=meta, _goals=goals, _dist=dist_fn):
                robot, agent, n_steps = ctx.robot, ctx.agent, ctx.config.max_steps
                rule = agent.stop_rule
                real_check = rule.check
                reasoner = agent.reasoner
                alt = None
                if shadow is not None and reasoner is not None:
                    from robot_nav.language.prior import LanguageReasoner

                    alt = LanguageReasoner(
                        reasoner.scorer, dataclasses.replace(reasoner.config, goal_signal=shadow)
                    )
                    alt.reset(agent.instruction)
                    alt_box: dict = {}
                    agent.reasoner = ShadowReasoner(reasoner, alt, alt_box)
                    spec = alt.goal_spec
                    _meta.update(
                        alt_goal=None if spec is None else spec.phrase, alt_region=bool(spec and spec.region)
                    )
                parsed = getattr(agent.reasoner, "parsed", None)
                _meta.update(
                    goal_phrase=getattr(parsed, "goal_phrase", None),
                    clauses=len(getattr(parsed, "sub_instructions", ()) or ()) or 1,
                    landmarks=[lm.phrase for lm in getattr(parsed, "landmarks", ())],
                )

                def check(step, goal, has_candidates, value=None, travelled=None):
                    real_check(step, goal, has_candidates, value, travelled)  # keeps the rule's state honest
                    sim = robot.sim
                    gt = robot.gt_positions[-1]
                    gdist = math.inf
                    if goal.xy is not None:
                        p = sim.odom_origin.compose(type(sim.odom_origin)(goal.xy[0], goal.xy[1], 0.0))
                        gdist = float(np.min(np.hypot(*(_goals - np.array([p.x, p.y])).T)))
                    last = getattr(agent.reasoner, "last", None)
                    gr = last.grounding if last is not None else None
                    extra = {}
                    if alt is not None and "sig" in alt_box:
                        a = alt_box["sig"]
                        extra = {
                            "alt_conf": a.confidence,
                            "alt_dist": a.distance if math.isfinite(a.distance) else None,
                            "alt_xy": list(a.xy) if a.xy is not None else None,
                            "alt_views": a.views,
                        }
                    _rows.append(
                        {
                            **extra,
                            "step": step,
                            "conf": goal.confidence,
                            "dist": goal.distance if math.isfinite(goal.distance) else None,
                            "xy": list(goal.xy) if goal.xy is not None else None,
                            "views": goal.views,
                            "cand": bool(has_candidates),
                            "travelled": travelled,
                            "gt": [float(gt[0]), float(gt[1])],
                            "geo": float(_dist(np.array([gt]))[0]),
                            "grounded_err": gdist if math.isfinite(gdist) else None,
                            "frame_conf": None if gr is None else gr.frame_confidence,
                        }
                    )
                    if step + 1 >= n_steps:
                        return StopDecision(True, StopReason.STEP_LIMIT)
                    return StopDecision(False, StopReason.NONE)

                agent.stop_rule = TracedStopRule(rule, check)

            cfg = RunConfig(
                episode_id=ep.episode_id,
                split=split,
                variant=variant,
                seed=episode_seed(split, ep.episode_id, variant, 0),
                max_steps=max_steps,
            )
            res = execute_run(cfg, ep, hooks=RunHooks(on_start=on_start))
            rec = {
                "episode": ep.episode_id,
                "instruction": ep.instruction.instruction_text,
                "radius": ep.success_radius,
                "geodesic_start": float(dist_fn(np.array([ep.start_position[:2]]))[0]),
                **meta,
                "steps": res.steps,
                "rows": rows,
            }
            fh.write(json.dumps(rec) + "\n")
            fh.flush()
            near = [r for r in rows if r["geo"] < ep.success_radius]
            print(
                f"{ep.episode_id}: goal={meta.get('goal_phrase')!r} steps={res.steps} "
                f"decisions in radius={len(near)} "
                f"max conf there={max((r['conf'] for r in near), default=0):.2f}",
                flush=True,
            )
    return 0


def load(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _signal(r: dict, prefix: str = "") -> GoalSignal:
    d, xy = r[prefix + "dist"], r[prefix + "xy"]
    return GoalSignal(
        float(r[prefix + "conf"]),
        math.inf if d is None else float(d),
        tuple(xy) if xy else None,
        r[prefix + "views"],
    )


def replay(ep: dict, cfg: StopConfig, prefix: str = "") -> dict:
    """The episode `cfg` would have produced on this trace: stop step, reason, success, SPL, NE."""
    rows = ep["rows"]
    inputs = [StopInputs(_signal(r, prefix), r["cand"], travelled=r["travelled"]) for r in rows]
    stop_k, reason = first_stop(cfg, inputs, int(ep["clauses"]))
    if reason is StopReason.NONE:  # the trace ended without a stop: counted as the step limit here
        reason = StopReason.STEP_LIMIT
    pos = np.array([r["gt"] for r in rows[: stop_k + 1]])
    tl = float(np.sum(np.hypot(*np.diff(pos, axis=0).T))) if len(pos) > 1 else 0.0
    ne = rows[stop_k]["geo"]
    called = reason is not StopReason.STEP_LIMIT
    success = called and ne < ep["radius"]
    l_start = ep["geodesic_start"]
    spl = float(success) * l_start / max(l_start, tl, 1e-9)
    return {
        "reason": reason.value,
        "success": success,
        "spl": spl,
        "ne": ne,
        "step": stop_k,
        "false_stop": called and not success,
    }


def summarise(eps: list[dict], cfg: StopConfig, prefix: str = "") -> dict:
    res = [replay(e, cfg, prefix) for e in eps]
    n = len(res)
    return {
        "sr": sum(r["success"] for r in res) / n,
        "spl": sum(r["spl"] for r in res) / n,
        "false_stops": sum(r["false_stop"] for r in res),
        "false_goal_stops": sum(r["false_stop"] and r["reason"] == "goal_grounded" for r in res),
        "step_limit": sum(r["reason"] == "step_limit" for r in res),
        "goal_stops": sum(r["reason"] == "goal_grounded" for r in res),
        "per_episode": res,
    }


def blockers(r: dict, cfg: StopConfig, required_travel: float, prefix: str = "") -> list[str]:
    out = []
    if r[prefix + "conf"] < cfg.confidence_threshold:
        out.append("confidence")
    if r[prefix + "dist"] is None or r[prefix + "dist"] > cfg.stop_distance:
        out.append("distance")
    if r[prefix + "views"] is not None and r[prefix + "views"] < cfg.min_views:
        out.append("views")
    if r["travelled"] is not None and r["travelled"] < required_travel:
        out.append("travel")
    return out


def report(eps: list[dict], near: float, verbose: bool, prefix: str = "") -> int:
    cfg = StopConfig()
    total: Counter[str] = Counter()
    n_near = 0
    for ep in eps:
        req = cfg.travel_per_clause * (int(ep["clauses"]) - 1)
        rows = [r for r in ep["rows"] if r["geo"] <= near]
        inside = [r for r in ep["rows"] if r["geo"] < ep["radius"]]
        cnt: Counter[str] = Counter()
        for r in rows:
            b = blockers(r, cfg, req, prefix)
            for name in b or ["confirm/consistency"]:
                cnt[name] += 1
        n_near += len(rows)
        total.update(cnt)
        confs = [r[prefix + "conf"] for r in inside]
        far = [r[prefix + "conf"] for r in ep["rows"] if r["geo"] >= ep["radius"]]
        errs = [r["grounded_err"] for r in inside if r["grounded_err"] is not None]
        print(
            f"{ep['episode']}: goal={ep['goal_phrase']!r} clauses={ep['clauses']} in radius {len(inside)} "
            f"decisions, <= {near} m {len(rows)}; conf in radius max {max(confs, default=0):.2f} "
            f"median {np.median(confs) if confs else 0:.2f}, outside max {max(far, default=0):.2f}; "
            f"min geodesic {min(r['geo'] for r in ep['rows']):.2f} m; grounded->goal median "
            f"{np.median(errs) if errs else float('nan'):.2f} m; blockers {dict(cnt)}"
        )
        print(f"    ...{ep['instruction'][-90:]!r} alt goal {ep.get('alt_goal')!r}")
        if verbose:
            for r in rows[:: max(1, len(rows) // 12)]:
                print(
                    f"    t={r['step']:3d} geo={r['geo']:.2f} conf={r[prefix + 'conf']:.2f} "
                    f"d={r[prefix + 'dist']} views={r[prefix + 'views']} err={r['grounded_err']} "
                    f"frame={r['frame_conf']} trav={r['travelled']:.1f}/{req:.1f} "
                    f"block={blockers(r, cfg, req, prefix)}"
                )
    print(f"{n_near} decisions within {near} m; blocked by (a decision can have several): {dict(total)}")
    return 0


def replay_grid(eps: list[dict], prefix: str = "", per_episode: bool = False) -> int:
    base = StopConfig()
    rows = []
    grid = itertools.product(
        (0.4, 0.45, 0.5, 0.55, 0.6), (1.0, 1.5, 2.0), (1, 2), (2, 3), (base.travel_per_clause, 0.0)
    )
    for thr, dist, views, confirm, travel in grid:
        cfg = dataclasses.replace(
            base,
            confidence_threshold=thr,
            stop_distance=dist,
            min_views=views,
            confirm_steps=confirm,
            travel_per_clause=travel,
        )
        s = summarise(eps, cfg, prefix)
        rows.append((thr, dist, views, confirm, travel, s))
    print(
        f"{len(eps)} episodes; default = {base.confidence_threshold}, {base.stop_distance}, {base.min_views}"
    )
    print("thr  dist views confirm travel |  SR   SPL  false(goal) step_limit goal_stops")
    for thr, dist, views, confirm, travel, s in rows:
        print(
            f"{thr:.2f} {dist:.1f}  {views}     {confirm}      {travel:.2f}  | {s['sr']:.2f} {s['spl']:.2f}  "
            f"{s['false_stops']:2d}({s['false_goal_stops']:2d})      {s['step_limit']:2d}        "
            f"{s['goal_stops']:2d}"
        )
    if per_episode:
        for name, cfg in (("default", base),):
            s = summarise(eps, cfg, prefix)
            for e, r in zip(eps, s["per_episode"], strict=True):
                print(
                    f"  {name} {e['episode']}: {r['reason']} step {r['step']} ne {r['ne']:.2f} "
                    f"success {r['success']}"
                )
    return 0


def rooms(scenes: int, views: int, threshold: float, distance: float, seed: int) -> int:
    """One-frame room-goal grounding on train scenes (= val_seen's scenes): random navigable poses, the
    instruction names the room the robot is in ("true") or another room type of the model ("wrong");
    prints how often each goal signal passes confidence >= threshold and distance <= distance."""
    from robot_nav.language.grounding_check import scene_robot
    from robot_nav.language.prior import LanguageReasoner, PriorConfig
    from robot_nav.mapping.mapper import Mapper
    from robot_nav.robot.spec import load_robot_spec
    from robot_nav.robot.types import Pose2D
    from robot_nav.scenes.registry import list_scenes
    from robot_nav.tasks.instructions import room_at

    torch.set_num_threads(1)
    base = LanguageReasoner.from_weights()
    signals = {m: LanguageReasoner(base.scorer, PriorConfig(goal_signal=m)) for m in ("margin", "typed")}
    model_rooms = base.scorer.meta.room_classes
    rs = load_robot_spec()
    rng = np.random.default_rng(seed)
    infos = list_scenes("train")
    names = [i.name for i in infos[:: max(1, len(infos) // scenes)][:scenes]]
    hits = {(m, kind): [0, 0] for m in signals for kind in ("true", "wrong")}
    top: dict[tuple[str, str], list[float]] = {k: [] for k in hits}
    for name in names:
        with scene_robot(name, rs) as (spec, xy, robot):
            for _ in range(views):
                p = xy[rng.integers(len(xy))]
                room = room_at(spec, p)
                if room is None or room.type not in model_rooms:
                    continue
                obs = robot.reset(Pose2D(float(p[0]), float(p[1]), float(rng.uniform(-math.pi, math.pi))))
                state = Mapper().update(obs)
                wrong = str(rng.choice([r for r in model_rooms if r != room.type]))
                for kind, rtype in (("true", room.type), ("wrong", wrong)):
                    text = f"walk ahead and stop once you are in the {rtype.replace('_', ' ')}"
                    for m, r in signals.items():
                        r.reset(text)
                        sig = r.goal_confidence(text, obs, state)
                        h = hits[(m, kind)]
                        h[0] += int(sig.confidence >= threshold and sig.distance <= distance)
                        h[1] += 1
                        top[(m, kind)].append(r.last.grounding.frame_confidence)
    print(f"{len(names)} train scenes; grounded = confidence >= {threshold} and distance <= {distance} m")
    for (m, kind), (h, n) in hits.items():
        print(
            f"  {m:6s} {kind:5s} room: grounded {h}/{n}, frame top-3 goal value median "
            f"{np.median(top[(m, kind)]):.2f}"
        )
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("trace")
    t.add_argument("--split", default="val_seen")
    t.add_argument("--episodes", type=int, default=15)
    t.add_argument("--skip", type=int, default=0)
    t.add_argument("--variant", default="vlfm")
    t.add_argument("--max-steps", type=int, default=500)
    t.add_argument("--out", type=Path, required=True)
    r = sub.add_parser("report")
    r.add_argument("trace", type=Path, nargs="+")
    r.add_argument("--near", type=float, default=2.0)
    r.add_argument("--verbose", action="store_true")
    r.add_argument("--signal", choices=("agent", "alt"), default="agent", help="alt = the shadow signal")
    p = sub.add_parser("replay")
    p.add_argument("trace", type=Path, nargs="+")
    p.add_argument("--signal", choices=("agent", "alt"), default="agent", help="alt = the shadow signal")
    p.add_argument("--per-episode", action="store_true")
    t.add_argument("--shadow", default=None, help="PriorConfig.goal_signal to record next to the agent's")
    q = sub.add_parser("rooms")
    q.add_argument("--scenes", type=int, default=8)
    q.add_argument("--views", type=int, default=10)
    q.add_argument("--threshold", type=float, default=0.6)
    q.add_argument("--distance", type=float, default=1.0)
    q.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.cmd == "rooms":
        return rooms(args.scenes, args.views, args.threshold, args.distance, args.seed)
    if args.cmd == "trace":
        if args.split in ("val_unseen", "test"):
            print("refusing to trace/tune on held-out splits (val_unseen, test)", file=sys.stderr)
            return 2
        return trace(
            args.split, args.episodes, args.skip, args.variant, args.max_steps, args.out, args.shadow
        )
    eps = [e for path in args.trace for e in load(path)]
    if args.cmd == "report":
        return report(eps, args.near, args.verbose, "alt_" if args.signal == "alt" else "")
    return replay_grid(eps, "alt_" if args.signal == "alt" else "", args.per_episode)


if __name__ == "__main__":
    sys.exit(main())
