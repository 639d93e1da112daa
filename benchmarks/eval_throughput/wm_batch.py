"""What batching across episodes buys the learned parts: CPU time per episode-decision of the shipped world
model's rollout (K=8 candidates x S=2 samples, H=4) when E episodes' requests run as one `rollout_many`
call, the VAE encoding of one new frame per episode, and the language patch encoder on one observation per
episode; whether the batched results equal the one-at-a-time ones (max |difference|); and the share of a
single rollout's CPU time per torch op (`rollout_op_share`, torch.profiler self CPU time).

    python benchmarks/eval_throughput/wm_batch.py --episodes 1,2,4,8 --repeats 3 \
        --out benchmarks/results/eval_throughput/wm_batch.json

One torch thread (an eval worker's setting); CPU time of this process (`time.process_time`).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from robot_nav.machine import cpu_model


def _cpu_per(fn, repeats: int) -> float:
    fn()  # warm-up
    t = time.process_time()
    for _ in range(repeats):
        fn()
    return (time.process_time() - t) / repeats


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", default="1,2,4,8")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/eval_throughput/wm_batch.json"))
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    from robot_nav.imagination.checkpoint import load_world_model
    from robot_nav.imagination.rollout import RolloutRequest, inference_dtype
    from robot_nav.language.vision import LanguageScorer, prepare_images
    from robot_nav.paths import default_wm_weights

    dtype = inference_dtype(None)
    wm = load_world_model(default_wm_weights(), dtype=dtype)
    R = 64
    torch.manual_seed(0)
    n_max = max(int(e) for e in args.episodes.split(","))
    ctxs = [wm.encode_frames(torch.rand(wm.m, 4, R, R) * 2 - 1) for _ in range(n_max)]
    acts = [torch.randn(8, 4, 4) * 0.1 + torch.tensor([0.1, 0.0, 0.0, 1.0]) for _ in range(n_max)]
    texts = [torch.randn(384) for _ in range(n_max)]

    def requests(n: int) -> list[RolloutRequest]:
        return [
            RolloutRequest(ctxs[i], acts[i], texts[i], 2, None, 2, torch.Generator().manual_seed(i))
            for i in range(n)
        ]

    scorer = LanguageScorer.from_weights()
    model = scorer.model
    rows = []
    for n in (int(e) for e in args.episodes.split(",")):
        alone = [wm.rollout(r.context, r.actions, r.text, 2, None, 2, r.generator) for r in requests(n)]
        many = wm.rollout_many(requests(n))
        diff = max(float((a.latents - b.latents).abs().max()) for a, b in zip(alone, many, strict=True))
        diff_rgb = max(float((a.rgb - b.rgb).abs().max()) for a, b in zip(alone, many, strict=True))
        t_one = (
            _cpu_per(
                lambda n=n: [
                    wm.rollout(r.context, r.actions, r.text, 2, None, 2, r.generator) for r in requests(n)
                ],
                args.repeats,
            )
            / n
        )
        t_many = _cpu_per(lambda n=n: wm.rollout_many(requests(n)), args.repeats) / n
        frames = torch.rand(n, 4, R, R) * 2 - 1
        enc_one = _cpu_per(lambda n=n, f=frames: [wm.encode_frames(f[i : i + 1]) for i in range(n)], 5) / n
        enc_many = _cpu_per(lambda f=frames: wm.encode_frames(f), 5) / n
        z1 = torch.cat([wm.encode_frames(frames[i : i + 1]) for i in range(n)])
        enc_diff = float((z1 - wm.encode_frames(frames)).abs().max())
        imgs = prepare_images(
            np.random.default_rng(0).integers(0, 255, (n, 128, 128, 3), dtype=np.uint8), 128
        )
        with torch.inference_mode():
            pe_one = _cpu_per(lambda n=n, x=imgs: [model(x[i : i + 1]) for i in range(n)], 5) / n
            pe_many = _cpu_per(lambda x=imgs: model(x), 5) / n
            pe_diff = float((torch.cat([model(imgs[i : i + 1]) for i in range(n)]) - model(imgs)).abs().max())
        row = {
            "episodes": n,
            "rollout_cpu_s_per_episode": {"alone": round(t_one, 4), "batched": round(t_many, 4)},
            "rollout_speedup": round(t_one / t_many, 3),
            "rollout_max_abs_diff": {"latents": diff, "rgb": diff_rgb},
            "vae_encode_cpu_ms_per_frame": {
                "alone": round(1000 * enc_one, 2),
                "batched": round(1000 * enc_many, 2),
            },
            "vae_encode_max_abs_diff": enc_diff,
            "patch_encoder_cpu_ms_per_image": {
                "alone": round(1000 * pe_one, 2),
                "batched": round(1000 * pe_many, 2),
            },
            "patch_encoder_max_abs_diff": pe_diff,
        }
        rows.append(row)
        print(json.dumps(row), flush=True)
    # where one K=8 x S=2 rollout's CPU goes, by torch op (self CPU time, torch.profiler)
    from torch.profiler import ProfilerActivity, profile

    r0 = requests(1)[0]
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        wm.rollout(r0.context, r0.actions, r0.text, 2, None, 2, r0.generator)
    ops = sorted(prof.key_averages(), key=lambda e: -e.self_cpu_time_total)
    total = sum(e.self_cpu_time_total for e in ops)
    op_share = {e.key: round(e.self_cpu_time_total / total, 4) for e in ops[:12]}
    print(json.dumps(op_share), flush=True)
    out = {
        "command": "python " + " ".join(sys.argv),
        "rollout_op_share": op_share,
        "cpu_model": cpu_model(),
        "dtype": str(dtype),
        "note": "CPU time of one process, one torch thread, on a machine shared with other jobs",
        "rows": rows,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
