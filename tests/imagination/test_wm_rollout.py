from __future__ import annotations

import pytest
import torch

from robot_nav.errors import ConfigError
from robot_nav.imagination.cdit import CDiT, CDiTConfig
from robot_nav.imagination.data import ActionStats
from robot_nav.imagination.rollout import WorldModel
from robot_nav.imagination.vae import VAE, VAEConfig


def _wm(perturb: bool = True) -> WorldModel:
    torch.manual_seed(0)
    cdit = CDiT(CDiTConfig(latent_size=4, patch_size=2, hidden_size=32, depth=2, num_heads=2))
    if perturb:  # move away from the adaLN-Zero init so outputs depend on the noise
        for p in cdit.parameters():
            torch.nn.init.normal_(p, std=0.05)
    return WorldModel(VAE(VAEConfig(base_channels=8)), cdit, ActionStats.default(), sample_steps=4)


def test_rollout_shapes_and_sparse_decoding():
    wm = _wm()
    K, S, H = 3, 2, 4
    acts = torch.zeros(K, H, 4)
    acts[..., 3] = 1.0
    res = wm.rollout(torch.rand(4, 4, 16, 16) * 2 - 1, acts, torch.randn(384), samples=S, decode_every=2)
    assert res.latents.shape == (K, S, H, 4, 4, 4)
    assert res.decoded_steps == (2, 4)
    assert res.rgb.shape == (K, S, 2, 3, 16, 16) and res.depth.shape == (K, S, 2, 16, 16)
    assert res.sigma.shape == (K,) and bool((res.sigma > 0).all())
    assert res.rgb_spread.shape == (K, 2, 16, 16) and res.depth_spread.shape == (K, 2, 16, 16)
    assert float(res.rgb.min()) >= 0 and float(res.rgb.max()) <= 1
    one = wm.rollout(
        torch.randn(4, 4, 4, 4), acts, torch.randn(384), samples=1, decode_every=1
    )  # latent context
    assert one.decoded_steps == (1, 2, 3, 4) and torch.count_nonzero(one.sigma) == 0


def _reference_rollout(
    wm: WorldModel, ctx: torch.Tensor, acts: torch.Tensor, text: torch.Tensor, noise: torch.Tensor
) -> tuple[torch.Tensor, list[torch.Tensor]]:
    """The plain sliding-window sampler: encode the whole (B, m) window every rollout step."""
    from robot_nav.imagination.cdit import Conditioning
    from robot_nav.imagination.diffusion import ddim_sample

    B, H = acts.shape[:2]
    tok, mode = wm.tokens(acts)
    window, out, windows = ctx, [], []
    for tau in range(H):
        windows.append(window)
        cond = Conditioning(tok[:, tau], torch.full((B,), float(tau + 1)), mode[:, tau], text)
        kvs = wm.cdit.encode_context(window)
        z = ddim_sample(lambda z, t, c=cond, k=kvs: wm.cdit.forward_kv(z, t, c, k), noise[:, tau], 4)
        out.append(z)
        window = torch.cat([window[:, 1:], z[:, None]], 1)
    return torch.stack(out, 1), windows


def test_rollout_is_autoregressive_and_seeded():
    wm = _wm()
    calls = []
    orig = wm.cdit.encode_context

    def spy(frames, first_slot=None):
        calls.append((frames.shape[:2], first_slot))
        return orig(frames, first_slot)

    wm.cdit.encode_context = spy
    ctx = torch.randn(2, 4, 4, 4, 4)
    acts = torch.rand(2, 6, 4)  # H = 6 > m = 4: the window ends up all predictions
    text = torch.randn(2, 384)
    noise = torch.randn(2, 6, 4, 4, 4)
    out = wm.rollout_latents(ctx, acts, text, noise=noise)
    # keys/values once per rollout step (context part + prediction part), never per denoising step
    assert calls == [
        ((2, 4), 0),
        ((2, 3), 0),
        ((2, 1), 3),
        ((2, 2), 0),
        ((2, 2), 2),
        ((2, 1), 0),
        ((2, 3), 1),
        ((2, 4), 0),
        ((2, 4), 0),
    ]
    wm.cdit.encode_context = orig
    ref, windows = _reference_rollout(wm, ctx, acts, text, noise)
    torch.testing.assert_close(out, ref, atol=1e-5, rtol=1e-4)  # = encoding the whole sliding window
    torch.testing.assert_close(windows[1][:, -1], ref[:, 0])  # step 2 sees the prediction of step 1
    torch.testing.assert_close(windows[1][:, :3], ctx[:, 1:])
    # a context / text of batch 1 is shared by all rollouts: same result as B copies
    one = torch.randn(1, 4, 4, 4, 4)
    shared = wm.rollout_latents(one, acts, text[:1], noise=noise)
    copies = wm.rollout_latents(one.expand(2, -1, -1, -1, -1), acts, text[:1].expand(2, -1), noise=noise)
    torch.testing.assert_close(shared, copies, atol=1e-5, rtol=1e-4)
    again = wm.rollout_latents(ctx, acts, torch.randn(2, 384), generator=torch.Generator().manual_seed(1))
    first = wm.rollout_latents(ctx, acts, text, generator=torch.Generator().manual_seed(1))
    assert not torch.equal(first, again)  # text differs -> output differs
    a = wm.rollout_latents(ctx, acts, text, generator=torch.Generator().manual_seed(3))
    b = wm.rollout_latents(ctx, acts, text, generator=torch.Generator().manual_seed(3))
    torch.testing.assert_close(a, b)
    with pytest.raises(ConfigError, match="batch 3"):
        wm.rollout_latents(torch.randn(3, 4, 4, 4, 4), acts, text, noise=noise)


