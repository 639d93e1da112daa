from __future__ import annotations

import itertools
import math

import pytest
import torch
from torch.utils.flop_counter import FlopCounterMode

from robot_nav.errors import ConfigError
from robot_nav.imagination.cdit import CDiT, CDiT_models, CDiTConfig, Conditioning, action_tokens, cdit_config

CFG = CDiTConfig(latent_size=8, patch_size=2, hidden_size=32, depth=2, num_heads=2)


def _cond(B: int) -> Conditioning:
    return Conditioning(
        torch.randn(B, 5), torch.ones(B), torch.zeros(B, dtype=torch.long), torch.randn(B, 384)
    )


def test_shapes_and_registry():
    m = CDiT(CFG)
    x = torch.randn(3, 4, 8, 8)
    ctx = torch.randn(3, 4, 4, 8, 8)
    out = m(x, torch.rand(3), ctx, _cond(3))
    assert out.shape == x.shape
    assert set(CDiT_models) == {"tiny", "small", "base"}
    n = [sum(p.numel() for p in CDiT(c).parameters()) for c in CDiT_models.values()]
    assert n[0] < n[1] < n[2]
    with pytest.raises(ConfigError, match="unknown CDiT size"):
        cdit_config("huge")
    with pytest.raises(ConfigError, match="divisible"):
        CDiTConfig(latent_size=9, patch_size=2)


def test_adaln_zero_init_is_identity():
    m = CDiT(CFG)
    ctx = m.embed_context(torch.randn(2, 4, 4, 8, 8))
    c = torch.randn(2, 32)
    h = torch.randn(2, 16, 32)
    for blk in m.blocks:
        assert torch.equal(blk(h, c, blk.context_kv(ctx)), h)
    # the zero-initialised final layer makes the whole model output 0
    assert (
        torch.count_nonzero(m(torch.randn(2, 4, 8, 8), torch.rand(2), torch.randn(2, 4, 4, 8, 8), _cond(2)))
        == 0
    )
    # after perturbing the modulation, a block is no longer the identity (the test can fail)
    torch.nn.init.normal_(m.blocks[0].adaLN_modulation[-1].weight)
    assert not torch.allclose(m.blocks[0](h, c, m.blocks[0].context_kv(ctx)), h)


def _flops(m: CDiT, n_ctx: int) -> int:
    x = torch.randn(1, 4, 8, 8)
    ctx = torch.randn(1, n_ctx, 4, 8, 8)
    with FlopCounterMode(display=False) as fc, torch.no_grad():
        m(x, torch.rand(1), ctx, _cond(1))
    return fc.get_total_flops()


def test_cross_attention_cost_linear_in_m():
    m = CDiT(CFG)
    f = [_flops(m, k) for k in (1, 2, 3, 4)]
    d = [b - a for a, b in itertools.pairwise(f)]
    assert d[0] > 0
    assert d[0] == d[1] == d[2]  # constant increment per context frame: linear, no m^2 term


def test_action_tokens():
    a = torch.tensor([[0.02, -0.01, 0.3, 2.0], [0.0, 0.0, -0.01, 1.0]])
    tok, mode = action_tokens(a, (0.01, 0.005, 1.5), turn_threshold=0.05)
    expect = torch.tensor(
        [
            [2.0, -2.0, math.sin(0.3), math.cos(0.3), 2.0 / 1.5],
            [0.0, 0.0, math.sin(-0.01), math.cos(-0.01), 1 / 1.5],
        ]
    )
    torch.testing.assert_close(tok, expect)
    assert mode.tolist() == [1, 0]


def test_conditioning_changes_output():
    torch.manual_seed(0)
    m = CDiT(CFG)
    for p in m.parameters():  # leave adaLN-Zero: random weights so conditioning matters
        torch.nn.init.normal_(p, std=0.1)
    x, t, ctx = torch.randn(1, 4, 8, 8), torch.rand(1), torch.randn(1, 4, 4, 8, 8)
    c1, c2 = _cond(1), _cond(1)
    assert not torch.allclose(m(x, t, ctx, c1), m(x, t, ctx, c2))
    assert not torch.allclose(m(x, t, ctx, c1), m(x, t, torch.randn_like(ctx), c1))


