"""The Imagination-to-Value (I2V) head: per-pixel confidence of an (imagined) RGB-D frame.

Seven dense cues per pixel (`dense_cues`, `CUE_NAMES` order), all in [0, 1]. The first four come from one
pass of the language reasoner's patch encoder over the RGB (`alignment_cues`):

    A  alignment: the scorer's instruction alignment s(u, v) (weighted over all landmark phrases)
    G  goal: the goal landmark's margin p_goal / (p_goal + best rival phrase) (0.5 = a tie)
    L  landmarks: the same margin of the instruction's other (route) landmarks, max over them
    R  goal room: the margin of the instruction's last-named room type against the other room types
       (0 when the instruction names no room)

and three from the predicted depth and the rollout spreads:

    F  traversability / free space: the predicted depth's point lies on the floor (height below
       `floor_height` in base_link, soft edge `floor_softness`)
    O  obstacle proximity: not floor, and near (exp(-range / obstacle_range))
    U  uncertainty: per-pixel spread of the predicted depth across rollout samples (/ `spread_scale`),
       or of the RGB (/ `rgb_spread_scale`), whichever is larger

A head (`I2VHead`) uses a subset of the cues (`HeadInit.cues`; stored with its weights):

    w = softplus(w_raw) / sum(softplus(w_raw))        non-negative, sums to 1      (C,)
    z = sum_c sign_c w_c cue_c + b                    sign + for value cues, - for O and U
    Pi(u, v) = sigmoid(z / T),  T = softplus(t_raw) + 1e-3                          in [0, 1]

`LEGACY_CUES` (A, F, O, U) is the four-cue head fitted against geodesic progress; weights files written
before the cue set was stored load as that head.

Weights are fitted by `robot-nav train i2v` (`robot_nav.value.train`) and stored in
`weights/i2v_head.safetensors` with a JSON metadata block (config, which inputs were used, fit summary).

    python -c "from robot_nav.value.head import I2VHead; print(I2VHead().describe())"
"""

from __future__ import annotations

import json
import math
import weakref
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from robot_nav.errors import CheckpointError, ConfigError
from robot_nav.robot.types import CameraIntrinsics
from robot_nav.value.projection import points_in_base

CUE_NAMES = ("alignment", "goal", "landmarks", "room", "traversability", "obstacle", "uncertainty")
CUE_SIGNS = (1.0, 1.0, 1.0, 1.0, 1.0, -1.0, -1.0)  # + for the value cues, - for the penalties
ALIGNMENT_CUES = CUE_NAMES[:4]  # the channels `alignment_cues` computes from the RGB
LEGACY_CUES = ("alignment", "traversability", "obstacle", "uncertainty")
GOAL_CUES = CUE_NAMES  # the goal-bearing head: every cue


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
    """alignment (N, 4, H, W) from `alignment_cues` (or (N, H, W): the scorer's s alone, the goal, landmark
    and room channels 0), depth (N, H, W) [m], spreads (N, H, W) or None (true frames: 0).

    Returns (cues (N, 7, H, W) float32 in [0, 1] in `CUE_NAMES` order, valid (N, H, W) bool: pixels with a
    usable depth).
    """
    cfg = config or CueConfig()
    depth = np.asarray(depth, dtype=np.float64)
    alignment = np.asarray(alignment, dtype=np.float64)
    if depth.ndim != 3:
        raise ValueError(f"depth {depth.shape} must be (N, H, W)")
    if alignment.shape == depth.shape:
        alignment = np.concatenate(
            [alignment[:, None], np.zeros((depth.shape[0], len(ALIGNMENT_CUES) - 1, *depth.shape[1:]))], 1
        )
    if alignment.shape != (depth.shape[0], len(ALIGNMENT_CUES), *depth.shape[1:]):
        raise ValueError(
            f"alignment {alignment.shape} must be (N, H, W) or (N, {len(ALIGNMENT_CUES)}, H, W) "
            f"for depth {depth.shape}"
        )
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
    geo = np.stack([floor, obstacle, np.clip(unc, 0.0, 1.0)], axis=1)  # (N, 3, H, W)
    cues = np.concatenate([alignment, geo], axis=1)  # (N, 7, H, W)
    cues = np.where(valid[:, None], cues, 0.0)
    return np.clip(cues, 0.0, 1.0).astype(np.float32), valid


