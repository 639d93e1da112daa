"""Batched imagination: K candidate action sequences x S noise samples, H autoregressive steps.

    wm = WorldModel.load(vae_ckpt, cdit_ckpt)              # see robot_nav.imagination.checkpoint
    res = wm.rollout(context_frames, actions, text, samples=2, steps=4, decode_every=2)

Step tau = 1..H denoises the latent of frame m-1+tau from noise, cross-attending to the m most recent
latents (ground truth at first, then its own predictions: a sliding window), conditioned on action tau.
All K*S rollouts run as one batch; the context keys/values are computed once per step and reused by
every denoising step. Only every `decode_every`-th predicted latent is decoded (sparse decoding).
sigma_A (per candidate) = mean over steps and latent elements of the std across the S samples.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import torch

from robot_nav.errors import ConfigError
from robot_nav.imagination.cdit import CDiT, Conditioning, action_tokens
from robot_nav.imagination.data import ActionStats, channel_to_depth
from robot_nav.imagination.diffusion import ddim_step, time_grid
from robot_nav.imagination.vae import VAE


@dataclass(frozen=True)
class RolloutResult:
    latents: torch.Tensor  # (K, S, H, C, h, w) imagined scaled latents
    decoded_steps: tuple[int, ...]  # rollout steps tau (1-based) that were decoded
    rgb: torch.Tensor  # (K, S, H', 3, R, R) float in [0, 1], H' = len(decoded_steps)
    depth: torch.Tensor  # (K, S, H', R, R) [m]
    sigma: torch.Tensor  # (K,) sigma_A: latent spread across samples (0 when S == 1)
    rgb_spread: torch.Tensor  # (K, H', R, R) per-pixel std across samples of RGB (mean over channels)
    depth_spread: torch.Tensor  # (K, H', R, R) [m] per-pixel std across samples of depth


def sample_std(x: torch.Tensor, dim: int) -> torch.Tensor:
    """Unbiased std over `dim` (same as `x.std(dim)`; written out because aten::std took ~40x longer than
    this on the CPU here: 40 ms vs 1 ms for an (8, 2, 2, 3, 64, 64) tensor, 13 % of a rollout)."""
    n = x.shape[dim]
    return ((x - x.mean(dim, keepdim=True)) ** 2).sum(dim).div(max(n - 1, 1)).sqrt()


class WorldModel:
    """VAE + CDiT + action normalisation + sampler settings: the object the planner calls."""

    def __init__(
        self,
        vae: VAE,
        cdit: CDiT,
        action_stats: ActionStats,
        sample_steps: int = 4,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        """dtype: weights/activations of inference (bf16 runs ~2x faster on AMX CPUs; the diffusion state
        z and the sampler arithmetic stay fp32)."""
        self.vae, self.cdit = vae.eval().to(dtype), cdit.eval().to(dtype)
        self.action_stats = action_stats
        self.sample_steps = sample_steps
        self.dtype = dtype

    @property
    def m(self) -> int:
        return self.cdit.config.context_frames

    def tokens(self, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return action_tokens(actions, self.action_stats.scales, self.cdit.config.turn_threshold)

    @torch.no_grad()
    def encode_frames(self, frames: torch.Tensor) -> torch.Tensor:
        """frames (..., 4, R, R) model input -> latents (..., C, h, w)."""
        lead = frames.shape[:-3]
        z = self.vae.encode(frames.reshape(-1, *frames.shape[-3:]).to(self.dtype)).float()
        return z.view(*lead, *z.shape[1:])

    @torch.no_grad()
    def decode_latents(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """latents (N, C, h, w) -> rgb (N, 3, R, R) in [0, 1], depth (N, R, R) [m]."""
        x = self.vae.decode(z.to(self.dtype)).float().clamp(-1, 1)
        return (x[:, :3] + 1) * 0.5, channel_to_depth(x[:, 3])

    @torch.no_grad()
    def rollout_latents(
        self,
        context: torch.Tensor,
        actions: torch.Tensor,
        text: torch.Tensor,
        steps: int | None = None,
        generator: torch.Generator | None = None,
        noise: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """context (B, m, C, h, w) latents, actions (B, H, 4) raw, text (B, 384) -> (B, H, C, h, w).

        `noise` (B, H, C, h, w) fixes the initial noise of every step (for teacher/student comparisons).
        """
        B, H = actions.shape[:2]
        if context.shape[1] != self.m:
            raise ConfigError(f"context has {context.shape[1]} frames, the model was trained with m={self.m}")
        steps = steps or self.sample_steps
        grid = time_grid(steps)
        tok, mode = self.tokens(actions)  # (B, H, 5), (B, H)
        window = context
        out = []
        for tau in range(H):
            cond = Conditioning(tok[:, tau], torch.full((B,), float(tau + 1)), mode[:, tau], text)
            kvs = self.cdit.encode_context(window)  # once per rollout step

            def fn(
                z: torch.Tensor, t: torch.Tensor, cond: Conditioning = cond, kvs: list = kvs
            ) -> torch.Tensor:
                return self.cdit.forward_kv(z, t, cond, kvs)

            shape = context[:, 0].shape
            z = noise[:, tau] if noise is not None else torch.randn(shape, generator=generator)
            for t, s in itertools.pairwise(grid):
                z = ddim_step(fn, z, t, s)
            out.append(z)
            window = torch.cat([window[:, 1:], z[:, None]], 1)  # slide the context window
        return torch.stack(out, 1)

    @torch.no_grad()
    def rollout(
        self,
        context_frames: torch.Tensor,
        actions: torch.Tensor,
        text: torch.Tensor,
        samples: int = 2,
        steps: int | None = None,
        decode_every: int = 2,
        generator: torch.Generator | None = None,
    ) -> RolloutResult:
        """context_frames (m, 4, R, R) model input or (m, C, h, w) latents; actions (K, H, 4); text (384,)."""
        K, H = actions.shape[:2]
        S = samples
        if decode_every < 1 or S < 1:
            raise ConfigError(f"decode_every and samples must be >= 1, got {decode_every}, {samples}")
        ctx = context_frames
        if ctx.shape[-1] != self.cdit.config.latent_size:  # frames, not latents
            ctx = self.encode_frames(ctx)  # (m, C, h, w)
        B = K * S
        ctx_b = ctx[None].expand(B, *ctx.shape)  # (K*S, m, C, h, w)
        act_b = actions.repeat_interleave(S, dim=0)  # (K*S, H, 4): candidate-major
        text_b = text.view(1, -1).expand(B, -1)
        lat = self.rollout_latents(ctx_b, act_b, text_b, steps, generator)  # (K*S, H, C, h, w)
        lat = lat.view(K, S, H, *lat.shape[2:])
        dec_steps = tuple(range(decode_every, H + 1, decode_every)) or (H,)
        sel = lat[:, :, [d - 1 for d in dec_steps]]  # (K, S, H', C, h, w)
        rgb, depth = self.decode_latents(sel.flatten(0, 2))  # (K*S*H', 3, R, R), (K*S*H', R, R)
        rgb = rgb.view(K, S, len(dec_steps), *rgb.shape[1:])
        depth = depth.view(K, S, len(dec_steps), *depth.shape[1:])
        if S > 1:
            sigma = sample_std(lat, 1).mean(dim=(1, 2, 3, 4))
            rgb_spread = sample_std(rgb, 1).mean(dim=2)
            depth_spread = sample_std(depth, 1)
        else:
            sigma = torch.zeros(K)
            rgb_spread = torch.zeros(K, len(dec_steps), *rgb.shape[-2:])
            depth_spread = torch.zeros_like(rgb_spread)
        return RolloutResult(lat, dec_steps, rgb, depth, sigma, rgb_spread, depth_spread)