def test_gelu_tanh_matches_torch_with_and_without_autograd():
    from robot_nav.imagination.cdit import gelu_tanh

    x = torch.randn(64, 96) * 3
    ref = torch.nn.functional.gelu(x, approximate="tanh")
    with torch.no_grad():
        torch.testing.assert_close(gelu_tanh(x), ref, atol=2e-6, rtol=1e-5)
    xg = x.clone().requires_grad_(True)
    y = gelu_tanh(xg)
    y.sum().backward()  # training path: differentiable
    xr = x.clone().requires_grad_(True)
    torch.nn.functional.gelu(xr, approximate="tanh").sum().backward()
    torch.testing.assert_close(xg.grad, xr.grad)


def _block_reference(blk, x, c, kv):
    """The block as first written: modulate() and x + g * f(.) with F.gelu (before the addcmul rewrite)."""
    from robot_nav.imagination.cdit import modulate

    def attn(a, h, kv=None):
        B, N, D = h.shape
        if a.cross:
            q, (k, v) = a._split(a.q(h)), kv
        else:
            q, k, v = (a._split(t) for t in a.qkv(h).chunk(3, dim=-1))
        o = torch.nn.functional.scaled_dot_product_attention(q, k, v)
        return a.proj(o.transpose(1, 2).reshape(B, N, D))

    s1, b1, g1, s2, b2, g2, s3, b3, g3 = blk.adaLN_modulation(c).chunk(9, dim=1)
    x = x + g1.unsqueeze(1) * attn(blk.attn, modulate(blk.norm1(x), b1, s1))
    x = x + g2.unsqueeze(1) * attn(blk.cross_attn, modulate(blk.norm2(x), b2, s2), kv)
    h = modulate(blk.norm3(x), b3, s3)
    h = blk.mlp[2](torch.nn.functional.gelu(blk.mlp[0](h), approximate="tanh"))
    return x + g3.unsqueeze(1) * h


def test_block_equals_reference_formula_and_keeps_state_dict_keys():
    from robot_nav.imagination.cdit import CDiTBlock

    torch.manual_seed(0)
    blk = CDiTBlock(32, 2, 4.0)
    for p in blk.parameters():  # away from adaLN-Zero so every branch contributes
        torch.nn.init.normal_(p, std=0.1)
    x, c = torch.randn(3, 16, 32), torch.randn(3, 32)
    kv = blk.context_kv(torch.randn(3, 48, 32))
    with torch.no_grad():
        torch.testing.assert_close(blk(x, c, kv), _block_reference(blk, x, c, kv), atol=1e-5, rtol=1e-5)
    assert {k for k in blk.state_dict() if k.startswith("mlp.")} == {
        "mlp.0.weight",
        "mlp.0.bias",
        "mlp.2.weight",
        "mlp.2.bias",
    }  # the checkpoint layout of nn.Sequential(Linear, GELU, Linear)


def test_context_slots_embed_like_the_whole_window():
    torch.manual_seed(0)
    m = CDiT(CFG)
    torch.nn.init.normal_(m.frame_embed, std=0.5)
    ctx = torch.randn(2, 4, 4, 8, 8)
    whole = m.encode_context(ctx)
    parts = [m.encode_context(ctx[:, :3], first_slot=0), m.encode_context(ctx[:, 3:], first_slot=3)]
    for (k, v), (k0, v0), (k1, v1) in zip(whole, *parts, strict=True):
        torch.testing.assert_close(k, torch.cat([k0, k1], 2))
        torch.testing.assert_close(v, torch.cat([v0, v1], 2))
    with pytest.raises(ConfigError, match="slot 2"):
        m.encode_context(ctx[:, :3], first_slot=2)


def test_bf16_gelu_table_equals_the_in_place_chain_bitwise():
    from robot_nav.imagination.cdit import gelu_tanh, gelu_tanh_ops

    every = torch.arange(-32768, 32768, dtype=torch.int32).to(torch.int16).view(torch.bfloat16)
    torch.manual_seed(0)
    x = (torch.randn(3, 17, 40) * 4).to(torch.bfloat16)
    with torch.no_grad():
        for t in (every, x, x.transpose(1, 2)):  # every bit pattern (nan, inf, -0 included), a strided view
            got, ref = gelu_tanh(t), gelu_tanh_ops(t)
            assert got.shape == t.shape and got.dtype == torch.bfloat16
            assert torch.equal(got.view(torch.int16), ref.view(torch.int16))
        xf = x.float()
        assert torch.equal(gelu_tanh(xf), gelu_tanh_ops(xf))  # fp32: the chain itself
