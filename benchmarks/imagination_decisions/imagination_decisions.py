"""Can imagination change target decisions for the better? A decision-level benchmark.

    S=benchmarks/imagination_decisions/imagination_decisions.py R=benchmarks/results/imagination_decisions
    python $S --split val_seen --episodes 10 --max-steps 150 --workers 2 --out $R/val_seen
    python $S --out $R/val_seen --summary-only
    python $S --out $R/val_unseen --summary-only --tuned $R/val_seen/decisions.json

The agent drives closed loop with the planner's own choice (vistav2 with l1 = 0, so every decision is
vlfm's) through the ordinary eval machinery (`robot_nav.harness.probe.run_probe_eval`, the eval's episodes
and seeds, resumable). At every decision the imagination term acts where the target is chosen
(`layer = "first"`: the best candidate of each of the K = 8 best targets, extended along its path to the
final layer's 8 actions) twice, on the same state: with the world model's frames (the term the agent
carries) and with the true frames at the same imagined camera poses (a second term with
`frames = "oracle"`, added by the probe's `extra_terms` and given a `SimFrameSource`). Neither changes the
decision (l1 = 0): this is a probe, so every rule is judged on the same states.

Per decision and imagined target the probe records: the pre-score (S_base + V_prior of the target's
best first-layer candidate), the planner's path length to the target, the true geodesic from the target to
the goal (mapped from the agent's frame to the world through the robot's true pose), sigma_A, and the
imagination's raw value of the target under several readings of the same V_img maps:
`route_g{G}` (the observed cells along the route, weight G ** metres; `value.fusion.route_scores`), `view`
(all observed cells), `poses` (the term before issue 20: sum over x_tau + the l_path part), and one cue
alone as the value (`A_route_g1` / `A_view`: the language alignment; `F_route_g1`: the floor-ness). The chosen
(final) target, the target gap and the stop-cue concentrations (model / oracle / V_prior alone, with the
robot's true geodesic to the goal) are recorded too.

Oracle cost of a target = path length + geodesic to the goal; a rule's regret = its target's cost minus the
best target's. Rules over decisions with >= 2 imagined targets of known geodesic:
  - `random` (expected), `planner` (the target the agent pursued = vlfm's choice), `pre` (argmax pre-score
    of the first layer: the planner's ranking where the term acts),
  - `{model,oracle}:{reading}:alone` (argmax raw among kept targets; the model's gate replayed at theta),
  - `{model,oracle}:{reading}:{none,gap,gapn}:l1={L}[:theta={T}]` (argmax pre + the term the agent would
    add: `value.fusion.apply_gate` / `scale_to_gap`, exactly what `ImaginationTerm.score` computes; `gapn` is
    `gap` with `FusionConfig.spread_floor` ~0, i.e. only the ranking of the raw values counts).
`--summary-only` tunes reading, scale, l1 and theta per frame source on the split it summarises (run it on
val_seen), writes them to OUT/decisions.json; `--tuned FILE` evaluates those tuned rules on another split
(val_unseen) instead of tuning there. 95 % CIs resample whole episodes (decisions within an episode are
not independent). Writes OUT/probes.jsonl (one line per episode; committed gzipped as probes.jsonl.gz,
which --summary-only reads when probes.jsonl is absent) and OUT/decisions.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from robot_nav.tasks.metrics import episode_bootstrap_ci

PROBES_FILE = "probes.jsonl"
SUMMARY_FILE = "decisions.json"
ROUTE_GAMMAS = (0.6, 0.8, 0.9, 1.0)  # [1/m] route_gamma values recorded per decision
CUE_READINGS = ("A_route_g1", "A_view", "F_route_g1")  # one cue alone as the value (A alignment, F floor)
READINGS = (*(f"route_g{g:g}" for g in ROUTE_GAMMAS), "view", "poses", *CUE_READINGS)
L1 = {
    "none": (0.5, 1.0, 2.0, 5.0, 10.0, 20.0),
    "gap": (0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 4.0),
    "gapn": (0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 4.0),  # "gap" without the spread floor: scale-free (cues ~1e-6)
}
GAPN_FLOOR = 1e-12  # FusionConfig.spread_floor of the "gapn" rules
THETAS = (0.4, 0.6, 0.8, 1.0)  # model gate percentiles replayed on the recorded sigma_A
# the driving term: the final-layer preset's short-stride model, neutral (l1 0), acting on the first layer
PROBE_OPTIONS = {"preset": "near", "l1": 0.0, "layer": "first", "reading": "route"}


def _path_length(path: np.ndarray) -> float:
    p = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


# ------------------------------------------------------------------------------------------- probing
def readings(d: Any, term: Any) -> dict[str, list[float | None]]:
    """Raw value per imagined candidate of debug `d` under each of READINGS (None: too few cells)."""
    from robot_nav.robot.kinematics import relative_poses
    from robot_nav.value.fusion import fusion_scores, path_points, path_scores, route_scores

    fu, grid = term.config.fusion, d.grid
    v, obs = np.asarray(d.v_img, dtype=np.float64), np.asarray(d.observed, dtype=bool)
    routes = list(d.routes_ego) if d.reading == "route" else [term.route_ego(c, d.ego) for c in d.candidates]
    out: dict[str, list[float | None]] = {}
    for g in ROUTE_GAMMAS:
        raw, _, _ = route_scores(v, obs, routes, grid, fu.corridor, g, fu.min_cells)
        out[f"route_g{g:g}"] = [float(x) if math.isfinite(x) else None for x in raw]
    view = []
    for k in range(len(d.candidates)):
        n = int(obs[k].sum())
        view.append(float(v[k][obs[k]].mean()) if n >= fu.min_cells else None)
    out["view"] = view
    T = min(len(c.poses) for c in d.candidates)
    poses_ego = relative_poses(np.stack([c.poses[:T] for c in d.candidates]), d.ego)
    raw = fusion_scores(v, obs, poses_ego, grid, fu.gamma)
    paths = []
    for c in d.candidates:
        pts = path_points(c.path, c.poses[-1, :2], fu.path_lookahead, grid.resolution)
        paths.append(relative_poses(np.column_stack([pts, np.zeros(len(pts))]), d.ego)[:, :2])
    raw = raw + fu.l_path * fu.gamma**T * path_scores(v, obs, paths, grid)
    out["poses"] = [float(x) for x in raw]
    return out


def cue_readings(d: Any, term: Any, obs: Any) -> dict[str, list[float | None]]:
    """One I2V cue alone as the value map, read like the head's: the language alignment A (the cue that
    could carry the instruction) and the floor-ness F (what the fitted head mostly is), each per pixel of
    the term's imagined frames (sample 0; the oracle's only frame), splatted at c_tau, LSE over tau, read
    over the route region (gamma 1) and, for A, over every observed cell. Diagnoses the value design on
    the same decisions: if A read on true frames does not rank targets, no head built on it will."""
    import torch

    from robot_nav.robot.kinematics import relative_poses
    from robot_nav.value.fusion import lse_aggregate, route_scores
    from robot_nav.value.head import dense_cues
    from robot_nav.value.projection import scale_intrinsics, splat

    cfg, fu, grid = term.config, term.config.fusion, d.grid
    K, Hd, R = d.rgb.shape[0], d.rgb.shape[1], d.rgb.shape[2]
    frames = torch.from_numpy(np.ascontiguousarray(d.rgb)).float().div(255.0).permute(0, 1, 4, 2, 3)
    align = np.asarray(term.scorer.align(frames.reshape(K * Hd, 3, R, R), term.instruction).s, np.float32)
    depth = np.asarray(d.depth, dtype=np.float32).reshape(K * Hd, R, R)
    k_int = scale_intrinsics(obs.intrinsics, R, R)
    cues, valid = dense_cues(
        align.reshape(K * Hd, R, R), depth, k_int, obs.T_base_camera, None, None, cfg.cues
    )
    c_tau = np.array([c.poses[i] for c in d.candidates for i in d.pose_index])
    c_ego = relative_poses(c_tau, d.ego)
    taus = np.asarray(d.decoded_steps)
    routes = list(d.routes_ego) if d.reading == "route" else [term.route_ego(c, d.ego) for c in d.candidates]
    out: dict[str, list[float | None]] = {}
    G = grid.cells
    for name, ch in (("A", 0), ("F", 1)):
        proj, seen = splat(cues[:, ch], depth, c_ego, k_int, obs.T_base_camera, grid, valid)
        v, o = lse_aggregate(
            proj.reshape(K, Hd, G, G), seen.reshape(K, Hd, G, G), taus, fu.beta, fu.gamma_img
        )
        raw, _, _ = route_scores(v, o, routes, grid, fu.corridor, 1.0, fu.min_cells)
        out[f"{name}_route_g1"] = [float(x) if math.isfinite(x) else None for x in raw]
        if name == "A":
            out["A_view"] = [
                float(v[k][o[k]].mean()) if o[k].sum() >= fu.min_cells else None for k in range(K)
            ]
    return out


def concentrations(d: Any, radius: float) -> dict[str, float]:
    """Stop cue: share of the value mass within `radius` of the robot, from the term's fused V_img and
    from V_prior alone on the same observed cells (the paper's cue and its no-imagination control)."""
    from robot_nav.value.fusion import value_concentration

    if d.v_img_fused is None or d.observed is None:
        return {}
    seen = (np.asarray(d.observed, bool) & np.asarray(d.keep, bool)[:, None, None]).any(axis=0)
    out = {"imagined": value_concentration(d.v_img_fused, seen, d.grid, radius)}
    if d.v_prior_ego is not None:
        out["prior_same_cells"] = value_concentration(d.v_prior_ego, seen, d.grid, radius)
        out["prior_window"] = value_concentration(d.v_prior_ego, np.ones_like(seen), d.grid, radius)
    return out


def probe(sim: Any, info: Any, dist_fn: Any, terms: dict[str, Any], obs: Any = None) -> dict[str, Any] | None:
    """One decision -> {step, chosen, gap, targets: [{pre, path_m, d_goal_m, model: {...}, oracle: {...}}]}
    (None when the terms did not act at this decision)."""
    from robot_nav.robot.types import Pose2D

    debug = {}
    for name, term in terms.items():
        d = term.last_debug
        if d is None or d.step != info.step or not len(d.candidates) or d.v_img is None:
            return None
        debug[name] = d
    dm = debug["model"]
    gt, est = sim.ground_truth_pose(), info.map_state.pose
    targets = []
    reads = {name: readings(d, terms[name]) for name, d in debug.items()}
    if obs is not None:  # the cues alone (the camera's intrinsics and pose come with the observation)
        for name, d in debug.items():
            reads[name].update(cue_readings(d, terms[name], obs))
    index = {name: {c.target: k for k, c in enumerate(d.candidates)} for name, d in debug.items()}
    for k, c in enumerate(dm.candidates):
        w = gt.compose(Pose2D(float(c.target[0]), float(c.target[1]), 0.0).relative_to(est))
        dg = float(dist_fn(np.array([[w.x, w.y]]))[0])
        row: dict[str, Any] = {
            "pre": float(dm.pre_scores[k]),
            "path_m": _path_length(c.path),
            "d_goal_m": dg if math.isfinite(dg) else None,
        }
        for name, d in debug.items():
            j = index[name].get(c.target)
            if j is None:
                row[name] = None
                continue
            cells = int(d.region_cells[j]) if d.region_cells is not None else None
            far = d.candidates[j].poses[d.pose_index[-1]]  # the last decoded camera pose
            row[name] = {"sigma": float(d.sigma[j]), "cells": cells,
                         "far_m": float(math.hypot(far[0] - d.ego.x, far[1] - d.ego.y)),
                         **{r: vals[j] for r, vals in reads[name].items()}}  # fmt: skip
        targets.append(row)
    chosen = info.plan.best.target if info.plan is not None and info.plan.best is not None else None
    pos = sim.ground_truth_pose()
    d_robot = float(dist_fn(np.array([[pos.x, pos.y]]))[0])
    radius = terms["model"].config.fusion.concentration_radius
    return {
        "step": int(info.step),
        "chosen": [k for k, c in enumerate(dm.candidates) if c.target == chosen][:1] or [None],
        "gap": float(dm.target_gap) if math.isfinite(dm.target_gap) else None,
        "final_targets": int(dm.final_targets),
        "d_goal_robot_m": d_robot if math.isfinite(d_robot) else None,
        "conc": {name: concentrations(d, radius) for name, d in debug.items()},
        "rollout_s": {name: float(d.rollout_s) for name, d in debug.items()},
        "total_s": float(info.timings.total_s),
        "targets": targets,
    }


# probe frame sources: the shipped world model, true frames, the world model of --long-weights
FRAME_KINDS = ("model", "oracle", "long")


def source_spec(name: str) -> tuple[str, float]:
    """A probe source's (frames, reach [m]): "model" / "oracle" (as far as the final layer reaches) or
    "model_r{M}" / "oracle_r{M}" (imagined M metres along each target's route, every model step decoded);
    "long_r{M}": as model_r{M} with the world model of `--long-weights` (a long-stride one needs a reach)."""
    frames, _, reach = name.partition("_r")
    if frames not in FRAME_KINDS or (reach and not reach.replace(".", "", 1).isdigit()):
        raise SystemExit(
            f"unknown probe source {name!r}: model, oracle, model_r<metres>, oracle_r<metres>, long_r<metres>"
        )
    return frames, float(reach or 0.0)


@functools.lru_cache(maxsize=2)
def _long_world_model(path: str, dtype: Any, attention: str) -> Any:
    """The world model of `--long-weights`, loaded once per worker process (not once per episode)."""
    from robot_nav.imagination.checkpoint import load_world_model

    return load_world_model(path, dtype=dtype, attention=attention)


def extra_term(model_term: Any, agent: Any, name: str, long_weights: str = "") -> Any:
    """A further imagination term with the same scorer, head and config, on the frames and at the reach of
    probe source `name` (`source_spec`); the same world model, or for "long" the one in `long_weights`."""
    from robot_nav.agent.imagination_term import ImaginationTerm

    frames, reach = source_spec(name)
    cfg = dataclasses.replace(model_term.config, frames="model" if frames == "long" else frames, reach=reach)
    if reach > 0:  # every model step decoded: frames spread along the whole reach
        cfg = dataclasses.replace(cfg, decode_every=1)
    wm = model_term.wm
    if frames == "long":
        cfg = dataclasses.replace(cfg, weights=long_weights)
        wm = _long_world_model(long_weights, model_term.wm.dtype, cfg.attention)
    term = ImaginationTerm(
        cfg, wm, model_term.scorer, model_term.text_encoder, prior=agent.config.prior, head=model_term.head
    )
    term.name = f"imagination_{name}"
    return term


def is_model(src: str) -> bool:
    """Whether probe source `src` has world-model frames (a sigma_A gate to replay)."""
    return source_spec(src)[0] in ("model", "long")


def episode_sources(episodes: list[dict[str, Any]]) -> tuple[str, ...]:
    """The probe sources recorded in `episodes` ("model" first), from the stop-cue entries."""
    found: dict[str, None] = {}
    for ep in episodes:
        for row in ep["decisions"]:
            found.update(dict.fromkeys(row.get("conc", {})))
    return tuple(sorted(found, key=lambda s: (s != "model", s)))


def make_probe(job: Any, sources: tuple[str, ...] = ("model", "oracle"), long_weights: str = "") -> Any:
    """One episode's decision probe (`robot_nav.harness.probe`): the agent's imagination term and one more
    term per further source in `sources` (probes only: l1 = 0 adds nothing to the scores), `probe` at every
    decision."""
    from robot_nav.harness.frames import SimFrameSource
    from robot_nav.harness.probe import Probe, ProbeStep

    del job  # the same probe for every episode
    terms: dict[str, Any] = {}

    def extra_terms(ctx: Any) -> list[Any]:
        model = next(t for t in ctx.agent.terms if t.name == "imagination")
        terms["model"] = model
        for name in sources:
            if name == "model":
                continue
            term = extra_term(model, ctx.agent, name, long_weights)
            if source_spec(name)[0] == "oracle":
                term.set_frame_source(SimFrameSource(ctx.sim))
            term.reset(ctx.agent.instruction)
            terms[name] = term
        return [t for name, t in terms.items() if name != "model"]

    def on_decision(step: ProbeStep) -> dict[str, Any] | None:
        ctx = step.context
        return probe(ctx.sim, step.info, step.goal_distance, terms, ctx.robot.last_obs)

    return Probe(on_decision, extra_terms=extra_terms)


# ------------------------------------------------------------------------------------------ analysis
def _raw(t: dict[str, Any], src: str, reading: str) -> float | None:
    s = t.get(src)
    return None if s is None else s.get(reading)


def _term(ts: list[dict[str, Any]], src: str, reading: str, scale: str, l1: float, theta: float,
          gap: float | None) -> np.ndarray:  # fmt: skip
    """The term the agent would add to each target (`ImaginationTerm.score`, layer "first")."""
    from robot_nav.value.fusion import FusionConfig, apply_gate, gate, scale_to_gap

    raw = np.array([np.nan if _raw(t, src, reading) is None else _raw(t, src, reading) for t in ts])
    sig = np.array([t[src]["sigma"] for t in ts])
    keep = gate(sig, theta)[0] if is_model(src) else np.ones(len(ts), dtype=bool)
    keep = keep & np.isfinite(raw)
    raw0 = np.where(np.isfinite(raw), raw, 0.0)
    if scale in ("gap", "gapn"):
        g = gap if gap is not None else math.nan
        floor = FusionConfig().spread_floor if scale == "gap" else GAPN_FLOOR
        return scale_to_gap(raw0, keep, l1, True, g, floor)
    return apply_gate(raw0, keep, l1, True)


def rule_names(sources: tuple[str, ...] = ("model", "oracle")) -> list[str]:
    names = ["random", "planner", "pre"]
    for src in sources:
        gated = is_model(src)
        for r in READINGS:
            thetas = THETAS if gated else (1.0,)
            names += [f"{src}:{r}:alone" + (f":theta={th:g}" if gated else "") for th in thetas]
            for scale, l1s in L1.items():
                for l1 in l1s:
                    for th in thetas:
                        names.append(f"{src}:{r}:{scale}:l1={l1:g}" + (f":theta={th:g}" if gated else ""))
    return names


def parse_rule(rule: str) -> dict[str, Any]:
    parts = rule.split(":")
    out: dict[str, Any] = {"src": parts[0], "reading": parts[1], "theta": 1.0}
    if parts[2] == "alone":
        out["alone"] = True
        rest = parts[3:]
    else:
        out["alone"], out["scale"], out["l1"] = False, parts[2], float(parts[3].split("=")[1])
        rest = parts[4:]
    for p in rest:
        if p.startswith("theta="):
            out["theta"] = float(p.split("=")[1])
    return out


def decision_choices(row: dict[str, Any], rules: list[str]) -> dict[str, tuple[float, float]] | None:
    """Per rule: (regret [m], agrees with the oracle) at one decision; None with < 2 usable targets.

    Terms are computed over all imagined targets of the decision (gate and centring as the term does); the
    choice is made among the usable ones (known geodesic)."""
    from robot_nav.value.fusion import gate

    sources = tuple(row.get("conc", {})) or ("model", "oracle")
    alltargets = [t for t in row["targets"] if all(t.get(s) for s in sources)]
    use = [i for i, t in enumerate(alltargets) if t["d_goal_m"] is not None]
    if len(use) < 2:
        return None
    cost = np.array([alltargets[i]["path_m"] + alltargets[i]["d_goal_m"] for i in use])
    best = float(cost.min())
    pre = np.array([t["pre"] for t in alltargets])

    def res(i: int) -> tuple[float, float]:  # i: index into alltargets (a usable one)
        c = cost[use.index(i)]
        return float(c - best), float(c <= best + 1e-9)

    def pick(score: np.ndarray) -> int:
        return use[int(np.argmax(score[use]))]

    out: dict[str, tuple[float, float]] = {"random": (float((cost - best).mean()), 1.0 / len(use))}
    out["pre"] = res(pick(pre))
    ch = row["chosen"][0]
    if ch is not None and row["targets"][ch] in alltargets:
        i = next(j for j, t in enumerate(alltargets) if t is row["targets"][ch])
        if i in use:
            out["planner"] = res(i)
    for rule in rules:
        if rule in ("random", "planner", "pre"):
            continue
        p = parse_rule(rule)
        if p["alone"]:
            vals = [_raw(t, p["src"], p["reading"]) for t in alltargets]
            raw = np.array([np.nan if v is None else v for v in vals])
            ok = np.isfinite(raw)
            if is_model(p["src"]):
                keep, _ = gate(np.array([t[p["src"]]["sigma"] for t in alltargets]), p["theta"])
                ok &= keep
            okuse = [i for i in use if ok[i]]
            if len(okuse) >= 2:
                out[rule] = res(okuse[int(np.argmax(raw[okuse]))])
            continue
        term = _term(alltargets, p["src"], p["reading"], p["scale"], p["l1"], p["theta"], row.get("gap"))
        out[rule] = res(pick(pre + term))
    return out


def rule_table(episodes: list[dict[str, Any]], rules: list[str], seed: int = 0, boot: int = 2000) -> dict:
    """Mean regret / agreement per rule and the paired regret difference rule - planner, with CIs."""
    per_ep: list[list[dict[str, tuple[float, float]]]] = []
    n_dec = 0
    for ep in episodes:
        rows = []
        for row in ep["decisions"]:
            n_dec += 1
            ch = decision_choices(row, rules)
            if ch is not None and "planner" in ch:
                rows.append(ch)
        if rows:
            per_ep.append(rows)
    rng = np.random.default_rng(seed)
    table = {}
    for rule in rules:
        eps = [np.array([ch[rule] for ch in rows if rule in ch]) for rows in per_ep]
        diffs = [np.array([[ch[rule][0] - ch["planner"][0]] for ch in rows if rule in ch]) for rows in per_ep]
        keep = [i for i, e in enumerate(eps) if len(e)]
        if not keep:
            continue
        eps, diffs = [eps[i] for i in keep], [diffs[i] for i in keep]
        allv, alld = np.concatenate(eps), np.concatenate(diffs)
        entry = {"n": len(allv), "regret_m": float(allv[:, 0].mean()), "agree": float(allv[:, 1].mean()),
                 "regret_minus_planner_m": float(alld.mean())}  # fmt: skip
        if boot:
            lo, hi = episode_bootstrap_ci(eps, rng, boot)
            dlo, dhi = episode_bootstrap_ci(diffs, rng, boot)
            entry.update(regret_ci=[float(lo[0]), float(hi[0])], agree_ci=[float(lo[1]), float(hi[1])],
                         regret_minus_planner_ci=[float(dlo[0]), float(dhi[0])])  # fmt: skip
        table[rule] = entry
    return {"episodes": len(per_ep), "decisions": n_dec,
            "decisions_used": sum(len(r) for r in per_ep), "rules": table}  # fmt: skip


def tune(episodes: list[dict[str, Any]], coverage: float = 0.8) -> dict[str, str]:
    """Per frame source: the fused rule (reading, scale, l1, theta) of lowest mean regret, and the best
    'alone' rule among those that decide at >= `coverage` of the decisions (a rule that only decides where
    two targets pass a tight gate would be picked for its few easy decisions). No CIs are needed to choose;
    the chosen rules are then re-evaluated with CIs (and on another split with --tuned)."""
    sources = episode_sources(episodes)
    res = rule_table(episodes, rule_names(sources), boot=0)
    table, used = res["rules"], res["decisions_used"]
    out = {}
    for src in sources:
        ok = {r: v for r, v in table.items() if r.startswith(src + ":") and v["n"] >= coverage * used}
        fused = {r: v for r, v in ok.items() if ":alone" not in r}
        alone = {r: v for r, v in ok.items() if ":alone" in r}
        if fused:
            out[f"{src}_fused"] = min(fused, key=lambda r: (fused[r]["regret_m"], r))
        if alone:
            out[f"{src}_alone"] = min(alone, key=lambda r: (alone[r]["regret_m"], r))
    return out


def fixed_rules(sources: tuple[str, ...] = ("model", "oracle")) -> list[str]:
    """Rules always reported (untuned): the term as the agent would carry it at a few settings."""
    out = []
    for src in sources:
        th = ":theta=0.6" if is_model(src) else ""
        out += [f"{src}:route_g1:alone{th}", f"{src}:poses:alone{th}", f"{src}:view:alone{th}",
                f"{src}:A_view:alone{th}", f"{src}:F_route_g1:alone{th}",
                f"{src}:route_g1:gap:l1=1{th}", f"{src}:poses:none:l1=1{th}"]  # fmt: skip
    return out


def _auc(pos: np.ndarray, neg: np.ndarray) -> float:
    """ROC AUC (Mann-Whitney U / (n_pos n_neg)), ties counted half."""
    x = np.concatenate([pos, neg])
    order = np.argsort(x, kind="mergesort")
    ranks = np.empty(len(x))
    ranks[order] = np.arange(1, len(x) + 1)
    for v in np.unique(x):  # average ranks of ties
        tie = x == v
        ranks[tie] = ranks[tie].mean()
    return float((ranks[: len(pos)].sum() - len(pos) * (len(pos) + 1) / 2) / (len(pos) * len(neg)))


STOP_NEAR_M = (1.0, 2.0, 3.0)  # [m] geodesic distance to the goal below which a decision counts as "near"


def stop_cue(episodes: list[dict[str, Any]]) -> dict[str, Any] | None:
    """How well each value-concentration cue (share of the value mass within 1.5 m of the robot) separates
    decisions near the goal (geodesic <= each of STOP_NEAR_M) from the rest: ROC AUC per cue, pooled over
    decisions, and the Spearman correlation of the cue with the robot's geodesic distance to the goal
    (negative: the cue rises as the goal comes near). Imagined cues against V_prior alone on the same
    observed cells and on the whole window (the control that credits any gain to imagination)."""
    rows = [(r["d_goal_robot_m"], r["conc"]) for ep in episodes for r in ep["decisions"]
            if r.get("d_goal_robot_m") is not None and r.get("conc")]  # fmt: skip
    if not rows:
        return None
    dist = np.array([d for d, _ in rows])
    cues = {f"{src}:imagined": (src, "imagined") for src in episode_sources(episodes)}
    cues |= {
        "prior_same_cells": ("model", "prior_same_cells"),
        "prior_window": ("model", "prior_window"),
    }
    out: dict[str, Any] = {
        "decisions": len(rows),
        "near": {f"{m:g}": int((dist <= m).sum()) for m in STOP_NEAR_M},
    }
    for name, (src, key) in cues.items():
        x = np.array([c.get(src, {}).get(key, np.nan) for _, c in rows], dtype=np.float64)
        ok = np.isfinite(x)
        entry: dict[str, Any] = {}
        for m in STOP_NEAR_M:
            y = dist <= m
            pos, neg = x[ok & y], x[ok & ~y]
            if len(pos) and len(neg):
                entry[f"auc_{m:g}m"] = _auc(pos, neg)
        if ok.sum() > 2:
            rx = np.argsort(np.argsort(x[ok])).astype(float)
            rd = np.argsort(np.argsort(dist[ok])).astype(float)
            entry["spearman_vs_distance"] = float(np.corrcoef(rx, rd)[0, 1])
        out[name] = entry
    return out


CONTRASTS = (  # (a, b): paired regret a - b on the decisions where both decide
    ("model:route_g1:alone:theta=1", "model:poses:alone:theta=1"),  # reading where the frames see
    ("oracle:route_g1:alone", "oracle:poses:alone"),
    ("oracle:route_g1:alone", "model:route_g1:alone:theta=1"),  # true futures vs the world model's
    ("oracle:A_view:alone", "model:A_view:alone:theta=1"),
    ("oracle:A_view:alone", "oracle:route_g1:alone"),  # the alignment cue vs the fitted head
)


def contrasts(episodes: list[dict[str, Any]], tuned: dict[str, str], seed: int = 1) -> dict[str, Any]:
    """Paired regret differences between rules (CONTRASTS, and the tuned oracle rules against the tuned
    model rules: the gap between true-future and world-model imagination), CIs resampling episodes."""
    sources = episode_sources(episodes)
    pairs = [p for p in CONTRASTS if all(r.split(":")[0] in sources for r in p)]
    for kind in ("fused", "alone"):
        for src in sources:  # every source's tuned rule against the world model's (the gap to the truth)
            if src != "model" and f"{src}_{kind}" in tuned and f"model_{kind}" in tuned:
                pairs.append((tuned[f"{src}_{kind}"], tuned[f"model_{kind}"]))
        for src in sources:  # each reach against the final layer's, same frames
            frames, reach = source_spec(src)
            twin = f"model_r{reach:g}"  # the long-stride world model against the shipped one, same reach
            if frames == "long" and f"{src}_{kind}" in tuned and f"{twin}_{kind}" in tuned:
                pairs.append((tuned[f"{src}_{kind}"], tuned[f"{twin}_{kind}"]))
            if reach > 0 and f"{src}_{kind}" in tuned and f"{frames}_{kind}" in tuned:
                pairs.append((tuned[f"{src}_{kind}"], tuned[f"{frames}_{kind}"]))
    rules = list(dict.fromkeys(r for pair in pairs for r in pair))
    per_ep = []
    for ep in episodes:
        rows = [decision_choices(row, rules) for row in ep["decisions"]]
        per_ep.append([r for r in rows if r is not None])
    rng = np.random.default_rng(seed)
    out = {}
    for a, b in pairs:
        eps = [np.array([[ch[a][0] - ch[b][0]] for ch in rows if a in ch and b in ch]) for rows in per_ep]
        eps = [e for e in eps if len(e)]
        if not eps:
            continue
        lo, hi = episode_bootstrap_ci(eps, rng)
        out[f"{a} - {b}"] = {"n": int(sum(len(e) for e in eps)), "mean_m": float(np.concatenate(eps).mean()),
                             "ci": [float(lo[0]), float(hi[0])]}  # fmt: skip
    return out


def summarise(episodes: list[dict[str, Any]], tuned: dict[str, str] | None = None) -> dict[str, Any]:
    tuned_here = tuned is None
    if tuned is not None:  # rules of sources this split was not probed with are left out
        have = set(episode_sources(episodes))
        tuned = {k: r for k, r in tuned.items() if r.split(":")[0] in have}
    tuned = tune(episodes) if tuned is None else tuned
    rules = [
        "random",
        "planner",
        "pre",
        *fixed_rules(episode_sources(episodes)),
        *dict.fromkeys(tuned.values()),
    ]
    rules = list(dict.fromkeys(rules))
    out = rule_table(episodes, rules)
    out["tuned"] = tuned
    out["tuned_on"] = "this split" if tuned_here else "another split (--tuned)"
    out["stop_cue"] = stop_cue(episodes)
    out["contrasts"] = contrasts(episodes, tuned)
    lat = [r["rollout_s"] for ep in episodes for r in ep["decisions"]]
    if lat:
        out["rollout_median_s"] = {k: float(np.median([x[k] for x in lat])) for k in lat[0]}
    tts = [r["total_s"] for ep in episodes for r in ep["decisions"]]
    if tts:
        out["probe_decision_median_s"] = float(np.median(tts))
    ts = [len(r["targets"]) for ep in episodes for r in ep["decisions"]]
    out["imagined_targets_mean"] = float(np.mean(ts)) if ts else None
    far: dict[str, list[float]] = {}
    for ep in episodes:
        for r in ep["decisions"]:
            for t in r["targets"]:
                for src, v in t.items():
                    if isinstance(v, dict) and "far_m" in v:
                        far.setdefault(src, []).append(v["far_m"])
    if far:  # how far ahead each source's last imagined camera was
        out["far_camera_m"] = {src: {"median": float(np.median(v)), "p90": float(np.percentile(v, 90))}
                               for src, v in far.items()}  # fmt: skip
    flips = {}
    for key in [f"{src}_fused" for src in episode_sources(episodes)]:
        if key in tuned:
            n = tot = 0
            for ep in episodes:
                for row in ep["decisions"]:
                    ch = decision_choices(row, [tuned[key]])
                    if ch is None or "planner" not in ch or tuned[key] not in ch:
                        continue
                    tot += 1
                    n += ch[tuned[key]][0] != ch["planner"][0]
            flips[key] = {"decisions": tot, "changed_regret": n}
    out["changed"] = flips
    return out


def markdown(summary: dict[str, Any]) -> str:
    lines = [
        f"{summary['episodes']} episodes, {summary['decisions']} probed decisions, "
        f"{summary['decisions_used']} with >= 2 imagined targets of known geodesic; "
        f"rules tuned on {summary['tuned_on']}: "
        + ", ".join(f"{k} = `{v}`" for k, v in summary["tuned"].items()),
        "",
        "| choose the target by | decisions | regret [m] (95 % CI) | regret - planner, paired [m] | "
        "agrees with the oracle (95 % CI) |",
        "|---|---|---|---|---|",
    ]
    for rule, r in summary["rules"].items():
        d, dci = r["regret_minus_planner_m"], r["regret_minus_planner_ci"]
        lines.append(
            f"| {rule} | {r['n']} | {r['regret_m']:.2f} [{r['regret_ci'][0]:.2f}, {r['regret_ci'][1]:.2f}] | "
            f"{d:+.2f} [{dci[0]:+.2f}, {dci[1]:+.2f}] | "
            f"{r['agree']:.2f} [{r['agree_ci'][0]:.2f}, {r['agree_ci'][1]:.2f}] |"
        )
    con = summary.get("contrasts")
    if con:
        lines += ["", "| paired contrast (regret a - b) | decisions | mean [m] (95 % CI) |", "|---|---|---|"]
        for name, c in con.items():
            lines.append(f"| {name} | {c['n']} | {c['mean_m']:+.2f} [{c['ci'][0]:+.2f}, {c['ci'][1]:+.2f}] |")
    sc = summary.get("stop_cue")
    if sc:
        near = ", ".join(f"{n} within {m} m" for m, n in sc["near"].items())
        head = " | ".join(f"AUC near <= {m:g} m" for m in STOP_NEAR_M)
        lines += [
            "",
            f"Stop cue: value concentration within 1.5 m of the robot ({sc['decisions']} decisions; {near})",
            "",
            f"| cue | {head} | Spearman vs distance |",
            "|---|" + "---|" * (len(STOP_NEAR_M) + 1),
        ]
        for name, e in sc.items():
            if not isinstance(e, dict) or name == "near":
                continue
            cells = [f"{e[f'auc_{m:g}m']:.2f}" if f"auc_{m:g}m" in e else "-" for m in STOP_NEAR_M]
            rho = e.get("spearman_vs_distance")
            lines.append(
                f"| {name} | " + " | ".join(cells) + (f" | {rho:+.2f} |" if rho is not None else " | - |")
            )
    return "\n".join(lines)


def read_probes(path: Path) -> list[dict[str, Any]]:
    """The probed episodes of OUT/probes.jsonl (or the committed, gzipped probes.jsonl.gz)."""
    gz = path.with_name(path.name + ".gz")
    if path.is_file():
        text = path.read_text()
    elif gz.is_file():
        import gzip

        text = gzip.decompress(gz.read_bytes()).decode()
    else:
        return []
    out: dict[str, dict[str, Any]] = {}
    for line in text.splitlines():
        try:
            ep = json.loads(line)
        except json.JSONDecodeError:
            continue  # a torn last line of an interrupted run
        out[ep["episode_id"]] = ep  # a rerun episode: its last run
    return list(out.values())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--split", default="val_seen")
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--task", choices=("r2r", "objectnav"), default=None)
    ap.add_argument("--max-steps", type=int, default=150)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--summary-only", action="store_true")
    ap.add_argument(
        "--i2v-head",
        default=None,
        help="I2V head every source reads its frames with (default: weights/i2v_head.safetensors)",
    )
    ap.add_argument("--tuned", type=Path, default=None, help="decisions.json whose tuned rules to evaluate")
    ap.add_argument(
        "--sources",
        default="model,oracle",
        help="probe sources: model, oracle, model_r<M>, oracle_r<M> (M metres along each route), long_r<M>",
    )
    ap.add_argument(
        "--long-weights",
        default="weights/wm_long.pt",
        help="world model of the long_r<M> sources (default: the shipped long-stride model)",
    )
    args = ap.parse_args(argv)
    out = args.out
    probes = out / PROBES_FILE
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
            imagination_options=ImaginationOptions(**PROBE_OPTIONS, head_weights=args.i2v_head),
            progress=False,
        )
        sources = tuple(dict.fromkeys(["model", *args.sources.split(",")]))
        for name in sources:
            source_spec(name)  # fail before any episode runs
        if any(source_spec(n)[0] == "long" for n in sources) and not Path(args.long_weights).is_file():
            raise SystemExit(f"--long-weights {args.long_weights} does not exist")
        if args.i2v_head is not None and not Path(args.i2v_head).is_file():
            raise SystemExit(f"--i2v-head {args.i2v_head} does not exist")
        probe = functools.partial(make_probe, sources=sources, long_weights=args.long_weights)
        run_probe_eval(config, probe, probes)
    tuned = json.loads(args.tuned.read_text())["tuned"] if args.tuned is not None else None
    summary = summarise(read_probes(probes), tuned)
    summary["command"] = " ".join(
        ["python", "benchmarks/imagination_decisions/imagination_decisions.py", *(argv or sys.argv[1:])]
    )
    old = out / SUMMARY_FILE
    if args.summary_only and old.is_file():
        summary["run_command"] = json.loads(old.read_text()).get("run_command")
    elif not args.summary_only:
        summary["run_command"] = summary["command"]
    out.mkdir(parents=True, exist_ok=True)
    old.write_text(json.dumps(summary, indent=1) + "\n")
    print(markdown(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
