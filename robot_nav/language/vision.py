"""Vision encoder with per-patch features in the MiniLM text space, its contrastive loss, and the scorer.

`PatchEncoder` (a small CNN, ~0.5 M parameters): RGB (B, 3, H, W) in [0, 1] (any H, W; resized to
`image_size`) -> unit-norm patch features (B, 384, h, w), h = w = image_size / patch_size (16 at 128 px).
Trained with InfoNCE (`patch_infonce`): each patch's target is the text embedding of a phrasing of its
ground-truth object category and, separately, of its room type, against the whole class-phrase bank,
with a learnable temperature (CLIP's logit scale).

`LanguageScorer` turns an instruction into per-pixel alignment s(u, v): a softmax (at the learned
temperature) over [goal landmark, other landmarks, background phrases, distractor class prototypes],
taken relative to the patch's best phrase (r_k = p_k / max_j p_j, 1 where phrase k wins); with weights
trained on colours (`ReasonerWeightsMeta.color_words`), a goal that names one ("the blue rug") also gets
its other-colour variants ("the green rug", ...) as rivals, so a rug of another colour does not ground it;
s = sum_k w_k r_k over the landmark phrases (goal weight largest), and r_goal separately; both
upsampled to the image. `frame_scores` gives one score per image (mean of the top fraction of patch scores).

    python -m robot_nav.language.vision --weights weights/language/reasoner.safetensors
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from robot_nav.errors import CheckpointError, ConfigError
from robot_nav.language.text import EMBED_DIM, ParsedInstruction, parse_instruction
from robot_nav.language.vocab import BACKGROUND_PHRASES


@dataclass(frozen=True)
class VisionConfig:
    image_size: int = 128  # [px] inputs are resized to image_size x image_size
    patch_size: int = 8  # [px] stride of the patch grid (3 stride-2 stages); 128 / 8 = 16 patches per side
    width: int = 96  # [channels] at patch resolution
    blocks: int = 3  # [-] residual dilated conv blocks at patch resolution (dilations 1, 2, 4, ...)
    embed_dim: int = EMBED_DIM  # [-] output feature size = text embedding size
    init_temperature: float = 0.07  # [-] initial InfoNCE temperature (logit scale = 1 / T)
    max_logit_scale: float = 100.0  # [-] clamp of the learnable logit scale (CLIP)

    def __post_init__(self) -> None:
        if self.patch_size != 8:
            raise ConfigError(
                f"VisionConfig.patch_size must be 8 (three stride-2 stages), got {self.patch_size}"
            )
        if self.image_size < 32 or self.image_size % self.patch_size:
            raise ConfigError(
                f"VisionConfig.image_size must be >= 32 and divisible by 8, got {self.image_size}"
            )
        if self.width < 8:
            raise ConfigError(f"VisionConfig.width must be >= 8, got {self.width}")
        if self.blocks < 0:
            raise ConfigError(f"VisionConfig.blocks must be >= 0, got {self.blocks}")
        if self.embed_dim < 1:
            raise ConfigError(f"VisionConfig.embed_dim must be >= 1, got {self.embed_dim}")
        if not (0.0 < self.init_temperature < 1.0):
            raise ConfigError(f"VisionConfig.init_temperature must be in (0, 1), got {self.init_temperature}")

    @property
    def grid(self) -> int:
        return self.image_size // self.patch_size


def _conv(c_in: int, c_out: int, stride: int = 1, dilation: int = 1) -> nn.Sequential:
    groups = math.gcd(8, c_out)
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, stride=stride, padding=dilation, dilation=dilation, bias=False),
        nn.GroupNorm(groups, c_out),
        nn.GELU(),
    )


class _Block(nn.Module):
    def __init__(self, width: int, dilation: int) -> None:
        super().__init__()
        self.body = nn.Sequential(_conv(width, width, dilation=dilation), _conv(width, width))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.body(x)


class PatchEncoder(nn.Module):
    """RGB -> unit-norm patch features in the text space. forward: (B, 3, H, W) -> (B, D, h, w)."""

    MEAN = (0.485, 0.456, 0.406)
    STD = (0.229, 0.224, 0.225)

    def __init__(self, config: VisionConfig | None = None) -> None:
        super().__init__()
        self.config = c = config or VisionConfig()
        w = c.width
        self.stem = nn.Sequential(
            _conv(3, w // 3 or 1, 2), _conv(w // 3 or 1, 2 * w // 3, 2), _conv(2 * w // 3, w, 2)
        )
        self.blocks = nn.Sequential(*[_Block(w, 2 ** (i % 3)) for i in range(c.blocks)])
        self.context = nn.Linear(w, w)  # global (room-level) context added to every patch
        self.head = nn.Sequential(nn.Conv2d(2 * w, 2 * w, 1), nn.GELU(), nn.Conv2d(2 * w, c.embed_dim, 1))
        self.logit_scale = nn.Parameter(torch.tensor(math.log(1.0 / c.init_temperature)))
        self.register_buffer("mean", torch.tensor(self.MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(self.STD).view(1, 3, 1, 1), persistent=False)

    def scale(self) -> torch.Tensor:
        """Learned logit scale 1/T, clamped to [1, max_logit_scale]."""
        return self.logit_scale.exp().clamp(1.0, self.config.max_logit_scale)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        x = prepare_images(images, self.config.image_size)  # (B, 3, S, S) in [0, 1]
        x = (x - self.mean) / self.std
        x = self.blocks(self.stem(x))  # (B, w, h, w)
        ctx = self.context(x.mean(dim=(2, 3)))  # (B, w)
        x = torch.cat([x, ctx[:, :, None, None].expand_as(x)], dim=1)  # (B, 2w, h, w)
        return F.normalize(self.head(x), dim=1)  # (B, D, h, w)


def prepare_images(images: torch.Tensor | np.ndarray, size: int) -> torch.Tensor:
    """(B, 3, H, W) float in [0, 1] or uint8 (or (B, H, W, 3) uint8 numpy) -> (B, 3, size, size) float32."""
    if isinstance(images, np.ndarray):
        if images.ndim == 3:
            images = images[None]
        if images.ndim == 4 and images.shape[-1] == 3 and images.shape[1] != 3:
            images = images.transpose(0, 3, 1, 2)
        images = torch.from_numpy(np.ascontiguousarray(images))
    if images.ndim != 4 or images.shape[1] != 3:
        raise ConfigError(f"images must be (B, 3, H, W), got shape {tuple(images.shape)}")
    if images.shape[2] < 8 or images.shape[3] < 8:
        raise ConfigError(f"images must be at least 8x8 pixels, got {tuple(images.shape[2:])}")
    x = images.float() / 255.0 if images.dtype == torch.uint8 else images.float()
    if not torch.isfinite(x).all():
        raise ConfigError("images contain NaN or inf")
    if x.shape[2] != size or x.shape[3] != size:
        x = F.interpolate(x, size=(size, size), mode="bilinear", align_corners=False, antialias=True)
    return x.clamp(0.0, 1.0)


def patch_labels(
    pixel_labels: torch.Tensor, grid: int, num_classes: int, min_fraction: float = 0.4
) -> torch.Tensor:
    """Majority label per patch: pixel_labels (B, H, W) long (-1 = ignore) -> (B, grid, grid) long.

    A patch whose most frequent valid label covers less than `min_fraction` of it is ignored.
    """
    valid = pixel_labels >= 0
    onehot = F.one_hot(pixel_labels.clamp(min=0), num_classes).permute(0, 3, 1, 2).float()  # (B, C, H, W)
    onehot = onehot * valid[:, None].float()
    frac = F.adaptive_avg_pool2d(onehot, grid)  # (B, C, g, g)
    best, idx = frac.max(dim=1)
    idx[best < min_fraction] = -1
    return idx


def patch_infonce(
    features: torch.Tensor,
    labels: torch.Tensor,
    bank: torch.Tensor,
    logit_scale: torch.Tensor,
    class_weights: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """InfoNCE of patches against a class bank.

    features (B, D, h, w) unit-norm; labels (B, h, w) long in [0, C) or -1 (ignored); bank (C, D) unit-norm;
    class_weights (C,) optional per-class loss weights (e.g. inverse sqrt frequency: walls/floors dominate).
    Returns (mean loss over labelled patches, top-1 accuracy over them); (0, nan) if none are labelled.
    """
    f = features.permute(0, 2, 3, 1).reshape(-1, features.shape[1])  # (N, D)
    y = labels.reshape(-1)  # (N,)
    keep = y >= 0
    if not bool(keep.any()):
        return features.sum() * 0.0, torch.tensor(float("nan"))
    logits = logit_scale * f[keep] @ bank.t()  # (N', C)
    loss = F.cross_entropy(logits, y[keep], weight=class_weights)
    acc = (logits.argmax(dim=1) == y[keep]).float().mean()
    return loss, acc.detach()


# --------------------------------------------------------------------------------------------------------
# Weights I/O
# --------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ReasonerWeightsMeta:
    """What ships next to the weights (JSON): the model config and the classes it was trained on."""

    vision: VisionConfig
    object_classes: tuple[str, ...]
    room_classes: tuple[str, ...]
    train_summary: str = ""  # free-text: data, steps, accuracy, command
    color_words: tuple[str, ...] = ()  # colours taught by the colour x category term (empty: none)


def save_weights(model: PatchEncoder, meta: ReasonerWeightsMeta, path: Path, half: bool = True) -> None:
    """Write `path` (.safetensors) and `path.with_suffix('.json')` (config + classes)."""
    from safetensors.torch import save_file

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sd = {
        k: (v.half() if half and v.is_floating_point() and v.ndim > 0 else v).contiguous()
        for k, v in model.state_dict().items()
    }
    save_file(sd, str(path), metadata={"format": "robot_nav.language.PatchEncoder"})
    path.chmod(0o644)
    doc = asdict(meta)
    path.with_suffix(".json").write_text(json.dumps(doc, indent=2) + "\n")


def load_weights(path: Path) -> tuple[PatchEncoder, ReasonerWeightsMeta]:
    """Load a PatchEncoder from `path` (.safetensors + .json); missing/corrupt/mismatched: CheckpointError."""
    path = Path(path)
    meta_path = path.with_suffix(".json")
    if not path.is_file():
        raise CheckpointError(f"language weights not found: {path} (train them: robot-nav train language)")
    if not meta_path.is_file():
        raise CheckpointError(f"language weights config not found: {meta_path}")
    try:
        doc = json.loads(meta_path.read_text())
        meta = ReasonerWeightsMeta(
            vision=VisionConfig(**doc["vision"]),
            object_classes=tuple(doc["object_classes"]),
            room_classes=tuple(doc["room_classes"]),
            train_summary=str(doc.get("train_summary", "")),
            color_words=tuple(str(c) for c in doc.get("color_words", ())),
        )
    except (ValueError, KeyError, TypeError) as exc:
        raise CheckpointError(f"language weights config {meta_path} is malformed: {exc}") from exc
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    try:
        sd = load_file(str(path))
    except (SafetensorError, OSError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"language weights {path} are corrupt or truncated: {exc}") from exc
    model = PatchEncoder(meta.vision)
    ref = model.state_dict()
    try:
        sd = {k: v.to(ref[k].dtype) for k, v in sd.items() if k in ref}
        model.load_state_dict(sd, strict=True)
    except (RuntimeError, KeyError) as exc:
        raise CheckpointError(
            f"language weights {path} do not match the config in {meta_path}: {exc}"
        ) from exc
    model.eval()
    return model, meta


def default_weights_path() -> Path:
    from robot_nav.paths import weights_dir

    return weights_dir() / "language" / "reasoner.safetensors"


# --------------------------------------------------------------------------------------------------------
# Scorer
# --------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ScorerConfig:
    distractor_max_similarity: float = (
        0.75  # [-] class prototypes closer than this to a landmark are not negatives
    )
    use_distractors: bool = True  # add known class prototypes as extra negatives in the softmax
    top_fraction: float = 0.05  # [-] frame score = mean of this top fraction of patch scores
    temperature: float | None = None  # [-] softmax temperature; None = the model's learned one

    def __post_init__(self) -> None:
        if not (-1.0 <= self.distractor_max_similarity <= 1.0):
            raise ConfigError(
                "ScorerConfig.distractor_max_similarity must be in [-1, 1], got "
                f"{self.distractor_max_similarity}"
            )
        if not (0.0 < self.top_fraction <= 1.0):
            raise ConfigError(f"ScorerConfig.top_fraction must be in (0, 1], got {self.top_fraction}")
        if self.temperature is not None and not (self.temperature > 0.0):
            raise ConfigError(f"ScorerConfig.temperature must be > 0, got {self.temperature}")


def color_rivals(goal_phrase: str, colors: tuple[str, ...]) -> list[str]:
    """The goal phrase with its colour word swapped for each other colour of `colors` ('blue rug' ->
    ['black rug', ...]); [] when it names no colour of `colors` (or `colors` is empty)."""
    words = goal_phrase.split()
    at = [i for i, w in enumerate(words) if w in colors]
    if not at:
        return []
    i = at[0]
    return [" ".join([*words[:i], c, *words[i + 1 :]]) for c in colors if c != words[i]]


@dataclass(frozen=True)
class InstructionQuery:
    """An instruction ready for scoring: its phrases' embeddings and weights."""

    parsed: ParsedInstruction
    phrases: tuple[str, ...]  # [goal, other landmarks..., background..., distractors...]
    embeddings: np.ndarray  # (K, 384) float32 unit rows, in `phrases` order
    weights: np.ndarray  # (K,) float32 share of each phrase in s(u, v); goal first, 0 for negatives
    num_landmarks: int  # goal + other landmarks (the first num_landmarks phrases)