def goal_room_class(scorer, parsed, min_similarity: float = 0.5) -> int | None:
    """Index into `scorer.meta.room_classes` of the instruction's last-named room (vocabulary phrasings
    first, then text cosine >= `min_similarity`); None when it names no room the model knows."""
    from robot_nav.language.text import is_room_phrase
    from robot_nav.language.vocab import phrases_for

    rooms = tuple(scorer.meta.room_classes)
    named = [lm.phrase for lm in parsed.landmarks if is_room_phrase(lm.phrase)]
    if not named or not rooms:
        return None
    words = named[-1].lower().split()
    for i, name in enumerate(rooms):
        for ph in (name.replace("_", " "), *phrases_for(name, room=True)):
            w = ph.lower().split()
            w = w[1:] if w and w[0] in ("a", "an", "the") else w
            if w and words[-len(w) :] == w:
                return i
    emb = scorer.text.encode([named[-1], *(phrases_for(n, room=True)[0] for n in rooms)])
    sim = emb[1:] @ emb[0]
    k = int(np.argmax(sim))
    return k if float(sim[k]) >= min_similarity else None


_ROOM_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _margins(p: torch.Tensor) -> torch.Tensor:
    """p (B, K, h, w) probabilities -> (B, K, h, w) margin p_k / (p_k + max_{j != k} p_j)."""
    top2 = p.topk(min(2, p.shape[1]), dim=1).values  # (B, 2, h, w)
    best = top2[:, :1]
    second = top2[:, 1:2] if p.shape[1] > 1 else torch.zeros_like(best)
    rival = torch.where(p >= best, second, best)  # the best other phrase
    return p / (p + rival).clamp_min(1e-12)


@torch.inference_mode()
def alignment_cues(scorer, images: torch.Tensor | np.ndarray, instruction) -> np.ndarray:
    """The four language cues of `ALIGNMENT_CUES` from one patch-encoder pass: images (B, 3, H, W) in
    [0, 1] / uint8 (or (B, H, W, 3) uint8) -> (B, 4, H, W) float32 in [0, 1] (bilinear from the patch grid).

    `scorer` is a `robot_nav.language.vision.LanguageScorer`; the encoder sees the frames at its own
    `image_size` (the shipped one: 64 px, the world model's resolution). A scorer without patch features
    (only `align(images, instruction)`) gives its `s` (and `goal_margin`, when it has one); the route
    landmark and room channels are then 0.
    """
    from robot_nav.language.vision import prepare_images
    from robot_nav.language.vocab import build_phrase_bank

    if not all(hasattr(scorer, a) for a in ("model", "meta", "text", "query")):
        a = scorer.align(images, instruction)
        s_ = np.asarray(a.s, dtype=np.float32)
        g = getattr(a, "goal_margin", None)
        g = np.zeros_like(s_) if g is None else np.asarray(g, dtype=np.float32)
        z = np.zeros_like(s_)
        return np.clip(np.stack([s_, g, z, z], axis=1), 0.0, 1.0)

    x = prepare_images(images, scorer.model.config.image_size)
    out_hw = tuple(images.shape[2:]) if images.shape[1] == 3 else tuple(images.shape[1:3])
    q = scorer.query(instruction)
    feats = scorer.model(x)  # (B, D, h, w)
    scale = 1.0 / scorer.config.temperature if scorer.config.temperature else float(scorer.model.scale())
    logits = scale * torch.einsum("bdhw,kd->bkhw", feats, torch.from_numpy(q.embeddings))
    p = logits.softmax(dim=1)  # (B, K, h, w)
    r = p / p.amax(dim=1, keepdim=True)
    s = torch.einsum("bkhw,k->bhw", r, torch.from_numpy(q.weights))
    m = _margins(p)
    goal = m[:, 0]
    n_land = int(q.num_landmarks)
    route = m[:, 1:n_land].amax(dim=1) if n_land > 1 else torch.zeros_like(goal)
    room = torch.zeros_like(goal)
    cache = _ROOM_CACHE.setdefault(scorer, {})  # per scorer: room prototypes, room class per instruction
    key = ("room", q.parsed.text if q.parsed is not None else "")
    if key not in cache:
        if len(cache) > 256:
            cache.clear()
        cache[key] = goal_room_class(scorer, q.parsed) if q.parsed is not None else None
    k = cache[key]
    if k is not None:
        if "bank" not in cache:
            bank = build_phrase_bank(tuple(scorer.meta.room_classes), scorer.text, room=True)
            cache["bank"] = torch.from_numpy(np.asarray(bank.prototypes, dtype=np.float32))
        pr = (scale * torch.einsum("bdhw,kd->bkhw", feats, cache["bank"])).softmax(dim=1)
        room = _margins(pr)[:, k]
    cues = torch.stack([s, goal, route, room], dim=1)  # (B, 4, h, w)
    up = F.interpolate(cues, size=out_hw, mode="bilinear", align_corners=False)
    return up.clamp(0.0, 1.0).numpy().astype(np.float32)


