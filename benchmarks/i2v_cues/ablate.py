"""Which cues carry the instruction into the I2V value? Refit the head per cue set and target on the
train split's views, score every head on val_seen (selection) and val_unseen (reported).

    python benchmarks/i2v_cues/ablate.py --views /tmp/i2v_views --inputs true_frames \
        --out benchmarks/results/i2v_cues

Reads `<views>/<inputs>_{train,val_seen,val_unseen}.npz` (written by `render.py`). Rows: the current
(legacy, progress-fitted) head as shipped before, refits of the legacy cue set, the all-cue head on both
targets, the all-cue head with each cue dropped, and language-only heads. For true frames a last row
refits the all-cue head on the language cues of the full-resolution render (resolution check). Metrics
(`robot_nav.value.train.head_metrics`): pixel AUC of Pi for the goal-region label, pixel correlation with
geodesic progress, and the same per view (mean Pi). The headline rows carry 95 % CIs from resampling
val_unseen scenes (`--boot`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from robot_nav.value.head import CUE_NAMES, LEGACY_CUES, legacy_head_path, load_head
from robot_nav.value.train import I2VFitConfig, auc, fit_head, head_metrics, load_views, target_of


def _rows(target: str) -> list[tuple[str, str, tuple[str, ...]]]:
    rows = [
        ("legacy cues, progress (refit)", "progress", LEGACY_CUES),
        (f"legacy cues, {target}", target, LEGACY_CUES),
        ("all cues, progress", "progress", CUE_NAMES),
        ("all cues, blend", "blend", CUE_NAMES),
        ("all cues, goal_region", "goal_region", CUE_NAMES),
    ]
    rows += [(f"all - {c}, {target}", target, tuple(x for x in CUE_NAMES if x != c)) for c in CUE_NAMES]
    rows += [
        (f"language only (A, G, L, R), {target}", target, CUE_NAMES[:4]),
        (f"goal cue only, {target}", target, ("goal",)),
        (f"goal + room + traversability, {target}", target, ("goal", "room", "traversability")),
    ]
    return rows


def _with_target(samples, target: str):
    return [dataclasses.replace(s, target=target_of(target, s.progress, s.region)) for s in samples]


def _native(samples):
    """The same views with the four language channels from the full-resolution render."""
    out = []
    for s in samples:
        cues = s.cues.copy()
        cues[:4] = np.where(s.valid[None], s.native_alignment, 0.0)
        out.append(dataclasses.replace(s, cues=cues))
    return out


def _boot_auc(head, samples, n: int, seed: int = 0, stride: int = 4) -> tuple[float, float]:
    """95 % CI of the pixel AUC for the goal region, resampling scenes (every `stride`-th pixel per axis)."""
    samples = [
        dataclasses.replace(
            s, valid=s.valid[::stride, ::stride], region=s.region[::stride, ::stride], cues=s.cues
        )
        for s in samples
    ]
    pi = head.confidence(np.stack([s.cues for s in samples]))[:, ::stride, ::stride]
    scenes = sorted({s.scene for s in samples})
    idx = {sc: [i for i, s in enumerate(samples) if s.scene == sc] for sc in scenes}
    rng = np.random.default_rng(seed)
    vals = []
    for _ in range(n):
        pick = [i for sc in rng.choice(scenes, len(scenes)) for i in idx[sc]]
        m = np.stack([samples[i].valid for i in pick])
        r = np.stack([samples[i].region for i in pick])
        a = auc(pi[pick][m], r[m])
        if np.isfinite(a):
            vals.append(a)
    lo, hi = np.percentile(vals, [2.5, 97.5]) if vals else (float("nan"), float("nan"))
    return float(lo), float(hi)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--views", type=Path, required=True)
    ap.add_argument("--inputs", choices=("true_frames", "imagined"), required=True)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/i2v_cues"))
    ap.add_argument(
        "--current", type=Path, default=None, help="the head to compare against (default: legacy)"
    )
    ap.add_argument("--boot", type=int, default=200, help="scene resamples for the headline CIs")
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument(
        "--target", choices=("goal_region", "blend"), default="goal_region", help="target of the cue ablation"
    )
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    data = {sp: load_views(a.views / f"{a.inputs}_{sp}.npz")[0] for sp in ("train", "val_seen", "val_unseen")}
    current, _ = load_head(a.current or legacy_head_path())
    results: list[dict] = []

    def score(name: str, head, target: str | None, cues, fit: dict | None, views=None) -> None:
        views = views or data
        row = {"row": name, "target": target, "cues": list(cues), "head": head.describe()}
        for sp in ("val_seen", "val_unseen"):
            row[sp] = head_metrics(head, views[sp])
        if fit is not None:
            row["bce_fit"] = fit["bce_fit"]
            row["cue_target_corr_fit"] = fit["cue_target_corr_fit"]
        results.append(row)
        m = row["val_seen"]
        print(
            f"{name:45s} val_seen auc {m['auc_region']:.3f} view {m['view_auc_region']:.3f} "
            f"corr {m['corr_progress']:+.3f}",
            flush=True,
        )
        return head

    label = "current head (legacy, progress)" if a.current is None else f"current head ({a.current.name})"
    score(label, current, None, current.cue_names, None)
    heads = {}
    for name, target, cues in _rows(a.target):
        cfg = I2VFitConfig(target=target, head_cues=cues, steps=a.steps, inputs=a.inputs)
        head, fit = fit_head(_with_target(data["train"], target), cfg, fit_uncertainty=a.inputs == "imagined")
        heads[name] = score(name, head, target, cues, fit)
    if all(s.native_alignment is not None for sp in data.values() for s in sp):
        nat = {sp: _native(v) for sp, v in data.items()}
        cfg = I2VFitConfig(target=a.target, head_cues=CUE_NAMES, steps=a.steps, inputs=a.inputs)
        head, fit = fit_head(_with_target(nat["train"], a.target), cfg)
        score(f"all cues, {a.target}, language at full res", head, a.target, CUE_NAMES, fit, nat)
        for sp in ("val_seen", "val_unseen"):  # the goal cue alone, at both resolutions
            for label, views in (("64 px", data[sp]), ("full res", nat[sp])):
                m = np.stack([s.valid for s in views])
                g = np.stack([s.cues[1] for s in views])
                r = np.stack([s.region for s in views])
                results.append(
                    {"row": f"goal cue alone ({label})", "split": sp, "auc_region": auc(g[m], r[m])}
                )
    # headline CIs on val_unseen
    ci = {}
    for name, head in (
        ("current", current),
        ("all cues, goal_region", heads["all cues, goal_region"]),
        ("all cues, blend", heads["all cues, blend"]),
    ):
        ci[name] = _boot_auc(head, data["val_unseen"], a.boot)
    out = {
        "inputs": a.inputs,
        "views": {sp: len(v) for sp, v in data.items()},
        "scenes": {sp: len({s.scene for s in v}) for sp, v in data.items()},
        "rows": results,
        "val_unseen_auc_region_ci95": ci,
        "seconds": round(time.perf_counter() - t0, 1),
    }
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / f"{a.inputs}.json").write_text(json.dumps(out, indent=1) + "\n")
    (a.out / f"{a.inputs}.md").write_text(_table(out) + "\n")
    print(_table(out))
    return 0


def _cells(m: dict) -> str:
    top = m.get("heading_top1")
    head = f"{top:.3f} / {m['heading_regret']:.3f}" if top is not None else "-"
    return (
        f"{m['auc_region']:.3f} / {m['view_auc_region']:.3f} | {m['within_view_corr_progress']:+.3f} | "
        f"{m['corr_progress']:+.3f} | {head}"
    )


def _table(out: dict) -> str:
    lines = [
        f"inputs: {out['inputs']}; views {out['views']}; scenes {out['scenes']}",
        "",
        "AUC: goal region, pixel / view. corr: Pi with geodesic progress, within view (mean) and pooled "
        "pixels. heading: top-1 / regret of the best-valued heading among the headings of one pose.",
        "",
        "| head | fitted shares | val_seen AUC | within corr | px corr | heading "
        "| val_unseen AUC | within corr | px corr | heading |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in out["rows"]:
        if "val_seen" not in r:
            continue
        w = ", ".join(f"{k[:4]} {v:.2f}" for k, v in r["head"]["weights"].items())
        lines.append(f"| {r['row']} | {w} | {_cells(r['val_seen'])} | {_cells(r['val_unseen'])} |")
    for r in out["rows"]:
        if "split" in r:
            lines.append(f"\n{r['row']}, {r['split']}: pixel AUC {r['auc_region']:.3f}")
    for k, (lo, hi) in out["val_unseen_auc_region_ci95"].items():
        lines.append(f"\nval_unseen pixel AUC 95 % CI (scene resampling), {k}: [{lo:.3f}, {hi:.3f}]")
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
