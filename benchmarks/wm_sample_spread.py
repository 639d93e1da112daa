"""How far a world model's samples spread: sigma_A and the decoded per-pixel spreads the I2V head reads.

The I2V head's uncertainty cue is the per-pixel spread of the decoded frames across the S rollout samples,
and the head's weights were fitted on one world model's spreads. A model whose samples spread less (or
more) shifts that cue. For every checkpoint, on the same held-out windows with the same seed, prints the
mean over windows of: sigma_A (latent std across samples, the gate's input), the depth spread [m] and the
RGB spread (per-pixel std across the S decoded samples, averaged over pixels and tau).

    python benchmarks/wm_sample_spread.py --data /tmp/wm_vs --windows 64 --samples 2 \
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
    B, S = b.actions.shape[0], samples
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        ctx = wm.encode_frames(b.frames[:, :m]).repeat_interleave(S, 0)
        lat = wm.rollout_latents(
            ctx, b.actions.repeat_interleave(S, 0), b.text.repeat_interleave(S, 0), None, gen
        )  # (B*S, H, C, h, w)
        lat = lat.view(B, S, H, *lat.shape[2:])
        rgb, depth = wm.decode_latents(lat.flatten(0, 2))  # (B*S*H, 3, R, R), (B*S*H, R, R)
    rgb = rgb.view(B, S, H, *rgb.shape[1:]).float()
    depth = depth.view(B, S, H, *depth.shape[1:]).float()
    return {
        "sample_steps": wm.sample_steps,
        "windows": B,
        "sigma_a": float(lat.float().std(1).mean()),
        "depth_spread_m": float(depth.std(1).mean()),
        "rgb_spread": float(rgb.std(1).mean()),
        "depth_mean_m": float(depth.mean()),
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
