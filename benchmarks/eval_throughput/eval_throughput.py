"""Episodes per CPU-hour, the episode-at-a-time eval against the lockstep-batched one, side by side.

    python benchmarks/eval_throughput/eval_throughput.py --variants vistav2,vlfm --episodes 8 --batch 8 \
        --max-steps 500 --out benchmarks/results/eval_throughput/throughput.json

For every variant, the same val_seen episodes (the eval's own selection, R2R) run twice through
`robot_nav.harness.evaluate.run_eval`, each in one worker process (`--workers 1`):

    old   --batch 1   one episode after the other (the eval as it was)
    new   --batch N   N episodes stepped in lockstep in threads of the worker, rollouts batched

With `--old-tree DIR` the old side is another checkout instead (e.g. a git worktree of a base commit):

    git worktree add --detach ../wt-base <base-commit>
    python benchmarks/eval_throughput/eval_throughput.py --old-tree ../wt-base --old-batch 1 --batch 1 \
        --variants vistav2,vlfm --episodes 8 --max-steps 32 \
        --out benchmarks/results/eval_throughput/trees.json

    old   DIR's code, --old-batch (default 1)       new   this checkout's code, --batch N

With `--old-options JSON` / `--new-options JSON` each side runs with its own imagination options
(`robot_nav.harness.config.ImaginationOptions` fields; this checkout only), e.g. the world model every 4th
decision against every decision, where the records are expected to differ and the per-episode outcomes
(success, SPL, NE, steps) are listed side by side:

    python benchmarks/eval_throughput/eval_throughput.py --variants vistav2 --episodes 8 --max-steps 120 \
        --old-batch 1 --batch 1 --old-options '{"layer": "first", "reach": 2.0}' \
        --new-options '{"layer": "first", "reach": 2.0, "imagine_every": 4}' --out F

Each side then runs `run_eval` in a fresh process whose `PYTHONPATH` is that side's checkout (cwd = the
checkout, so its weights and scenes; ROBOT_NAV_CACHE, if set, is shared), and its CPU time is that process
and its workers (`RUSAGE_CHILDREN`): interpreter start, imports and model loading are in both sides.
`--rounds R` repeats the old/new pair R times (alternating the order) and sums the CPU time.

Old and new alternate (vistav2: old then new; the next variant: new then old, ...) so that a change of load
on the shared machine does not favour one side. CPU time = this process + its finished children
(`resource.getrusage`, user + system), so the worker's model loading is in both; the parent's components
are loaded before anything is timed. `episodes_per_cpu_hour` = episodes / CPU hours; `speedup` = new / old
(the same as CPU old / CPU new); wall time is reported beside it. Per-episode outcomes are compared field
by field (all record fields except the wall-clock timings and `code_sha`): `identical` lists the pairs
whose records match.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from robot_nav.machine import cpu_model

TIMING = {"step_times", "latency", "latency_parts", "wall_time_s", "realtime"}
CODE = {"code_sha"}  # names the commit: differs between --old-tree and this checkout by design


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


# one eval in a fresh process of a given checkout (--old-tree mode); argv: split variant episodes out
# batch max_steps
TREE_EVAL = """
import sys, torch
torch.set_num_threads(1)
from pathlib import Path
from robot_nav.harness.evaluate import EvalConfig, run_eval
split, variant, episodes, out, batch, steps = sys.argv[1:7]
cfg = EvalConfig(split=split, variants=(variant,), episodes=int(episodes), task="r2r", out_dir=Path(out),
                 workers=1, batch=int(batch), max_steps=int(steps), progress=False)
res = run_eval(cfg)
print("failed", res.n_failed)
"""


def _children_cpu() -> float:
    c = resource.getrusage(resource.RUSAGE_CHILDREN)
    return c.ru_utime + c.ru_stime


def _run_tree(tree: Path, variant: str, batch: int, args: argparse.Namespace, out: Path) -> tuple:
    """run_eval with `tree`'s code in a fresh process: (CPU s of it and its workers, wall s, failed)."""
    env = dict(os.environ, PYTHONPATH=str(tree), OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-c", TREE_EVAL, args.split, variant, str(args.episodes), str(out.resolve())]
    cmd += [str(batch), str(args.max_steps)]
    c0, w0 = _children_cpu(), time.perf_counter()
    res = subprocess.run(cmd, cwd=tree, env=env, check=True, capture_output=True, text=True)
    cpu, wall = _children_cpu() - c0, time.perf_counter() - w0
    return cpu, wall, int(res.stdout.split()[-1])


def _run(
    variant: str,
    batch: int,
    args: argparse.Namespace,
    out: Path,
    tree: Path | None = None,
    options: dict | None = None,
) -> dict:
    from robot_nav.harness.config import ImaginationOptions
    from robot_nav.harness.evaluate import EvalConfig, run_eval

    if out.exists():
        shutil.rmtree(out)  # a fresh directory: nothing resumed
    if tree is not None:
        cpu, wall, failed = _run_tree(tree, variant, batch, args, out)
    else:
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
            imagination_options=ImaginationOptions.from_mapping(options),
        )
        c0, w0 = _cpu(), time.perf_counter()
        failed = run_eval(cfg).n_failed
        cpu, wall = _cpu() - c0, time.perf_counter() - w0
    recs = _records(out)
    steps = sum(int(r.get("steps") or 0) for r in recs.values())
    return {
        "batch": batch,
        "episodes": len(recs),
        "failed": failed,
        "decisions": steps,
        "cpu_s": round(cpu, 2),
        "wall_s": round(wall, 2),
        "options": options or {},
        "outcomes": {
            eid: {
                **{k: (r.get("metrics") or {}).get(k) for k in ("success", "spl", "ne")},
                **{k: r.get(k) for k in ("steps", "collisions", "stop_reason")},
            }
            for eid, r in sorted(recs.items())
        },
        "episodes_per_cpu_hour": round(len(recs) / (cpu / 3600.0), 2),
        "episodes_per_wall_hour": round(len(recs) / (wall / 3600.0), 2),
        "cpu_ms_per_decision": round(1000 * cpu / max(steps, 1), 1),
    }


