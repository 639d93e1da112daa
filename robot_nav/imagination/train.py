"""Training of the VAE, the CDiT world model (teacher) and its progressive distillation (student).

    robot-nav train vae --data DIR --steps 20000 --out weights/vae.pt
    robot-nav train world-model --data DIR --vae vae.pt --size tiny --steps 100000 --out wm.pt [--resume]
    robot-nav train distill --data DIR --teacher wm.pt --steps-per-stage 5000 --out student.pt [--resume]

All three share one loop: AdamW, EMA of the weights, cosine LR with linear warmup, gradient-norm
clipping, optional bf16 autocast, a JSONL loss log next to the checkpoint (`<out>.jsonl`), a checkpoint
every `checkpoint_every` steps (atomic) and exact resume: weights, EMA, optimizer, step, the torch RNG of
the noise sampler, and the data stream position are restored, so a resumed run continues with the same
losses an uninterrupted one would have had.

Multi-process data-parallel training (DDP, gloo on CPU): launch the same command under `torchrun`

    torchrun --nproc_per_node 2 -m robot_nav.cli train world-model --data D --vae vae.pt --out wm.pt

When WORLD_SIZE > 1 (set by torchrun, with RANK / MASTER_ADDR / MASTER_PORT) `run_loop` initialises the gloo
process group, wraps the model in `DistributedDataParallel` (gradients averaged over ranks: the effective
batch is world_size x batch_size), and gives rank r every world_size-th window of the one seeded stream
(windows r, r + W, r + 2W, ...: disjoint across ranks, and a single StreamPosition still describes where all
ranks are, so resume is exact). The noise generator is shared; each rank draws its noise from a generator
seeded from it and its rank. Only rank 0 writes checkpoints and the loss log (loss averaged over ranks;
`world_size` and per-rank batch digests in each record). Without WORLD_SIZE (or WORLD_SIZE = 1) nothing of
this runs and the loop is the single-process one, bit for bit.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from robot_nav.errors import CheckpointError, ConfigError
from robot_nav.imagination.cdit import CDiT, Conditioning, action_tokens, cdit_config
from robot_nav.imagination.checkpoint import (
    action_stats_from_checkpoint,
    cdit_from_checkpoint,
    config_json,
    load_checkpoint,
    load_state,
    load_vae,
    save_checkpoint,
    vae_from_checkpoint,
)
from robot_nav.imagination.data import (
    ActionStats,
    StreamPosition,
    WindowBatch,
    WindowDataset,
    collate_windows,
    frames_to_tensor,
    load_manifest,
    load_shard,
    strided_action_stats,
)
from robot_nav.imagination.diffusion import diffusion_loss
from robot_nav.imagination.distill import distill_schedule, progressive_distillation_loss
from robot_nav.imagination.vae import VAE, VAEConfig


@dataclass(frozen=True)
class OptimConfig:
    data: str = "data/train"  # data directory with manifest.json
    out: str = "checkpoints/model.pt"  # checkpoint file; the loss log goes to <out>.jsonl
    steps: int = 1000  # total optimizer steps (for distill: per stage)
    batch_size: int = 32
    lr: float = 3e-4  # peak learning rate
    min_lr_ratio: float = 0.1  # cosine decays to lr * min_lr_ratio
    warmup: int = 100  # [steps] linear warmup
    weight_decay: float = 0.01
    grad_clip: float = 1.0  # max global gradient norm
    ema_decay: float = 0.999
    checkpoint_every: int = 500  # [steps]
    log_every: int = 10  # [steps]
    seed: int = 0
    bf16: bool = False  # bf16 autocast for forward/backward (see docs/world_model.md for when it helps)
    resume: bool = False
    threads: int = 0  # torch threads; 0 = leave torch's default
    stop_at: int = (
        0  # stop this invocation at this step (0 = at `steps`); the LR schedule still spans `steps`
    )
    time_limit: float = (
        0.0  # [s] stop this invocation (after checkpointing) once this much time passed; 0 = none
    )

    def __post_init__(self) -> None:
        for name in ("steps", "batch_size", "checkpoint_every", "log_every"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not (self.lr > 0 and 0 <= self.min_lr_ratio <= 1 and self.warmup >= 0 and self.grad_clip > 0):
            raise ConfigError(
                f"bad optimizer settings lr={self.lr} warmup={self.warmup} clip={self.grad_clip}"
            )
        if not 0 <= self.ema_decay < 1:
            raise ConfigError(f"ema_decay must be in [0, 1), got {self.ema_decay}")


@dataclass(frozen=True)
class VAETrainConfig(OptimConfig):
    vae: VAEConfig = field(default_factory=VAEConfig)
    calib_frames: int = 256  # frames used to compute the latent scale factor


@dataclass(frozen=True)
class WorldModelTrainConfig(OptimConfig):
    vae_ckpt: str = "weights/vae.pt"
    size: str = "tiny"  # key of CDiT_models
    context: int = 4  # m
    horizon: int = 4  # H
    latents: str = ""  # latent cache directory from `train cache-latents` ("" = encode frames on the fly)
    stride: int = 1  # [stored frames] between model frames: one model step composes this many actions

    def __post_init__(self) -> None:
        super().__post_init__()
        cdit_config(self.size)  # validates the name
        if self.stride < 1:
            raise ConfigError(f"stride must be >= 1 stored frames, got {self.stride}")


@dataclass(frozen=True)
class DistillTrainConfig(OptimConfig):
    teacher: str = "checkpoints/wm.pt"  # world-model checkpoint (its EMA weights are the first teacher), or a
    # student (exported or not) to distil further, with teacher_steps = its sample_steps
    teacher_steps: int = 64  # DDIM steps of the original teacher
    final_steps: int = 4  # student steps after the last stage
    context: int = 4
    horizon: int = 4
    latents: str = ""  # latent cache directory (must come from the teacher's embedded VAE)

    def __post_init__(self) -> None:
        super().__post_init__()
        distill_schedule(self.teacher_steps, self.final_steps)


def lr_at(cfg: OptimConfig, step: int, total: int) -> float:
    if step < cfg.warmup:
        return cfg.lr * (step + 1) / cfg.warmup
    p = min(1.0, (step - cfg.warmup) / max(1, total - cfg.warmup))
    return cfg.lr * (cfg.min_lr_ratio + (1 - cfg.min_lr_ratio) * 0.5 * (1 + math.cos(math.pi * p)))


@torch.no_grad()
def ema_update(ema: nn.Module, model: nn.Module, decay: float) -> None:
    for pe, pm in zip(ema.parameters(), model.parameters(), strict=True):
        pe.lerp_(pm, 1.0 - decay)
    for be, bm in zip(ema.buffers(), model.buffers(), strict=True):
        be.copy_(bm)


LossFn = Callable[[WindowBatch, torch.Generator], tuple[torch.Tensor, dict[str, float]]]


@dataclass(frozen=True)
class DistInfo:
    """Data-parallel layout of this process (from torchrun's environment)."""

    rank: int = 0  # [-] this process
    world_size: int = 1  # [-] processes; 1 = not distributed

    @property
    def active(self) -> bool:
        return self.world_size > 1

    @classmethod
    def from_env(cls) -> DistInfo:
        import os

        try:
            world = int(os.environ.get("WORLD_SIZE", "1"))
            rank = int(os.environ.get("RANK", "0"))
        except ValueError as exc:
            raise ConfigError(f"bad WORLD_SIZE/RANK in the environment: {exc}") from None
        if world < 1 or not 0 <= rank < world:
            raise ConfigError(f"bad WORLD_SIZE={world} / RANK={rank} in the environment")
        return cls(rank, world)


def init_distributed(info: DistInfo) -> None:
    """Join the gloo process group of a torchrun launch (once per process; env:// rendezvous)."""
    import torch.distributed as dist

    if not dist.is_available():
        raise ConfigError("WORLD_SIZE > 1 but this torch build has no torch.distributed")
    if not dist.is_initialized():
        dist.init_process_group("gloo", rank=info.rank, world_size=info.world_size)


class _LossModule(nn.Module):
    """The loss as a module, so DistributedDataParallel sees the forward (and syncs the gradients of
    `model`, which the loss function uses) even though the loss calls model methods other than forward."""

    def __init__(self, model: nn.Module, loss_fn: Any) -> None:
        super().__init__()
        self.model = model
        self.loss_fn = loss_fn

    def forward(self, batch: WindowBatch, gen: torch.Generator) -> Any:
        return self.loss_fn(batch, gen)


def _batch_digest(batch: WindowBatch) -> str:
    return hashlib.sha256(batch.frames.numpy().tobytes()).hexdigest()[:10]


def _param_digest(model: nn.Module) -> str:
    h = hashlib.sha256()
    for p in model.parameters():
        h.update(p.detach().contiguous().numpy().tobytes())
    return h.hexdigest()[:10]


@dataclass
class LoopState:
    """Mutable state of a running loop (what a checkpoint restores)."""

    model: nn.Module
    ema: nn.Module
    opt: torch.optim.Optimizer
    gen: torch.Generator
    step: int = 0
    position: StreamPosition = StreamPosition()  # noqa: RUF009 (frozen)


def _new_state(model: nn.Module, cfg: OptimConfig) -> LoopState:
    decay, no_decay = [], []
    for p in model.parameters():
        (decay if p.dim() >= 2 else no_decay).append(p)
    opt = torch.optim.AdamW(
        [{"params": decay, "weight_decay": cfg.weight_decay}, {"params": no_decay, "weight_decay": 0.0}],
        lr=cfg.lr,
        betas=(0.9, 0.99),
    )
    gen = torch.Generator().manual_seed(cfg.seed)
    return LoopState(model, copy.deepcopy(model).requires_grad_(False), opt, gen)


def _state_payload(st: LoopState) -> dict[str, Any]:
    return {
        "model": st.model.state_dict(),
        "ema": st.ema.state_dict(),
        "optimizer": st.opt.state_dict(),
        "step": st.step,
        "rng": st.gen.get_state(),
        "stream_epoch": st.position.epoch,
        "stream_index": st.position.index,
    }


def _restore(st: LoopState, ck: dict[str, Any], path: str) -> None:
    load_state(st.model, ck["model"], path, "model")
    load_state(st.ema, ck["ema"], path, "EMA")
    try:
        st.opt.load_state_dict(ck["optimizer"])
        st.gen.set_state(ck["rng"])
        st.step = int(ck["step"])
        st.position = StreamPosition(int(ck["stream_epoch"]), int(ck["stream_index"]))
    except (KeyError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"checkpoint {path} cannot resume training: {exc}") from exc


def run_loop(
    cfg: OptimConfig,
    st: LoopState,
    loss_fn: LossFn,
    context: int,
    horizon: int,
    total_steps: int,
    save: Callable[[LoopState], None],
    log_extra: dict[str, Any] | None = None,
    append_log: bool = False,
    stride: int = 1,
) -> list[float]:
    """Train from st.step to total_steps; returns the losses of the steps run (this rank's, under DDP).

    Under torchrun (WORLD_SIZE > 1) the same loop runs DDP (gloo) over WORLD_SIZE processes (see the module
    docstring): each rank takes its share of one global chunk of the shared window stream, noise comes from
    a per-rank generator split off the shared one, the log is rank 0's with the mean loss and per-rank
    digests, and the time limit and checkpoints are collective."""
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    info = DistInfo.from_env()
    rank, world = (info.rank, info.world_size) if info.active else (0, 1)
    forward: Callable[..., tuple[torch.Tensor, dict[str, float]]] = loss_fn
    if info.active:
        from torch.nn.parallel import DistributedDataParallel

        init_distributed(info)
        # DDP broadcasts rank 0's parameters and buffers: every rank starts from the same weights
        forward = DistributedDataParallel(_LossModule(st.model, loss_fn), find_unused_parameters=True)
    lat = getattr(cfg, "latents", "") or None
    ds = WindowDataset(
        cfg.data, context, horizon, seed=cfg.seed, position=st.position, latent_dir=lat, stride=stride
    )
    it = iter(ds)
    log_path = Path(str(cfg.out) + ".jsonl")
    if rank == 0:
        log_path.parent.mkdir(parents=True, exist_ok=True)
    losses: list[float] = []
    t0 = time.perf_counter()
    st.model.train()
    # a fresh run starts a fresh log
    log = log_path.open("a" if st.step > 0 or append_log else "w") if rank == 0 else None
    try:
        stop = min(total_steps, cfg.stop_at) if cfg.stop_at > 0 else total_steps
        while st.step < stop:
            # one global chunk of world x batch windows from the shared stream; rank r keeps r, r+W, ...
            chunk = [next(it) for _ in range(cfg.batch_size * world)]
            batch = collate_windows(chunk[rank::world])
            st.position = ds.yielded
            lr = lr_at(cfg, st.step, total_steps)
            for g in st.opt.param_groups:
                g["lr"] = lr
            gen = st.gen
            if info.active:  # shared generator -> a per-rank noise generator (all ranks consume st.gen alike)
                sub_seed = int(torch.randint(0, 2**62, (1,), generator=st.gen))
                gen = torch.Generator().manual_seed(sub_seed + rank)
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=cfg.bf16):
                loss, parts = forward(batch, gen)
            st.opt.zero_grad(set_to_none=True)
            loss.backward()  # under DDP the gradients are all-reduced (averaged) here
            gnorm = float(nn.utils.clip_grad_norm_(st.model.parameters(), cfg.grad_clip))
            st.opt.step()
            st.step += 1
            decay = min(cfg.ema_decay, (1 + st.step) / (10 + st.step))
            ema_update(st.ema, st.model, decay)
            losses.append(float(loss.detach()))
            if st.step % cfg.log_every == 0 or st.step == total_steps:
                rec = {"step": st.step, "loss": losses[-1], "lr": lr, "grad_norm": gnorm, **parts}
                if info.active:
                    rec.update(_ddp_log_fields(losses[-1], batch, st.model, world))
                if log is not None:
                    rec["elapsed_s"] = round(time.perf_counter() - t0, 3)
                    log.write(json.dumps({**rec, **(log_extra or {})}) + "\n")
                    log.flush()
            out_of_time = cfg.time_limit > 0 and time.perf_counter() - t0 > cfg.time_limit
            if info.active and cfg.time_limit > 0:  # a collective decision, or the ranks would part ways
                flag = torch.tensor([int(out_of_time)])
                torch.distributed.all_reduce(flag, op=torch.distributed.ReduceOp.MAX)
                out_of_time = bool(flag.item())
            if st.step % cfg.checkpoint_every == 0 or st.step == stop or out_of_time:
                if rank == 0:
                    save(st)
                if info.active:
                    torch.distributed.barrier()  # nobody runs ahead of (or exits before) the checkpoint
            if out_of_time:
                break
    finally:
        if log is not None:
            log.close()
    return losses


