"""Contrastive training of the patch encoder on labelled renders; evaluation of patch top-1 accuracy.

Loss per step: InfoNCE(patch features, object-class bank) + room_weight * InfoNCE(patch features, room
bank) [+ color_weight * InfoNCE(patches of objects with a nameable colour, colour x category bank: "the
blue rug" against "the green rug" and "the blue chair")], the banks holding one randomly drawn phrasing
per class (MiniLM embeddings, frozen), logits scaled by the encoder's learnable logit scale.
Augmentation: horizontal flips and brightness/contrast.

    robot-nav train language --out weights/language/reasoner.safetensors
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from robot_nav.errors import ConfigError
from robot_nav.language.data import PatchDataset
from robot_nav.language.vision import (
    PatchEncoder,
    ReasonerWeightsMeta,
    VisionConfig,
    patch_infonce,
    prepare_images,
    save_weights,
)
from robot_nav.language.vocab import (
    BACKGROUND_CATEGORIES,
    COLOR_WORDS,
    PhraseBank,
    build_color_bank,
    build_phrase_bank,
)


@dataclass(frozen=True)
class TrainConfig:
    out: Path = Path("weights/language/reasoner.safetensors")  # weights file (+ .json config next to it)
    train_split: str = "train"  # registry split rendered for training (never val_unseen/test)
    eval_split: str = "val_unseen"  # held-out split rendered for the accuracy report only
    views_per_scene: int = 24  # [views] training renders per scene
    eval_views_per_scene: int = 10  # [views] held-out renders per scene
    max_scenes: int = 0  # [scenes] training scenes, evenly spread over the split's list (0 = all)
    eval_max_scenes: int = 12  # [scenes] held-out scenes (0 = all)
    time_limit: float = 7200.0  # [s] wall-clock budget of the optimisation loop (a safety bound)
    max_steps: int = 8481  # [steps] optimisation steps (the shipped weights' budget; binds first)
    batch_size: int = 32  # [images] per step
    lr: float = 3e-3  # [-] AdamW peak learning rate (cosine decay over the time or step budget)
    weight_decay: float = 0.02  # [-]
    room_weight: float = 0.5  # [-] weight of the room-type InfoNCE term
    color_weight: float = 0.0  # [-] weight of the colour x category InfoNCE term (0 = off, as shipped)
    balance_power: float = 0.5  # [-] class weights freq^-p in the loss (0 = none; wall/floor dominate)
    threads: int = 2  # [threads] torch intra-op threads
    render_workers: int = 2  # [processes] scenes rendered in parallel (the renders do not depend on it)
    seed: int = 0  # [-] rendering poses, init, batches
    image_size: int = 64  # [px] PatchEncoder input size (8x8 patches at 64 px); renders are 128 px
    width: int = 64  # [channels] PatchEncoder width
    blocks: int = 2  # [-] PatchEncoder residual blocks

    def __post_init__(self) -> None:
        if self.train_split in ("val_unseen", "test"):
            raise ConfigError(
                f"TrainConfig.train_split must not be a held-out split, got {self.train_split!r}"
            )
        for name in ("views_per_scene", "batch_size", "threads", "max_steps", "render_workers"):
            if getattr(self, name) < 1:
                raise ConfigError(f"TrainConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.eval_views_per_scene < 0 or self.max_scenes < 0 or self.eval_max_scenes < 0:
            raise ConfigError("TrainConfig.eval_views_per_scene, max_scenes and eval_max_scenes must be >= 0")
        if self.image_size % 8 or self.image_size < 32:
            raise ConfigError(
                f"TrainConfig.image_size must be a multiple of 8 and >= 32, got {self.image_size}"
            )
        if not (self.time_limit > 0 and math.isfinite(self.time_limit)):
            raise ConfigError(f"TrainConfig.time_limit must be > 0 [s], got {self.time_limit}")
        if not (math.isfinite(self.color_weight) and self.color_weight >= 0):
            raise ConfigError(f"TrainConfig.color_weight must be finite and >= 0, got {self.color_weight!r}")
        if not (self.lr > 0 and self.weight_decay >= 0 and self.room_weight >= 0):
            raise ConfigError(
                "TrainConfig: lr > 0, weight_decay >= 0, room_weight >= 0 needed, got "
                f"{self.lr}, {self.weight_decay}, {self.room_weight}"
            )


@dataclass(frozen=True)
class TrainResult:
    steps: int
    seconds: float  # [s] optimisation wall time
    final_loss: float  # [-] mean loss of the last 20 steps
    first_loss: float  # [-] mean loss of the first 20 steps
    train_object_acc: float  # [-] patch top-1 on the last 20 training batches
    eval_object_acc: float  # [-] patch top-1 on held-out views (nan if none)
    eval_room_acc: float  # [-] room-type patch top-1 on held-out views (nan if none)
    eval_foreground_acc: float  # [-] object top-1 on held-out patches that are not wall/floor/ceiling
    eval_patches: int  # [patches] labelled held-out object patches
    eval_color_acc: float = math.nan  # [-] colour top-1 among the true category's colours (held out)
    eval_color_patches: int = 0  # [patches] held-out patches with a nameable object colour


def _augment(x: torch.Tensor, gen: torch.Generator, *labels: torch.Tensor):
    """x (B, 3, H, W) float, labels each (B, g, g): random h-flip + brightness/contrast jitter."""
    flip = torch.rand(x.shape[0], generator=gen) < 0.5
    x = torch.where(flip[:, None, None, None], x.flip(-1), x)
    ys = tuple(torch.where(flip[:, None, None], y.flip(-1), y) for y in labels)
    b = 1.0 + 0.4 * (torch.rand(x.shape[0], 1, 1, 1, generator=gen) - 0.5)
    c = 0.2 * (torch.rand(x.shape[0], 1, 1, 1, generator=gen) - 0.5)
    mean = x.mean(dim=(1, 2, 3), keepdim=True)
    return ((x - mean) * b + mean + c).clamp(0, 1), *ys


def color_targets(data: PatchDataset, n_colors: int = len(COLOR_WORDS)) -> np.ndarray:
    """(N, g, g) int64 index into the colour bank (object * n_colors + colour); -1 where a patch has no
    nameable colour, no object label, or shows a background category (walls are not goals)."""
    if data.color_labels is None:
        raise ConfigError("the dataset has no colour labels (rendered before DATA_VERSION 2?)")
    yo = data.object_labels.astype(np.int64)
    yc = data.color_labels.astype(np.int64)
    bg = [data.object_classes.index(c) for c in BACKGROUND_CATEGORIES if c in data.object_classes]
    keep = (yo >= 0) & (yc >= 0) & ~np.isin(yo, bg)
    return np.where(keep, yo * n_colors + yc, -1)


def _class_weights(labels: np.ndarray, n: int, power: float) -> torch.Tensor:
    """(n,) loss weights freq^-power, normalised to mean 1 over the labelled patches; unseen classes 0."""
    y = labels[labels >= 0].astype(np.int64)
    freq = np.bincount(y, minlength=n).astype(np.float64)
    w = np.where(freq > 0, np.maximum(freq, 1.0) ** -power, 0.0)
    w *= len(y) / max(float((w * freq).sum()), 1e-12)
    return torch.from_numpy(w.astype(np.float32))


def _draw_bank(bank: PhraseBank, gen: torch.Generator) -> torch.Tensor:
    """One random phrasing per class -> (C, D)."""
    emb = torch.from_numpy(bank.embeddings)  # (C, P, D)
    idx = torch.randint(0, emb.shape[1], (emb.shape[0],), generator=gen)
    return emb[torch.arange(emb.shape[0]), idx]


def fit(
    model: PatchEncoder,
    data: PatchDataset,
    obj_bank: PhraseBank,
    room_bank: PhraseBank,
    config: TrainConfig,
    log: Callable[[str], None] = print,
    color_bank: PhraseBank | None = None,
) -> tuple[int, float, list[float], list[float]]:
    """Optimise `model` in place on `data`. Returns (steps, seconds, losses, object accuracies).

    `color_bank` (from `vocab.build_color_bank(data.object_classes, ...)`) is needed when
    `config.color_weight` > 0."""
    if config.color_weight > 0:
        if color_bank is None:
            raise ConfigError("TrainConfig.color_weight > 0 needs a colour bank (vocab.build_color_bank)")
        if len(color_bank.names) != len(data.object_classes) * len(COLOR_WORDS):
            raise ConfigError(
                f"colour bank has {len(color_bank.names)} classes, expected "
                f"{len(data.object_classes)} object classes x {len(COLOR_WORDS)} colours"
            )
    prev_threads = torch.get_num_threads()
    torch.set_num_threads(config.threads)
    try:
        return _fit(model, data, obj_bank, room_bank, config, log, color_bank)
    finally:
        torch.set_num_threads(prev_threads)


def _fit(model, data, obj_bank, room_bank, config, log, color_bank):
    torch.manual_seed(config.seed)
    gen = torch.Generator().manual_seed(config.seed)
    opt = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    images = torch.from_numpy(data.images).permute(0, 3, 1, 2)  # (N, 3, H, W) uint8
    yo_all = torch.from_numpy(data.object_labels.astype(np.int64))
    yr_all = torch.from_numpy(data.room_labels.astype(np.int64))
    w_obj = _class_weights(data.object_labels, len(data.object_classes), config.balance_power)
    w_room = _class_weights(data.room_labels, max(len(data.room_classes), 1), config.balance_power)
    use_color = config.color_weight > 0
    if use_color:
        yc_np = color_targets(data)
        yc_all = torch.from_numpy(yc_np)
        w_col = _class_weights(yc_np, len(color_bank.names), config.balance_power)
        log(
            f"colour target: {int((yc_np >= 0).sum())} patches, "
            f"{len(color_bank.names)} colour x category pairs"
        )
    losses: list[float] = []
    accs: list[float] = []
    t0 = time.monotonic()
    step = 0
    model.train()
    while step < config.max_steps:
        elapsed = time.monotonic() - t0
        if elapsed >= config.time_limit:
            break
        # cosine over whichever budget binds first: wall clock or steps (a step budget makes a run on a
        # loaded machine the same run as on a quiet one)
        frac = min(max(elapsed / config.time_limit, step / config.max_steps), 1.0)
        warm = min(1.0, (step + 1) / 30)
        for g in opt.param_groups:
            g["lr"] = config.lr * warm * (0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * frac)))
        idx = torch.randint(0, len(data), (min(config.batch_size, len(data)),), generator=gen)
        x = prepare_images(images[idx], model.config.image_size)
        # the colour labels are flipped with the rest only when used (no extra random draws either way)
        x, yo, yr, *yc = _augment(x, gen, yo_all[idx], yr_all[idx], *([yc_all[idx]] if use_color else []))
        feats = model(x)  # (B, D, g, g)
        scale = model.scale()
        lo, acc = patch_infonce(feats, yo, _draw_bank(obj_bank, gen), scale, w_obj)
        lr_, _ = patch_infonce(feats, yr, _draw_bank(room_bank, gen), scale, w_room)
        loss = lo + config.room_weight * lr_
        if use_color:
            lc, _ = patch_infonce(feats, yc[0], _draw_bank(color_bank, gen), scale, w_col)
            loss = loss + config.color_weight * lc
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        losses.append(loss.item())
        accs.append(float(acc))
        step += 1
        if step % 25 == 0:
            log(
                f"  step {step:5d}  {time.monotonic() - t0:6.1f}s  loss {np.mean(losses[-25:]):.3f}  "
                f"obj acc {np.nanmean(accs[-25:]):.3f}  T {1 / scale.item():.3f}"
            )
    model.eval()
    return step, time.monotonic() - t0, losses, accs


@torch.inference_mode()
def evaluate(
    model: PatchEncoder, data: PatchDataset, obj_bank: PhraseBank, room_bank: PhraseBank, batch: int = 32
) -> tuple[float, float, int]:
    """Patch top-1 against class prototypes: (object accuracy, room accuracy, labelled object patches)."""
    obj = torch.from_numpy(obj_bank.prototypes)
    room = torch.from_numpy(room_bank.prototypes)
    hit_o = n_o = hit_r = n_r = 0
    model.eval()
    for i in range(0, len(data), batch):
        x = torch.from_numpy(data.images[i : i + batch]).permute(0, 3, 1, 2)
        f = model(x)  # (b, D, g, g)
        po = torch.einsum("bdhw,cd->bchw", f, obj).argmax(1)
        pr = torch.einsum("bdhw,cd->bchw", f, room).argmax(1)
        yo = torch.from_numpy(data.object_labels[i : i + batch].astype(np.int64))
        yr = torch.from_numpy(data.room_labels[i : i + batch].astype(np.int64))
        hit_o += int(((po == yo) & (yo >= 0)).sum())
        n_o += int((yo >= 0).sum())
        hit_r += int(((pr == yr) & (yr >= 0)).sum())
        n_r += int((yr >= 0).sum())
    return (hit_o / n_o if n_o else math.nan), (hit_r / n_r if n_r else math.nan), n_o


@torch.inference_mode()
def evaluate_color(
    model: PatchEncoder, data: PatchDataset, color_bank: PhraseBank, batch: int = 32
) -> tuple[float, int]:
    """Colour top-1 given the true category: over patches with a colour target, is the best of the
    category's colour phrases ("the blue rug", "the green rug", ...) the right one? (accuracy, patches)."""
    targets = color_targets(data)
    n_col = len(COLOR_WORDS)
    proto = torch.from_numpy(color_bank.prototypes)  # (C_obj * n_col, D)
    hit = n = 0
    model.eval()
    for i in range(0, len(data), batch):
        y = torch.from_numpy(targets[i : i + batch])  # (b, g, g)
        keep = y >= 0
        if not bool(keep.any()):
            continue
        x = torch.from_numpy(data.images[i : i + batch]).permute(0, 3, 1, 2)
        f = model(x).permute(0, 2, 3, 1)[keep]  # (n, D)
        sim = (f @ proto.t()).reshape(len(f), -1, n_col)  # (n, C_obj, n_col)
        obj, col = y[keep] // n_col, y[keep] % n_col
        pred = sim[torch.arange(len(f)), obj].argmax(dim=1)  # (n,)
        hit += int((pred == col).sum())
        n += len(f)
    return (hit / n if n else math.nan), n


