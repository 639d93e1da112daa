"""CPU time of one world-model rollout (the shipped model, K=8 candidates x S=2 samples, H=4 steps, the
model's denoising steps, sparse decoding), two checkouts side by side, and whether their outputs are
bit-identical; plus the kernel alternatives tried for the rollout's shapes.

    git worktree add --detach ../wt-base <base-commit>
    python benchmarks/world_model_cost/wm_cost.py --old-tree ../wt-base --rounds 4 --repeats 3 \
        --out benchmarks/results/world_model_cost/wm_cost.json

Each side runs in a fresh process whose `PYTHONPATH` is that side's checkout (one torch thread, the
inference dtype the eval uses: bf16 where the CPU has bf16 matmuls), old and new alternating per round.
A side rolls out 4 fixed requests (seeded contexts, actions, texts, noise generators) `repeats` times;
CPU time = `time.process_time()` of those rollouts. Outputs (latents, RGB, depth, sigma, spreads) of the
two sides are compared bit for bit.

`kernels`: on this checkout, CPU ms per call of the alternatives for the rollout's shapes (16 rows,
4 heads of 32, 64 queries over 64 or 256 keys; GELU on (1024, 512)), each with its max |difference|
from what the rollout uses (a difference changes rollouts; only bit-identical ones are used).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve()


def _cpu_ms(fn, n: int) -> float:
    fn()
    t = time.process_time()
    for _ in range(n):
        fn()
    return round(1000 * (time.process_time() - t) / n, 3)


def child(out: Path, repeats: int) -> None:
    import torch

    torch.set_num_threads(1)
    from robot_nav.imagination.checkpoint import load_world_model
    from robot_nav.imagination.rollout import inference_dtype
    from robot_nav.paths import default_wm_weights

    wm = load_world_model(default_wm_weights(), dtype=inference_dtype(None))
    torch.manual_seed(0)
    cases = []
    for _ in range(4):
        ctx = wm.encode_frames(torch.rand(wm.m, 4, 64, 64) * 2 - 1)
        acts = torch.randn(8, 4, 4) * 0.1 + torch.tensor([0.1, 0.0, 0.0, 1.0])
        cases.append((ctx, acts, torch.randn(384)))

    def run() -> list:
        return [
            wm.rollout(c, a, t, 2, None, 2, torch.Generator().manual_seed(i))
            for i, (c, a, t) in enumerate(cases)
        ]

    res = run()  # warm-up, and the outputs
    t = time.process_time()
    for _ in range(repeats):
        run()
    ms = 1000 * (time.process_time() - t) / (repeats * len(cases))
    blob = [(r.latents, r.rgb, r.depth, r.sigma, r.rgb_spread, r.depth_spread) for r in res]
    torch.save({"ms": ms, "dtype": str(wm.dtype), "outputs": blob}, out)


def kernels() -> dict:
    import torch
    import torch.nn.functional as F
    from torch.nn.attention import SDPBackend, sdpa_kernel

    from robot_nav.imagination.cdit import gelu_tanh, gelu_tanh_ops

    torch.set_num_threads(1)
    torch.manual_seed(0)
    bf = torch.bfloat16
    out: dict[str, dict] = {}

    def diff(a, b) -> float:
        return float((a.float() - b.float()).abs().max())

    q = torch.randn(16, 64, 4, 32).to(bf).transpose(1, 2)  # (B, heads, N, d), as the model's views
    for keys in (64, 256):
        k, v = torch.randn(16, 4, keys, 32).to(bf), torch.randn(16, 4, keys, 32).to(bf)
        ref = F.scaled_dot_product_attention(q, k, v)
        row = {"flash (used)": _cpu_ms(lambda k=k, v=v: F.scaled_dot_product_attention(q, k, v), 50)}
        with sdpa_kernel(SDPBackend.MATH):
            o = F.scaled_dot_product_attention(q, k, v)
            row["math"] = _cpu_ms(lambda k=k, v=v: F.scaled_dot_product_attention(q, k, v), 50)
        row["math_max_diff"] = diff(o, ref)

        def fp32(k=k, v=v):
            return F.scaled_dot_product_attention(q.float(), k.float(), v.float()).to(bf)

        row["flash_fp32"], row["flash_fp32_max_diff"] = _cpu_ms(fp32, 50), diff(fp32(), ref)

        def manual(k=k, v=v):
            return torch.matmul((torch.matmul(q, k.transpose(-1, -2)) * 32**-0.5).softmax(-1), v)

        row["bmm_softmax_bf16"], row["bmm_softmax_bf16_max_diff"] = _cpu_ms(manual, 50), diff(manual(), ref)
        out[f"attention_64x{keys}"] = row
    k1, v1 = torch.randn(1, 4, 256, 32).to(bf), torch.randn(1, 4, 256, 32).to(bf)
    ke, ve = k1.expand(16, -1, -1, -1), v1.expand(16, -1, -1, -1)
    out["cross_attention_shared_context"] = {
        "copied_keys (old)": _cpu_ms(
            lambda: F.scaled_dot_product_attention(q, torch.cat([ke], 2), torch.cat([ve], 2)), 50
        ),
        "broadcast_view (new)": _cpu_ms(lambda: F.scaled_dot_product_attention(q, ke, ve), 50),
        "max_diff": diff(
            F.scaled_dot_product_attention(q, ke, ve),
            F.scaled_dot_product_attention(q, torch.cat([ke], 2), torch.cat([ve], 2)),
        ),
    }
    x = (torch.randn(1024, 512) * 3).to(bf)
    with torch.no_grad():
        ref = gelu_tanh_ops(x)
        out["gelu_tanh_1024x512"] = {
            "in_place_chain (old)": _cpu_ms(lambda: gelu_tanh_ops(x), 50),
            "table (new)": _cpu_ms(lambda: gelu_tanh(x), 50),
            "F.gelu_tanh": _cpu_ms(lambda: F.gelu(x, approximate="tanh"), 50),
            "table_max_diff": diff(gelu_tanh(x), ref),
            "F.gelu_max_diff": diff(F.gelu(x, approximate="tanh"), ref),
        }
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--old-tree", type=Path, required=True)
    ap.add_argument("--new-tree", type=Path, default=HERE.parents[2])
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=3, help="passes over the 4 requests per side and round")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--child", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child is not None:
        child(args.child, args.repeats)
        return 0
    sys.path.insert(0, str(args.new_tree.resolve()))  # kernels() measures this checkout's code
    import torch

    from robot_nav.machine import cpu_model

    trees = {"old": args.old_tree.resolve(), "new": args.new_tree.resolve()}
    ms: dict[str, list[float]] = {"old": [], "new": []}
    outputs: dict[str, list] = {}
    dtype = None
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            for side in ("old", "new") if r % 2 == 0 else ("new", "old"):
                path = Path(tmp) / f"{side}.pt"
                env = dict(os.environ, PYTHONPATH=str(trees[side]), OMP_NUM_THREADS="1")
                cmd = [sys.executable, str(HERE), "--old-tree", ".", "--out", "-", "--child", str(path)]
                subprocess.run([*cmd, "--repeats", str(args.repeats)], cwd=trees[side], env=env, check=True)
                res = torch.load(path)
                ms[side].append(round(res["ms"], 2))
                outputs.setdefault(side, res["outputs"])
                dtype = res["dtype"]
                print(side, r, ms[side][-1], flush=True)
    pairs = [
        (a, b) for x, y in zip(outputs["old"], outputs["new"], strict=True) for a, b in zip(x, y, strict=True)
    ]
    result = {
        "command": "python " + " ".join(sys.argv),
        "cpu_model": cpu_model(),
        "dtype": dtype,
        "torch": torch.__version__,
        "trees": {k: str(v) for k, v in trees.items()},
        "note": "CPU ms per rollout (K=8 x S=2, H=4, one torch thread), per round; old and new alternate",
        "old_ms_per_rollout": ms["old"],
        "new_ms_per_rollout": ms["new"],
        "old_ms_median": sorted(ms["old"])[len(ms["old"]) // 2],
        "new_ms_median": sorted(ms["new"])[len(ms["new"]) // 2],
        "speedup": round(sum(ms["old"]) / sum(ms["new"]), 3),
        "bit_identical": all(torch.equal(a, b) for a, b in pairs),
        "max_abs_difference": max(float((a.float() - b.float()).abs().max()) for a, b in pairs),
        "kernels": kernels(),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: result[k] for k in ("speedup", "bit_identical", "old_ms_median", "new_ms_median")}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