def _ddp_log_fields(rank_loss: float, batch: Any, model: nn.Module, world: int) -> dict[str, Any]:
    """Log fields of a DDP step (a collective: every rank calls it): the mean loss over the ranks and
    per-rank digests of the batch (differ: disjoint data per rank) and the weights (equal: in sync)."""
    mean_loss = torch.tensor([rank_loss], dtype=torch.float64)
    torch.distributed.all_reduce(mean_loss)
    digests: list[Any] = [None] * world  # per rank: (batch digest, weights digest)
    torch.distributed.all_gather_object(digests, (_batch_digest(batch), _param_digest(model)))
    return {
        "loss": float(mean_loss) / world,
        "world_size": world,
        "rank_loss": rank_loss,
        "batch_digests": [d[0] for d in digests],
        "param_digests": [d[1] for d in digests],
    }


# ----------------------------------------------------------------------------------------------- VAE


def train_vae(cfg: VAETrainConfig) -> list[float]:
    torch.manual_seed(cfg.seed)
    st = _new_state(VAE(cfg.vae), cfg)
    if cfg.resume and Path(cfg.out).exists():
        _restore(st, load_checkpoint(cfg.out, ("vae",)), cfg.out)
    calib = collate_windows(
        [
            w
            for _, w in zip(
                range(cfg.calib_frames), WindowDataset(cfg.data, 1, 0, seed=cfg.seed + 1), strict=False
            )
        ]
    ).frames[:, 0]

    def loss_fn(b: WindowBatch, gen: torch.Generator) -> tuple[torch.Tensor, dict[str, float]]:
        return st.model.loss(b.frames[:, 0], gen)

    def save(s: LoopState) -> None:
        scale = s.ema.calibrate_scale(calib)  # from the EMA encoder: the weights that ship
        s.model.scale_factor.fill_(scale)
        save_checkpoint(
            cfg.out,
            {
                "kind": "vae",
                "model_config": config_json(cfg.vae),
                "train_config": config_json(cfg),
                **_state_payload(s),
            },
        )

    return run_loop(cfg, st, loss_fn, 1, 0, cfg.steps, save)