def train_on(
    train: PatchDataset,
    held_out: PatchDataset | None,
    text_encoder,
    config: TrainConfig,
    log: Callable[[str], None] = print,
    save: bool = True,
) -> tuple[PatchEncoder, ReasonerWeightsMeta, TrainResult]:
    """Train on a dataset, evaluate on a held-out one (remapped onto the training classes), save."""
    torch.set_num_threads(config.threads)
    obj_bank = build_phrase_bank(train.object_classes, text_encoder)
    room_bank = (
        build_phrase_bank(train.room_classes, text_encoder, room=True)
        if train.room_classes
        else build_phrase_bank(("room",), text_encoder, room=True)
    )
    vcfg = VisionConfig(image_size=config.image_size, width=config.width, blocks=config.blocks)
    grid = vcfg.grid
    if train.object_labels.shape[1] != grid:
        raise ConfigError(
            f"training labels are {train.object_labels.shape[1]}x{train.object_labels.shape[2]} patches, "
            f"the model makes {grid}x{grid}"
        )
    torch.manual_seed(config.seed)
    model = PatchEncoder(vcfg)
    log(
        f"training on {len(train)} views, {len(train.object_classes)} object classes, "
        f"{len(train.room_classes)} room types"
    )
    color_bank = build_color_bank(train.object_classes, text_encoder) if config.color_weight > 0 else None
    steps, secs, losses, accs = fit(model, train, obj_bank, room_bank, config, log, color_bank)
    eo = er = efg = ecol = math.nan
    n_eval = n_col = 0
    if held_out is not None and len(held_out):
        ho = held_out.remap(train.object_classes, train.room_classes)
        eo, er, n_eval = evaluate(model, ho, obj_bank, room_bank)
        bg = [train.object_classes.index(c) for c in BACKGROUND_CATEGORIES if c in train.object_classes]
        fg_labels = np.where(np.isin(ho.object_labels, bg), -1, ho.object_labels).astype(np.int16)
        fg = PatchDataset(ho.images, fg_labels, ho.room_labels, ho.object_classes, ho.room_classes)
        efg, _, _ = evaluate(model, fg, obj_bank, room_bank)
        if color_bank is not None and ho.color_labels is not None:
            ecol, n_col = evaluate_color(model, ho, color_bank)
    k = min(20, len(losses))
    result = TrainResult(
        steps,
        secs,
        float(np.mean(losses[-k:])) if k else math.nan,
        float(np.mean(losses[:k])) if k else math.nan,
        float(np.nanmean(accs[-k:])) if k else math.nan,
        eo,
        er,
        efg,
        n_eval,
        ecol,
        n_col,
    )
    summary = (
        f"{steps} steps in {secs:.0f}s on {len(train)} renders of split {config.train_split!r}; "
        f"held-out {config.eval_split!r}: object patch top-1 {eo:.3f} (not wall/floor/ceiling: {efg:.3f}), "
        f"room top-1 {er:.3f} "
        f"over {n_eval} patches"
        + (f", colour top-1 given the category {ecol:.3f} over {n_col} patches" if color_bank else "")
        + "; "
        f"config {json.dumps(asdict(config), default=str)}"
    )
    meta = ReasonerWeightsMeta(
        vcfg, train.object_classes, train.room_classes, summary, COLOR_WORDS if color_bank else ()
    )
    if save:
        save_weights(model, meta, Path(config.out))
        log(f"wrote {config.out} and {Path(config.out).with_suffix('.json')}")
    return model, meta, result


