"""Open-loop comparison of world-model samplers (checkpoint x DDIM steps) on held-out windows, paired by seed.

Every (split, seed, model) is one `robot-nav eval-wm` run (`run_eval_wm`) written to
`<out>/<split>_s<seed>_<label>.json`; runs that exist are skipped (rerun the command to resume). The same
seed gives every model the same windows and the same initial noise, so the models differ only in the
sampler. The table reports, per split and model, the mean over seeds of PSNR and depth AbsRel at tau 1 and 4,
the action discrimination (other window / mirrored) and the sigma_A-vs-error correlation (Pearson /
Spearman), with the per-seed Pearson values: one seed's correlation moves by ~0.1-0.2 with the noise draw.

    robot-nav collect --split val_seen --frames 1200 --out /tmp/wm_vs
    robot-nav collect --split val_unseen --frames 1200 --out /tmp/wm_vu
    python benchmarks/world_model/wm_sampler_steps.py --seeds 0,1,2 \
        --data val_seen=/tmp/wm_vs,val_unseen=/tmp/wm_vu \
        --model student4_at4=weights/wm_student.pt --model student4_at2=weights/wm_student.pt:2 \
        --model student2_at2=weights/wm_student_2step.pt --out benchmarks/results/world_model/sampler_steps
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path
from typing import Any

from robot_nav.errors import ConfigError


def parse_model(text: str) -> tuple[str, str, int | None]:
    """ "label=ckpt[:steps]" -> (label, ckpt, steps or None)."""
    label, sep, rest = text.partition("=")
    if not sep or not label or not rest:
        raise ConfigError(f"--model must be LABEL=CKPT[:STEPS], got {text!r}")
    ckpt, colon, steps = rest.rpartition(":")
    if not colon or not steps.isdigit():
        return label, rest, None
    return label, ckpt, int(steps)


def parse_data(text: str) -> dict[str, str]:
    out = {}
    for part in text.split(","):
        split, sep, path = part.partition("=")
        if not sep or not split or not path:
            raise ConfigError(f"--data must be SPLIT=DIR[,SPLIT=DIR...], got {text!r}")
        out[split] = path
    return out


def run_all(
    data: dict[str, str], models: list[tuple[str, str, int | None]], seeds: list[int], out: Path, windows: int
) -> None:
    from robot_nav.imagination.evaluate import EvalConfig, run_eval_wm

    out.mkdir(parents=True, exist_ok=True)
    for split, path in data.items():
        for seed in seeds:
            for label, ckpt, steps in models:
                dst = out / f"{split}_s{seed}_{label}.json"
                if dst.is_file():
                    continue
                cfg = EvalConfig(
                    data=path, ckpt=ckpt, ckpt_steps=steps, split=split, windows=windows, seed=seed,
                    json_out=str(dst),
                )  # fmt: skip
                run_eval_wm(cfg)
                print(f"wrote {dst}", flush=True)


def summarise(out: Path, splits: list[str], labels: list[str], seeds: list[int]) -> dict[str, Any]:
    table: dict[str, Any] = {}
    for split in splits:
        for label in labels:
            runs = []
            for seed in seeds:
                f = out / f"{split}_s{seed}_{label}.json"
                if f.is_file():
                    runs.append(json.loads(f.read_text()))
            if not runs:
                continue
            student = [r["model"]["student"] for r in runs]
            sigma = [r["sigma_error_correlation"]["student"] for r in runs]
            disc = [r["action_discrimination"]["student"] for r in runs]
            latency = [r["latency"]["student"] for r in runs]
            row = {
                "seeds": len(runs),
                "steps": runs[0]["latency"]["student"]["steps"],
                "ckpt": runs[0]["config"]["ckpt"],
                "psnr_tau1": statistics.mean(s[0]["psnr"] for s in student),
                "psnr_tau4": statistics.mean(s[-1]["psnr"] for s in student),
                "abs_rel_tau1": statistics.mean(s[0]["abs_rel"] for s in student),
                "abs_rel_tau4": statistics.mean(s[-1]["abs_rel"] for s in student),
                "discrimination_other": statistics.mean(d["other_window"] for d in disc),
                "discrimination_mirrored": statistics.mean(d["mirrored"] for d in disc),
                "sigma_pearson": statistics.mean(c["pearson"] for c in sigma),
                "sigma_spearman": statistics.mean(c["spearman"] for c in sigma),
                "sigma_pearson_per_seed": [c["pearson"] for c in sigma],
                "seconds_per_window": statistics.mean(lat["seconds_per_window"] for lat in latency),
            }
            table.setdefault(split, {})[label] = row
    return table


def markdown(table: dict[str, Any]) -> str:
    lines = [
        "| split | model | steps | seeds | PSNR tau 1 / 4 [dB] | depth AbsRel tau 1 / 4 | "
        "discrimination other / mirrored | sigma_A vs error Pearson / Spearman (Pearson per seed) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for split, rows in table.items():
        for label, r in rows.items():
            per = ", ".join(f"{p:.2f}" for p in r["sigma_pearson_per_seed"])
            lines.append(
                f"| {split} | {label} | {r['steps']} | {r['seeds']} | "
                f"{r['psnr_tau1']:.2f} / {r['psnr_tau4']:.2f} "
                f"| {r['abs_rel_tau1']:.3f} / {r['abs_rel_tau4']:.3f} | {r['discrimination_other']:.2f} / "
                f"{r['discrimination_mirrored']:.2f} | {r['sigma_pearson']:.2f} / {r['sigma_spearman']:.2f} "
                f"({per}) |"
            )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", required=True, help="SPLIT=DIR[,SPLIT=DIR...] (from `robot-nav collect`)")
    p.add_argument("--model", action="append", required=True, help="LABEL=CKPT[:STEPS] (repeatable)")
    p.add_argument("--seeds", default="0,1,2", help="comma-separated eval seeds")
    p.add_argument("--windows", type=int, default=64)
    p.add_argument("--out", type=Path, required=True, help="directory of the per-run JSONs + summary.json")
    p.add_argument("--summary-only", action="store_true", help="tabulate the runs in --out, run nothing")
    args = p.parse_args(argv)
    try:
        data = parse_data(args.data)
        models = [parse_model(m) for m in args.model]
        seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    except (ConfigError, ValueError) as exc:
        p.error(str(exc))
    if not args.summary_only:
        run_all(data, models, seeds, args.out, args.windows)
    table = summarise(args.out, list(data), [m[0] for m in models], seeds)
    if not table:
        raise SystemExit(f"no runs in {args.out}")
    (args.out / "summary.json").write_text(json.dumps(table, indent=2) + "\n")
    print(markdown(table))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
