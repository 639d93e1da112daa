"""CDiT attention kernels (`cdit.ATTENTION_KERNELS`): the "bmm" kernel against flash SDPA and exact (fp64)
attention, its shared-context path, option validation, and the contiguous token layout of PatchEmbed."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from robot_nav.errors import ConfigError
from robot_nav.imagination.cdit import (
    ATTENTION_KERNELS,
    CDiT,
    CDiTConfig,
    Conditioning,
    PatchEmbed,
    bmm_attention,
    check_attention,
)
from robot_nav.imagination.data import ActionStats
from robot_nav.imagination.evaluate import EvalConfig
from robot_nav.imagination.rollout import WorldModel
from robot_nav.imagination.vae import VAE, VAEConfig


def _qkv(keys: int, dtype: torch.dtype, shared: bool = False, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    q = torch.randn(6, 16, 2, 8, generator=g).to(dtype).transpose(1, 2)  # (B, heads, N, d) view
    if shared:
        k = torch.randn(1, 2, keys, 8, generator=g).to(dtype).expand(6, -1, -1, -1)
        v = torch.randn(1, 2, keys, 8, generator=g).to(dtype).expand(6, -1, -1, -1)
    else:
        k = torch.randn(6, 2, keys, 8, generator=g).to(dtype)
        v = torch.randn(6, 2, keys, 8, generator=g).to(dtype)
    return q, k, v


def _exact(q, k, v):
    return F.scaled_dot_product_attention(q.double(), k.double(), v.double())


@pytest.mark.parametrize("shared", [False, True])
@pytest.mark.parametrize("keys", [16, 64])
def test_bmm_attention_matches_sdpa_in_fp32(keys: int, shared: bool) -> None:
    q, k, v = _qkv(keys, torch.float32, shared)
    torch.testing.assert_close(
        bmm_attention(q, k, v), F.scaled_dot_product_attention(q, k, v), atol=1e-5, rtol=0
    )


@pytest.mark.parametrize("shared", [False, True])
def test_bmm_attention_in_bf16_is_within_bf16_rounding_of_exact(shared: bool) -> None:
    """bf16 scores and probabilities: a few bf16 ulps of the O(1) outputs from exact attention (measured
    <= 2e-2 for the rollout's shapes, flash <= 4e-3); 5e-2 bounds it, and a wrong kernel is O(1) off."""
    q, k, v = _qkv(64, torch.bfloat16, shared)
    err = (bmm_attention(q, k, v).double() - _exact(q, k, v)).abs().max()
    assert err < 5e-2
    assert bmm_attention(q, k, v).dtype == torch.bfloat16


@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_shared_context_view_and_copies_give_the_same_bits(dtype: torch.dtype) -> None:
    """A broadcast view of one row of keys (stride 0, a lone rollout's shared context) and B copies of it
    (a batch of requests) give bit-identical attention: one matmul per row either way."""
    q, k, v = _qkv(32, dtype, shared=True)
    assert k.stride(0) == 0
    assert torch.equal(bmm_attention(q, k, v), bmm_attention(q, k.contiguous(), v.contiguous()))


def _perturbed_cdit(seed: int = 0) -> CDiT:
    torch.manual_seed(seed)
    cdit = CDiT(
        CDiTConfig(latent_size=8, patch_size=2, hidden_size=32, depth=2, num_heads=2, context_frames=2)
    )
    for p in cdit.parameters():  # off the adaLN-Zero init, so every block (and its attention) acts
        torch.nn.init.normal_(p, std=0.1)
    return cdit.eval()


def _inputs(cdit: CDiT, B: int = 3):
    g = torch.Generator().manual_seed(1)
    cfg = cdit.config
    x = torch.randn(B, cfg.latent_channels, cfg.latent_size, cfg.latent_size, generator=g)
    ctx = torch.randn(
        B, cfg.context_frames, cfg.latent_channels, cfg.latent_size, cfg.latent_size, generator=g
    )
    cond = Conditioning(torch.randn(B, 5, generator=g), torch.ones(B), torch.zeros(B, dtype=torch.long),
                        torch.randn(B, 384, generator=g))  # fmt: skip
    return x, torch.full((B,), 0.5), ctx, cond


@torch.no_grad()
def test_cdit_forward_with_bmm_is_close_to_sdpa_in_fp32() -> None:
    cdit = _perturbed_cdit()
    x, t, ctx, cond = _inputs(cdit)
    kvs = cdit.encode_context(ctx)
    ref = cdit.forward_kv(x, t, cond, kvs)
    out = cdit.forward_kv(x, t, cond, kvs, attention="bmm")
    torch.testing.assert_close(out, ref, atol=1e-4, rtol=1e-4)


def test_attention_option_names_the_bad_value() -> None:
    assert ATTENTION_KERNELS == ("sdpa", "bmm")
    assert check_attention("bmm") == "bmm"
    with pytest.raises(ConfigError, match=r"'flash'"):
        check_attention("flash")
    cdit = _perturbed_cdit()
    x, t, ctx, cond = _inputs(cdit)
    with pytest.raises(ConfigError, match=r"'math'"):
        cdit.forward_kv(x, t, cond, cdit.encode_context(ctx), attention="math")
    wm = WorldModel(VAE(VAEConfig(base_channels=8)), cdit, ActionStats.default(), 2)
    assert wm.attention == "sdpa"
    with pytest.raises(ConfigError, match=r"'fast'"):
        WorldModel(VAE(VAEConfig(base_channels=8)), cdit, ActionStats.default(), 2, attention="fast")
    with pytest.raises(ConfigError, match=r"'BMM'"):
        wm.with_attention("BMM")
    with pytest.raises(ConfigError, match=r"'none'"):
        EvalConfig(attention="none")


@torch.no_grad()
@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_rollout_with_bmm_shares_weights_and_stays_close(dtype: torch.dtype) -> None:
    """`with_attention` is the same model (no weight copy) with another kernel; its rollout of the same
    noise is close to the flash one: fp32 to rounding, bf16 to the kernel's rounding carried through 2
    steps x 2 denoising steps (bound 0.25 on latents of std ~1; measured on the shipped model: RMS 1.6 %)."""
    cdit = _perturbed_cdit()
    wm = WorldModel(VAE(VAEConfig(base_channels=8)), cdit, ActionStats.default(), 2, dtype)
    fast = wm.with_attention("bmm")
    assert fast.cdit is wm.cdit and fast.vae is wm.vae and wm.attention == "sdpa" and fast.attention == "bmm"
    cfg = cdit.config
    g = torch.Generator().manual_seed(0)
    ctx = torch.randn(cfg.context_frames, cfg.latent_channels, cfg.latent_size, cfg.latent_size, generator=g)
    acts = torch.randn(4, 2, 4, generator=g) * 0.1
    text = torch.randn(384, generator=g)
    a = wm.rollout(ctx, acts, text, 2, None, 1, torch.Generator().manual_seed(3))
    b = fast.rollout(ctx, acts, text, 2, None, 1, torch.Generator().manual_seed(3))
    tol = 1e-4 if dtype == torch.float32 else 0.25
    torch.testing.assert_close(b.latents, a.latents, atol=tol, rtol=0)
    if dtype == torch.bfloat16:
        assert not torch.equal(a.latents, b.latents)  # the kernel did change (bf16 rounding)


@torch.no_grad()
@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_patch_embed_tokens_are_contiguous_and_the_forward_bit_identical(
    dtype: torch.dtype, monkeypatch: pytest.MonkeyPatch
) -> None:
    cdit = _perturbed_cdit().to(dtype)
    x, t, ctx, cond = _inputs(cdit)
    tok = cdit.x_embedder(x.to(dtype))
    assert tok.is_contiguous()
    kvs = cdit.encode_context(ctx)
    new = cdit.forward_kv(x, t, cond, kvs)

    def strided(self: PatchEmbed, z: torch.Tensor) -> torch.Tensor:  # the (B, D, N) conv layout, transposed
        return self.proj(z).flatten(2).transpose(1, 2)

    monkeypatch.setattr(PatchEmbed, "forward", strided)
    assert not cdit.x_embedder(x.to(dtype)).is_contiguous()
    old = cdit.forward_kv(x, t, cond, cdit.encode_context(ctx))
    assert torch.equal(new, old)