def run_train_language(config: TrainConfig, log: Callable[[str], None] = print) -> TrainResult:
    """Render the training split (and the held-out split for the report), train, save the weights."""
    from robot_nav.language.data import render_split
    from robot_nav.language.text import shared_text_encoder

    t = time.monotonic()
    log(f"rendering split {config.train_split!r} ...")
    grid = config.image_size // 8
    train = render_split(
        config.train_split,
        config.views_per_scene,
        config.max_scenes,
        config.seed,
        grid,
        log,
        workers=config.render_workers,
    )
    held = None
    if config.eval_views_per_scene:
        log(f"rendering held-out split {config.eval_split!r} (evaluation only) ...")
        held = render_split(
            config.eval_split,
            config.eval_views_per_scene,
            config.eval_max_scenes,
            config.seed + 1,
            grid,
            log,
            workers=config.render_workers,
        )
    log(f"rendering took {time.monotonic() - t:.0f}s")
    _, _, result = train_on(train, held, shared_text_encoder(), config, log)
    log(
        f"done: {result.steps} steps, loss {result.first_loss:.3f} -> {result.final_loss:.3f}; "
        f"held-out object top-1 {result.eval_object_acc:.3f} (not wall/floor/ceiling "
        f"{result.eval_foreground_acc:.3f}), room top-1 {result.eval_room_acc:.3f} "
        f"({result.eval_patches} patches)"
        + (
            f"; colour top-1 given the category {result.eval_color_acc:.3f} "
            f"({result.eval_color_patches} patches)"
            if config.color_weight > 0
            else ""
        )
    )
    return result
