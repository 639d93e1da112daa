"""Progressive distillation on a toy 2-D problem: the 4-step student must match the 64-step teacher
much better than the teacher itself sampled with only 4 DDIM steps."""

from __future__ import annotations

import copy

import pytest
import torch
from torch import nn

from robot_nav.imagination.diffusion import ddim_sample, diffusion_loss
from robot_nav.imagination.distill import distill_schedule, progressive_distillation_loss


class ToyDenoiser(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(2 + 16, 128), nn.SiLU(), nn.Linear(128, 128), nn.SiLU(), nn.Linear(128, 2)
        )

    def forward(self, z: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        f = torch.arange(1, 9, dtype=torch.float32)[None] * t[:, None] * 3.14159
        return self.net(torch.cat([z, torch.sin(f), torch.cos(f)], 1))


def _data(n: int, g: torch.Generator) -> torch.Tensor:  # 4-mode mixture on a ring
    k = torch.randint(0, 4, (n,), generator=g).float() * (3.14159 / 2)
    return torch.stack([torch.cos(k), torch.sin(k)], 1) * 1.5 + 0.08 * torch.randn(n, 2, generator=g)


@pytest.mark.slow  # ~6 s on one core
def test_progressive_distillation_toy():
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(0)
    teacher = ToyDenoiser()
    opt = torch.optim.Adam(teacher.parameters(), 2e-3)
    for _ in range(600):
        loss = diffusion_loss(teacher, _data(256, g), g)
        opt.zero_grad()
        loss.backward()
        opt.step()
    teacher.requires_grad_(False)
    original = copy.deepcopy(teacher)
    student = None
    for n in distill_schedule(64, 4):
        student = copy.deepcopy(teacher).requires_grad_(True)
        opt = torch.optim.Adam(student.parameters(), 1e-3)
        for _ in range(150):
            loss = progressive_distillation_loss(student, teacher, _data(256, g), n, g)
            opt.zero_grad()
            loss.backward()
            opt.step()
        teacher = copy.deepcopy(student).requires_grad_(False)
    noise = torch.randn(2000, 2, generator=g)
    with torch.no_grad():
        ref = ddim_sample(original, noise, 64)
        stu = ddim_sample(student, noise, 4)
        naive = ddim_sample(original, noise, 4)
    err_student = (stu - ref).norm(dim=1).mean()
    err_naive = (naive - ref).norm(dim=1).mean()
    assert err_student < 0.6 * err_naive, (float(err_student), float(err_naive))