def _add(a: dict, b: dict) -> dict:
    """Two runs of the same side summed (--rounds): totals added, rates recomputed."""
    out = dict(a)
    for k in ("episodes", "failed", "decisions", "cpu_s", "wall_s"):
        out[k] = round(a[k] + b[k], 2) if isinstance(a[k], float) else a[k] + b[k]
    out["episodes_per_cpu_hour"] = round(out["episodes"] / (out["cpu_s"] / 3600.0), 2)
    out["episodes_per_wall_hour"] = round(out["episodes"] / (out["wall_s"] / 3600.0), 2)
    out["cpu_ms_per_decision"] = round(1000 * out["cpu_s"] / max(out["decisions"], 1), 1)
    return out


def compare(old: dict[str, dict], new: dict[str, dict]) -> dict:
    """Episode ids whose records are identical, and per differing episode the fields that differ."""
    same, diff = [], {}
    for eid in sorted(set(old) | set(new)):
        a, b = old.get(eid), new.get(eid)
        if a is None or b is None:
            diff[eid] = ["missing"]
            continue
        keys = sorted((set(a) | set(b)) - TIMING - CODE)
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
        "--old-tree", type=Path, default=None, help="checkout whose code is the old side (default: this one)"
    )
    ap.add_argument("--old-batch", type=int, default=1, help="--batch of the old side")
    ap.add_argument("--rounds", type=int, default=1, help="old/new pairs per variant (--old-tree mode)")
    ap.add_argument("--old-options", type=json.loads, default=None, help="ImaginationOptions of the old side")
    ap.add_argument("--new-options", type=json.loads, default=None, help="ImaginationOptions of the new side")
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
    from robot_nav.harness.evaluate import code_fingerprint

    if args.work is None:
        args.work = Path(tempfile.mkdtemp(prefix="eval_throughput_"))
    variants = args.variants.split(",")
    for v in variants if args.old_tree is None else ():
        # the parent's own loads (plan_eval checks the components) happen before timing
        for comp in variant_requirements(variant_config(v)):
            shared_components().load(comp, v)
    result: dict[str, object] = {
        "command": "python " + " ".join(sys.argv),
        "cpu_model": cpu_model(),
        "code_sha": code_fingerprint(),  # this checkout's robot_nav sources (the new side with --old-tree)
        "machine": platform.machine(),
        "split": args.split,
        "episodes": args.episodes,
        "max_steps": args.max_steps,
        "note": "CPU time = user + system of this process and its finished children (the eval worker); the "
        "machine is shared with other jobs, so old and new alternate within one run",
    }
    trees = None
    if args.old_tree is not None:
        trees = {"old": args.old_tree.resolve(), "new": Path(__file__).resolve().parents[2]}
        result["trees"] = {k: str(t) for k, t in trees.items()}
        result["note"] = (
            "CPU time = user + system of a fresh process per side (that side's checkout on PYTHONPATH) and "
            "its eval worker: interpreter start, imports and model loading are in both; old and new "
            "alternate within one run"
        )
    if trees is not None and (args.old_options or args.new_options):
        raise SystemExit(
            "--old-options / --new-options compare options of this checkout, not with --old-tree"
        )
    batches = {"old": args.old_batch, "new": args.batch}
    options = {"old": args.old_options, "new": args.new_options}
    from robot_nav.harness.config import ImaginationOptions

    for side, opts in options.items():  # a bad key fails here, not after the other side's run
        ImaginationOptions.from_mapping(opts, f"--{side}-options")
    for i, v in enumerate(variants):
        runs: dict[str, dict] = {}
        orders = []
        for r in range(args.rounds if trees else 1):
            order = ("old", "new") if (i + r) % 2 == 0 else ("new", "old")
            orders.append(list(order))
            for side in order:
                out = args.work / f"{side}_{v}" if r == 0 else args.work / f"{side}_{v}_r{r}"
                run = _run(v, batches[side], args, out, trees[side] if trees else None, options[side])
                print(v, side, r, json.dumps(run), flush=True)
                runs[side] = run if side not in runs else _add(runs[side], run)
        cmp = compare(_records(args.work / f"old_{v}"), _records(args.work / f"new_{v}"))
        old, new = runs["old"], runs["new"]
        result[v] = {
            "speedup": round(new["episodes_per_cpu_hour"] / old["episodes_per_cpu_hour"], 3),
            "wall_speedup": round(old["wall_s"] / new["wall_s"], 3),
            "old": old,
            "new": new,
            "order": orders[0] if len(orders) == 1 else orders,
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