def test_candidates_batched_equal_individual():
    wm = _wm()
    ctx = torch.randn(4, 4, 4, 4)
    acts = torch.rand(3, 4, 4)
    text = torch.randn(384)
    noise = torch.randn(3, 4, 4, 4, 4)
    batched = wm.rollout_latents(
        ctx[None].expand(3, -1, -1, -1, -1), acts, text[None].expand(3, -1), noise=noise
    )
    for k in range(3):
        single = wm.rollout_latents(ctx[None], acts[k : k + 1], text[None], noise=noise[k : k + 1])
        torch.testing.assert_close(batched[k : k + 1], single, atol=1e-5, rtol=1e-4)


def test_bf16_inference_close_to_fp32():
    wm32 = _wm()
    wm16 = WorldModel(wm32.vae, type(wm32.cdit)(wm32.cdit.config), wm32.action_stats, 4, torch.bfloat16)
    wm16.cdit.load_state_dict({k: v.to(torch.bfloat16) for k, v in wm32.cdit.state_dict().items()})
    wm32 = _wm()
    ctx, acts, text = torch.randn(2, 4, 4, 4, 4), torch.rand(2, 2, 4), torch.randn(2, 384)
    noise = torch.randn(2, 2, 4, 4, 4)
    a = wm32.rollout_latents(ctx, acts, text, noise=noise)
    b = wm16.rollout_latents(ctx, acts, text, noise=noise)
    assert b.dtype == torch.float32
    assert float((a - b).abs().mean()) < 0.1 * float(a.abs().mean()) + 1e-3


def test_inference_dtype_follows_cpu_bf16_hardware():
    from robot_nav.imagination.rollout import bf16_is_fast, inference_dtype

    amx = "processor\t: 0\nflags\t\t: fpu avx512f amx_bf16 amx_tile\nbugs\t\t: spectre\n"
    plain = "processor\t: 0\nflags\t\t: fpu avx2 avx512f avx512bw\n"
    assert bf16_is_fast(amx) and bf16_is_fast(plain.replace("avx2", "avx512_bf16"))
    assert not bf16_is_fast(plain) and not bf16_is_fast("")
    assert inference_dtype(True) == torch.bfloat16 and inference_dtype(False) == torch.float32
    assert inference_dtype(None) == (torch.bfloat16 if bf16_is_fast() else torch.float32)


class _CopiedKV(WorldModel):
    """The window's keys/values always materialised per row (as before the broadcast view)."""

    def _window_kv(self, *args, **kw):
        return [(k.contiguous(), v.contiguous()) for k, v in super()._window_kv(*args, **kw)]


@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_shared_context_keys_are_a_broadcast_view_with_the_same_rollout(dtype):
    base = _wm()
    wm = WorldModel(base.vae, base.cdit, base.action_stats, base.sample_steps, dtype)
    copied = _CopiedKV(base.vae, base.cdit, base.action_stats, base.sample_steps, dtype)
    ctx = wm.encode_frames(torch.rand(4, 4, 16, 16) * 2 - 1)
    kvs = wm._window_kv(ctx[None], [], 0, 6)
    assert all(k.shape[0] == 6 and k.stride(0) == 0 for k, _ in kvs)  # tau = 0: one copy, not six
    acts = torch.randn(3, 4, 4) * 0.1
    text = torch.randn(384)
    a = wm.rollout(ctx, acts, text, 2, None, 2, torch.Generator().manual_seed(1))
    b = copied.rollout(ctx, acts, text, 2, None, 2, torch.Generator().manual_seed(1))
    assert torch.equal(a.latents, b.latents) and torch.equal(a.rgb, b.rgb)
