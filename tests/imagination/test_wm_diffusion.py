from __future__ import annotations

import pytest
import torch

from robot_nav.errors import ConfigError
from robot_nav.imagination.diffusion import alpha_sigma, ddim_sample, predict_x_eps, q_sample, v_target
from robot_nav.imagination.distill import distill_schedule


def test_v_parameterisation_roundtrip():
    x, eps, t = torch.randn(5, 3), torch.randn(5, 3), torch.rand(5)
    z = q_sample(x, t, eps)
    xh, eh = predict_x_eps(z, t, v_target(x, t, eps))
    torch.testing.assert_close(xh, x)
    torch.testing.assert_close(eh, eps)
    a, s = alpha_sigma(t)
    torch.testing.assert_close(a**2 + s**2, torch.ones(5))


def test_ddim_with_oracle_reaches_point_mass():
    x0 = torch.tensor([[1.5, -0.5]])

    def oracle(z: torch.Tensor, t: torch.Tensor) -> torch.Tensor:  # exact v for data = delta(x0)
        a, s = alpha_sigma(t)
        eps = (z - a[:, None] * x0) / s[:, None]
        return a[:, None] * eps - s[:, None] * x0

    for steps in (1, 4, 50):
        torch.testing.assert_close(
            ddim_sample(oracle, torch.randn(4, 2), steps), x0.expand(4, 2), atol=1e-4, rtol=0
        )


def test_distill_schedule():
    assert distill_schedule(64, 4) == [32, 16, 8, 4]
    assert distill_schedule(8, 1) == [4, 2, 1]
    with pytest.raises(ConfigError):
        distill_schedule(50, 4)