@dataclass(frozen=True)
class HeadInit:
    """Initial / default head parameters (used when no fitted weights exist)."""

    weights: tuple[float, ...] = (0.4, 0.3, 0.2, 0.1)  # [-] cue shares in `cues` order (normalised to 1)
    bias: float = 0.0  # [-] logit offset
    temperature: float = 0.25  # [-] logit temperature
    cues: tuple[str, ...] = LEGACY_CUES  # cues the head uses, names from CUE_NAMES

    def __post_init__(self) -> None:
        if not self.cues or len(set(self.cues)) != len(self.cues) or not set(self.cues) <= set(CUE_NAMES):
            raise ConfigError(
                f"HeadInit.cues must be distinct names from {', '.join(CUE_NAMES)}, got {self.cues!r}"
            )
        n = len(self.cues)
        if len(self.weights) != n or not all(math.isfinite(w) and w > 0 for w in self.weights):
            raise ConfigError(f"HeadInit.weights must be {n} finite values > 0, got {self.weights!r}")
        if not (math.isfinite(self.temperature) and self.temperature > 1e-3):
            raise ConfigError(f"HeadInit.temperature must be > 1e-3, got {self.temperature!r}")
        if not math.isfinite(self.bias):
            raise ConfigError(f"HeadInit.bias must be finite, got {self.bias!r}")


def _softplus_inv(y: float) -> float:
    return float(y + math.log(-math.expm1(-y))) if y < 20 else float(y)


def head_init(cues: tuple[str, ...], bias: float = 0.0, temperature: float = 0.25) -> HeadInit:
    """`HeadInit` with equal shares over `cues`."""
    return HeadInit(weights=(1.0,) * len(cues), bias=bias, temperature=temperature, cues=tuple(cues))


class I2VHead(nn.Module):
    """Pi = sigmoid((w . (signs * cues) + b) / T) per pixel over the head's cues; w >= 0 (softplus,
    normalised), T > 0. Takes the full `dense_cues` stack (N, 7, H, W) and picks its own channels, or a
    stack of exactly its own cues (N, C, H, W) in `cue_names` order."""

    def __init__(self, init: HeadInit | None = None) -> None:
        super().__init__()
        init = init or HeadInit()
        self.cue_names: tuple[str, ...] = tuple(init.cues)
        total = sum(init.weights)
        self.w_raw = nn.Parameter(torch.tensor([_softplus_inv(w / total) for w in init.weights]))  # (C,)
        self.bias = nn.Parameter(torch.tensor(float(init.bias)))
        self.t_raw = nn.Parameter(torch.tensor(_softplus_inv(init.temperature - 1e-3)))
        idx = [CUE_NAMES.index(n) for n in self.cue_names]
        self.register_buffer("signs", torch.tensor([CUE_SIGNS[i] for i in idx]))
        self.register_buffer("channels", torch.tensor(idx), persistent=False)
        self.source = "default"  # where the parameters came from (default / fitted on ...)

    def select(self, cues: torch.Tensor) -> torch.Tensor:
        """(N, 7, H, W) full stack or (N, C, H, W) own cues -> (N, C, H, W) in `cue_names` order."""
        if cues.shape[1] == len(CUE_NAMES):
            return cues.index_select(1, self.channels)
        if cues.shape[1] == len(self.cue_names):
            return cues
        raise ValueError(
            f"cues have {cues.shape[1]} channels; the head takes {len(CUE_NAMES)} (all) or "
            f"{len(self.cue_names)} ({', '.join(self.cue_names)})"
        )

    def cue_weights(self) -> torch.Tensor:
        w = F.softplus(self.w_raw)  # (4,)
        return w / w.sum()

    def temperature(self) -> torch.Tensor:
        return F.softplus(self.t_raw) + 1e-3

    def logits(self, cues: torch.Tensor) -> torch.Tensor:
        """cues (N, 7 or C, H, W) -> (N, H, W) logits z / T."""
        w = self.cue_weights() * self.signs  # (C,)
        return (torch.einsum("nchw,c->nhw", self.select(cues), w) + self.bias) / self.temperature()

    def forward(self, cues: torch.Tensor) -> torch.Tensor:
        """cues (N, 7 or C, H, W) -> Pi (N, H, W) in [0, 1]."""
        return torch.sigmoid(self.logits(cues))

    @torch.no_grad()
    def confidence(self, cues: np.ndarray) -> np.ndarray:
        """numpy convenience: cues (N, 7 or C, H, W) -> (N, H, W) float32 in [0, 1]."""
        return self(torch.from_numpy(np.asarray(cues, dtype=np.float32))).numpy()

    def describe(self) -> dict[str, object]:
        w = self.cue_weights().detach().tolist()
        return {
            "weights": dict(zip(self.cue_names, [round(x, 4) for x in w], strict=True)),
            "bias": round(float(self.bias.detach()), 4),
            "temperature": round(float(self.temperature().detach()), 4),
            "source": self.source,
        }


