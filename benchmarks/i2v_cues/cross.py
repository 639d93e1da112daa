"""Heads fitted on IMAGINED frames, scored on the TRUE-frame val caches (the ones with several headings per
pose), for the decision-like heading metrics that imagined caches (one rollout per pose) do not have.

    python benchmarks/i2v_cues/cross.py --views /tmp/i2v_views --out benchmarks/results/i2v_cues

The true frames have no rollout spread (uncertainty cue 0), so this scores the heads' other cues only.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from robot_nav.value.head import CUE_NAMES, default_head_path, legacy_head_path, load_head
from robot_nav.value.train import I2VFitConfig, fit_head, load_views


def pose_regrets(head, views) -> np.ndarray:
    """Per pose (heading group): best mean progress over its headings minus that of the best-valued one."""
    pi = head.confidence(np.stack([s.cues for s in views]))
    groups: dict[int, list[int]] = {}
    for i, s in enumerate(views):
        if s.group >= 0 and s.valid.any():
            groups.setdefault(s.group, []).append(i)
    out = []
    for g in sorted(groups):
        idx = groups[g]
        if len(idx) < 2:
            continue
        v_pi = np.array([pi[i][views[i].valid].mean() for i in idx])
        v_prog = np.array([views[i].progress[views[i].valid].mean() for i in idx])
        out.append(v_prog.max() - v_prog[int(np.argmax(v_pi))])
    return np.array(out)


def paired_ci(diff: np.ndarray, n: int = 2000, seed: int = 0) -> tuple[float, float, float]:
    """Mean and 95 % bootstrap CI of a paired difference, resampling poses."""
    rng = np.random.default_rng(seed)
    boots = [diff[rng.integers(0, len(diff), len(diff))].mean() for _ in range(n)]
    lo, hi = np.percentile(boots, [2.5, 97.5])
    return float(diff.mean()), float(lo), float(hi)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--views", type=Path, required=True)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/i2v_cues"))
    ap.add_argument("--shipped", type=Path, default=None, help="default: weights/i2v_head.safetensors")
    a = ap.parse_args(argv)
    from robot_nav.value.train import head_metrics

    heads = {
        "current head (legacy, progress)": load_head(legacy_head_path())[0],
        "shipped head": load_head(a.shipped or default_head_path())[0],
    }
    for target in ("goal_region", "blend", "progress"):
        train, _ = load_views(a.views / "imagined_train.npz", target)
        cfg = I2VFitConfig(target=target, head_cues=CUE_NAMES, inputs="imagined")
        heads[f"all cues, {target} (imagined fit)"] = fit_head(train, cfg, fit_uncertainty=True)[0]
    rows = []
    for split in ("val_seen", "val_unseen"):
        views, _ = load_views(a.views / f"true_frames_{split}.npz")
        for name, head in heads.items():
            m = head_metrics(head, views)
            rows.append({"row": name, "split": split, "head": head.describe(), **m})
            print(
                f"{split:10s} {name:40s} AUC {m['auc_region']:.3f} "
                f"within {m['within_view_corr_progress']:+.3f} "
                f"heading top1 {m['heading_top1']:.3f} regret {m['heading_regret']:.3f} "
                f"({m['heading_groups']} poses)",
                flush=True,
            )
        base = pose_regrets(heads["current head (legacy, progress)"], views)
        for name in list(heads)[1:]:
            mean, lo, hi = paired_ci(pose_regrets(heads[name], views) - base)
            rows.append({"row": name, "split": split, "regret_minus_current": [mean, lo, hi]})
            print(f"{split:10s} {name:40s} regret - current {mean:+.3f} [{lo:+.3f}, {hi:+.3f}]", flush=True)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "imagined_heads_on_true_frames.json").write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
