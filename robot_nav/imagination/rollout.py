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

import copy
import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import torch

from robot_nav.errors import ConfigError
from robot_nav.imagination.cdit import CDiT, Conditioning, action_tokens, check_attention
from robot_nav.imagination.data import ActionStats, channel_to_depth
from robot_nav.imagination.diffusion import ddim_step, time_grid
from robot_nav.imagination.vae import VAE


@dataclass(frozen=True)
class RolloutGroup:
    """Rows of one request inside a batched rollout (`WorldModel.rollout_latents(groups=...)`)."""

    rows: int  # [rollouts] K*S of the request
    generator: torch.Generator | None  # its noise generator (None: torch's default one)


@dataclass(frozen=True, eq=False)
class RolloutRequest:
    """The arguments of one `WorldModel.rollout` call, to be batched with others (`rollout_many`)."""

    context: torch.Tensor  # (m, 4, R, R) model-input frames or (m, C, h, w) latents
    actions: torch.Tensor  # (K, H, 4) raw actions
    text: torch.Tensor  # (384,) instruction embedding
    samples: int = 2  # S [rollouts] per candidate
    steps: int | None = None  # [denoising steps]; None = the model's
    decode_every: int = 2  # [model steps]
    generator: torch.Generator | None = None  # the request's noise generator

    def __post_init__(self) -> None:
        if self.decode_every < 1 or self.samples < 1:
            raise ConfigError(
                f"decode_every and samples must be >= 1, got {self.decode_every}, {self.samples}"
            )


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


BF16_CPU_FLAGS = ("amx_bf16", "avx512_bf16")  # CPU features that make bf16 matmuls faster than fp32


def bf16_is_fast(cpuinfo: str | None = None) -> bool:
    """True where the CPU has bf16 matmul hardware (`BF16_CPU_FLAGS` in /proc/cpuinfo).

    Without it oneDNN emulates bf16 in fp32 plus conversions: on an AVX-512 Xeon without AMX or
    AVX512-BF16 a 1024^3 matmul runs 9 GFLOP/s in bf16 vs 29 in fp32 and the K=8, S=2 rollout 1.8x
    slower in bf16; with AMX bf16 is ~1.5-2x faster. `cpuinfo`: the file's text (tests).
    """
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text()
        except OSError:
            return False
    flags = set()
    for line in cpuinfo.splitlines():
        if line.startswith("flags"):
            flags.update(line.partition(":")[2].split())
            break
    return any(f in flags for f in BF16_CPU_FLAGS)


def inference_dtype(bf16: bool | None = None) -> torch.dtype:
    """The world model's inference dtype: bf16 / fp32 as asked, or (None) bf16 only where it is fast."""
    if bf16 is None:
        bf16 = bf16_is_fast()
    return torch.bfloat16 if bf16 else torch.float32


