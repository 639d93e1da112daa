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
