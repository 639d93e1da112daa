"""Decision effect of a world-model option: the shipped vistav2 term and a twin with the option, on the same
decisions.

    python benchmarks/world_model_cost/wm_options_decisions.py --option attention=sdpa --split val_seen \
        --episodes 4 --task r2r --max-steps 50 --out OUT

(The shipped term's attention kernel is "bmm"; at a4bafb4 it was "sdpa" and the comparison `--option
attention=bmm`: benchmarks/results/world_model_cost/README.md.)

The agent drives closed loop with the shipped term (the eval's episodes, seeds and machinery: `plan_eval` /
`run_job`, one episode at a time in this process). A twin term (the same config with `--option` applied,
the same world-model weights through `WorldModel.with_attention`, the same scorer, head, prior and noise
seed) sees every observation the shipped term sees and scores the same candidates at every call, in
alternating order (shipped first at even decisions). Its scores are never used: both terms are judged on
the same states. Per decision where the world model ran (the final beam layer):

- the fused score S_base + V_prior term + imagination term of every final-layer candidate, with either
  term's output: does the argmax (the chosen candidate) change, and does its target?
- the imagination term of the imagined candidates: max |difference|, and that difference relative to the
  spread (std) of the shipped term across them; the same for the raw (unweighted) term; sigma_A's relative
  difference; the candidates whose gate decision flips;
- CPU time (`time.process_time()`) of each term's call.

Writes OUT/decisions.jsonl (one line per decision) and OUT/summary.json (fractions, quantiles, CPU).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

# option name -> values to compare with the shipped term. Besides the options under test, two yardsticks of
# how much decisions move anyway: "bf16=false" (the fp32 world model, what a CPU without bf16 hardware runs:
# `rollout.inference_dtype`) and "seed=1" (other rollout noise: the sampler's own variation)
OPTIONS = {"attention": ("sdpa", "bmm"), "bf16": ("false",), "seed": ("1",)}


def parse_option(text: str) -> tuple[str, object]:
    name, _, value = text.partition("=")
    if name not in OPTIONS or value not in OPTIONS[name]:
        raise SystemExit(f"--option must be one of {[f'{k}={v}' for k, vs in OPTIONS.items() for v in vs]}")
    return name, {"bf16": False, "seed": int(value) if name == "seed" else 0}.get(name, value)


def _twin(term: Any, agent: Any, option: tuple[str, object]) -> Any:
    from robot_nav.agent.imagination_term import ImaginationTerm

    name, value = option
    cfg = dataclasses.replace(term.config, **{name: value})
    if name == "bf16":  # its own copy of the weights in fp32
        from robot_nav.imagination.checkpoint import load_world_model
        from robot_nav.imagination.rollout import inference_dtype

        wm = load_world_model(
            cfg.weights_path(),
            sample_steps=cfg.sample_steps,
            dtype=inference_dtype(cfg.bf16),
            attention=cfg.attention,
        )
    else:
        wm = term.wm.with_attention(cfg.attention)
    twin = ImaginationTerm(cfg, wm, term.scorer, term.text_encoder, prior=agent.config.prior, head=term.head)
    twin.reset(agent.instruction)
    return twin


def compare(cands: list, pre: np.ndarray, ref: np.ndarray, alt: np.ndarray, d_ref: Any, d_alt: Any) -> dict:
    """One decision's row: choices with either term, and the term's differences on the imagined ones."""
    i_ref, i_alt = int(np.argmax(pre + ref)), int(np.argmax(pre + alt))
    idx = {id(c): i for i, c in enumerate(cands)}
    top = [idx[id(c)] for c in d_ref.candidates]
    spread = float(np.std(ref[top])) if len(top) > 1 else 0.0
    diff = float(np.max(np.abs(alt[top] - ref[top]))) if top else 0.0
    raw_r, raw_a = np.nan_to_num(d_ref.raw), np.nan_to_num(d_alt.raw)
    raw_spread = float(np.std(raw_r)) if len(raw_r) > 1 else 0.0
    sig_r, sig_a = np.asarray(d_ref.sigma, float), np.asarray(d_alt.sigma, float)
    return {
        "step": int(d_ref.step),
        "candidates": len(cands),
        "imagined": len(top),
        "choice_changed": i_ref != i_alt,
        "target_changed": cands[i_ref].target != cands[i_alt].target,
        "term_max_abs_diff": diff,
        "term_diff_over_spread": diff / spread if spread > 0 else None,
        "raw_max_abs_diff": float(np.max(np.abs(raw_a - raw_r))) if len(raw_r) else 0.0,
        "raw_diff_over_spread": float(np.max(np.abs(raw_a - raw_r))) / raw_spread if raw_spread > 0 else None,
        "sigma_max_rel_diff": float(np.max(np.abs(sig_a - sig_r) / np.maximum(sig_r, 1e-12))),
        "gate_flips": int(np.sum(np.asarray(d_ref.keep) != np.asarray(d_alt.keep))),
        "ref_rollout_s": float(d_ref.rollout_s),
        "alt_rollout_s": float(d_alt.rollout_s),
    }


def work(job: Any, option: tuple[str, object]) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """One episode: the eval record and the compared decisions."""
    from robot_nav.harness.evaluate import run_job
    from robot_nav.harness.run import RunHooks

    rows: list[dict[str, Any]] = []
    wrapped: list[Any] = []

    def on_start(ctx: Any) -> None:
        term = next(t for t in ctx.agent.terms if t.name == "imagination")
        wrapped.append(term)  # the registry keeps the term for the next episode: unwrapped after this one
        twin = _twin(term, ctx.agent, option)
        score, conc = term.score, term.concentration
        calls = [0]

        def both(cands: Any, context: Any) -> np.ndarray:
            before = term.last_debug
            first_ref = calls[0] % 2 == 0
            t = {}
            for who in ("ref", "alt") if first_ref else ("alt", "ref"):
                t0 = time.process_time()
                out = score(cands, context) if who == "ref" else twin.score(cands, context)
                t[who] = (np.asarray(out, dtype=np.float64), time.process_time() - t0)
            d_ref, d_alt = term.last_debug, twin.last_debug
            if d_ref is not None and d_ref is not before and d_ref.step == context.step and d_alt is not None:
                calls[0] += 1
                pre = np.array([c.S_base for c in cands], dtype=np.float64)
                if term.prior_term is not None:
                    pre = pre + term.prior_term.score(cands, context)
                row = compare(list(cands), pre, t["ref"][0], t["alt"][0], d_ref, d_alt)
                row.update(ref_cpu_s=t["ref"][1], alt_cpu_s=t["alt"][1], episode_id=job.episode.episode_id)
                rows.append(row)
            return t["ref"][0]

        def concentration(context: Any) -> Any:
            twin.concentration(context)  # the twin's history sees every observation the shipped term sees
            return conc(context)

        term.score, term.concentration = both, concentration

    try:
        rec = run_job(job, RunHooks(on_start=on_start))
    finally:
        for term in wrapped:  # back to the class's methods (the wrappers are instance attributes)
            del term.score, term.concentration
    return rec, rows


def _q(xs: list[float], q: float) -> float | None:
    return float(np.quantile(xs, q)) if xs else None


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    n = len(rows)
    ratio = [r["term_diff_over_spread"] for r in rows if r["term_diff_over_spread"] is not None]
    raw_ratio = [r["raw_diff_over_spread"] for r in rows if r["raw_diff_over_spread"] is not None]
    ref_cpu = sum(r["ref_cpu_s"] for r in rows)
    alt_cpu = sum(r["alt_cpu_s"] for r in rows)
    return {
        "decisions": n,
        "episodes": len({r["episode_id"] for r in rows}),
        "choice_changed_fraction": sum(r["choice_changed"] for r in rows) / max(n, 1),
        "target_changed_fraction": sum(r["target_changed"] for r in rows) / max(n, 1),
        "choice_changed": sum(r["choice_changed"] for r in rows),
        "target_changed": sum(r["target_changed"] for r in rows),
        "gate_flips_per_decision": sum(r["gate_flips"] for r in rows) / max(n, 1),
        "term_max_abs_diff": {
            "median": _q([r["term_max_abs_diff"] for r in rows], 0.5),
            "p90": _q([r["term_max_abs_diff"] for r in rows], 0.9),
            "max": _q([r["term_max_abs_diff"] for r in rows], 1.0),
        },
        "term_diff_over_spread": {"median": _q(ratio, 0.5), "p90": _q(ratio, 0.9), "max": _q(ratio, 1.0)},
        "raw_diff_over_spread": {
            "median": _q(raw_ratio, 0.5),
            "p90": _q(raw_ratio, 0.9),
            "max": _q(raw_ratio, 1.0),
        },
        "sigma_max_rel_diff": {
            "median": _q([r["sigma_max_rel_diff"] for r in rows], 0.5),
            "max": _q([r["sigma_max_rel_diff"] for r in rows], 1.0),
        },
        "cpu_ms_per_term_call": {"shipped": 1000 * ref_cpu / max(n, 1), "option": 1000 * alt_cpu / max(n, 1)},
        "cpu_speedup_of_term_call": ref_cpu / alt_cpu if alt_cpu > 0 else None,
        "rollout_ms_median": {
            "shipped": 1000 * _q([r["ref_rollout_s"] for r in rows], 0.5) if n else None,
            "option": 1000 * _q([r["alt_rollout_s"] for r in rows], 0.5) if n else None,
        },
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--option", required=True, help="NAME=VALUE, e.g. attention=bmm")
    ap.add_argument("--split", default="val_seen")
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--task", choices=("r2r", "objectnav"), default=None)
    ap.add_argument("--max-steps", type=int, default=60)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    option = parse_option(args.option)
    import torch

    torch.set_num_threads(1)
    from robot_nav.harness.evaluate import EvalConfig, ResultWriter, execute_jobs, finish_eval, plan_eval
    from robot_nav.machine import cpu_model

    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    config = EvalConfig(
        split=args.split,
        variants=("vistav2",),
        episodes=args.episodes,
        out_dir=out / "eval",
        workers=0,
        seed=args.seed,
        max_steps=args.max_steps,
        task=args.task,
        progress=False,
    )
    plan = plan_eval(config)
    jobs = list(plan.jobs)
    writer = ResultWriter(plan.results_path)
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    worker = functools.partial(work, option=option)
    for job, (rec, rs) in execute_jobs(jobs, config, plan.results_path, worker=worker):
        writer.write(rec)
        rows.extend(rs)
        print(f"{job.episode.episode_id}: {rec.get('status')} {len(rs)} decisions", flush=True)
    writer.close()
    finish_eval(plan, len(jobs), t0)
    with (out / "decisions.jsonl").open("w") as f:
        for r in rows:
            f.write(json.dumps(r) + "\n")
    summary = {
        "command": "python benchmarks/world_model_cost/wm_options_decisions.py "
        + " ".join(argv or sys.argv[1:]),
        "cpu_model": cpu_model(),
        "option": f"{option[0]}={option[1]}",
        **summarise(rows),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