# ---------------------------------------------------------------------------------------- latent cache

LATENT_META = "latents.json"


def vae_digest(vae: VAE) -> str:
    """sha256 over the VAE's weights and scale factor: ties a latent cache to the exact VAE."""
    h = hashlib.sha256()
    for k, v in sorted(vae.state_dict().items()):
        h.update(k.encode())
        h.update(v.detach().float().contiguous().numpy().tobytes())
    return h.hexdigest()[:16]


@torch.no_grad()
def cache_latents(data_dir: str | Path, vae_ckpt: str | Path, out_dir: str | Path, batch: int = 256) -> int:
    """Encode every frame of a data directory once: <out_dir>/shard_NNNNN.npy (T, C, h, w) float16 scaled
    latents + latents.json (VAE digest). World-model training then skips the VAE (most of its cost).
    Returns the number of frames encoded."""
    vae = load_vae(vae_ckpt)
    man = load_manifest(data_dir)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    n = 0
    for info in man.shards:
        sh = load_shard(Path(data_dir) / info.file)
        zs = []
        for s in range(0, len(sh.rgb), batch):
            x = frames_to_tensor(sh.rgb[s : s + batch], sh.depth[s : s + batch])
            zs.append(vae.encode(x).half().numpy())
        np.save(out / (Path(info.file).stem + ".npy"), np.concatenate(zs, 0))
        n += len(sh.rgb)
    meta = {"vae_ckpt": str(vae_ckpt), "vae_digest": vae_digest(vae), "frames": n, "data": str(data_dir)}
    (out / LATENT_META).write_text(json.dumps(meta, indent=1))
    return n


