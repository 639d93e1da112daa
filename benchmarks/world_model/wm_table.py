"""Markdown table of a `robot-nav eval-wm` JSON: per tau, RGB PSNR / SSIM and depth AbsRel / delta<1.25
for the student, the teacher (if evaluated), the VAE reconstruction ceiling and the two baselines.

    python benchmarks/world_model/wm_table.py benchmarks/results/world_model/eval_val_unseen.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def table(res: dict) -> str:
    rows = [(f"model: {k}", v) for k, v in res["model"].items()]
    if "vae_reconstruction" in res:
        rows.append(("VAE reconstruction (ceiling)", res["vae_reconstruction"]))
    rows += [(f"baseline: {k}", v) for k, v in res["baselines"].items()]
    out = [
        "| predictor | tau | PSNR [dB] | SSIM | depth AbsRel | depth d<1.25 |",
        "|---|---|---|---|---|---|",
    ]
    for name, per_tau in rows:
        for tau, m in zip(res["tau"], per_tau, strict=True):
            cells = f"{m['psnr']:.2f} | {m['ssim']:.3f} | {m['abs_rel']:.3f} | {m['delta_125']:.3f}"
            out.append(f"| {name} | {tau} | {cells} |")
    out.append("")
    for name, d in res.get("action_discrimination", {}).items():
        out.append(f"action discrimination ({name}): {json.dumps(d)}")
    for name, d in res.get("sigma_error_correlation", {}).items():
        out.append(f"sigma_A vs error ({name}): pearson {d['pearson']:.3f}, spearman {d['spearman']:.3f}")
    for name, d in res.get("latency", {}).items():
        out.append(f"eval cost ({name}): {json.dumps(d)}")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("json", type=Path)
    a = p.parse_args(argv)
    print(table(json.loads(a.json.read_text())))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
