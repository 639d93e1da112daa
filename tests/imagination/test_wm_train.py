from __future__ import annotations

import json

import pytest
import torch

from robot_nav.errors import CheckpointError, ConfigError
from robot_nav.imagination.checkpoint import load_checkpoint, load_vae, load_world_model, save_checkpoint
from robot_nav.imagination.data import WindowDataset, collate_windows, load_manifest
from robot_nav.imagination.train import (
    DistillTrainConfig,
    cdit_loss,
    export_checkpoint,
    train_distill,
    train_world_model,
)


def _fixed_loss(wm_path, syn_dir) -> float:
    wm = load_world_model(wm_path, ema=False)
    b = collate_windows([w for _, w in zip(range(16), WindowDataset(syn_dir, 4, 4, seed=9), strict=False)])
    g = torch.Generator().manual_seed(123)
    with torch.no_grad():
        return float(sum(cdit_loss(wm.cdit, wm.vae, wm.action_stats, b, g, 4) for _ in range(4)) / 4)


def test_training_reduces_loss(syn_dir, vae_ckpt, tmp_path, make_wm_config):
    out = tmp_path / "wm.pt"
    train_world_model(make_wm_config(syn_dir, vae_ckpt, out, steps=1, lr=1e-9, warmup=0))
    before = _fixed_loss(out, syn_dir)
    out2 = tmp_path / "wm2.pt"
    losses = train_world_model(make_wm_config(syn_dir, vae_ckpt, out2, steps=40, batch_size=8, lr=2e-3))
    after = _fixed_loss(out2, syn_dir)
    assert after < 0.8 * before, (before, after)
    log = [json.loads(line) for line in (tmp_path / "wm2.pt.jsonl").read_text().splitlines()]
    assert [r["step"] for r in log] == list(range(1, 41)) and len(losses) == 40


def test_resume_is_exact(syn_dir, vae_ckpt, tmp_path, make_wm_config):
    full = train_world_model(make_wm_config(syn_dir, vae_ckpt, tmp_path / "a.pt", steps=5))
    first = train_world_model(make_wm_config(syn_dir, vae_ckpt, tmp_path / "b.pt", steps=5, stop_at=3))
    assert first == full[:3]
    rest = train_world_model(make_wm_config(syn_dir, vae_ckpt, tmp_path / "b.pt", steps=5, resume=True))
    assert rest == full[3:]  # bit-identical losses after resume (weights, EMA, optimizer, RNG, data position)
    a, b = load_checkpoint(tmp_path / "a.pt"), load_checkpoint(tmp_path / "b.pt")
    for k in a["ema"]:
        assert torch.equal(a["ema"][k], b["ema"][k])
    cfg = json.loads(a["train_config"])
    assert cfg["size"] == "tiny" and cfg["steps"] == 5  # resolved config is in the checkpoint


def test_checkpoint_errors(wm_ckpt, vae_ckpt, tmp_path):
    with pytest.raises(CheckpointError, match="does not exist"):
        load_world_model(tmp_path / "nope.pt")
    raw = wm_ckpt.read_bytes()
    (tmp_path / "trunc.pt").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(CheckpointError, match="truncated"):
        load_world_model(tmp_path / "trunc.pt")
    (tmp_path / "junk.pt").write_bytes(b"\x00" * 100)
    with pytest.raises(CheckpointError):
        load_world_model(tmp_path / "junk.pt")
    with pytest.raises(CheckpointError, match="'vae' checkpoint"):
        load_world_model(vae_ckpt)
    ck = load_checkpoint(wm_ckpt)
    cfg = json.loads(ck["model_config"])
    cfg["hidden_size"] = 64
    ck["model_config"] = json.dumps(cfg)
    save_checkpoint(tmp_path / "shape.pt", {k: v for k, v in ck.items() if k != "format"})
    with pytest.raises(CheckpointError, match="do not fit"):
        load_world_model(tmp_path / "shape.pt")
    torch.save(
        {"format": 1, "kind": "vae", "model": {}, "model_config": "{}", "step": 0, "obj": object()},
        tmp_path / "pickle.pt",
    )
    with pytest.raises(CheckpointError, match="weights-only"):
        load_vae(tmp_path / "pickle.pt")


