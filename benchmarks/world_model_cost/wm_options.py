"""CPU time of one world-model rollout with each attention kernel (`cdit.ATTENTION_KERNELS`), side by side
in one process, and how far each kernel's outputs are from the default's ("sdpa"); plus "sdpa_strided":
the flash kernel with the patch embedding's tokens left in the conv's strided layout (the conv's layout,
as at 470fdb2; same values), to time that bit-identical change in the same process.

    python benchmarks/world_model_cost/wm_options.py --rounds 6 --repeats 3 \
        --out benchmarks/results/world_model_cost/wm_options.json

The shipped model (one torch thread, the eval's inference dtype: bf16 where the CPU has bf16 matmuls), the
4 fixed requests of `wm_cost.py` (K=8 candidates x S=2 samples, H=4 model steps, the model's denoising
steps, every 2nd step decoded; seeded contexts, actions, texts, noise generators). Per round every kernel
rolls them out `repeats` times, the kernels' order alternating per round so that a change of load favours
none; CPU time = `time.process_time()` of those rollouts. Differences: max |a - b| of each output
(latents, decoded RGB in [0, 1], depth [m], sigma_A, spreads) against "sdpa", and the RMS of the latent
difference relative to the latents' RMS. `kernels`: CPU ms per attention call of the rollout's shapes
(16 rows, 4 heads of 32, 64 queries over 64 keys, 256 keys, 256 shared keys), with max |error| against
fp64 attention of the same bf16 inputs (flash is not exact either).
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve()
sys.path.insert(0, str(HERE.parents[2]))

FIELDS = ("latents", "rgb", "depth", "sigma", "rgb_spread", "depth_spread")


def _cpu_ms(fn, n: int) -> float:
    fn()
    t = time.process_time()
    for _ in range(n):
        fn()
    return round(1000 * (time.process_time() - t) / n, 3)


def kernels() -> dict:
    import torch
    import torch.nn.functional as F

    from robot_nav.imagination.cdit import bmm_attention

    torch.manual_seed(0)
    bf = torch.bfloat16
    out: dict[str, dict] = {}
    q = torch.randn(16, 64, 4, 32).to(bf).transpose(1, 2)  # (B, heads, N, d), as the model's views

    def err(o, k, v) -> float:
        ref = F.scaled_dot_product_attention(q.double(), k.double(), v.double())
        return float((o.double() - ref).abs().max())

    cases = {}
    for keys in (64, 256):
        cases[f"64x{keys}"] = (torch.randn(16, 4, keys, 32).to(bf), torch.randn(16, 4, keys, 32).to(bf))
    k1, v1 = torch.randn(1, 4, 256, 32).to(bf), torch.randn(1, 4, 256, 32).to(bf)
    cases["64x256_shared"] = (k1.expand(16, -1, -1, -1), v1.expand(16, -1, -1, -1))
    for name, (k, v) in cases.items():
        sd = F.scaled_dot_product_attention(q, k, v)
        bm = bmm_attention(q, k, v)
        out[name] = {
            "sdpa_ms": _cpu_ms(lambda k=k, v=v: F.scaled_dot_product_attention(q, k, v), 50),
            "bmm_ms": _cpu_ms(lambda k=k, v=v: bmm_attention(q, k, v), 50),
            "sdpa_err_vs_fp64": err(sd, k, v),
            "bmm_err_vs_fp64": err(bm, k, v),
            "bmm_vs_sdpa_max_diff": float((bm.float() - sd.float()).abs().max()),
        }
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--repeats", type=int, default=3, help="passes over the 4 requests per kernel and round")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    from robot_nav.imagination.cdit import ATTENTION_KERNELS, PatchEmbed
    from robot_nav.imagination.checkpoint import load_world_model
    from robot_nav.imagination.rollout import inference_dtype
    from robot_nav.machine import cpu_model
    from robot_nav.paths import default_wm_weights

    base = load_world_model(default_wm_weights(), dtype=inference_dtype(None))
    models = {k: base.with_attention(k) for k in ATTENTION_KERNELS}

    class StridedPatchEmbed(torch.nn.Module):
        """`PatchEmbed` with the conv's layout: the tokens a transposed view (features strided by N)."""

        def __init__(self, embed: PatchEmbed) -> None:
            super().__init__()
            self.proj = embed.proj

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return self.proj(x).flatten(2).transpose(1, 2)

    strided = copy.copy(
        base
    )  # the same VAE, stats and settings; a copy of the CDiT with the strided embedding
    strided.cdit = copy.deepcopy(base.cdit)
    strided.cdit.x_embedder = StridedPatchEmbed(strided.cdit.x_embedder)
    models["sdpa_strided"] = strided

    torch.manual_seed(0)
    cases = []
    for _ in range(4):
        ctx = base.encode_frames(torch.rand(base.m, 4, 64, 64) * 2 - 1)
        acts = torch.randn(8, 4, 4) * 0.1 + torch.tensor([0.1, 0.0, 0.0, 1.0])
        cases.append((ctx, acts, torch.randn(384)))

    def run(name: str) -> list:
        wm = models[name]
        return [
            wm.rollout(c, a, t, 2, None, 2, torch.Generator().manual_seed(i))
            for i, (c, a, t) in enumerate(cases)
        ]

    outputs = {k: run(k) for k in models}  # warm-up, and the outputs
    ms: dict[str, list[float]] = {k: [] for k in models}
    order = list(models)
    for r in range(args.rounds):
        for k in order if r % 2 == 0 else order[::-1]:
            t = time.process_time()
            for _ in range(args.repeats):
                run(k)
            ms[k].append(round(1000 * (time.process_time() - t) / (args.repeats * len(cases)), 2))
            print(k, r, ms[k][-1], flush=True)
    ref = outputs["sdpa"]
    diffs: dict[str, dict[str, float]] = {}
    for k, res in outputs.items():
        if k == "sdpa":
            continue
        d = {
            f: max(float((getattr(a, f) - getattr(b, f)).abs().max()) for a, b in zip(res, ref, strict=True))
            for f in FIELDS
        }
        num = sum(float(((a.latents - b.latents) ** 2).sum()) for a, b in zip(res, ref, strict=True))
        den = sum(float((b.latents**2).sum()) for b in ref)
        d["latents_rel_rms"] = round((num / den) ** 0.5, 5)
        # against the spread the method has anyway: the difference between a rollout's two noise samples
        pair = sum(float(((b.latents[:, 0] - b.latents[:, 1]) ** 2).sum()) * 2 for b in ref)
        d["latents_rms_over_sample_difference"] = round((num / pair) ** 0.5, 5)
        num_rgb = sum(float(((a.rgb - b.rgb) ** 2).sum()) for a, b in zip(res, ref, strict=True))
        pair_rgb = sum(float(((b.rgb[:, 0] - b.rgb[:, 1]) ** 2).sum()) * 2 for b in ref)
        d["rgb_rms_over_sample_difference"] = round((num_rgb / pair_rgb) ** 0.5, 5)
        d["sigma_mean_abs_rel"] = round(
            sum(float(((a.sigma - b.sigma).abs() / b.sigma).mean()) for a, b in zip(res, ref, strict=True))
            / len(ref),
            5,
        )
        diffs[k] = d
    med = {k: sorted(v)[len(v) // 2] for k, v in ms.items()}
    result = {
        "command": "python benchmarks/world_model_cost/wm_options.py " + " ".join(argv or sys.argv[1:]),
        "cpu_model": cpu_model(),
        "dtype": str(base.dtype),
        "torch": torch.__version__,
        "note": "CPU ms per rollout (K=8 x S=2, H=4, one torch thread), per round; kernels alternate",
        "ms_per_rollout": ms,
        "ms_median": med,
        "speedup_vs_sdpa": {k: round(sum(ms["sdpa"]) / sum(v), 3) for k, v in ms.items()},
        "speedup_contiguous_tokens": round(sum(ms["sdpa_strided"]) / sum(ms["sdpa"]), 3),
        "max_difference_vs_sdpa": diffs,
        "sdpa_strided_bit_identical": all(
            torch.equal(getattr(a, f), getattr(b, f))
            for a, b in zip(outputs["sdpa_strided"], ref, strict=True)
            for f in FIELDS
        ),
        "kernels": kernels(),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    keys = ("ms_median", "speedup_vs_sdpa", "speedup_contiguous_tokens", "sdpa_strided_bit_identical")
    print(json.dumps({k: result[k] for k in keys}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
