"""World-model quality with each attention kernel: `robot-nav eval-wm` (`imagination.evaluate.run_eval_wm`)
run per kernel on the same held-out windows and noise (same --seed: paired), metrics side by side.

    robot-nav collect --split val_unseen --frames 2000 --out DATA
    python benchmarks/world_model_cost/wm_options_quality.py --data DATA --seeds 0,1,2 --windows 64 \
        --out benchmarks/results/world_model_cost/quality_attention.json

Per seed and kernel one eval-wm of the shipped checkpoint (the eval's inference dtype; every other setting
eval-wm's default). Reported per rollout step tau: RGB PSNR / SSIM and depth AbsRel / delta<1.25 of each
kernel and their paired difference (bmm - sdpa), averaged over seeds; action discrimination and the
sigma-error correlation per kernel. The world model's batch here is 64 windows x 2 samples with per-row
contexts, so the shared-context path of `cdit.bmm_attention` is not exercised (the agent's is; see
`wm_options.py` and `wm_options_decisions.py`).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve()
sys.path.insert(0, str(HERE.parents[2]))

METRICS = ("psnr", "ssim", "abs_rel", "delta_125")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--windows", type=int, default=64)
    ap.add_argument("--split", default="val_unseen")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    from robot_nav.imagination.cdit import ATTENTION_KERNELS
    from robot_nav.imagination.evaluate import EvalConfig, run_eval_wm
    from robot_nav.machine import cpu_model

    seeds = [int(s) for s in args.seeds.split(",")]
    runs: dict[str, list[dict]] = {k: [] for k in ATTENTION_KERNELS}
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds:
            for k in ATTENTION_KERNELS:
                cfg = EvalConfig(data=args.data, split=args.split, windows=args.windows, seed=seed,
                                 attention=k, json_out=str(Path(tmp) / f"{k}_{seed}.json"))  # fmt: skip
                runs[k].append(run_eval_wm(cfg))
                print(k, seed, json.dumps(runs[k][-1]["model"]["student"][-1]), flush=True)
    H = len(runs["sdpa"][0]["tau"])
    per_tau = []
    for t in range(H):
        row: dict = {"tau": t + 1}
        for m in METRICS:
            vals = {k: [r["model"]["student"][t][m] for r in runs[k]] for k in runs}
            row[m] = {k: round(sum(v) / len(v), 4) for k, v in vals.items()}
            diffs = [b - a for a, b in zip(vals["sdpa"], vals["bmm"], strict=True)]
            row[m]["bmm_minus_sdpa"] = round(sum(diffs) / len(diffs), 4)
            row[m]["bmm_minus_sdpa_per_seed"] = [round(d, 4) for d in diffs]
        per_tau.append(row)
    result = {
        "command": "python benchmarks/world_model_cost/wm_options_quality.py "
        + " ".join(argv or sys.argv[1:]),
        "cpu_model": cpu_model(),
        "seeds": seeds,
        "windows": args.windows,
        "per_tau": per_tau,
        "action_discrimination": {
            k: [r["action_discrimination"]["student"] for r in v] for k, v in runs.items()
        },
        "sigma_error_correlation": {
            k: [r["sigma_error_correlation"]["student"] for r in v] for k, v in runs.items()
        },
        "seconds_per_window": {
            k: [r["latency"]["student"]["seconds_per_window"] for r in v] for k, v in runs.items()
        },
        "copy_last_baseline": runs["sdpa"][0]["baselines"]["copy_last"],
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(per_tau, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
