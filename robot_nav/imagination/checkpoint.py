"""Checkpoints: `torch.save` of plain tensors / dicts / strings / ints, loaded with `weights_only=True`.

Every checkpoint holds `kind` ("vae", "world_model" or "student"), `format` (version), `step`, the
resolved configs as JSON strings (`model_config`, `train_config`) and the weights. World-model and
student checkpoints embed the VAE (weights + config) and the action statistics, so one file is enough
to imagine: `load_world_model(path)`. Anything missing, truncated or of the wrong shape raises
`CheckpointError` naming the file and the problem.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict
from pathlib import Path
from typing import Any

import torch
from torch import nn

from robot_nav.errors import CheckpointError
from robot_nav.imagination.cdit import CDiT, CDiTConfig
from robot_nav.imagination.data import ActionStats
from robot_nav.imagination.vae import VAE, VAEConfig

CKPT_FORMAT = 1
KINDS = ("vae", "world_model", "student")


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> None:
    """Atomic save (write to a temp file, then rename) so an interrupted save never leaves a torn file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save({"format": CKPT_FORMAT, **payload}, tmp)
    os.replace(tmp, path)


def load_checkpoint(path: str | Path, kinds: tuple[str, ...] = KINDS) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except (
        Exception
    ) as exc:  # truncated zip, bad pickle, disallowed global: all mean "not a usable checkpoint"
        raise CheckpointError(
            f"checkpoint {path} is truncated or not a weights-only torch file: {exc}"
        ) from exc
    if not isinstance(ck, dict) or ck.get("format") != CKPT_FORMAT:
        raise CheckpointError(f"checkpoint {path} is not a robot_nav checkpoint (format {CKPT_FORMAT})")
    if ck.get("kind") not in kinds:
        raise CheckpointError(
            f"checkpoint {path} is a {ck.get('kind')!r} checkpoint, expected one of {kinds}"
        )
    for key in ("model", "model_config", "step"):
        if key not in ck:
            raise CheckpointError(f"checkpoint {path} lacks {key!r}")
    return ck


def check_finite(state: dict[str, Any], path: str | Path, what: str) -> None:
    """CheckpointError when any floating-point tensor of `state` holds NaN or inf (a diverged or corrupted
    training run); the message names the first such tensor and the count."""
    bad: list[tuple[str, int]] = []
    for key, value in state.items():
        if isinstance(value, torch.Tensor) and value.is_floating_point():
            n = int(value.numel() - torch.isfinite(value).sum().item())
            if n:
                bad.append((str(key), n))
    if bad:
        total = sum(n for _, n in bad)
        raise CheckpointError(
            f"checkpoint {path}: {what} weights hold {total} non-finite values (NaN/inf) in {len(bad)} "
            f"tensors, first {bad[0][0]!r}"
        )


def load_state(module: nn.Module, state: dict[str, torch.Tensor], path: str | Path, what: str) -> None:
    if isinstance(state, dict):
        check_finite(state, path, what)
    try:
        module.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()
        raise CheckpointError(
            f"checkpoint {path}: {what} weights do not fit the model: {' '.join(first[:3])}"
        ) from exc


def vae_from_checkpoint(ck: dict[str, Any], path: str | Path, embedded: bool = False) -> VAE:
    """The VAE of a "vae" checkpoint, or (embedded=True) the VAE embedded in a world-model checkpoint."""
    cfg_key, state_key = ("vae_config", "vae") if embedded else ("model_config", "model")
    try:
        cfg = VAEConfig(**json.loads(ck[cfg_key]))
        state = ck[state_key]
    except (KeyError, TypeError, ValueError) as exc:  # ValueError: JSON and ConfigError
        raise CheckpointError(f"checkpoint {path}: bad or missing VAE config/weights: {exc}") from exc
    vae = VAE(cfg)
    load_state(vae, state, path, "VAE")
    return vae.eval()


def load_vae(path: str | Path) -> VAE:
    """The VAE of a "vae" checkpoint, or the one embedded in a world-model / student checkpoint."""
    ck = load_checkpoint(path)
    if ck["kind"] != "vae":
        return vae_from_checkpoint(ck, path, embedded=True)
    vae = vae_from_checkpoint(ck, path)
    if "ema" in ck:
        load_state(vae, ck["ema"], path, "VAE EMA")
    return vae


def cdit_from_checkpoint(ck: dict[str, Any], path: str | Path, ema: bool = True) -> CDiT:
    try:
        cfg = CDiTConfig(**json.loads(ck["model_config"]))
    except (KeyError, TypeError, ValueError) as exc:  # ValueError: JSON and ConfigError
        raise CheckpointError(f"checkpoint {path}: bad CDiT config: {exc}") from exc
    model = CDiT(cfg)
    load_state(model, ck["ema"] if ema and "ema" in ck else ck["model"], path, "CDiT")
    return model.eval()


def action_stats_from_checkpoint(ck: dict[str, Any], path: str | Path) -> ActionStats:
    try:
        d = json.loads(ck["action_stats"])
        return ActionStats(tuple(d["mean"]), tuple(d["std"]), tuple(d["abs_mean"]), int(d["count"]))
    except (KeyError, TypeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"checkpoint {path}: bad or missing action_stats: {exc}") from exc


def load_world_model(
    path: str | Path,
    ema: bool = True,
    sample_steps: int | None = None,
    dtype: torch.dtype = torch.float32,
    attention: str = "sdpa",
):
    """A world-model or student checkpoint -> `WorldModel` (VAE embedded; student defaults to its steps;
    `attention`: the CDiT's attention kernel, `cdit.ATTENTION_KERNELS`)."""
    from robot_nav.imagination.rollout import WorldModel

    ck = load_checkpoint(path, ("world_model", "student"))
    vae = vae_from_checkpoint(ck, path, embedded=True)
    cdit = cdit_from_checkpoint(ck, path, ema)
    steps = sample_steps or int(ck.get("sample_steps", 50))
    return WorldModel(vae, cdit, action_stats_from_checkpoint(ck, path), steps, dtype, attention)


def config_json(cfg: object) -> str:
    return json.dumps(asdict(cfg), default=str)  # type: ignore[arg-type]