@dataclass(frozen=True)
class Alignment:
    """r_k = p_k / max_j p_j (softmax probability relative to the patch's best phrase; 1 = phrase k wins).

    s = sum_k w_k r_k over the landmark phrases; goal = r_goal.
    """

    s: np.ndarray  # (B, H, W) float32 in [0, 1]: instruction alignment, weighted over landmarks
    goal: np.ndarray  # (B, H, W) float32 in [0, 1]: relative probability that the pixel shows the goal
    s_patch: np.ndarray  # (B, h, w) patch-level s
    goal_patch: np.ndarray  # (B, h, w) patch-level goal probability
    goal_margin: np.ndarray | None = None  # (B, H, W) p_goal / (p_goal + max_{k != goal} p_k) in [0, 1]
    goal_margin_patch: np.ndarray | None = None  # (B, h, w) patch-level goal margin
    # (B, L, h, w) per landmark phrase (the query's first L phrases: goal, then the others in order of
    # mention) p_k / (p_k + max_{j != k} p_j): where each landmark of the route clearly wins
    landmark_margin_patch: np.ndarray | None = None


class LanguageScorer:
    """Vision encoder + text encoder: per-pixel alignment, goal probability and frame-level scores."""

    def __init__(
        self, model: PatchEncoder, meta: ReasonerWeightsMeta, text_encoder, config: ScorerConfig | None = None
    ):
        self.model = model.eval()
        self.meta = meta
        self.text = text_encoder
        self.config = config or ScorerConfig()
        from robot_nav.language.vocab import phrases_for

        self._class_phrases = tuple(phrases_for(n)[0] for n in meta.object_classes) + tuple(
            phrases_for(n, room=True)[0] for n in meta.room_classes
        )
        self._class_emb: np.ndarray | None = None
        self._queries: dict[str, InstructionQuery] = {}

    @classmethod
    def from_weights(
        cls, path: Path | None = None, text_encoder=None, config: ScorerConfig | None = None
    ) -> LanguageScorer:
        from robot_nav.language.text import shared_text_encoder

        model, meta = load_weights(path or default_weights_path())
        return cls(model, meta, text_encoder or shared_text_encoder(), config)

    def query(self, instruction: str | ParsedInstruction) -> InstructionQuery:
        """Parse + encode an instruction (cached per text)."""
        parsed = instruction if isinstance(instruction, ParsedInstruction) else parse_instruction(instruction)
        hit = self._queries.get(parsed.text)
        if hit is not None:
            return hit
        if parsed.landmarks:
            lms = [parsed.landmarks[-1], *parsed.landmarks[:-1]]  # goal first
            land_phr = [lm.phrase for lm in lms]
            land_w = [lm.weight for lm in lms]
        else:
            land_phr, land_w = [parsed.goal_phrase or "a goal"], [1.0]
        land_emb = self.text.encode(land_phr)  # (L, D)
        bg_emb = self.text.encode(list(BACKGROUND_PHRASES))
        phrases, embs = list(land_phr) + list(BACKGROUND_PHRASES), [land_emb, bg_emb]
        rivals = color_rivals(land_phr[0], self.meta.color_words)
        if rivals:
            phrases += rivals
            embs.append(self.text.encode(rivals))
        if self.config.use_distractors:
            if self._class_emb is None:
                self._class_emb = self.text.encode(list(self._class_phrases))
            sim = self._class_emb @ land_emb.T  # (C, L)
            keep = sim.max(axis=1) < self.config.distractor_max_similarity
            phrases += [p for p, k in zip(self._class_phrases, keep, strict=True) if k]
            embs.append(self._class_emb[keep])
        emb = np.concatenate(embs, axis=0).astype(np.float32)
        w = np.zeros(len(phrases), dtype=np.float32)
        w[: len(land_w)] = land_w
        w /= max(float(w.sum()), 1e-12)
        q = InstructionQuery(parsed, tuple(phrases), emb, w, len(land_phr))
        if len(self._queries) > 256:
            self._queries.clear()
        self._queries[parsed.text] = q
        return q

    @torch.inference_mode()
    def align(self, images: torch.Tensor | np.ndarray, instruction: str | ParsedInstruction) -> Alignment:
        """images (B, 3, H, W) in [0, 1] / uint8 (or (B, H, W, 3) uint8) -> Alignment at (H, W)."""
        x = prepare_images(images, self.model.config.image_size)
        out_hw = tuple(images.shape[2:]) if images.shape[1] == 3 else tuple(images.shape[1:3])
        q = self.query(instruction)
        feats = self.model(x)  # (B, D, h, w)
        scale = 1.0 / self.config.temperature if self.config.temperature else float(self.model.scale())
        logits = scale * torch.einsum("bdhw,kd->bkhw", feats, torch.from_numpy(q.embeddings))  # (B, K, h, w)
        p = logits.softmax(dim=1)
        r = p / p.amax(dim=1, keepdim=True)  # (B, K, h, w): 1 for the winning phrase of each patch
        s = torch.einsum("bkhw,k->bhw", r, torch.from_numpy(q.weights))  # (B, h, w)
        goal = r[:, 0]  # (B, h, w)
        # calibrated goal evidence: the goal's probability against its strongest competitor (0.5 = a tie,
        # > 0.5 only where the goal phrase clearly beats every other phrase; r_goal is 1 for any win)
        rival = p[:, 1:].amax(dim=1) if p.shape[1] > 1 else torch.zeros_like(p[:, 0])  # (B, h, w)
        margin = p[:, 0] / (p[:, 0] + rival).clamp_min(1e-12)  # (B, h, w)
        L = q.num_landmarks
        if p.shape[1] > 1:  # each landmark's best rival: the top phrase, or the runner-up where it wins
            top2 = p.topk(2, dim=1)  # values / indices (B, 2, h, w)
            k_idx = torch.arange(L).view(1, L, 1, 1)
            wins = top2.indices[:, :1] == k_idx  # (B, L, h, w)
            lm_rival = torch.where(wins, top2.values[:, 1:2], top2.values[:, :1])
        else:
            lm_rival = torch.zeros_like(p[:, :L])
        lm_margin = p[:, :L] / (p[:, :L] + lm_rival).clamp_min(1e-12)  # (B, L, h, w)
        up = F.interpolate(
            torch.stack([s, goal, margin], 1), size=out_hw, mode="bilinear", align_corners=False
        )
        return Alignment(
            s=up[:, 0].clamp(0, 1).numpy(),
            goal=up[:, 1].clamp(0, 1).numpy(),
            s_patch=s.numpy(),
            goal_patch=goal.numpy(),
            goal_margin=up[:, 2].clamp(0, 1).numpy(),
            goal_margin_patch=margin.numpy(),
            landmark_margin_patch=lm_margin.numpy(),
        )

    def frame_scores(
        self, images: torch.Tensor | np.ndarray, instruction: str | ParsedInstruction
    ) -> np.ndarray:
        """One score in [0, 1] per image (B,): mean of the top `top_fraction` of patch alignments."""
        a = self.align(images, instruction)
        flat = a.s_patch.reshape(a.s_patch.shape[0], -1)
        k = max(1, round(self.config.top_fraction * flat.shape[1]))
        return np.sort(flat, axis=1)[:, -k:].mean(axis=1).astype(np.float32)

    @torch.inference_mode()
    def classify_patches(self, images: torch.Tensor | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Top-1 object class index and room class index per patch: two (B, h, w) int arrays."""
        from robot_nav.language.vocab import build_phrase_bank

        feats = self.model(prepare_images(images, self.model.config.image_size))
        obj = torch.from_numpy(build_phrase_bank(self.meta.object_classes, self.text).prototypes)
        room = torch.from_numpy(build_phrase_bank(self.meta.room_classes, self.text, room=True).prototypes)
        o = torch.einsum("bdhw,cd->bchw", feats, obj).argmax(1)
        r = torch.einsum("bdhw,cd->bchw", feats, room).argmax(1)
        return o.numpy(), r.numpy()


def _main(argv: list[str]) -> int:
    import argparse

    ap = argparse.ArgumentParser(description="Print the frame score of a random image for an instruction.")
    ap.add_argument("--weights", type=Path, default=None)
    ap.add_argument("--instruction", default="walk past the sofa and stop by the fridge")
    a = ap.parse_args(argv)
    scorer = LanguageScorer.from_weights(a.weights)
    img = torch.rand(2, 3, 128, 128)
    print(
        "frame scores:",
        scorer.frame_scores(img, a.instruction),
        "phrases:",
        scorer.query(a.instruction).phrases[:6],
    )
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
