"""Shared fixtures: a tiny synthetic data set and tiny VAE/CDiT checkpoints (built once per session)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from robot_nav.imagination.data import SyntheticConfig, write_synthetic
from robot_nav.imagination.train import VAETrainConfig, WorldModelTrainConfig, train_vae, train_world_model
from robot_nav.imagination.vae import VAEConfig

torch.set_num_threads(1)

TINY_VAE = VAEConfig(base_channels=8)


@pytest.fixture(scope="session")
def syn_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("syn") / "data"
    write_synthetic(d, SyntheticConfig(trajectories=6, length=20, resolution=16, seed=0), frames_per_shard=48)
    return d


@pytest.fixture(scope="session")
def vae_ckpt(syn_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ck") / "vae.pt"
    train_vae(
        VAETrainConfig(
            data=str(syn_dir), out=str(out), steps=10, batch_size=8, vae=TINY_VAE, warmup=2, calib_frames=64
        )
    )
    return out


def wm_config(syn_dir: Path, vae_ckpt: Path, out: Path, **kw) -> WorldModelTrainConfig:
    base = dict(
        data=str(syn_dir),
        out=str(out),
        vae_ckpt=str(vae_ckpt),
        steps=6,
        batch_size=4,
        warmup=2,
        checkpoint_every=100,
        log_every=1,
        lr=1e-3,
    )
    base.update(kw)
    return WorldModelTrainConfig(**base)


@pytest.fixture(scope="session")
def make_wm_config():
    return wm_config


@pytest.fixture(scope="session")
def wm_ckpt(syn_dir: Path, vae_ckpt: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ck") / "wm.pt"
    train_world_model(wm_config(syn_dir, vae_ckpt, out))
    return out
