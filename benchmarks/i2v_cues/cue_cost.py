"""What the four language cues cost per decision against the scorer's s alone: `alignment_cues` vs
`LanguageScorer.align` on K x H' = 16 frames of 64 x 64, interleaved in one process (median of --reps).

    python benchmarks/i2v_cues/cue_cost.py --threads 2 --reps 30 \
        --json benchmarks/results/i2v_cues/cue_cost.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
import torch

from robot_nav.language.vision import LanguageScorer
from robot_nav.value.head import alignment_cues

INSTRUCTION = "Walk past the sofa into the kitchen and stop next to the fridge."


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reps", type=int, default=30)
    ap.add_argument("--frames", type=int, default=16)
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    scorer = LanguageScorer.from_weights()
    rgb = torch.rand(a.frames, 3, 64, 64, generator=torch.Generator().manual_seed(0))
    alignment_cues(scorer, rgb, INSTRUCTION)  # warm-up (query, room bank)
    scorer.align(rgb, INSTRUCTION)
    t_s, t_cues = [], []
    for _ in range(a.reps):
        t0 = time.perf_counter()
        scorer.align(rgb, INSTRUCTION)
        t_s.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        alignment_cues(scorer, rgb, INSTRUCTION)
        t_cues.append(time.perf_counter() - t0)
    out = {
        "frames": a.frames,
        "threads": a.threads,
        "reps": a.reps,
        "scorer_align_s_median_ms": 1e3 * float(np.median(t_s)),
        "alignment_cues_median_ms": 1e3 * float(np.median(t_cues)),
        "machine": platform.processor() or platform.machine(),
        "load_average": os.getloadavg(),
    }
    print(json.dumps(out, indent=1))
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