def test_vae_scale_and_export(vae_ckpt, wm_ckpt, syn_dir, tmp_path):
    vae = load_vae(vae_ckpt)
    b = collate_windows([w for _, w in zip(range(64), WindowDataset(syn_dir, 1, 0, seed=1), strict=False)])
    with torch.no_grad():
        z = vae.encode(b.frames[:, 0])
    assert 0.7 < float(z.std()) < 1.3  # latent scale factor computed from data
    n = export_checkpoint(wm_ckpt, tmp_path / "slim.pt")
    assert n < wm_ckpt.stat().st_size / 3
    wm = load_world_model(tmp_path / "slim.pt")
    assert wm.cdit.x_embedder.proj.weight.dtype == torch.float32


def test_distill_runs_and_resumes(wm_ckpt, syn_dir, tmp_path):
    base = dict(
        data=str(syn_dir),
        teacher=str(wm_ckpt),
        steps=2,
        batch_size=2,
        warmup=1,
        teacher_steps=8,
        final_steps=2,
        checkpoint_every=1,
        log_every=1,
    )
    out = tmp_path / "st.pt"
    losses = train_distill(DistillTrainConfig(out=str(out), **base))
    assert len(losses) == 4 and all(torch.isfinite(torch.tensor(losses)))  # 2 stages (8 -> 4 -> 2) x 2 steps
    wm = load_world_model(out)
    assert wm.sample_steps == 2
    log = [json.loads(line) for line in (tmp_path / "st.pt.jsonl").read_text().splitlines()]
    assert [r["student_steps"] for r in log] == [4, 4, 2, 2]  # both stages logged
    part = tmp_path / "st2.pt"
    first = train_distill(DistillTrainConfig(out=str(part), stop_at=1, **base))
    rest = train_distill(DistillTrainConfig(out=str(part), resume=True, **base))
    assert first + rest == losses
    with pytest.raises(ConfigError):
        DistillTrainConfig(teacher_steps=48, final_steps=5)


def test_distill_continues_from_an_exported_student(wm_ckpt, syn_dir, tmp_path):
    """A further stage (here 2 -> 1) from a shipped student: its VAE makes the latent cache, its step count
    must be --teacher-steps."""
    from robot_nav.imagination.train import cache_latents

    base = dict(data=str(syn_dir), steps=1, batch_size=2, warmup=1, checkpoint_every=1, log_every=1)
    first = tmp_path / "st4.pt"
    train_distill(
        DistillTrainConfig(out=str(first), teacher=str(wm_ckpt), teacher_steps=4, final_steps=2, **base)
    )
    shipped = tmp_path / "st4_slim.pt"
    export_checkpoint(first, shipped)  # fp16 EMA weights, no optimizer state
    cache_latents(syn_dir, shipped, tmp_path / "lat")  # the student's embedded VAE
    out = tmp_path / "st1.pt"
    cfg = dict(teacher=str(shipped), latents=str(tmp_path / "lat"), final_steps=1, **base)
    losses = train_distill(DistillTrainConfig(out=str(out), teacher_steps=2, **cfg))
    assert len(losses) == 1 and torch.isfinite(torch.tensor(losses)).all()
    assert load_world_model(out).sample_steps == 1
    with pytest.raises(ConfigError, match="2-step student; --teacher-steps must be 2, got 4"):
        train_distill(DistillTrainConfig(out=str(tmp_path / "bad.pt"), teacher_steps=4, **cfg))


def test_manifest_stats_used(wm_ckpt, syn_dir):
    wm = load_world_model(wm_ckpt)
    assert wm.action_stats == load_manifest(syn_dir).action_stats


def test_latent_cache_matches_on_the_fly(syn_dir, vae_ckpt, wm_ckpt, tmp_path, make_wm_config):
    from robot_nav.imagination.train import cache_latents

    n = cache_latents(syn_dir, vae_ckpt, tmp_path / "lat")
    assert n == load_manifest(syn_dir).frames
    plain = train_world_model(make_wm_config(syn_dir, vae_ckpt, tmp_path / "a.pt", steps=3))
    cached = train_world_model(
        make_wm_config(syn_dir, vae_ckpt, tmp_path / "b.pt", steps=3, latents=str(tmp_path / "lat"))
    )
    assert cached == pytest.approx(plain, rel=2e-2)  # same windows, same noise; latents rounded to fp16
    other = tmp_path / "vae2.pt"
    ck = load_checkpoint(vae_ckpt)
    ck["ema"] = {k: v + 0.01 if v.is_floating_point() else v for k, v in ck["ema"].items()}
    save_checkpoint(other, {k: v for k, v in ck.items() if k != "format"})
    with pytest.raises(ConfigError, match="different VAE"):
        train_world_model(make_wm_config(syn_dir, other, tmp_path / "c.pt", latents=str(tmp_path / "lat")))
