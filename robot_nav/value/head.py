"""The Imagination-to-Value (I2V) head: per-pixel confidence of an (imagined) RGB-D frame.

Four dense cues per pixel (`dense_cues`), all in [0, 1]:

    A  instruction alignment: the language reasoner's per-pixel score s(u, v) of the imagined RGB
    F  traversability / free space: the predicted depth's point lies on the floor (height below
       `floor_height` in base_link, soft edge `floor_softness`)
    O  obstacle proximity: not floor, and near (exp(-range / obstacle_range))
    U  uncertainty: per-pixel spread of the predicted depth across rollout samples (/ `spread_scale`),
       or of the RGB (/ `rgb_spread_scale`), whichever is larger

and the head (`I2VHead`, 6 learned numbers):

    w = softplus(w_raw) / sum(softplus(w_raw))        non-negative, sums to 1      (4,)
    z = w_A A + w_F F - w_O O - w_U U + b
    Pi(u, v) = sigmoid(z / T),  T = softplus(t_raw) + 1e-3                          in [0, 1]

Weights are fitted by `robot-nav train i2v` (`robot_nav.value.train`) and stored in
`weights/i2v_head.safetensors` with a JSON metadata block (config, which inputs were used, fit summary).

    python -c "from robot_nav.value.head import I2VHead; print(I2VHead().describe())"
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from robot_nav.errors import CheckpointError, ConfigError
from robot_nav.robot.types import CameraIntrinsics
from robot_nav.value.projection import points_in_base

CUE_NAMES = ("alignment", "traversability", "obstacle", "uncertainty")
CUE_SIGNS = (1.0, 1.0, -1.0, -1.0)  # + for the value cues, - for the penalties


@dataclass(frozen=True)
class CueConfig:
    floor_height: float = 0.08  # [m] points below this height in base_link count as floor (traversable)
    floor_softness: float = 0.02  # [m] width of the soft floor edge (sigmoid scale)
    obstacle_range: float = 1.0  # [m] decay length of the obstacle-proximity cue
    spread_scale: float = 0.5  # [m] depth spread across samples that counts as fully uncertain
    rgb_spread_scale: float = 0.15  # [-] RGB spread (in [0, 1] units) that counts as fully uncertain
    far_depth: float = 5.9  # [m] depth at or beyond this is "no return" (the model's channel saturates at 6)

    def __post_init__(self) -> None:
        for name in ("floor_softness", "obstacle_range", "spread_scale", "rgb_spread_scale", "far_depth"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"CueConfig.{name} must be finite and > 0, got {value!r}")
        if not math.isfinite(self.floor_height):
            raise ConfigError(f"CueConfig.floor_height must be finite, got {self.floor_height!r}")


def dense_cues(
    alignment: np.ndarray,
    depth: np.ndarray,
    intrinsics: CameraIntrinsics,
    T_base_camera: np.ndarray,
    depth_spread: np.ndarray | None = None,
    rgb_spread: np.ndarray | None = None,
    config: CueConfig | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """alignment (N, H, W) in [0, 1], depth (N, H, W) [m], spreads (N, H, W) or None (true frames: 0).

    Returns (cues (N, 4, H, W) float32 in [0, 1] in `CUE_NAMES` order, valid (N, H, W) bool: pixels with a
    usable depth).
    """
    cfg = config or CueConfig()
    depth = np.asarray(depth, dtype=np.float64)
    alignment = np.asarray(alignment, dtype=np.float64)
    if alignment.shape != depth.shape or depth.ndim != 3:
        raise ValueError(f"alignment {alignment.shape} and depth {depth.shape} must both be (N, H, W)")
    pts = points_in_base(depth, intrinsics, T_base_camera)  # (N, H, W, 3)
    valid = np.isfinite(depth) & (depth > intrinsics.near) & (depth < cfg.far_depth)
    z = pts[..., 2]
    rng = np.hypot(pts[..., 0], pts[..., 1])
    floor = 1.0 / (1.0 + np.exp(np.clip((z - cfg.floor_height) / cfg.floor_softness, -50, 50)))
    obstacle = (1.0 - floor) * np.exp(-rng / cfg.obstacle_range)
    unc = np.zeros_like(depth)
    if depth_spread is not None:
        unc = np.maximum(unc, np.asarray(depth_spread, dtype=np.float64) / cfg.spread_scale)
    if rgb_spread is not None:
        unc = np.maximum(unc, np.asarray(rgb_spread, dtype=np.float64) / cfg.rgb_spread_scale)
    cues = np.stack([alignment, floor, obstacle, np.clip(unc, 0.0, 1.0)], axis=1)  # (N, 4, H, W)
    cues = np.where(valid[:, None], cues, 0.0)
    return np.clip(cues, 0.0, 1.0).astype(np.float32), valid


@dataclass(frozen=True)
class HeadInit:
    """Initial / default head parameters (used when no fitted weights exist)."""

    weights: tuple[float, float, float, float] = (0.4, 0.3, 0.2, 0.1)  # [-] cue shares, A F O U (sum 1)
    bias: float = 0.0  # [-] logit offset
    temperature: float = 0.25  # [-] logit temperature

    def __post_init__(self) -> None:
        if len(self.weights) != 4 or not all(math.isfinite(w) and w > 0 for w in self.weights):
            raise ConfigError(f"HeadInit.weights must be 4 finite values > 0, got {self.weights!r}")
        if not (math.isfinite(self.temperature) and self.temperature > 1e-3):
            raise ConfigError(f"HeadInit.temperature must be > 1e-3, got {self.temperature!r}")
        if not math.isfinite(self.bias):
            raise ConfigError(f"HeadInit.bias must be finite, got {self.bias!r}")


def _softplus_inv(y: float) -> float:
    return float(y + math.log(-math.expm1(-y))) if y < 20 else float(y)


class I2VHead(nn.Module):
    """Pi = sigmoid((w . (signs * cues) + b) / T) per pixel; w >= 0 (softplus, normalised), T > 0."""

    def __init__(self, init: HeadInit | None = None) -> None:
        super().__init__()
        init = init or HeadInit()
        total = sum(init.weights)
        self.w_raw = nn.Parameter(torch.tensor([_softplus_inv(w / total) for w in init.weights]))  # (4,)
        self.bias = nn.Parameter(torch.tensor(float(init.bias)))
        self.t_raw = nn.Parameter(torch.tensor(_softplus_inv(init.temperature - 1e-3)))
        self.register_buffer("signs", torch.tensor(CUE_SIGNS))
        self.source = "default"  # where the parameters came from (default / fitted on ...)

    def cue_weights(self) -> torch.Tensor:
        w = F.softplus(self.w_raw)  # (4,)
        return w / w.sum()

    def temperature(self) -> torch.Tensor:
        return F.softplus(self.t_raw) + 1e-3

    def logits(self, cues: torch.Tensor) -> torch.Tensor:
        """cues (N, 4, H, W) -> (N, H, W) logits z / T."""
        w = self.cue_weights() * self.signs  # (4,)
        return (torch.einsum("nchw,c->nhw", cues, w) + self.bias) / self.temperature()

    def forward(self, cues: torch.Tensor) -> torch.Tensor:
        """cues (N, 4, H, W) -> Pi (N, H, W) in [0, 1]."""
        return torch.sigmoid(self.logits(cues))

    @torch.no_grad()
    def confidence(self, cues: np.ndarray) -> np.ndarray:
        """numpy convenience: cues (N, 4, H, W) -> (N, H, W) float32 in [0, 1]."""
        return self(torch.from_numpy(np.asarray(cues, dtype=np.float32))).numpy()

    def describe(self) -> dict[str, object]:
        w = self.cue_weights().detach().tolist()
        return {
            "weights": dict(zip(CUE_NAMES, [round(x, 4) for x in w], strict=True)),
            "bias": round(float(self.bias.detach()), 4),
            "temperature": round(float(self.temperature().detach()), 4),
            "source": self.source,
        }


@dataclass(frozen=True)
class HeadMeta:
    """Metadata stored with the head's weights."""

    inputs: str  # "imagined" (world-model rollouts) or "true_frames" (simulator renders at the future poses)
    target: str  # what the head was fitted against
    cue_config: str  # JSON of the CueConfig used for fitting
    fit_config: str  # JSON of the resolved fit config
    summary: str  # JSON of the fit summary (losses, correlations, counts, time)


