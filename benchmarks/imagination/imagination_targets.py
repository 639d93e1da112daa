"""Can the imagination term pick the better target? Decision-level oracle check of vistav2 (issue 6).

    python benchmarks/imagination/imagination_targets.py --split val_seen --episodes 6 --max-steps 200 \\
        --workers 2 --out benchmarks/results/imagination/targets/val_seen
    python benchmarks/imagination/imagination_targets.py --summary-only \\
        --out benchmarks/results/imagination/targets/val_seen

Closed-loop SR needs hundreds of episodes to show a small effect; this asks the sharper question at every
decision. vistav2 runs with `--imagination-selection per_target` (the best candidate of every target is
imagined; at the shipped l1 = 1 the term almost never changes the target, so the robot drives like vlfm)
through the ordinary eval machinery (`robot_nav.harness.probe.run_probe_eval`: same episodes and seeds as
`robot-nav eval`, results.jsonl with the usual records, resumable). The probe records, per imagined decision
and per target the term saw: the pre-score (S_base + V_prior, best candidate of the target), the imagination
term's raw value and gate of each of its imagined candidates, the planner's path length to the target, and
the ground-truth geodesic distance from the target to the goal (the target mapped from the agent's frame
into the world through the robot's true pose). Oracle cost of a target = path length + geodesic to goal.

Reported over decisions with >= 2 targets whose geodesic is defined: regret [m] (oracle cost of the chosen
target minus the best target's) and top-1 agreement with the oracle for choosing by
  - pre-score alone (what vlfm would choose among these targets),
  - the imagination term alone (best raw value among kept candidates),
  - the fused score pre + l1 * (raw - mean raw of the kept) for a sweep of l1 (gated candidates: pre only),
  - a uniformly random target (expected value),
  - the imagination term alone under other gates: the recorded sigma_A re-gated at theta in THETA_SWEEP
    (a decision-level replay of the gate sweep: same states, other gates; plus the fallback rate per theta),
with 95 % bootstrap CIs over episodes (decisions within an episode are not independent).
Writes OUT/decisions.jsonl (one line per episode) and OUT/targets.json.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from robot_nav.tasks.metrics import episode_bootstrap_ci

L1_SWEEP = (0.0, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0)
THETA_SWEEP = (0.2, 0.4, 0.6, 0.8, 1.0)  # gate percentiles replayed on the recorded sigma_A (decision level)
DECISIONS_FILE = "decisions.jsonl"


def _path_length(path: np.ndarray) -> float:
    p = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


def probe(sim: Any, info: Any, dist_fn: Any, map_range: float = math.inf) -> dict[str, Any] | None:
    """One imagined decision -> {step, chosen, targets: [{pre, path_m, d_goal_m, cands: [[pre, raw, keep]]}]}
    (None when the term did not run)."""
    from robot_nav.robot.types import Pose2D

    if "imagination" not in info.term_names:
        return None
    d = info.term_debug[info.term_names.index("imagination")]
    if d is None or d.step != info.step or hasattr(d, "source_step"):
        return None  # not imagined at this decision (a ReuseDebug: values reused, imagine_every > 1)
    if not len(d.candidates) or d.pre_scores is None:
        return None
    gt, est = sim.ground_truth_pose(), info.map_state.pose
    groups: dict[tuple[float, float], list[int]] = {}
    for k, c in enumerate(d.candidates):
        groups.setdefault(c.target, []).append(k)
    targets = []
    for t, ks in groups.items():
        best = max(ks, key=lambda k: d.pre_scores[k])
        w = gt.compose(Pose2D(float(t[0]), float(t[1]), 0.0).relative_to(est))
        dg = float(dist_fn(np.array([[w.x, w.y]]))[0])
        targets.append(
            {
                "pre": float(d.pre_scores[best]),
                "path_m": _path_length(d.candidates[best].path),
                "d_goal_m": dg if math.isfinite(dg) else None,
                "cands": [
                    [float(d.pre_scores[k]), float(d.raw[k]), bool(d.keep[k]), float(d.sigma[k])] for k in ks
                ],
            }
        )
    chosen = info.plan.best.target if info.plan is not None and info.plan.best is not None else None
    return {"step": int(info.step), "chosen": list(groups).index(chosen) if chosen in groups else None,
            "targets": targets, **novelty(d, info.map_state, map_range)}  # fmt: skip


def novelty(d: Any, map_state: Any, map_range: float = math.inf) -> dict[str, Any]:
    """How much of what the imagined frames saw the agent's map had not seen yet (vistav2 only): cells of
    the egocentric grid observed by any imagined frame of any candidate, and of those the ones not yet
    explored in the map (which already holds this decision's real frame); the same within `map_range` of
    the robot (the mapper's depth range: farther cells are unexplored only because the map ignores depth
    that far, while imagined frames are splatted up to `EgoGridConfig.max_range` from c_tau). {} without
    the term's maps."""
    from robot_nav.value.projection import ego_from_map

    if d.observed is None or map_state is None:
        return {}
    seen = np.asarray(d.observed, dtype=bool).any(axis=0)  # (G, G)
    explored = ego_from_map(map_state.explored.astype(np.float32), map_state, d.ego, d.grid) > 0.5
    ahead = [
        np.hypot(c.poses[i][0] - d.ego.x, c.poses[i][1] - d.ego.y) for c in d.candidates for i in d.pose_index
    ]
    far = float(max(ahead, default=0.0))  # [m] the farthest imagined camera pose c_tau from the robot
    near = np.linalg.norm(d.grid.cell_centres(), axis=-1) <= map_range  # (G, G) ego cells within range
    return {"imagined_cells": int(seen.sum()), "novel_cells": int((seen & ~explored).sum()),
            "imagined_cells_in_range": int((seen & near).sum()),
            "novel_cells_in_range": int((seen & near & ~explored).sum()), "camera_ahead_m": far}  # fmt: skip


def make_probe(job: Any) -> Any:
    """One episode's decision probe (`robot_nav.harness.probe`): `probe` at every decision."""
    from robot_nav.harness.probe import Probe, ProbeStep

    del job  # the same probe for every episode

    def on_decision(step: ProbeStep) -> dict[str, Any] | None:
        ctx = step.context
        return probe(ctx.sim, step.info, step.goal_distance, ctx.agent.mapper.config.max_range)

    return Probe(on_decision)


# ------------------------------------------------------------------------------------------ analysis
def decision_choices(row: dict[str, Any], l1s: tuple[float, ...]) -> dict[str, Any] | None:
    """Per rule: (regret [m], agrees with the oracle) at one decision; None with < 2 usable targets."""
    ts = [t for t in row["targets"] if t["d_goal_m"] is not None]
    if len(ts) < 2:
        return None
    cost = np.array([t["path_m"] + t["d_goal_m"] for t in ts])
    best = float(cost.min())

    def res(i: int) -> tuple[float, bool]:
        return float(cost[i] - best), bool(cost[i] <= best + 1e-9)

    out: dict[str, Any] = {"pre": res(int(np.argmax([t["pre"] for t in ts])))}
    kept = [(i, c) for i, t in enumerate(ts) for c in t["cands"] if c[2]]
    if len({i for i, _ in kept}) >= 2:
        raw_best: dict[int, float] = {}
        for i, c in kept:
            raw_best[i] = max(c[1], raw_best.get(i, -math.inf))
        out["imagination"] = res(max(raw_best, key=raw_best.get))
    mean_raw = float(np.mean([c[1] for _, c in kept])) if kept else 0.0
    for l1 in l1s:
        fused = [max(c[0] + (l1 * (c[1] - mean_raw) if c[2] else 0.0) for c in t["cands"]) for t in ts]
        out[f"fused_l1={l1:g}"] = res(int(np.argmax(fused)))
    out["random"] = (float((cost - best).mean()), float(1.0 / len(ts)))
    out.update(theta_choices(row["targets"], ts, res))
    return out


def theta_choices(targets: list[dict[str, Any]], ts: list[dict[str, Any]], res: Any) -> dict[str, Any]:
    """The imagination term alone under other gates: the recorded sigma_A of every imagined candidate of
    this decision (`targets`: all of the row's, as the term gated them) re-gated at each theta of
    THETA_SWEEP (`value.fusion.gate`), the best raw value among the kept candidates of the usable targets
    `ts` picks the target. Rules `imagination_theta=X` where >= 2 usable targets keep a candidate; runs
    recorded before sigma_A was (3-field candidates) give none."""
    from robot_nav.value.fusion import gate

    flat = [(t, c) for t in targets for c in t["cands"]]
    if not flat or any(len(c) < 4 for _, c in flat):
        return {}
    index = {id(t): i for i, t in enumerate(ts)}
    out = {}
    for theta in THETA_SWEEP:
        keep, _ = gate(np.array([c[3] for _, c in flat]), theta)
        best: dict[int, float] = {}
        for (t, c), k in zip(flat, keep, strict=True):
            if k and id(t) in index:
                i = index[id(t)]
                best[i] = max(c[1], best.get(i, -math.inf))
        if len(best) >= 2:
            out[f"imagination_theta={theta:g}"] = res(max(best, key=best.get))
    return out


def summarise(episodes: list[dict[str, Any]], l1s: tuple[float, ...] = L1_SWEEP, seed: int = 0) -> dict:
    """Mean regret and agreement per rule, and the paired regret difference rule - pre on the same decisions,
    each with a bootstrap CI over episodes (resampling episodes)."""
    per_ep: list[list[dict[str, tuple[float, bool]]]] = []
    n_dec = n_used = 0
    for ep in episodes:
        rows = []
        for row in ep["decisions"]:
            n_dec += 1
            ch = decision_choices(row, l1s)
            if ch is not None:
                rows.append(ch)
        n_used += len(rows)
        if rows:
            per_ep.append(rows)

    def order(rule: str) -> tuple[int, float]:
        if rule.startswith("fused_l1="):
            return 2, float(rule.split("=")[1])
        if rule.startswith("imagination_theta="):
            return 4, float(rule.split("=")[1])
        return {"random": 0, "pre": 1, "imagination": 3}.get(rule, 5), 0.0

    rules = sorted({r for rows in per_ep for ch in rows for r in ch}, key=order)
    rng = np.random.default_rng(seed)
    out: dict[str, Any] = {"episodes": len(per_ep), "decisions": n_dec, "decisions_with_2_targets": n_used}
    table = {}
    for rule in rules:
        eps = [np.array([ch[rule] for ch in rows if rule in ch], dtype=np.float64) for rows in per_ep]
        eps = [e for e in eps if len(e)]
        diffs = [
            np.array([[ch[rule][0] - ch["pre"][0]] for ch in rows if rule in ch], dtype=np.float64)
            for rows in per_ep
        ]
        diffs = [d for d in diffs if len(d)]
        allv = np.concatenate(eps)
        lo, hi = episode_bootstrap_ci(eps, rng)
        dlo, dhi = episode_bootstrap_ci(diffs, rng)
        table[rule] = {
            "n": len(allv),
            "regret_m": float(allv[:, 0].mean()),
            "regret_ci": [float(lo[0]), float(hi[0])],
            "agree": float(allv[:, 1].mean()),
            "agree_ci": [float(lo[1]), float(hi[1])],
            "regret_minus_pre_m": float(np.concatenate(diffs).mean()),
            "regret_minus_pre_ci": [float(dlo[0]), float(dhi[0])],
        }
    out["rules"] = table
    out["novelty"] = summarise_novelty(episodes, rng)
    out["fallback_by_theta"] = replay_fallback(episodes)
    return out


def replay_fallback(episodes: list[dict[str, Any]]) -> dict[str, float] | None:
    """Share of imagined candidates the gate drops at each theta of THETA_SWEEP (recorded sigma_A)."""
    from robot_nav.value.fusion import gate

    sigmas = [
        np.array([c[3] for t in row["targets"] for c in t["cands"]])
        for ep in episodes
        for row in ep["decisions"]
        if all(len(c) >= 4 for t in row["targets"] for c in t["cands"])
    ]
    sigmas = [x for x in sigmas if x.size]
    if not sigmas:
        return None
    n = sum(x.size for x in sigmas)
    return {f"{th:g}": float(sum((~gate(x, th)[0]).sum() for x in sigmas) / n) for th in THETA_SWEEP}


def summarise_novelty(episodes: list[dict[str, Any]], rng: np.random.Generator) -> dict[str, Any] | None:
    """Per decision: share of the imagined cells the map had not explored, and how far ahead the farthest
    imagined camera was; means with 95 % bootstrap CIs over episodes. None for runs recorded without it."""
    eps = [
        np.array([[r["novel_cells"] / r["imagined_cells"], r["camera_ahead_m"],
                   r["novel_cells_in_range"] / max(r["imagined_cells_in_range"], 1)]
                  for r in ep["decisions"] if r.get("imagined_cells") and "novel_cells_in_range" in r],
                 dtype=np.float64).reshape(-1, 3)
        for ep in episodes
    ]  # fmt: skip
    eps = [e for e in eps if len(e)]
    if not eps:
        return None
    allv = np.concatenate(eps)
    lo, hi = episode_bootstrap_ci(eps, rng)
    return {
        "decisions": len(allv),
        "novel_fraction": float(allv[:, 0].mean()),
        "novel_fraction_ci": [float(lo[0]), float(hi[0])],
        "decisions_with_no_novel_cell": float((allv[:, 0] == 0).mean()),
        "novel_fraction_in_map_range": float(allv[:, 2].mean()),
        "novel_fraction_in_map_range_ci": [float(lo[2]), float(hi[2])],
        "camera_ahead_m": float(allv[:, 1].mean()),
        "camera_ahead_ci": [float(lo[1]), float(hi[1])],
    }


def markdown(summary: dict[str, Any]) -> str:
    lines = [
        f"{summary['episodes']} episodes, {summary['decisions']} imagined decisions, "
        f"{summary['decisions_with_2_targets']} with >= 2 targets of known geodesic",
        "",
        "| choose the target by | decisions | regret [m] (95 % CI) | regret - pre, paired [m] | "
        "agrees with the oracle (95 % CI) |",
        "|---|---|---|---|---|",
    ]
    for rule, r in summary["rules"].items():
        d, dci = r["regret_minus_pre_m"], r["regret_minus_pre_ci"]
        lines.append(
            f"| {rule} | {r['n']} | {r['regret_m']:.2f} [{r['regret_ci'][0]:.2f}, {r['regret_ci'][1]:.2f}] | "
            f"{d:+.2f} [{dci[0]:+.2f}, {dci[1]:+.2f}] | "
            f"{r['agree']:.2f} [{r['agree_ci'][0]:.2f}, {r['agree_ci'][1]:.2f}] |"
        )
    fb = summary.get("fallback_by_theta")
    if fb:
        lines += ["", "Gate replayed on the recorded sigma_A, fallback rate: "
                  + ", ".join(f"theta {k}: {v:.2f}" for k, v in fb.items())]  # fmt: skip
    nov = summary.get("novelty")
    if nov:
        ci, ca, cr = nov["novel_fraction_ci"], nov["camera_ahead_ci"], nov["novel_fraction_in_map_range_ci"]
        lines += [
            "",
            f"What the imagined frames saw that the map had not ({nov['decisions']} decisions): "
            f"{nov['novel_fraction']:.3f} [{ci[0]:.3f}, {ci[1]:.3f}] of the imagined cells were unexplored "
            f"(not one new cell at {nov['decisions_with_no_novel_cell']:.0%} of decisions), "
            f"{nov['novel_fraction_in_map_range']:.3f} [{cr[0]:.3f}, {cr[1]:.3f}] within the mapper's depth "
            "range; the farthest "
            f"imagined camera {nov['camera_ahead_m']:.2f} m ahead [{ca[0]:.2f}, {ca[1]:.2f}].",
        ]
    return "\n".join(lines)


def read_decisions(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    out: dict[str, dict[str, Any]] = {}
    for line in path.read_text().splitlines():
        try:
            ep = json.loads(line)
        except json.JSONDecodeError:
            continue  # a torn last line of an interrupted run
        out[ep["episode_id"]] = ep  # a rerun episode: its last run
    return list(out.values())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--split", default="val_seen")
    ap.add_argument("--episodes", type=int, default=6)
    ap.add_argument("--task", choices=("r2r", "objectnav"), default=None)
    ap.add_argument("--max-steps", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--summary-only", action="store_true")
    ap.add_argument(
        "--selection",
        choices=("top", "per_target"),
        default="per_target",
        help="which candidates are imagined; with the shipped 'top' most decisions see one target only",
    )
    args = ap.parse_args(argv)
    out = args.out
    dec_path = out / DECISIONS_FILE
    if not args.summary_only:
        from robot_nav.harness.config import ImaginationOptions
        from robot_nav.harness.evaluate import EvalConfig
        from robot_nav.harness.probe import run_probe_eval

        config = EvalConfig(
            split=args.split,
            variants=("vistav2",),
            episodes=args.episodes,
            out_dir=out,
            workers=args.workers,
            seed=args.seed,
            max_steps=args.max_steps,
            task=args.task,
            imagination_options=ImaginationOptions(selection=args.selection),
            progress=False,
        )
        run_probe_eval(config, make_probe, dec_path)  # pairs without a record (their decisions are replaced)
    summary = summarise(read_decisions(dec_path))
    command = " ".join(["python", "benchmarks/imagination/imagination_targets.py", *(argv or sys.argv[1:])])
    old_path = out / "targets.json"
    if args.summary_only and old_path.is_file():  # keep the command that ran the episodes
        summary["command"] = json.loads(old_path.read_text()).get("command", command)
    else:
        summary["command"] = command
    out.mkdir(parents=True, exist_ok=True)
    (out / "targets.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(markdown(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
