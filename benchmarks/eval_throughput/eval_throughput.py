"""Episodes per CPU-hour, the episode-at-a-time eval against the lockstep-batched one, side by side.

    python benchmarks/eval_throughput/eval_throughput.py --variants vistav2,vlfm --episodes 8 --batch 8 \
        --max-steps 500 --out benchmarks/results/eval_throughput/throughput.json

For every variant, the same val_seen episodes (the eval's own selection, R2R) run twice through
`robot_nav.harness.evaluate.run_eval`, each in one worker process (`--workers 1`):

    old   --batch 1   one episode after the other (the eval as it was)
    new   --batch N   N episodes stepped in lockstep in threads of the worker, rollouts batched

Old and new alternate (vistav2: old then new; the next variant: new then old, ...) so that a change of load
on the shared machine does not favour one side. CPU time = this process + its finished children
(`resource.getrusage`, user + system), so the worker's model loading is in both; the parent's components
are loaded before anything is timed. `episodes_per_cpu_hour` = episodes / CPU hours; `speedup` = new / old
(the same as CPU old / CPU new); wall time is reported beside it. Per-episode outcomes are compared field by
field (all record fields except the wall-clock timings): `identical` lists the pairs whose records match.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

from robot_nav.machine import cpu_model

TIMING = {"step_times", "latency", "latency_parts", "wall_time_s", "realtime"}


def _cpu() -> float:
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def _text(value: object) -> str:
    if isinstance(value, dict) and "rollout_s" in value:
        value = {k: v for k, v in value.items() if k not in ("rollout_s", "i2v_s")}
    return json.dumps(value, sort_keys=True)


def _records(out: Path) -> dict[str, dict]:
    from robot_nav.harness.evaluate import RESULTS_FILE, read_results

    return {r["episode_id"]: r for r in read_results(out / RESULTS_FILE)}


def _run(variant: str, batch: int, args: argparse.Namespace, out: Path) -> dict:
    from robot_nav.harness.evaluate import EvalConfig, run_eval

    if out.exists():
        shutil.rmtree(out)  # a fresh directory: nothing resumed
    cfg = EvalConfig(
        split=args.split,
        variants=(variant,),
        episodes=args.episodes,
        task="r2r",
        out_dir=out,
        workers=1,
        batch=batch,
        max_steps=args.max_steps,
        progress=False,
    )
    c0, w0 = _cpu(), time.perf_counter()
    res = run_eval(cfg)
    cpu, wall = _cpu() - c0, time.perf_counter() - w0
    recs = _records(out)
    steps = sum(int(r.get("steps") or 0) for r in recs.values())
    return {
        "batch": batch,
        "episodes": len(recs),
        "failed": res.n_failed,
        "decisions": steps,
        "cpu_s": round(cpu, 2),
        "wall_s": round(wall, 2),
        "episodes_per_cpu_hour": round(len(recs) / (cpu / 3600.0), 2),
        "episodes_per_wall_hour": round(len(recs) / (wall / 3600.0), 2),
        "cpu_ms_per_decision": round(1000 * cpu / max(steps, 1), 1),
    }


def compare(old: dict[str, dict], new: dict[str, dict]) -> dict:
    """Episode ids whose records are identical, and per differing episode the fields that differ."""
    same, diff = [], {}
    for eid in sorted(set(old) | set(new)):
        a, b = old.get(eid), new.get(eid)
        if a is None or b is None:
            diff[eid] = ["missing"]
            continue
        keys = sorted((set(a) | set(b)) - TIMING)
        bad = [k for k in keys if _text(a.get(k)) != _text(b.get(k))]
        if bad:
            diff[eid] = bad
        else:
            same.append(eid)
    return {"identical": same, "different": diff}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--variants", default="vistav2,vlfm")
    ap.add_argument("--split", default="val_seen")
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--batch", type=int, default=8, help="episodes per lockstep batch (new path)")
    ap.add_argument("--max-steps", type=int, default=500)
    ap.add_argument(
        "--work", type=Path, default=None, help="eval directories (default: a new temporary directory)"
    )
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/eval_throughput/throughput.json"))
    ap.add_argument(
        "--merge", type=Path, nargs="+", help="only merge these result files (one per variant) into --out"
    )
    args = ap.parse_args(argv)
    if args.merge:
        merged: dict[str, object] = {"merged_from": [str(p) for p in args.merge], "runs": {}}
        for path in args.merge:
            part = json.loads(path.read_text())
            for k, v in part.items():
                if isinstance(v, dict) and "speedup" in v:
                    merged[k] = v
                else:
                    merged["runs"].setdefault(path.name, {})[k] = v  # type: ignore[union-attr]
        args.out.write_text(json.dumps(merged, indent=2) + "\n")
        return 0
    import torch

    torch.set_num_threads(1)
    from robot_nav.agent.agent import variant_config
    from robot_nav.harness.components import shared_components, variant_requirements

    if args.work is None:
        args.work = Path(tempfile.mkdtemp(prefix="eval_throughput_"))
    variants = args.variants.split(",")
    for v in variants:  # the parent's own loads (plan_eval checks the components) happen before timing
        for comp in variant_requirements(variant_config(v)):
            shared_components().load(comp, v)
    result: dict[str, object] = {
        "command": "python " + " ".join(sys.argv),
        "cpu_model": cpu_model(),
        "machine": platform.machine(),
        "split": args.split,
        "episodes": args.episodes,
        "max_steps": args.max_steps,
        "note": "CPU time = user + system of this process and its finished children (the eval worker); the "
        "machine is shared with other jobs, so old and new alternate within one run",
    }
    for i, v in enumerate(variants):
        order = ("old", "new") if i % 2 == 0 else ("new", "old")
        runs: dict[str, dict] = {}
        for side in order:
            out = args.work / f"{side}_{v}"
            runs[side] = _run(v, 1 if side == "old" else args.batch, args, out)
            print(v, side, json.dumps(runs[side]), flush=True)
        cmp = compare(_records(args.work / f"old_{v}"), _records(args.work / f"new_{v}"))
        old, new = runs["old"], runs["new"]
        result[v] = {
            "speedup": round(new["episodes_per_cpu_hour"] / old["episodes_per_cpu_hour"], 3),
            "wall_speedup": round(old["wall_s"] / new["wall_s"], 3),
            "old": old,
            "new": new,
            "order": list(order),
            "outcomes_identical": not cmp["different"],
            **cmp,
        }
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2) + "\n")  # checkpoint after every variant
    print(json.dumps({v: result[v]["speedup"] for v in variants}))  # type: ignore[index]
    return 0


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    sys.exit(main())
