"""Render the view caches the cue-ablation benchmark fits and scores (train / val_seen / val_unseen).

    python benchmarks/i2v_cues/render.py --inputs true_frames --out /tmp/i2v_views \
        --train 32x6 --val 20x6 --headings 4 --seed 0

One `.npz` per split (`robot_nav.value.train.save_views`): the seven cues of every view, both per-pixel
targets (goal region, geodesic progress) and, for true frames, the language cues of the full-resolution
render. With `--headings N` (true frames) every sampled pose is rendered at N headings evenly spaced
around the path heading (the decision-like heading metrics of `head_metrics`). The fit reads only the
train cache; val_seen selects, val_unseen is reported.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from robot_nav.value.train import I2VFitConfig, render_views, save_views


def _grid(text: str) -> tuple[int, int]:
    scenes, views = text.lower().split("x")
    return int(scenes), int(views)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--inputs", choices=("true_frames", "imagined"), required=True)
    ap.add_argument("--out", type=Path, required=True, help="folder for <inputs>_<split>.npz")
    ap.add_argument("--train", type=_grid, default=(16, 8), help="SCENESxVIEWS of the train split")
    ap.add_argument("--val", type=_grid, default=(8, 8), help="SCENESxVIEWS of val_seen and val_unseen")
    ap.add_argument("--splits", default="train,val_seen,val_unseen")
    ap.add_argument("--wm-weights", default=None)
    ap.add_argument("--headings", type=int, default=1, help="true frames: headings rendered per pose")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    log = {}
    for split in a.splits.split(","):
        scenes, views = a.train if split == "train" else a.val
        cfg = I2VFitConfig(
            scenes=scenes,
            views=views,
            inputs=a.inputs,
            wm_weights=a.wm_weights,
            seed=a.seed,
            headings=a.headings,
        )
        t0 = time.perf_counter()
        samples, inputs = render_views(cfg, t0 + 1e9, print, split=split)
        path = a.out / f"{inputs}_{split}.npz"
        save_views(samples, path, inputs)
        log[split] = {
            "views": len(samples),
            "scenes": scenes,
            "views_per_scene": views,
            "seconds": round(time.perf_counter() - t0, 1),
            "file": str(path),
        }
        print(json.dumps({split: log[split]}), flush=True)
    (a.out / f"{a.inputs}_render.json").write_text(json.dumps(log, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