def check_latent_cache(latent_dir: str | Path, vae: VAE) -> None:
    path = Path(latent_dir) / LATENT_META
    if not path.is_file():
        raise ConfigError(f"{latent_dir} is not a latent cache (no {LATENT_META}; run `train cache-latents`)")
    meta = json.loads(path.read_text())
    if meta.get("vae_digest") != vae_digest(vae):
        raise ConfigError(f"latent cache {latent_dir} was made with a different VAE ({meta.get('vae_ckpt')})")


# ---------------------------------------------------------------------------------------- world model


def select_targets(
    latents: torch.Tensor, actions: torch.Tensor, context: int, gen: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """latents or frames (B, m+H, ...), actions (B, H, 4) -> per sample a random step tau in 1..H:
    context (B, m, ...) = frames tau-1 .. tau+m-2, target (B, ...) = frame m-1+tau,
    action (B, 4) = action tau, tau (B,) float."""
    B, L = latents.shape[:2]
    H = L - context
    tau = torch.randint(1, H + 1, (B,), generator=gen)  # (B,)
    idx = (tau - 1)[:, None] + torch.arange(context)[None]  # (B, m)
    ar = torch.arange(B)
    ctx = latents[ar[:, None], idx]  # (B, m, C, h, w)
    target = latents[ar, context - 1 + tau]  # (B, C, h, w)
    return ctx, target, actions[ar, tau - 1], tau.float()


def encode_targets(
    vae: VAE, b: WindowBatch, context: int, gen: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Pick tau per sample on the frames, then VAE-encode only the m + 1 frames used (not all m + H):
    -> context latents (B, m, C, h, w), target latent (B, C, h, w), action (B, 4), tau (B,)."""
    if b.latents is not None:  # latent cache: nothing to encode
        return select_targets(b.latents, b.actions, context, gen)
    ctx_f, tgt_f, act, tau = select_targets(b.frames, b.actions, context, gen)
    B = ctx_f.shape[0]
    with torch.no_grad(), torch.autocast("cpu", enabled=False):
        z = vae.encode(torch.cat([ctx_f, tgt_f[:, None]], 1).flatten(0, 1).float())  # (B*(m+1), C, h, w)
    z = z.view(B, context + 1, *z.shape[1:])
    return z[:, :context], z[:, context], act, tau


def cdit_loss(
    model: CDiT, vae: VAE, stats: ActionStats, b: WindowBatch, gen: torch.Generator, context: int
) -> torch.Tensor:
    ctx, target, act, tau = encode_targets(vae, b, context, gen)
    tok, mode = action_tokens(act, stats.scales, model.config.turn_threshold)
    cond = Conditioning(tok, tau, mode, b.text)
    kvs = model.encode_context(ctx)
    return diffusion_loss(lambda z, t: model.forward_kv(z, t, cond, kvs), target, gen)


def wm_payload(
    kind: str, model_cfg: object, cfg: object, vae: VAE, stats: ActionStats, steps: int
) -> dict[str, Any]:
    return {
        "kind": kind,
        "model_config": config_json(model_cfg),
        "train_config": config_json(cfg),
        "vae_config": config_json(vae.config),
        "vae": vae.state_dict(),
        "action_stats": json.dumps(asdict(stats)),
        "sample_steps": steps,
    }


def train_world_model(cfg: WorldModelTrainConfig) -> list[float]:
    torch.manual_seed(cfg.seed)
    man = load_manifest(cfg.data)
    vae = load_vae(cfg.vae_ckpt).requires_grad_(False)
    if cfg.latents:
        check_latent_cache(cfg.latents, vae)
    latent_size = man.resolution // vae.config.factor
    mcfg = cdit_config(
        cfg.size,
        latent_size=latent_size,
        latent_channels=vae.config.latent_channels,
        context_frames=cfg.context,
        horizon=cfg.horizon,
        frame_stride=cfg.stride,
    )
    st = _new_state(CDiT(mcfg), cfg)
    stats = strided_action_stats(cfg.data, cfg.stride) if cfg.stride > 1 else man.action_stats
    if cfg.resume and Path(cfg.out).exists():
        ck = load_checkpoint(cfg.out, ("world_model",))
        _restore(st, ck, cfg.out)
        stats = action_stats_from_checkpoint(ck, cfg.out)  # keep the normalisation the run started with

    def loss_fn(b: WindowBatch, gen: torch.Generator) -> tuple[torch.Tensor, dict[str, float]]:
        return cdit_loss(st.model, vae, stats, b, gen, cfg.context), {}

    def save(s: LoopState) -> None:
        save_checkpoint(
            cfg.out, {**wm_payload("world_model", mcfg, cfg, vae, stats, 50), **_state_payload(s)}
        )

    return run_loop(cfg, st, loss_fn, cfg.context, cfg.horizon, cfg.steps, save, stride=cfg.stride)


# --------------------------------------------------------------------------------------- distillation


def distill_loss(
    student: CDiT,
    teacher: CDiT,
    vae: VAE,
    stats: ActionStats,
    b: WindowBatch,
    gen: torch.Generator,
    context: int,
    student_steps: int,
) -> torch.Tensor:
    ctx, target, act, tau = encode_targets(vae, b, context, gen)
    tok, mode = action_tokens(act, stats.scales, student.config.turn_threshold)
    cond = Conditioning(tok, tau, mode, b.text)
    kv_s = student.encode_context(ctx)
    with torch.no_grad():
        kv_t = teacher.encode_context(ctx)
    return progressive_distillation_loss(
        lambda zt, t: student.forward_kv(zt, t, cond, kv_s),
        lambda zt, t: teacher.forward_kv(zt, t, cond, kv_t),
        target,
        student_steps,
        gen,
    )


def train_distill(cfg: DistillTrainConfig) -> list[float]:
    """Runs the remaining stages of 64 -> 32 -> ... -> final_steps; `steps` optimizer steps per stage."""
    torch.manual_seed(cfg.seed)
    stages = distill_schedule(cfg.teacher_steps, cfg.final_steps)
    tck = load_checkpoint(cfg.teacher, ("world_model", "student"))
    if tck["kind"] == "student" and int(tck.get("sample_steps", 0)) != cfg.teacher_steps:
        # a further stage from a distilled student (e.g. 4 -> 2): its own step count is the teacher's
        raise ConfigError(
            f"--teacher {cfg.teacher} is a {tck.get('sample_steps')}-step student; "
            f"--teacher-steps must be {tck.get('sample_steps')}, got {cfg.teacher_steps}"
        )
    vae = vae_from_checkpoint(tck, cfg.teacher, embedded=True).requires_grad_(False)
    stats = action_stats_from_checkpoint(tck, cfg.teacher)
    teacher = cdit_from_checkpoint(tck, cfg.teacher, ema=True).requires_grad_(False)
    if cfg.latents:
        check_latent_cache(cfg.latents, vae)
    mcfg = teacher.config
    stage, st = 0, None
    if cfg.resume and Path(cfg.out).exists():
        ck = load_checkpoint(cfg.out, ("student",))
        stage = int(ck["stage"])
        load_state(teacher, ck["teacher"], cfg.out, "teacher")
        if int(ck["step"]) > 0:  # mid-stage; step 0 = a stage boundary, the next stage starts fresh
            st = _new_state(CDiT(mcfg), cfg)
            _restore(st, ck, cfg.out)
    losses: list[float] = []
    while stage < len(stages):
        n = stages[stage]
        if st is None:  # new stage: student starts as the teacher; fresh optimizer (Salimans & Ho)
            st = _new_state(copy.deepcopy(teacher).requires_grad_(True), cfg)
            st.gen.manual_seed(cfg.seed + 1000 * stage)
        cur = st

        def loss_fn(b: WindowBatch, gen: torch.Generator, n: int = n, cur: LoopState = cur):
            return distill_loss(cur.model, teacher, vae, stats, b, gen, cfg.context, n), {}

        def save(s: LoopState, n: int = n, stage: int = stage) -> None:
            done = s.step >= cfg.steps
            payload = {**wm_payload("student", mcfg, cfg, vae, stats, n), **_state_payload(s)}
            payload.update({"stage": stage + 1 if done else stage, "teacher": teacher.state_dict()})
            if done:  # stage finished: the next stage starts from a fresh state
                payload.update({"step": 0, "stream_epoch": 0, "stream_index": 0})
                payload["teacher"] = s.ema.state_dict()
                payload["model"] = s.ema.state_dict()
            save_checkpoint(cfg.out, payload)

        losses += run_loop(
            cfg,
            cur,
            loss_fn,
            cfg.context,
            cfg.horizon,
            cfg.steps,
            save,
            {"student_steps": n},
            append_log=stage > 0,
            stride=mcfg.frame_stride,
        )
        if cur.step < cfg.steps:  # stopped early (stop_at / time_limit): resume continues this stage
            return losses
        teacher.load_state_dict(cur.ema.state_dict())
        stage, st = stage + 1, None
    return losses


def export_checkpoint(src: str | Path, dst: str | Path, half: bool = True) -> int:
    """Slim copy for shipping: EMA weights only (fp16 when `half`), configs, VAE, stats; returns bytes."""
    ck = load_checkpoint(src)
    keep = {
        k: v
        for k, v in ck.items()
        if k in ("kind", "model_config", "train_config", "vae_config", "action_stats", "sample_steps", "step")
    }

    def cast(sd: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {k: (v.half() if half and v.is_floating_point() else v) for k, v in sd.items()}

    keep["model"] = cast(ck.get("ema", ck["model"]))
    if "vae" in ck:
        keep["vae"] = cast(ck["vae"])
    save_checkpoint(dst, keep)
    return Path(dst).stat().st_size
