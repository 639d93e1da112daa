"""Progressive distillation (Salimans & Ho, ICLR 2022, Algorithm 2) of a v-prediction DDIM sampler.

Stage k trains a student that takes N steps to match a teacher taking 2N DDIM steps: for t = i/N,
t' = t - 1/(2N), t'' = t - 1/N, the teacher runs z_t -> z_t' -> z_t'' and the student's x-prediction at
z_t is regressed on the x that makes ONE DDIM step land on z_t'':

    x_target = (z_t'' - (sigma_t'' / sigma_t) z_t) / (alpha_t'' - (sigma_t'' / sigma_t) alpha_t)

with weight max(SNR_t, 1) ("truncated SNR"). The student starts as a copy of the teacher; after a stage
it becomes the teacher of the next. Schedule: 64 -> 32 -> 16 -> 8 -> 4 (`distill_schedule`).
The loss is generic over model functions `f(z_t, t) -> v_hat`, so the CDiT and toy models share it.
"""

from __future__ import annotations

import torch

from robot_nav.errors import ConfigError
from robot_nav.imagination.diffusion import ModelFn, alpha_sigma, ddim_step, per_sample, predict_x_eps


def distill_schedule(teacher_steps: int = 64, final_steps: int = 4) -> list[int]:
    """Student step counts of the stages, e.g. (64, 4) -> [32, 16, 8, 4]."""
    if teacher_steps < 2 or final_steps < 1 or teacher_steps % final_steps:
        raise ConfigError(f"teacher_steps {teacher_steps} must be final_steps {final_steps} * 2^k")
    out, n = [], teacher_steps
    while n > final_steps:
        if n % 2:
            raise ConfigError(
                f"teacher_steps {teacher_steps} / final_steps {final_steps} is not a power of 2"
            )
        n //= 2
        out.append(n)
    return out


def progressive_distillation_loss(
    student_fn: ModelFn,
    teacher_fn: ModelFn,
    x: torch.Tensor,
    student_steps: int,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """x (B, ...) clean data; student_steps N: the student's step count in this stage."""
    B = x.shape[0]
    i = torch.randint(1, student_steps + 1, (B,), generator=generator)
    t = i.float() / student_steps  # (B,)
    t_mid = t - 0.5 / student_steps
    t2 = t - 1.0 / student_steps
    eps = torch.randn(x.shape, generator=generator)
    a_t, s_t = alpha_sigma(t)
    z_t = per_sample(a_t, x) * x + per_sample(s_t, x) * eps
    with torch.no_grad():
        z_mid = ddim_step(teacher_fn, z_t, t, t_mid)
        z_2 = ddim_step(teacher_fn, z_mid, t_mid, t2)
        a2, s2 = alpha_sigma(t2)
        ratio = s2 / s_t  # (B,)
        x_target = (z_2 - per_sample(ratio, x) * z_t) / per_sample(a2 - ratio * a_t, x)
    x_hat, _ = predict_x_eps(z_t, t, student_fn(z_t, t).float())
    w = torch.clamp(a_t**2 / s_t**2, min=1.0)  # truncated SNR weighting
    per = ((x_hat - x_target) ** 2).flatten(1).mean(1)  # (B,)
    return (w * per).mean()