def default_head_path() -> Path:
    from robot_nav.paths import weights_dir

    return weights_dir() / "i2v_head.safetensors"


def save_head(head: I2VHead, meta: HeadMeta, path: str | Path) -> None:
    from safetensors.torch import save_file

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tensors = {k: v.detach().float().contiguous() for k, v in head.state_dict().items()}
    save_file(tensors, str(path), metadata={k: str(v) for k, v in asdict(meta).items()})


def load_head(path: str | Path) -> tuple[I2VHead, HeadMeta]:
    """Fitted head + metadata; CheckpointError naming the file when missing or malformed."""
    from safetensors import SafetensorError, safe_open

    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"I2V head weights {path} do not exist (fit them: robot-nav train i2v)")
    try:
        with safe_open(str(path), framework="pt") as f:
            tensors = {k: f.get_tensor(k) for k in f.keys()}
            raw = f.metadata() or {}
        meta = HeadMeta(**{k: raw[k] for k in HeadMeta.__dataclass_fields__})
        json.loads(meta.summary)
    except (OSError, KeyError, TypeError, ValueError, RuntimeError, SafetensorError) as exc:
        raise CheckpointError(f"I2V head weights {path} are malformed: {exc}") from exc
    head = I2VHead()
    try:
        head.load_state_dict(tensors, strict=True)
    except RuntimeError as exc:
        raise CheckpointError(f"I2V head weights {path} do not fit the head: {exc}") from exc
    if not all(torch.isfinite(t).all() for t in tensors.values()):
        raise CheckpointError(f"I2V head weights {path} contain non-finite values")
    head.source = f"fitted ({meta.inputs}) from {path.name}"
    return head.eval(), meta