def parse_cues(text: str) -> tuple[str, ...]:
    """'all', a comma list of cue names, or 'all,-name,...' (drop cues) -> cue names in CUE_NAMES order."""
    parts = [p.strip() for p in text.split(",") if p.strip()]
    base: list[str] = []
    drop: set[str] = set()
    for p in parts:
        if p == "all":
            base.extend(CUE_NAMES)
        elif p == "legacy":
            base.extend(LEGACY_CUES)
        elif p.startswith("-"):
            drop.add(p[1:])
        else:
            base.append(p)
    unknown = sorted((set(base) | drop) - set(CUE_NAMES))
    if unknown:
        raise ConfigError(
            f"unknown cue(s) {', '.join(unknown)}; cues are {', '.join(CUE_NAMES)}, all, legacy"
        )
    if not base:
        base = list(CUE_NAMES)
    out = tuple(c for c in CUE_NAMES if c in base and c not in drop)
    if not out:
        raise ConfigError(f"--cues {text!r} leaves no cue")
    return out


@dataclass(frozen=True)
class HeadMeta:
    """Metadata stored with the head's weights."""

    inputs: str  # "imagined" (world-model rollouts) or "true_frames" (simulator renders at the future poses)
    target: str  # what the head was fitted against
    cue_config: str  # JSON of the CueConfig used for fitting
    fit_config: str  # JSON of the resolved fit config
    summary: str  # JSON of the fit summary (losses, correlations, counts, time)
    cues: str = json.dumps(list(LEGACY_CUES))  # JSON list of the head's cue names (older files: legacy)


def default_head_path() -> Path:
    from robot_nav.paths import weights_dir

    return weights_dir() / "i2v_head.safetensors"


def legacy_head_path() -> Path:
    """The four-cue head fitted against geodesic progress (kept for A/B: ROBOT_NAV_I2V_WEIGHTS=<this>)."""
    from robot_nav.paths import weights_dir

    return weights_dir() / "i2v_head_progress.safetensors"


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
        meta = HeadMeta(**{k: raw[k] for k in HeadMeta.__dataclass_fields__ if k in raw or k != "cues"})
        json.loads(meta.summary)
        cues = tuple(json.loads(meta.cues))
        head = I2VHead(head_init(cues))
    except (OSError, KeyError, TypeError, ValueError, RuntimeError, SafetensorError, ConfigError) as exc:
        raise CheckpointError(f"I2V head weights {path} are malformed: {exc}") from exc
    try:
        head.load_state_dict(tensors, strict=True)
    except RuntimeError as exc:
        raise CheckpointError(f"I2V head weights {path} do not fit the head: {exc}") from exc
    if not all(torch.isfinite(t).all() for t in tensors.values()):
        raise CheckpointError(f"I2V head weights {path} contain non-finite values")
    head.source = f"fitted ({meta.inputs}) from {path.name}"
    return head.eval(), meta