class WorldModel:
    """VAE + CDiT + action normalisation + sampler settings: the object the planner calls."""

    def __init__(
        self,
        vae: VAE,
        cdit: CDiT,
        action_stats: ActionStats,
        sample_steps: int = 4,
        dtype: torch.dtype = torch.float32,
        attention: str = "sdpa",
    ) -> None:
        """dtype: weights/activations of inference (bf16 runs ~2x faster on AMX CPUs and ~2x slower on
        CPUs without bf16 hardware: see `inference_dtype`; the diffusion state z and the sampler
        arithmetic stay fp32). attention: the CDiT's attention kernel (`cdit.ATTENTION_KERNELS`: "sdpa"
        the trained model's, "bmm" faster and not bit-identical; `with_attention`)."""
        self.vae, self.cdit = vae.eval().to(dtype), cdit.eval().to(dtype)
        # channels_last convolutions: VAE decode of 32 frames 0.34 -> 0.23 CPU s (fp32, 1 thread, Xeon)
        self.vae.to(memory_format=torch.channels_last)
        self.action_stats = action_stats
        self.sample_steps = sample_steps
        self.dtype = dtype
        self.attention = check_attention(attention)

    def with_attention(self, attention: str) -> WorldModel:
        """The same model (shared weights, no copy) rolling out with attention kernel `attention`."""
        other = copy.copy(self)
        other.attention = check_attention(attention)
        return other

    @property
    def m(self) -> int:
        return self.cdit.config.context_frames

    def tokens(self, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return action_tokens(actions, self.action_stats.scales, self.cdit.config.turn_threshold)

    @torch.no_grad()
    def encode_frames(self, frames: torch.Tensor) -> torch.Tensor:
        """frames (..., 4, R, R) model input -> latents (..., C, h, w)."""
        lead = frames.shape[:-3]
        x = frames.reshape(-1, *frames.shape[-3:]).to(self.dtype)
        z = self.vae.encode(x.contiguous(memory_format=torch.channels_last)).float().contiguous()
        return z.view(*lead, *z.shape[1:])

    @torch.no_grad()
    def decode_latents(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """latents (N, C, h, w) -> rgb (N, 3, R, R) in [0, 1], depth (N, R, R) [m]."""
        z = z.to(self.dtype).contiguous(memory_format=torch.channels_last)
        x = self.vae.decode(z).float().contiguous().clamp_(-1, 1)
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
        groups: Sequence[RolloutGroup] | None = None,
    ) -> torch.Tensor:
        """context (B or 1, m, C, h, w) latents, actions (B, H, 4) raw, text (B or 1, 384) -> (B, H, C, h, w).

        A context (or text) of batch 1 is shared by all B rollouts: its keys/values are computed once per
        rollout step, not B times. Per step tau the window is the last m - tau context frames followed by
        the tau predictions so far (a sliding window); keys/values are per frame and per token, so the
        shared frames and the predicted frames are encoded separately (each in its window slot) and
        concatenated: the same numbers as encoding the whole window, without B copies of the context.
        `noise` (B, H, C, h, w) fixes the initial noise of every step (for teacher/student comparisons).

        `groups` (several rollout requests in one batch, `rollout_many`): the B rows are the groups' rows in
        order, group g's context / text being `context[g]` / `text[g]` (context (G, m, ...), text (G, 384))
        and its noise drawn from its own generator, per step, exactly as a batch of that group alone would
        draw it; `generator` is then unused. Everything that is per group (context keys/values, the text
        embedding) is computed per group at batch 1, as a lone rollout computes it.
        """
        B, H = actions.shape[:2]
        m = self.m
        if context.shape[1] != m:
            raise ConfigError(f"context has {context.shape[1]} frames, the model was trained with m={m}")
        if groups is not None:
            if (
                sum(g.rows for g in groups) != B
                or context.shape[0] != len(groups)
                or text.shape[0] != len(groups)
            ):
                raise ConfigError(
                    f"{len(groups)} groups of {sum(g.rows for g in groups)} rows do not match actions batch "
                    f"{B}, context batch {context.shape[0]}, text batch {text.shape[0]}"
                )
        elif context.shape[0] not in (1, B) or text.shape[0] not in (1, B):
            raise ConfigError(
                f"context batch {context.shape[0]} / text batch {text.shape[0]} must be 1 or B = {B}"
            )
        steps = steps or self.sample_steps
        grid = time_grid(steps)
        cdit = self.cdit
        tok, mode = self.tokens(actions)  # (B, H, 5), (B, H)
        dt = cdit.pos_embed.dtype
        if groups is None:
            text_emb = cdit.y_embedder(text.to(dt)).expand(B, -1)  # constant over the rollout
            text_rows = text
        else:
            rows = torch.tensor([g.rows for g in groups])
            text_emb = torch.cat(
                [cdit.y_embedder(text[i : i + 1].to(dt)).expand(g.rows, -1) for i, g in enumerate(groups)]
            )
            text_rows = text.repeat_interleave(rows, dim=0)
        times = [torch.full((B,), t, dtype=torch.float32) for t in grid]
        attention = self.attention
        preds: list[torch.Tensor] = []
        for tau in range(H):
            cond = Conditioning(tok[:, tau], torch.full((B,), float(tau + 1)), mode[:, tau], text_rows)
            static = cdit.static_condition(cond, text_emb)  # (B, D): reused by every denoising step
            kvs = self._window_kv(context, preds, tau, B, groups)  # once per rollout step

            def fn(
                z: torch.Tensor,
                t: torch.Tensor,
                cond: Conditioning = cond,
                kvs: list = kvs,
                static: torch.Tensor = static,
            ) -> torch.Tensor:
                return cdit.forward_kv(z, t, cond, kvs, static, attention)

            if noise is not None:
                z = noise[:, tau]
            elif groups is not None:
                z = torch.cat(
                    [torch.randn((g.rows, *context.shape[-3:]), generator=g.generator) for g in groups]
                )
            else:
                z = torch.randn((B, *context.shape[-3:]), generator=generator)
            for t, s in itertools.pairwise(times):
                z = ddim_step(fn, z, t, s)
            preds.append(z)
        return torch.stack(preds, 1)

    def _window_kv(
        self,
        context: torch.Tensor,
        preds: list[torch.Tensor],
        tau: int,
        B: int,
        groups: Sequence[RolloutGroup] | None = None,
    ) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Per-block keys/values (B, heads, m*N, D/heads) of the window at rollout step tau (0-based):
        context frames tau.. in slots 0.., then the last min(tau, m) predictions. With `groups` the context
        of each group is encoded on its own (batch 1) and repeated over the group's rows."""
        m = self.m
        n_ctx = max(m - tau, 0)
        parts: list[list[tuple[torch.Tensor, torch.Tensor]]] = []
        if n_ctx and groups is not None:
            per = [
                self.cdit.encode_context(context[i : i + 1, tau:], first_slot=0) for i in range(len(groups))
            ]
            parts.append(
                [
                    (
                        torch.cat(
                            [p[b][0].expand(g.rows, -1, -1, -1) for p, g in zip(per, groups, strict=True)]
                        ),
                        torch.cat(
                            [p[b][1].expand(g.rows, -1, -1, -1) for p, g in zip(per, groups, strict=True)]
                        ),
                    )
                    for b in range(len(per[0]))
                ]
            )
        elif n_ctx:
            parts.append(self.cdit.encode_context(context[:, tau:], first_slot=0))
        recent = preds[len(preds) - (m - n_ctx) :] if m > n_ctx else []
        if recent:
            parts.append(self.cdit.encode_context(torch.stack(recent, 1), first_slot=n_ctx))
        out = []
        for blk in zip(*parts, strict=True):
            ks = [k.expand(B, -1, -1, -1) for k, _ in blk]
            vs = [v.expand(B, -1, -1, -1) for _, v in blk]
            if len(ks) == 1:  # the context alone: a broadcast view, not B copies (the same attention
                # values; the copy cost about half of the cross-attention's time)
                out.append((ks[0], vs[0]))
            else:
                out.append((torch.cat(ks, 2), torch.cat(vs, 2)))
        return out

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
        K = actions.shape[0]
        S = samples
        if decode_every < 1 or S < 1:
            raise ConfigError(f"decode_every and samples must be >= 1, got {decode_every}, {samples}")
        ctx = context_frames
        if ctx.shape[-1] != self.cdit.config.latent_size:  # frames, not latents
            ctx = self.encode_frames(ctx)  # (m, C, h, w)
        act_b = actions.repeat_interleave(S, dim=0)  # (K*S, H, 4): candidate-major
        # context and text of batch 1: shared by all K*S rollouts (their keys/values computed once)
        lat = self.rollout_latents(ctx[None], act_b, text.view(1, -1), steps, generator)  # (K*S, H, C, h, w)
        return self._finish(lat, K, S, decode_every)

    def _finish(self, lat: torch.Tensor, K: int, S: int, decode_every: int) -> RolloutResult:
        """(K*S, H, C, h, w) latents of one request -> its RolloutResult (sparse decoding, spreads)."""
        H = lat.shape[1]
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

    @torch.no_grad()
    def rollout_many(self, requests: Sequence[RolloutRequest]) -> list[RolloutResult]:
        """Several `rollout` calls (e.g. of different episodes) with one batched denoising pass per step:
        the denoiser runs once on all requests' K*S rows, every request keeps its own context, text and
        noise generator (drawn as `rollout` draws it) and is decoded on its own. Requests of different
        horizons or sampler steps are run in one batch per (H, steps). Returns the results in order.

        Numerics: each request gets the same values as its own `rollout` call except where the matrix
        kernels' results depend on the batch size (bf16 / fp32 GEMMs may block differently for more rows);
        `benchmarks/eval_throughput` measures the difference."""
        out: list[RolloutResult | None] = [None] * len(requests)
        by_shape: dict[tuple[int, int], list[int]] = {}
        for i, r in enumerate(requests):
            by_shape.setdefault((int(r.actions.shape[1]), int(r.steps or self.sample_steps)), []).append(i)
        for (_, steps), idx in by_shape.items():
            reqs = [requests[i] for i in idx]
            ctxs = []
            for r in reqs:
                ctx = r.context
                if ctx.shape[-1] != self.cdit.config.latent_size:
                    ctx = self.encode_frames(ctx)
                ctxs.append(ctx)
            groups = [RolloutGroup(int(r.actions.shape[0]) * r.samples, r.generator) for r in reqs]
            acts = torch.cat([r.actions.repeat_interleave(r.samples, dim=0) for r in reqs])
            texts = torch.stack([r.text.reshape(-1) for r in reqs])
            lat = self.rollout_latents(torch.stack(ctxs), acts, texts, steps, groups=groups)
            start = 0
            for i, r, g in zip(idx, reqs, groups, strict=True):
                out[i] = self._finish(
                    lat[start : start + g.rows], int(r.actions.shape[0]), r.samples, r.decode_every
                )
                start += g.rows
        return out  # type: ignore[return-value]
