"""World-model latency: K candidates x H steps with the distilled student, teacher vs student, FLOP/s.

    python benchmarks/latency/wm_latency.py --threads 2 --json wm_latency.json
    python benchmarks/latency/wm_latency.py --ckpt weights/wm_student.pt  # a trained checkpoint, not random
    python benchmarks/latency/wm_latency.py --sizes tiny,96x4x2,64x4x2 --student-steps 2 --no-train \\
        --fp32-only

Latency does not depend on the weights' values, so without --ckpt the registry's tiny/small CDiT (64x64
frames, 16x16x4 latents) and a VAE of `--vae-channels` (16 = the shipped one's width) are timed with
random weights. Each configuration is timed `--reps` times after a warm-up; the median is reported. A size
is a registry name or a custom shape `HIDDENxDEPTHxHEADS` (e.g. 64x4x2: the tiny CDiT's layout, narrower),
to see what shrinking the model buys. Achieved FLOP/s use FLOPs counted by torch.utils.flop_counter for
one rollout, against a dense matmul peak measured in the same run (fp32 and bf16, 2048^3). Also times one
training step fp32 vs bf16 autocast (the basis of the --bf16 choice).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import torch
from torch.utils.flop_counter import FlopCounterMode

from robot_nav.imagination.cdit import CDiT, CDiTConfig, cdit_config
from robot_nav.imagination.data import ActionStats
from robot_nav.imagination.rollout import WorldModel
from robot_nav.imagination.vae import VAE, VAEConfig


def size_config(size: str) -> CDiTConfig:
    """A registry size ("tiny") or a custom shape "HIDDENxDEPTHxHEADS" ("64x4x2")."""
    parts = size.split("x")
    if len(parts) == 3 and all(p.isdigit() for p in parts):
        hidden, depth, heads = map(int, parts)
        return cdit_config("tiny", hidden_size=hidden, depth=depth, num_heads=heads)
    return cdit_config(size)


def matmul_peak(dtype: torch.dtype, n: int = 2048, reps: int = 5) -> float:
    a, b = torch.randn(n, n, dtype=dtype), torch.randn(n, n, dtype=dtype)
    a @ b
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        a @ b
        ts.append(time.perf_counter() - t)
    return 2 * n**3 / min(ts)


def time_rollout(wm: WorldModel, K: int, H: int, S: int, steps: int, reps: int) -> tuple[float, list[float]]:
    ctx = torch.rand(wm.m, 4, 64, 64) * 2 - 1
    acts = torch.zeros(K, H, 4)
    acts[..., 0], acts[..., 3] = 0.02, 1.0
    acts[:, :, 2] = torch.linspace(-0.2, 0.2, K)[:, None]
    text = torch.randn(384)
    wm.rollout(ctx, acts, text, samples=S, steps=steps)  # warm-up
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        wm.rollout(ctx, acts, text, samples=S, steps=steps, decode_every=2)
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), ts


def time_parts(wm: WorldModel, K: int, H: int, S: int, steps: int, reps: int) -> dict[str, float]:
    """Median seconds of the three parts of a rollout: encode context, denoise (CDiT), decode (VAE)."""
    ctx = torch.rand(wm.m, 4, 64, 64) * 2 - 1
    acts = torch.zeros(K * S, H, 4)
    acts[..., 3] = 1.0
    text = torch.randn(K * S, 384)
    enc, den, dec = [], [], []
    for _ in range(reps):
        t0 = time.perf_counter()
        lat = wm.encode_frames(ctx)
        t1 = time.perf_counter()
        z = wm.rollout_latents(lat[None].expand(K * S, *lat.shape), acts, text, steps)
        t2 = time.perf_counter()
        wm.decode_latents(z[:, 1::2].flatten(0, 1))
        t3 = time.perf_counter()
        enc.append(t1 - t0)
        den.append(t2 - t1)
        dec.append(t3 - t2)
    return {
        "encode_s": statistics.median(enc),
        "denoise_s": statistics.median(den),
        "decode_s": statistics.median(dec),
    }


def rollout_flops(wm: WorldModel, K: int, H: int, S: int, steps: int) -> int:
    ctx = torch.rand(wm.m, 4, 64, 64)
    acts = torch.zeros(K, H, 4)
    acts[..., 3] = 1.0
    with FlopCounterMode(display=False) as fc:
        wm.rollout(ctx, acts, torch.randn(384), samples=S, steps=steps, decode_every=2)
    return fc.get_total_flops()


def train_step_time(size: str, bf16: bool, batch: int = 32, reps: int = 3) -> float:
    from robot_nav.imagination.cdit import Conditioning
    from robot_nav.imagination.diffusion import diffusion_loss

    m = CDiT(size_config(size))
    opt = torch.optim.AdamW(m.parameters(), 1e-4)
    x, ctx = torch.randn(batch, 4, 16, 16), torch.randn(batch, 4, 4, 16, 16)
    cond = Conditioning(
        torch.randn(batch, 5),
        torch.ones(batch),
        torch.zeros(batch, dtype=torch.long),
        torch.randn(batch, 384),
    )
    ts = []
    for i in range(reps + 1):
        t = time.perf_counter()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            kv = m.encode_context(ctx)
            loss = diffusion_loss(lambda z, tt, kv=kv: m.forward_kv(z, tt, cond, kv), x)
        opt.zero_grad()
        loss.backward()
        opt.step()
        if i:
            ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--sizes", default="tiny,small", help="registry names or HIDDENxDEPTHxHEADS shapes")
    ap.add_argument("--K", type=int, default=8)
    ap.add_argument("--H", type=int, default=4)
    ap.add_argument("--student-steps", type=int, default=4)
    ap.add_argument("--teacher-steps", type=int, default=50)
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--ckpt", default="", help="time a trained world-model/student checkpoint instead")
    ap.add_argument("--no-train", action="store_true", help="skip the training-step timing")
    ap.add_argument("--fp32-only", action="store_true", help="skip bf16 (no bf16 units: slower)")
    ap.add_argument("--vae-channels", type=int, default=16, help="VAE base width (shipped: 16)")
    ap.add_argument("--json", default="")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    out: dict = {
        "threads": a.threads,
        "K": a.K,
        "H": a.H,
        "student_steps": a.student_steps,
        "teacher_steps": a.teacher_steps,
        "torch": torch.__version__,
    }
    with torch.no_grad():
        out["peak_flops"] = {"fp32": matmul_peak(torch.float32), "bf16": matmul_peak(torch.bfloat16)}
    results = {}
    sizes = ["ckpt"] if a.ckpt else a.sizes.split(",")
    for size in sizes:
        for dtype in (torch.float32,) if a.fp32_only else (torch.float32, torch.bfloat16):
            if a.ckpt:
                from robot_nav.imagination.checkpoint import load_world_model

                wm = load_world_model(a.ckpt, dtype=dtype)
            else:
                vae = VAE(VAEConfig(base_channels=a.vae_channels))
                wm = WorldModel(vae, CDiT(size_config(size)), ActionStats.default(), a.student_steps, dtype)
            dn = "bf16" if dtype == torch.bfloat16 else "fp32"
            peak = out["peak_flops"][dn]
            for S in (1, 2):
                med, ts = time_rollout(wm, a.K, a.H, S, a.student_steps, a.reps)
                flops = rollout_flops(wm, a.K, a.H, S, a.student_steps)
                results[f"{size}/{dn}/S{S}"] = {
                    "student_s": med, "all_s": [round(t, 4) for t in ts], "gflop": flops / 1e9,
                    "achieved_flops": flops / med, "fraction_of_matmul_peak": flops / med / peak,
                    "meets_0.25s": med < 0.25,
                    **time_parts(wm, a.K, a.H, S, a.student_steps, max(1, a.reps // 2)),
                }  # fmt: skip
            t_teacher, _ = time_rollout(wm, a.K, a.H, 1, a.teacher_steps, 1)
            results[f"{size}/{dn}/S1"]["teacher_s"] = t_teacher
            results[f"{size}/{dn}/S1"]["teacher_over_student"] = (
                t_teacher / results[f"{size}/{dn}/S1"]["student_s"]
            )
            print(
                json.dumps(
                    {f"{size}/{dn}": {k: v for k, v in results.items() if k.startswith(f"{size}/{dn}")}}
                ),
                flush=True,
            )
    out["rollout"] = results
    if not a.no_train and not a.ckpt:
        out["train_step_s_batch32"] = {
            s: {"fp32": train_step_time(s, False), "bf16_autocast": train_step_time(s, True)} for s in sizes
        }
    text = json.dumps(out, indent=1)
    print(text)
    if a.json:
        with open(a.json, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
