"""CDiT: the Conditional Diffusion Transformer of Navigation World Models (Bar et al., 2025), with
VISTAv2 conditioning.

Per block (adaLN-Zero everywhere, DiT names):
  target-frame latent patches self-attend       x = x + g1 * SelfAttn(mod(LN(x), s1, b1))
  context tokens enter by cross-attention       x = x + g2 * CrossAttn(q=mod(LN(x), s2, b2), kv=LN(ctx))
  pointwise MLP                                  x = x + g3 * MLP(mod(LN(x), s3, b3))
Context tokens are the patch tokens of the last m frames (N tokens each), so the cross-attention costs
O(N * m * N): linear in m (self-attention over all m + 1 frames, as in a plain DiT, would be quadratic).
Context keys/values depend only on the context, so a sampler computes them once per rollout step
(`encode_context`) and reuses them for every denoising step.

Attention kernels (`ATTENTION_KERNELS`, the `attention` argument of `CDiT.forward_kv`): "sdpa" =
`F.scaled_dot_product_attention` (flash on CPU: what the model was trained and evaluated with); "bmm" =
`bmm_attention`, softmax(q k^T / sqrt(d)) v as two matmuls and a softmax in the input dtype (in bf16 the
scores and probabilities round to bf16; flash keeps them in fp32). "bmm" is faster for the rollout's small
shapes and not bit-identical (`benchmarks/world_model_cost/`, `wm_options.py`).

Conditioning vector c (B, D) = t_embedder(diffusion t) + a_embedder(action token) + step_embedder(tau)
+ mode_embedder(turn/straight) + y_embedder(instruction embedding), where the action token is
`[dx/sx, dy/sy, sin dtheta, cos dtheta, kappa/sk]` with (sx, sy, sk) from the training manifest,
tau in 1..H the rollout step (sinusoidal code) and the mode bit = |dtheta| > turn_threshold.

    python -m robot_nav.imagination.cdit   # parameter counts of the registry
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import torch
import torch.nn.functional as F
from torch import nn

from robot_nav.errors import ConfigError


@dataclass(frozen=True)
class CDiTConfig:
    latent_channels: int = 4  # z of the VAE latent
    latent_size: int = 16  # h = w of the latent grid
    patch_size: int = 2  # p: tokens per frame N = (latent_size / p)^2
    hidden_size: int = 128  # D
    depth: int = 4  # number of CDiT blocks
    num_heads: int = 4
    mlp_ratio: float = 4.0
    context_frames: int = 4  # m
    horizon: int = 4  # H: max rollout step (range of the step code)
    text_dim: int = 384  # instruction embedding size
    action_dim: int = 5  # [dx/sx, dy/sy, sin dtheta, cos dtheta, kappa/sk]
    turn_threshold: float = 0.05  # [rad] |dtheta| above this is a "turn" step (mode bit)
    frame_stride: int = 1  # [stored frames] between model frames (its actions compose that many steps)

    def __post_init__(self) -> None:
        if self.latent_size % self.patch_size:
            raise ConfigError(f"latent_size {self.latent_size} not divisible by patch_size {self.patch_size}")
        if self.hidden_size % self.num_heads or self.hidden_size % 4:
            raise ConfigError(
                f"hidden_size {self.hidden_size} must divide by num_heads {self.num_heads} and 4"
            )
        if min(self.depth, self.context_frames, self.horizon, self.num_heads, self.frame_stride) < 1:
            raise ConfigError(f"depth, context_frames, horizon, num_heads must be >= 1, got {self}")

    @property
    def num_patches(self) -> int:
        return (self.latent_size // self.patch_size) ** 2


CDiT_models: dict[str, CDiTConfig] = {
    "tiny": CDiTConfig(hidden_size=128, depth=4, num_heads=4),
    "small": CDiTConfig(hidden_size=256, depth=6, num_heads=4),
    "base": CDiTConfig(hidden_size=384, depth=12, num_heads=6),
}


def cdit_config(size: str, **overrides: object) -> CDiTConfig:
    if size not in CDiT_models:
        raise ConfigError(f"unknown CDiT size {size!r}; choose one of {sorted(CDiT_models)}")
    return replace(CDiT_models[size], **overrides)


ATTENTION_KERNELS = ("sdpa", "bmm")


def check_attention(kernel: object) -> str:
    """`kernel` if it is one of `ATTENTION_KERNELS`, else ConfigError naming it."""
    if kernel not in ATTENTION_KERNELS:
        raise ConfigError(f"attention kernel must be one of {ATTENTION_KERNELS}, got {kernel!r}")
    return kernel  # type: ignore[return-value]


def bmm_attention(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """softmax(q k^T / sqrt(d)) v for q (B, heads, N, d), k, v (B, heads, M, d) -> (B, heads, N, d).

    Two batched matmuls and a softmax in the input dtype, q scaled by 1/sqrt(d) before the first matmul.
    Every batch row is its own matmul of the same shape, whether k / v are copies or a broadcast view of
    one row (the shared context of `rollout_latents`): a lone rollout and a batch of requests
    (`rollout_many`) get the same values. (Stacking the queries of all rows over a shared context into one
    matmul per head was ~1.2x faster for that call, 1 % of a rollout, and gives other bits than the batch.)
    """
    q = q * q.shape[-1] ** -0.5
    return torch.matmul(torch.matmul(q, k.transpose(-1, -2)).softmax(-1), v)


def modulate(x: torch.Tensor, shift: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    return x * (1 + scale.unsqueeze(1)) + shift.unsqueeze(1)


_GELU_C = math.sqrt(2.0 / math.pi)


def gelu_tanh_ops(x: torch.Tensor) -> torch.Tensor:
    """GELU (tanh approximation) as a chain of in-place ops on one buffer (no autograd)."""
    t = (x * x).mul_(_GELU_C * 0.044715).add_(_GELU_C).mul_(x).tanh_().add_(1.0)
    return t.mul_(x).mul_(0.5)


_BF16_GELU: torch.Tensor | None = None  # gelu_tanh of every bf16 bit pattern, indexed by bits + 32768


def _bf16_gelu_table() -> torch.Tensor:
    global _BF16_GELU
    if _BF16_GELU is None:
        bits = torch.arange(-32768, 32768, dtype=torch.int32).to(torch.int16)
        with torch.no_grad():
            _BF16_GELU = gelu_tanh_ops(bits.view(torch.bfloat16))
    return _BF16_GELU


def gelu_tanh(x: torch.Tensor) -> torch.Tensor:
    """GELU, tanh approximation (= F.gelu(x, approximate="tanh") up to rounding).

    Without autograd it is computed in place on one buffer: on this project's CPU F.gelu's tanh variant
    took 2.7 ms for a (1024, 512) fp32 tensor, 7x a plain tanh; this chain of in-place ops is ~2x faster.
    In bf16 every op of the chain is elementwise and rounds to bf16, so the result is a function of the
    input's 16 bits alone: it is looked up in a table of the chain's results for all 65536 inputs (the
    same bits, 3.7x faster than the chain for a (1024, 512) tensor on an AVX512-BF16 EPYC). With
    autograd on (training) it is F.gelu itself.
    """
    if torch.is_grad_enabled() and x.requires_grad:
        return F.gelu(x, approximate="tanh")
    if x.dtype == torch.bfloat16:
        idx = x.reshape(-1).view(torch.int16).int().add_(32768)
        return _bf16_gelu_table().index_select(0, idx).view(x.shape)
    return gelu_tanh_ops(x)


class GELUTanh(nn.Module):
    """nn.GELU(approximate="tanh") computed by `gelu_tanh` (no parameters: the state dict is unchanged)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return gelu_tanh(x)


