"""Continuous-time cosine noise schedule, v-prediction, and the DDIM sampler (teacher and student).

  z_t = alpha_t x + sigma_t eps,  alpha_t = cos(pi t / 2), sigma_t = sin(pi t / 2), t in [0, 1]
  v   = alpha_t eps - sigma_t x   (the network's target; Salimans & Ho 2022)
  x_hat = alpha_t z_t - sigma_t v_hat,  eps_hat = sigma_t z_t + alpha_t v_hat
  DDIM (eta = 0) from t to s:  z_s = alpha_s x_hat + sigma_s eps_hat

The sampler is generic over `model_fn(z_t (B, ...), t (B,)) -> v_hat`, so the same code runs the CDiT
teacher (50 or 64 steps), the distilled student (<= 4 steps) and the toy models in the tests.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import torch

ModelFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def alpha_sigma(t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Cosine schedule: t (B,) in [0, 1] -> alpha_t, sigma_t (B,)."""
    return torch.cos(0.5 * math.pi * t), torch.sin(0.5 * math.pi * t)


def per_sample(a: torch.Tensor, like: torch.Tensor) -> torch.Tensor:  # (B,) -> (B, 1, 1, ...)
    return a.view(-1, *([1] * (like.dim() - 1)))


def q_sample(x: torch.Tensor, t: torch.Tensor, eps: torch.Tensor) -> torch.Tensor:
    a, s = alpha_sigma(t)
    return per_sample(a, x) * x + per_sample(s, x) * eps


def v_target(x: torch.Tensor, t: torch.Tensor, eps: torch.Tensor) -> torch.Tensor:
    a, s = alpha_sigma(t)
    return per_sample(a, x) * eps - per_sample(s, x) * x


def predict_x_eps(z: torch.Tensor, t: torch.Tensor, v: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    a, s = alpha_sigma(t)
    a, s = per_sample(a, z), per_sample(s, z)
    return a * z - s * v, s * z + a * v


def ddim_step(
    model_fn: ModelFn, z: torch.Tensor, t: float | torch.Tensor, s: float | torch.Tensor
) -> torch.Tensor:
    """One deterministic DDIM step from time t to time s < t (scalars or per-sample (B,)); z (B, ...)."""
    tt = torch.as_tensor(t, dtype=torch.float32).expand(z.shape[0])
    ss = torch.as_tensor(s, dtype=torch.float32).expand(z.shape[0])
    x_hat, eps_hat = predict_x_eps(z, tt, model_fn(z, tt).float())
    a_s, s_s = alpha_sigma(ss)
    return per_sample(a_s, z) * x_hat + per_sample(s_s, z) * eps_hat


def time_grid(steps: int) -> list[float]:
    """Uniform grid 1 = t_0 > t_1 > ... > t_steps = 0 (the grid progressive distillation halves)."""
    return [1.0 - i / steps for i in range(steps + 1)]


@torch.no_grad()
def ddim_sample(model_fn: ModelFn, noise: torch.Tensor, steps: int) -> torch.Tensor:
    """DDIM from pure noise z_1 = noise (B, ...) in `steps` uniform steps -> x_0 estimate (B, ...)."""
    grid = time_grid(steps)
    z = noise
    for t, s in itertools.pairwise(grid):
        z = ddim_step(model_fn, z, t, s)
    return z


def diffusion_loss(
    model_fn: ModelFn, x: torch.Tensor, generator: torch.Generator | None = None
) -> torch.Tensor:
    """v-prediction MSE at t ~ U(0, 1); x (B, ...) clean latents."""
    t = torch.rand(x.shape[0], generator=generator)
    eps = torch.randn(x.shape, generator=generator)
    v = model_fn(q_sample(x, t, eps), t)
    return ((v.float() - v_target(x, t, eps)) ** 2).mean()
