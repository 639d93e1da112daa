"""World-model training under `torchrun` with DDP (gloo on CPU), 2 processes, on the tiny synthetic data set.

    python -m pytest tests/imagination/test_ddp.py -q -m slow

Checks: the 2-process run trains and only rank 0 writes (one checkpoint, one log with one line per logged
step); the two ranks see different windows every step; a run stopped at step 2 and resumed under torchrun
reproduces the uninterrupted 2-process run (losses and EMA weights) exactly.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from robot_nav.imagination.checkpoint import load_checkpoint
from robot_nav.imagination.train import DistInfo

STEPS = 4


def _torchrun(syn_dir: Path, vae_ckpt: Path, out: Path, *extra: str) -> subprocess.CompletedProcess:
    cmd = [
        sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
        "-m", "robot_nav.cli", "train", "world-model", "--data", str(syn_dir), "--vae", str(vae_ckpt),
        "--size", "tiny", "--steps", str(STEPS), "--batch-size", "2", "--warmup", "1", "--lr", "1e-3",
        "--log-every", "1", "--checkpoint-every", "100", "--threads", "1", "--out", str(out), *extra,
    ]  # fmt: skip
    env = {k: v for k, v in os.environ.items() if k not in ("WORLD_SIZE", "RANK", "LOCAL_RANK")}
    env["OMP_NUM_THREADS"] = "1"
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 0, (p.stdout[-2000:], p.stderr[-4000:])
    return p


def _log(out: Path) -> list[dict]:
    return [json.loads(x) for x in Path(str(out) + ".jsonl").read_text().splitlines()]


def test_dist_info_from_env(monkeypatch) -> None:
    from robot_nav.errors import ConfigError

    monkeypatch.delenv("WORLD_SIZE", raising=False)
    monkeypatch.delenv("RANK", raising=False)
    assert DistInfo.from_env() == DistInfo(0, 1) and not DistInfo.from_env().active
    monkeypatch.setenv("WORLD_SIZE", "2")
    monkeypatch.setenv("RANK", "1")
    assert DistInfo.from_env() == DistInfo(1, 2) and DistInfo.from_env().active
    monkeypatch.setenv("RANK", "2")
    with pytest.raises(ConfigError, match="RANK=2"):
        DistInfo.from_env()


@pytest.mark.slow
def test_torchrun_two_processes_train_resume(syn_dir: Path, vae_ckpt: Path, tmp_path: Path) -> None:
    full = tmp_path / "full" / "wm.pt"
    _torchrun(syn_dir, vae_ckpt, full)
    log = _log(full)
    assert [r["step"] for r in log] == list(range(1, STEPS + 1))  # one line per step: only rank 0 logs
    assert all(r["world_size"] == 2 and len(r["batch_digests"]) == 2 for r in log)
    assert all(r["batch_digests"][0] != r["batch_digests"][1] for r in log)  # disjoint data per rank
    assert all(r["param_digests"][0] == r["param_digests"][1] for r in log)  # gradients synced: same weights
    assert len({r["param_digests"][0] for r in log}) == STEPS  # and they do change every step
    assert all(torch.isfinite(torch.tensor(r["loss"])) for r in log)
    assert sorted(p.name for p in full.parent.iterdir()) == ["wm.pt", "wm.pt.jsonl"]  # rank 1 wrote nothing
    ck = load_checkpoint(full, ("world_model",))
    assert int(ck["step"]) == STEPS and not any(k.startswith("module.") for k in ck["model"])

    part = tmp_path / "part" / "wm.pt"
    _torchrun(syn_dir, vae_ckpt, part, "--stop-at", "2")
    assert int(load_checkpoint(part, ("world_model",))["step"]) == 2
    _torchrun(syn_dir, vae_ckpt, part, "--resume")
    plog = _log(part)
    assert [r["step"] for r in plog] == list(range(1, STEPS + 1))
    assert [r["loss"] for r in plog] == [r["loss"] for r in log]  # resumed = uninterrupted, bit for bit
    assert [r["batch_digests"] for r in plog] == [r["batch_digests"] for r in log]
    a, b = load_checkpoint(full, ("world_model",)), load_checkpoint(part, ("world_model",))
    for k in a["ema"]:
        assert torch.equal(a["ema"][k], b["ema"][k]), k
