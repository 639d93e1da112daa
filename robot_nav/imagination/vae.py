"""Small convolutional KL-VAE on RGB + depth (4 channels): (B, 4, R, R) -> latent (B, z, R/f, R/f).

The default (R = 64, f = 4, z = 4) gives a 16x16x4 latent: 16x fewer numbers than the input, fine
enough to keep door frames and furniture edges that a 64x compression (8x8x4) blurs away. The latent is
multiplied by `scale_factor` (1 / std of the posterior means over training data, as in Stable Diffusion)
before diffusion, so that the diffusion model sees unit-variance latents.

    python -m robot_nav.imagination.vae   # prints parameter count and shapes
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from robot_nav.errors import ConfigError


@dataclass(frozen=True)
class VAEConfig:
    in_channels: int = 4  # RGB + depth channel
    latent_channels: int = 4  # z
    base_channels: int = 32  # width of the first stage (doubles per downsampling)
    downsample: int = 2  # number of /2 stages: f = 2**downsample (2 -> 64x64 becomes 16x16)
    kl_weight: float = 1e-4  # [-] beta on the KL term, per latent element relative to per-pixel recon
    depth_weight: float = 2.0  # [-] weight of the depth channel's reconstruction loss vs each RGB channel
    scale_factor: float = 1.0  # latent scaling, set from data by `calibrate_scale`

    def __post_init__(self) -> None:
        if self.in_channels < 1 or self.latent_channels < 1 or self.base_channels < 4:
            raise ConfigError(f"VAEConfig channels must be positive, got {self}")
        if self.base_channels % 8:
            raise ConfigError(
                f"VAEConfig.base_channels must be a multiple of 8 (GroupNorm), got {self.base_channels}"
            )
        if not 0 <= self.downsample <= 4:
            raise ConfigError(f"VAEConfig.downsample must be in 0..4, got {self.downsample}")
        if self.kl_weight < 0 or self.scale_factor <= 0:
            raise ConfigError(f"VAEConfig.kl_weight >= 0 and scale_factor > 0 required, got {self}")

    @property
    def factor(self) -> int:
        return 2**self.downsample


class ResBlock(nn.Module):
    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        self.norm1 = nn.GroupNorm(min(8, cin), cin)
        self.conv1 = nn.Conv2d(cin, cout, 3, padding=1)
        self.norm2 = nn.GroupNorm(min(8, cout), cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, padding=1)
        self.skip = nn.Conv2d(cin, cout, 1) if cin != cout else nn.Identity()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.conv1(F.silu(self.norm1(x)))
        h = self.conv2(F.silu(self.norm2(h)))
        return self.skip(x) + h


class VAE(nn.Module):
    def __init__(self, config: VAEConfig = VAEConfig()) -> None:
        super().__init__()
        self.config = config
        c = config.base_channels
        enc: list[nn.Module] = [nn.Conv2d(config.in_channels, c, 3, padding=1)]
        ch = c
        for _ in range(config.downsample):
            enc += [ResBlock(ch, ch), nn.Conv2d(ch, ch * 2, 4, stride=2, padding=1)]
            ch *= 2
        enc += [
            ResBlock(ch, ch),
            nn.GroupNorm(8, ch),
            nn.SiLU(),
            nn.Conv2d(ch, 2 * config.latent_channels, 3, padding=1),
        ]
        self.encoder = nn.Sequential(*enc)
        dec: list[nn.Module] = [nn.Conv2d(config.latent_channels, ch, 3, padding=1), ResBlock(ch, ch)]
        for _ in range(config.downsample):
            dec += [
                nn.Upsample(scale_factor=2, mode="nearest"),
                nn.Conv2d(ch, ch // 2, 3, padding=1),
                ResBlock(ch // 2, ch // 2),
            ]
            ch //= 2
        dec += [nn.GroupNorm(8, ch), nn.SiLU(), nn.Conv2d(ch, config.in_channels, 3, padding=1)]
        self.decoder = nn.Sequential(*dec)
        self.register_buffer("scale_factor", torch.tensor(float(config.scale_factor)))

    def posterior(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """x (B, 4, R, R) in [-1, 1] -> mean, logvar (B, z, R/f, R/f)."""
        mean, logvar = self.encoder(x).chunk(2, dim=1)
        return mean, logvar.clamp(-30.0, 20.0)

    def encode(
        self, x: torch.Tensor, sample: bool = False, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """x (B, 4, R, R) -> scaled latent (B, z, R/f, R/f) (posterior mean unless sample=True)."""
        mean, logvar = self.posterior(x)
        if sample:
            mean = mean + torch.exp(0.5 * logvar) * torch.randn(
                mean.shape, generator=generator, dtype=mean.dtype
            )
        return mean * self.scale_factor

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        """scaled latent (B, z, h, w) -> reconstruction (B, 4, h*f, w*f), ~[-1, 1] (no tanh; clamp later)."""
        return self.decoder(z / self.scale_factor)

    def loss(
        self, x: torch.Tensor, generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, dict[str, float]]:
        """ELBO-style loss: weighted L1 + L2 reconstruction + beta * KL; returns (loss, parts for the log)."""
        mean, logvar = self.posterior(x)
        z = mean + torch.exp(0.5 * logvar) * torch.randn(mean.shape, generator=generator, dtype=mean.dtype)
        rec = self.decoder(z)  # (B, 4, R, R)
        w = torch.ones(x.shape[1], dtype=x.dtype)
        w[-1] = self.config.depth_weight
        err = (rec - x).abs() + (rec - x) ** 2  # (B, 4, R, R)
        rec_loss = (err.mean(dim=(0, 2, 3)) * w).sum() / w.sum()
        kl = 0.5 * (mean**2 + logvar.exp() - 1.0 - logvar).mean()
        loss = rec_loss + self.config.kl_weight * kl
        return loss, {"rec": float(rec_loss.detach()), "kl": float(kl.detach())}

    @torch.no_grad()
    def calibrate_scale(self, x: torch.Tensor) -> float:
        """Set scale_factor = 1 / std of posterior means over a data batch x (N, 4, R, R); returns it."""
        mean, _ = self.posterior(x)
        s = 1.0 / float(mean.std().clamp_min(1e-6))
        self.scale_factor.fill_(s)
        return s


if __name__ == "__main__":
    v = VAE()
    x = torch.randn(2, 4, 64, 64)
    print(
        sum(p.numel() for p in v.parameters()),
        "params;",
        tuple(v.encode(x).shape),
        tuple(v.decode(v.encode(x)).shape),
    )
