"""How far a world model's samples spread: sigma_A and the decoded per-pixel spreads the I2V head reads.

The I2V head's uncertainty cue is the per-pixel spread of the decoded frames across the S rollout samples,
and the head's weights were fitted on one world model's spreads. A model whose samples spread less (or
more) shifts that cue. For every checkpoint, on the same held-out windows with the same seed, prints the
mean over windows of: sigma_A (latent std across samples, the gate's input), the depth spread [m] and the
RGB spread (per-pixel std across the S decoded samples, averaged over pixels and the decoded tau), all from
`WorldModel.rollout` exactly as the imagination term calls it (decode_every 2).

    python benchmarks/world_model/wm_sample_spread.py --data /tmp/wm_vs --windows 64 --samples 2 \
        weights/wm_student.pt weights/wm_student_2step.pt --json spread.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch


def spread(ckpt: str, data: str, windows: int, samples: int, seed: int) -> dict[str, float]:
    from robot_nav.imagination.checkpoint import load_world_model
    from robot_nav.imagination.data import WindowDataset, collate_windows
    from robot_nav.imagination.rollout import inference_dtype

    wm = load_world_model(ckpt, dtype=inference_dtype(None))
    m, H = wm.m, wm.cdit.config.horizon
    ds = WindowDataset(data, m, H, seed=seed, epochs=1, stride=wm.cdit.config.frame_stride)
    b = collate_windows([w for _, w in zip(range(windows), ds, strict=False)])
    gen = torch.Generator().manual_seed(seed)
    sig, rgb_s, depth_s, depth_m = [], [], [], []
    for i in range(b.actions.shape[0]):  # the agent's call: one context, K candidates (here 1), S samples
        res = wm.rollout(b.frames[i, :m], b.actions[i : i + 1], b.text[i], samples=samples, generator=gen)
        sig.append(float(res.sigma.mean()))
        rgb_s.append(float(res.rgb_spread.mean()))
        depth_s.append(float(res.depth_spread.mean()))
        depth_m.append(float(res.depth.mean()))
    n = len(sig)
    return {
        "sample_steps": wm.sample_steps,
        "windows": n,
        "sigma_a": sum(sig) / n,
        "depth_spread_m": sum(depth_s) / n,
        "rgb_spread": sum(rgb_s) / n,
        "depth_mean_m": sum(depth_m) / n,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("ckpts", nargs="+", help="world-model / student checkpoints")
    p.add_argument("--data", required=True, help="held-out data directory (`robot-nav collect`)")
    p.add_argument("--windows", type=int, default=64)
    p.add_argument("--samples", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    if args.samples < 2:
        p.error("--samples must be >= 2 (a spread needs two samples)")
    rows = {c: spread(c, args.data, args.windows, args.samples, args.seed) for c in args.ckpts}
    for c, r in rows.items():
        print(
            f"{c}: steps {r['sample_steps']}, sigma_A {r['sigma_a']:.4f}, "
            f"depth spread {r['depth_spread_m']:.4f} m "
            f"(mean depth {r['depth_mean_m']:.2f} m), RGB spread {r['rgb_spread']:.4f}"
        )
    if args.json is not None:
        args.json.write_text(
            json.dumps({"data": args.data, "seed": args.seed, "rows": rows}, indent=2) + "\n"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