def timestep_embedding(t: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    """Sinusoidal code of t (B,) -> (B, dim) (DiT's TimestepEmbedder)."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, dtype=torch.float32) / half)
    args = t.float()[:, None] * freqs[None]
    return torch.cat([torch.cos(args), torch.sin(args)], dim=-1)


def sincos_pos_embed_2d(dim: int, grid: int) -> torch.Tensor:
    """(grid*grid, dim) fixed 2-D sin-cos position embedding (MAE / DiT)."""
    ys, xs = torch.meshgrid(
        torch.arange(grid, dtype=torch.float32), torch.arange(grid, dtype=torch.float32), indexing="ij"
    )
    return torch.cat(
        [
            timestep_embedding(ys.ravel(), dim // 2, 10000.0),
            timestep_embedding(xs.ravel(), dim // 2, 10000.0),
        ],
        1,
    )


class TimestepEmbedder(nn.Module):
    """Scalar (diffusion time in [0, 1] scaled to [0, 1000], or rollout step) -> (B, D) via sinusoid + MLP."""

    def __init__(self, hidden_size: int, freq_dim: int = 256, scale: float = 1.0) -> None:
        super().__init__()
        self.freq_dim, self.scale = freq_dim, scale
        self.mlp = nn.Sequential(
            nn.Linear(freq_dim, hidden_size), nn.SiLU(), nn.Linear(hidden_size, hidden_size)
        )

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        w = self.mlp[0].weight
        return self.mlp(timestep_embedding(t * self.scale, self.freq_dim).to(w.dtype))


class PatchEmbed(nn.Module):
    """(B, C, h, w) -> (B, N, D) with a p x p strided conv.

    The tokens are returned contiguous (token-major): the conv's (B, D, N) layout transposed is a view with
    the features strided by N, which every later op of the residual stream would inherit (addcmul with the
    layers' contiguous outputs takes a slow mixed-stride path; each LayerNorm copies its input). Same
    values, 1.04-1.11x less CPU per rollout (bf16, one thread, AVX512-BF16 EPYC;
    benchmarks/results/world_model_cost/).
    """

    def __init__(self, channels: int, hidden: int, patch: int) -> None:
        super().__init__()
        self.proj = nn.Conv2d(channels, hidden, patch, stride=patch)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.proj(x).flatten(2).transpose(1, 2).contiguous()


class Attention(nn.Module):
    def __init__(self, dim: int, heads: int, cross: bool) -> None:
        super().__init__()
        self.heads, self.cross = heads, cross
        if cross:
            self.q = nn.Linear(dim, dim)
            self.kv = nn.Linear(dim, 2 * dim)
        else:
            self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)

    def _split(self, x: torch.Tensor) -> torch.Tensor:  # (B, L, D) -> (B, heads, L, D/heads)
        B, L, D = x.shape
        return x.view(B, L, self.heads, D // self.heads).transpose(1, 2)

    def context_kv(self, ctx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """ctx (B, m*N, D) -> k, v (B, heads, m*N, D/heads)."""
        k, v = self.kv(ctx).chunk(2, dim=-1)
        return self._split(k), self._split(v)

    def forward(
        self,
        x: torch.Tensor,
        kv: tuple[torch.Tensor, torch.Tensor] | None = None,
        kernel: str = "sdpa",
    ) -> torch.Tensor:
        """x (B, N, D) -> (B, N, D); `kernel` one of `ATTENTION_KERNELS`."""
        B, N, D = x.shape
        if self.cross:
            assert kv is not None
            q = self._split(self.q(x))
            k, v = kv
        else:  # one view + permute of the fused projection (same values as chunk + three splits)
            q, k, v = self.qkv(x).view(B, N, 3, self.heads, D // self.heads).permute(2, 0, 3, 1, 4).unbind(0)
        if kernel == "sdpa":
            o = F.scaled_dot_product_attention(q, k, v)  # (B, heads, N, D/heads)
        elif kernel == "bmm":
            o = bmm_attention(q, k, v)
        else:
            check_attention(kernel)
        return self.proj(o.transpose(1, 2).reshape(B, N, D))


class CDiTBlock(nn.Module):
    def __init__(self, dim: int, heads: int, mlp_ratio: float) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, elementwise_affine=False, eps=1e-6)
        self.attn = Attention(dim, heads, cross=False)
        self.norm2 = nn.LayerNorm(dim, elementwise_affine=False, eps=1e-6)
        self.norm_ctx = nn.LayerNorm(dim, eps=1e-6)
        self.cross_attn = Attention(dim, heads, cross=True)
        self.norm3 = nn.LayerNorm(dim, elementwise_affine=False, eps=1e-6)
        hidden = int(dim * mlp_ratio)
        self.mlp = nn.Sequential(nn.Linear(dim, hidden), GELUTanh(), nn.Linear(hidden, dim))
        self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(dim, 9 * dim))

    def context_kv(self, ctx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.cross_attn.context_kv(self.norm_ctx(ctx))

    def forward(
        self,
        x: torch.Tensor,
        c: torch.Tensor,
        kv: tuple[torch.Tensor, torch.Tensor],
        attention: str = "sdpa",
    ) -> torch.Tensor:
        """x (B, N, D) target tokens, c (B, D) conditioning, kv from `context_kv` -> (B, N, D);
        `attention`: the kernel of both attentions (`ATTENTION_KERNELS`).

        modulate and the gated residuals are single addcmul ops (shift + LN(x) * (1 + scale),
        x + gate * f(.)): the same arithmetic as `modulate` and x + g * f with fewer passes over memory.
        """
        mod = self.adaLN_modulation(c).unsqueeze(1)  # (B, 1, 9D)
        s1, b1, g1, s2, b2, g2, s3, b3, g3 = mod.chunk(9, dim=2)  # each (B, 1, D)
        x = torch.addcmul(x, g1, self.attn(torch.addcmul(b1, self.norm1(x), 1 + s1), kernel=attention))
        x = torch.addcmul(
            x, g2, self.cross_attn(torch.addcmul(b2, self.norm2(x), 1 + s2), kv, kernel=attention)
        )
        return torch.addcmul(x, g3, self.mlp(torch.addcmul(b3, self.norm3(x), 1 + s3)))


class FinalLayer(nn.Module):
    def __init__(self, dim: int, patch: int, channels: int) -> None:
        super().__init__()
        self.norm_final = nn.LayerNorm(dim, elementwise_affine=False, eps=1e-6)
        self.linear = nn.Linear(dim, patch * patch * channels)
        self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(dim, 2 * dim))

    def forward(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        shift, scale = self.adaLN_modulation(c).chunk(2, dim=1)
        return self.linear(modulate(self.norm_final(x), shift, scale))


@dataclass(frozen=True)
class Conditioning:
    """Everything a CDiT call is conditioned on besides the noisy target and diffusion time."""

    action: torch.Tensor  # (B, 5) normalised action token of this rollout step
    step: torch.Tensor  # (B,) rollout step tau in 1..H (float)
    mode: torch.Tensor  # (B,) long, 1 = turn, 0 = straight
    text: torch.Tensor  # (B, 384) instruction embedding


def action_tokens(
    actions: torch.Tensor, scales: tuple[float, float, float], turn_threshold: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """actions (..., 4) raw (dx, dy, dtheta, kappa) -> tokens (..., 5), mode bits (...,) long."""
    sx, sy, sk = scales
    dx, dy, dth, k = actions.unbind(-1)
    tok = torch.stack([dx / sx, dy / sy, torch.sin(dth), torch.cos(dth), k / sk], dim=-1)
    return tok, (dth.abs() > turn_threshold).long()


class CDiT(nn.Module):
    def __init__(self, config: CDiTConfig) -> None:
        super().__init__()
        self.config = cfg = config
        D, p, C = cfg.hidden_size, cfg.patch_size, cfg.latent_channels
        self.x_embedder = PatchEmbed(C, D, p)
        self.t_embedder = TimestepEmbedder(D, scale=1000.0)
        self.step_embedder = TimestepEmbedder(D, scale=1.0)
        self.a_embedder = nn.Sequential(nn.Linear(cfg.action_dim, D), nn.SiLU(), nn.Linear(D, D))
        self.mode_embedder = nn.Embedding(2, D)
        self.y_embedder = nn.Sequential(nn.Linear(cfg.text_dim, D), nn.SiLU(), nn.Linear(D, D))
        self.register_buffer(
            "pos_embed", sincos_pos_embed_2d(D, cfg.latent_size // p)[None], persistent=False
        )
        self.frame_embed = nn.Parameter(torch.zeros(1, cfg.context_frames, 1, D))  # which context frame
        self.blocks = nn.ModuleList([CDiTBlock(D, cfg.num_heads, cfg.mlp_ratio) for _ in range(cfg.depth)])
        self.final_layer = FinalLayer(D, p, C)
        self.initialize_weights()

    def initialize_weights(self) -> None:
        """DiT init: xavier linears; adaLN-Zero (modulation and final layer zero): every block is identity."""

        def _basic(m: nn.Module) -> None:
            if isinstance(m, nn.Linear):
                nn.init.xavier_uniform_(m.weight)
                nn.init.zeros_(m.bias)

        self.apply(_basic)
        w = self.x_embedder.proj.weight
        nn.init.xavier_uniform_(w.view(w.shape[0], -1))
        nn.init.normal_(self.frame_embed, std=0.02)
        for emb in (self.t_embedder, self.step_embedder):
            nn.init.normal_(emb.mlp[0].weight, std=0.02)
            nn.init.normal_(emb.mlp[2].weight, std=0.02)
        for blk in self.blocks:
            nn.init.zeros_(blk.adaLN_modulation[-1].weight)
            nn.init.zeros_(blk.adaLN_modulation[-1].bias)
        nn.init.zeros_(self.final_layer.adaLN_modulation[-1].weight)
        nn.init.zeros_(self.final_layer.adaLN_modulation[-1].bias)
        nn.init.zeros_(self.final_layer.linear.weight)
        nn.init.zeros_(self.final_layer.linear.bias)

    def unpatchify(self, x: torch.Tensor) -> torch.Tensor:
        """(B, N, p*p*C) -> (B, C, h, w)."""
        cfg = self.config
        p, C, g = cfg.patch_size, cfg.latent_channels, cfg.latent_size // cfg.patch_size
        x = x.view(x.shape[0], g, g, p, p, C)
        return torch.einsum("bhwpqc->bchpwq", x).reshape(x.shape[0], C, g * p, g * p)

    def embed_context(self, context: torch.Tensor, first_slot: int | None = None) -> torch.Tensor:
        """context (B, m', C, h, w) latents, m' <= m -> tokens (B, m'*N, D).

        The frames take the window slots first_slot .. first_slot + m' - 1 (which `frame_embed` they get);
        the default puts them in the last m' slots (the most recent frame last). Every op is per frame and
        per token, so slices of a window embed to the matching slices of the whole window's tokens.
        """
        B, m = context.shape[:2]
        slot = self.config.context_frames - m if first_slot is None else first_slot
        if slot < 0 or slot + m > self.config.context_frames:
            raise ConfigError(
                f"context frames {m} at slot {slot} do not fit the window of {self.config.context_frames}"
            )
        tok = self.x_embedder(context.flatten(0, 1).to(self.pos_embed.dtype)).view(
            B, m, -1, self.config.hidden_size
        )  # (B, m', N, D)
        tok = tok + self.pos_embed[:, None] + self.frame_embed[:, slot : slot + m]
        return tok.flatten(1, 2)

    def encode_context(
        self, context: torch.Tensor, first_slot: int | None = None
    ) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Per-block cross-attention keys/values (B, heads, m'*N, D/heads) of the context (B, m', C, h, w)
        in window slots first_slot.. (see `embed_context`); reused across denoising steps."""
        ctx = self.embed_context(context, first_slot)
        return [blk.context_kv(ctx) for blk in self.blocks]

    def static_condition(self, cond: Conditioning, text_emb: torch.Tensor | None = None) -> torch.Tensor:
        """The part of c that does not depend on the diffusion time: (B, D). `text_emb` = a precomputed
        `y_embedder(cond.text)` (constant over a rollout)."""
        dt = self.pos_embed.dtype
        y = self.y_embedder(cond.text.to(dt)) if text_emb is None else text_emb
        return (
            self.a_embedder(cond.action.to(dt))
            + self.step_embedder(cond.step)
            + self.mode_embedder(cond.mode)
            + y
        )

    def condition(
        self, t: torch.Tensor, cond: Conditioning, static: torch.Tensor | None = None
    ) -> torch.Tensor:
        """t (B,) diffusion time in [0, 1] -> c (B, D); `static` = a precomputed `static_condition(cond)`."""
        return self.t_embedder(t) + (self.static_condition(cond) if static is None else static)

    def forward_kv(
        self,
        x: torch.Tensor,
        t: torch.Tensor,
        cond: Conditioning,
        kvs: list[tuple[torch.Tensor, torch.Tensor]],
        static: torch.Tensor | None = None,
        attention: str = "sdpa",
    ) -> torch.Tensor:
        """x (B, C, h, w) noisy target latent, t (B,) -> model output (B, C, h, w) (v-prediction).
        `static`: a precomputed `static_condition(cond)` (B, D) (the sampler reuses it across steps);
        `attention`: the attention kernel (`ATTENTION_KERNELS`; "sdpa" = the trained model's)."""
        check_attention(attention)
        h = self.x_embedder(x.to(self.pos_embed.dtype)) + self.pos_embed  # (B, N, D)
        c = self.condition(t, cond, static)  # (B, D)
        for blk, kv in zip(self.blocks, kvs, strict=True):
            h = blk(h, c, kv, attention)
        return self.unpatchify(self.final_layer(h, c))  # (B, C, h, w)

    def forward(
        self, x: torch.Tensor, t: torch.Tensor, context: torch.Tensor, cond: Conditioning
    ) -> torch.Tensor:
        return self.forward_kv(x, t, cond, self.encode_context(context))


if __name__ == "__main__":
    for name, cfg in CDiT_models.items():
        print(name, sum(p.numel() for p in CDiT(cfg).parameters()) / 1e6, "M params")
