"""`WorldModel.rollout_many`: several requests (own context, text, samples, noise generator) in one batched
denoising pass give the same results as one `rollout` per request, up to the GEMM kernels' dependence on the
batch size (fp32: measured up to 6e-6 on these tiny-model outputs, 0 in bf16 here)."""

from __future__ import annotations

import pytest
import torch

from robot_nav.errors import ConfigError
from robot_nav.imagination.cdit import CDiT, CDiTConfig
from robot_nav.imagination.data import ActionStats
from robot_nav.imagination.rollout import RolloutRequest, WorldModel
from robot_nav.imagination.vae import VAE, VAEConfig

FIELDS = ("latents", "rgb", "depth", "sigma", "rgb_spread", "depth_spread")


def _wm(dtype: torch.dtype = torch.float32) -> WorldModel:
    torch.manual_seed(0)
    cdit = CDiT(CDiTConfig(latent_size=4, patch_size=2, hidden_size=32, depth=2, num_heads=2))
    for p in cdit.parameters():  # away from the adaLN-Zero init: outputs depend on context, text and noise
        torch.nn.init.normal_(p, std=0.05)
    return WorldModel(VAE(VAEConfig(base_channels=8)), cdit, ActionStats.default(), 2, dtype)


def _requests(n: int) -> list[dict]:
    torch.manual_seed(1)
    out = []
    for i in range(n):
        acts = torch.randn(2 + i, 4, 4) * 0.1
        acts[..., 3] = 1.0
        frames = i % 2 == 0  # model-input frames for some, latents for others
        ctx = torch.rand(4, 4, 16, 16) * 2 - 1 if frames else torch.randn(4, 4, 4, 4)
        out.append(dict(context=ctx, actions=acts, text=torch.randn(384), samples=1 + i % 2, seed=10 + i))
    return out


@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_rollout_many_equals_one_rollout_per_request(dtype: torch.dtype) -> None:
    wm = _wm(dtype)
    reqs = _requests(3)
    alone = [
        wm.rollout(
            r["context"],
            r["actions"],
            r["text"],
            samples=r["samples"],
            decode_every=2,
            generator=torch.Generator().manual_seed(r["seed"]),
        )
        for r in reqs
    ]
    many = wm.rollout_many(
        [
            RolloutRequest(
                r["context"],
                r["actions"],
                r["text"],
                r["samples"],
                None,
                2,
                torch.Generator().manual_seed(r["seed"]),
            )
            for r in reqs
        ]
    )
    assert len(many) == len(reqs)
    for a, b in zip(alone, many, strict=True):
        assert a.decoded_steps == b.decoded_steps
        for f in FIELDS:
            x, y = getattr(a, f).float(), getattr(b, f).float()
            assert x.shape == y.shape, f
            # a GEMM over more rows may block its sums differently: last-bit differences, never more
            assert torch.allclose(x, y, rtol=1e-4, atol=1e-4), (f, float((x - y).abs().max()))


def test_rollout_many_draws_each_request_from_its_own_generator() -> None:
    wm = _wm()
    r = _requests(1)[0]
    req = lambda seed: RolloutRequest(  # noqa: E731
        r["context"], r["actions"], r["text"], 2, None, 2, torch.Generator().manual_seed(seed)
    )
    a, b = wm.rollout_many([req(1), req(2)])
    assert not torch.equal(a.latents, b.latents)  # same inputs, different noise
    c, d = wm.rollout_many([req(1), req(1)])
    assert torch.equal(c.latents, d.latents) and torch.equal(a.latents, c.latents)


def test_rollout_many_groups_requests_of_different_horizons() -> None:
    wm = _wm()
    r = _requests(2)
    short = RolloutRequest(
        r[0]["context"], r[0]["actions"][:, :2], r[0]["text"], 1, None, 1, torch.Generator().manual_seed(0)
    )
    long = RolloutRequest(
        r[1]["context"], r[1]["actions"], r[1]["text"], 2, None, 2, torch.Generator().manual_seed(0)
    )
    s, lg = wm.rollout_many([short, long])
    assert s.latents.shape[2] == 2 and lg.latents.shape[2] == 4
    ref = wm.rollout(
        r[0]["context"],
        r[0]["actions"][:, :2],
        r[0]["text"],
        samples=1,
        decode_every=1,
        generator=torch.Generator().manual_seed(0),
    )
    assert torch.equal(ref.latents, s.latents)


def test_bad_request_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="samples"):
        RolloutRequest(torch.zeros(4, 4, 4, 4), torch.zeros(2, 4, 4), torch.zeros(384), samples=0)


@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_rollout_many_with_bmm_attention_is_close_to_one_rollout_per_request(dtype: torch.dtype) -> None:
    """With the "bmm" kernel too a batch of requests gives each request its lone rollout's values, up to the
    GEMMs' dependence on the batch size (the same bound as the flash kernel's test)."""
    wm = _wm(dtype).with_attention("bmm")
    reqs = _requests(3)
    gens = [torch.Generator().manual_seed(r["seed"]) for r in reqs]
    alone = [
        wm.rollout(r["context"], r["actions"], r["text"], samples=r["samples"], decode_every=2, generator=g)
        for r, g in zip(reqs, gens, strict=True)
    ]
    many = wm.rollout_many(
        [
            RolloutRequest(
                r["context"],
                r["actions"],
                r["text"],
                r["samples"],
                None,
                2,
                torch.Generator().manual_seed(r["seed"]),
            )
            for r in reqs
        ]
    )
    for a, b in zip(alone, many, strict=True):
        for f in FIELDS:
            x, y = getattr(a, f).float(), getattr(b, f).float()
            assert torch.allclose(x, y, rtol=1e-4, atol=1e-4), (f, float((x - y).abs().max()))
