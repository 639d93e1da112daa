"""CLI of the imagination room: data collection, training, export and evaluation of the world model.

    robot-nav collect --split train --out data/wm/train --frames 200000
    robot-nav train vae --data data/wm/train --steps 20000 --out checkpoints/vae.pt
    robot-nav train world-model --data data/wm/train --vae checkpoints/vae.pt --size tiny --steps 100000 \
        --out checkpoints/wm.pt [--resume]
    robot-nav train distill --data data/wm/train --teacher checkpoints/wm.pt --steps 4000 \
        --out checkpoints/st.pt
    robot-nav train export --ckpt checkpoints/st.pt --out weights/wm_student.pt
    robot-nav eval-wm --split val_unseen --ckpt weights/wm_student.pt --teacher checkpoints/wm.pt \
        --json eval.json
"""

from __future__ import annotations

import argparse
import json
import time

from robot_nav.cli import train_subparsers
from robot_nav.paths import repo_root

# sizes of robot_nav.imagination.cdit.CDiT_models (not imported here: torch would cost every robot-nav
# command seconds of start-up; tests/imagination/test_wm_cli.py checks the two agree)
CDIT_SIZES: tuple[str, ...] = ("base", "small", "tiny")


def default_data_dir(split: str) -> str:
    return str(repo_root() / "data" / "wm" / split)


def _optim_args(p: argparse.ArgumentParser, steps_help: str = "total optimizer steps") -> None:
    p.add_argument("--data", required=True, help="data directory written by `robot-nav collect`")
    p.add_argument("--out", required=True, help="checkpoint file (loss log: <out>.jsonl)")
    p.add_argument("--steps", type=int, default=1000, help=steps_help)
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--warmup", type=int, default=100, help="[steps] linear LR warmup")
    p.add_argument("--ema-decay", type=float, default=0.999)
    p.add_argument("--grad-clip", type=float, default=1.0)
    p.add_argument("--checkpoint-every", type=int, default=500, help="[steps]")
    p.add_argument("--log-every", type=int, default=10, help="[steps]")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--bf16", action="store_true", help="bf16 autocast (see docs/world_model.md)")
    p.add_argument("--resume", action="store_true", help="continue from --out if it exists")
    p.add_argument("--threads", type=int, default=0, help="torch threads (0 = default)")
    p.add_argument(
        "--stop-at", type=int, default=0, help="stop this run at this step (schedule spans --steps)"
    )
    p.add_argument("--time-limit", type=float, default=0.0, help="[s] checkpoint and stop after this long")


def _optim_kwargs(a: argparse.Namespace) -> dict:
    return dict(
        data=a.data, out=a.out, steps=a.steps, batch_size=a.batch_size, lr=a.lr, warmup=a.warmup,
        ema_decay=a.ema_decay, grad_clip=a.grad_clip, checkpoint_every=a.checkpoint_every,
        log_every=a.log_every, seed=a.seed, bf16=a.bf16, resume=a.resume, threads=a.threads,
        stop_at=a.stop_at, time_limit=a.time_limit,
    )  # fmt: skip


def _summary(losses: list[float], out: str) -> int:
    tail = losses[-10:]
    msg = {"out": out, "steps_run": len(losses), "last_loss": (sum(tail) / len(tail)) if tail else None}
    print(json.dumps(msg))
    return 0


def _cmd_train_vae(a: argparse.Namespace) -> int:
    from robot_nav.imagination.train import VAETrainConfig, train_vae
    from robot_nav.imagination.vae import VAEConfig

    cfg = VAETrainConfig(
        **_optim_kwargs(a), vae=VAEConfig(base_channels=a.base_channels, kl_weight=a.kl_weight)
    )
    return _summary(train_vae(cfg), a.out)


def _cmd_train_wm(a: argparse.Namespace) -> int:
    from robot_nav.imagination.train import WorldModelTrainConfig, train_world_model

    cfg = WorldModelTrainConfig(
        **_optim_kwargs(a), vae_ckpt=a.vae, size=a.size, latents=a.latents, stride=a.stride
    )
    return _summary(train_world_model(cfg), a.out)


def _cmd_train_distill(a: argparse.Namespace) -> int:
    from robot_nav.imagination.train import DistillTrainConfig, train_distill

    cfg = DistillTrainConfig(
        **_optim_kwargs(a),
        teacher=a.teacher,
        teacher_steps=a.teacher_steps,
        final_steps=a.final_steps,
        latents=a.latents,
    )
    return _summary(train_distill(cfg), a.out)


def _cmd_cache(a: argparse.Namespace) -> int:
    from robot_nav.imagination.train import cache_latents

    n = cache_latents(a.data, a.vae, a.out)
    print(json.dumps({"out": a.out, "frames": n}))
    return 0


def _cmd_export(a: argparse.Namespace) -> int:
    from robot_nav.imagination.train import export_checkpoint

    size = export_checkpoint(a.ckpt, a.out, half=not a.fp32)
    print(json.dumps({"out": a.out, "bytes": size}))
    return 0


def _cmd_collect(a: argparse.Namespace) -> int:
    from robot_nav.imagination.collect import CollectConfig, run_collect

    cfg = CollectConfig(
        split=a.split, out=a.out or default_data_dir(a.split), frames=a.frames, resolution=a.resolution,
        seed=a.seed, frames_per_shard=a.frames_per_shard,
        chunks=a.chunks, backend=a.backend, ray_address=a.ray_address, workers=a.workers,
        traj_frames=tuple(a.traj_frames),
    )  # fmt: skip
    t0 = time.perf_counter()
    man = run_collect(cfg)
    info = {
        "out": cfg.out,
        "frames": man.frames,
        "trajectories": man.trajectories,
        "bytes": man.bytes,
        "seconds": round(time.perf_counter() - t0, 2),
        "writer_seconds": round(man.write_seconds, 2),
    }
    print(json.dumps(info))
    return 0


def _cmd_eval(a: argparse.Namespace) -> int:
    from robot_nav.imagination.evaluate import EvalConfig, run_eval_wm
    from robot_nav.paths import default_wm_weights

    cfg = EvalConfig(
        data=a.data or default_data_dir(a.split), ckpt=a.ckpt or str(default_wm_weights()),
        teacher=a.teacher or "", split=a.split,
        windows=a.windows, samples=a.samples, json_out=a.json or "", seed=a.seed,
        teacher_steps=a.teacher_steps, ckpt_steps=a.ckpt_steps, rrd=a.rrd or "", rrd_windows=a.rrd_windows,
        attention=a.attention,
    )  # fmt: skip
    res = run_eval_wm(cfg)
    if not a.json:
        from robot_nav.outputs import dumps_strict

        print(dumps_strict(res, indent=1))
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    tsub = train_subparsers(subparsers)

    p = tsub.add_parser("vae", help="train the RGB-D VAE")
    _optim_args(p)
    p.add_argument("--base-channels", type=int, default=32)
    p.add_argument("--kl-weight", type=float, default=1e-4)
    p.set_defaults(func=_cmd_train_vae)

    p = tsub.add_parser("world-model", help="train the CDiT teacher (v-prediction diffusion)")
    _optim_args(p)
    p.add_argument("--vae", required=True, help="VAE checkpoint (from `train vae`)")
    p.add_argument("--size", choices=CDIT_SIZES, default="tiny")
    p.add_argument("--latents", default="", help="latent cache from `train cache-latents` (much faster)")
    p.add_argument(
        "--stride",
        type=int,
        default=1,
        help="[stored frames] per model step (one step composes this many actions)",
    )
    p.set_defaults(func=_cmd_train_wm)

    p = tsub.add_parser("distill", help="progressive distillation of a teacher into a <= 4-step student")
    _optim_args(p, "optimizer steps per distillation stage")
    p.add_argument(
        "--teacher",
        required=True,
        help="world-model checkpoint, or a student to distil further (--teacher-steps = its steps)",
    )
    p.add_argument("--teacher-steps", type=int, default=64)
    p.add_argument("--final-steps", type=int, default=4)
    p.add_argument("--latents", default="", help="latent cache made with the teacher's VAE")
    p.set_defaults(func=_cmd_train_distill)

    p = tsub.add_parser("cache-latents", help="encode a data directory once with a VAE (speeds up training)")
    p.add_argument("--data", required=True)
    p.add_argument("--vae", required=True, help="VAE checkpoint (or a world-model / student: its VAE)")
    p.add_argument("--out", required=True, help="latent cache directory")
    p.set_defaults(func=_cmd_cache, output_kinds={"out": "dir"})

    p = tsub.add_parser("export", help="slim a checkpoint for shipping (EMA weights, fp16)")
    p.add_argument("--ckpt", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--fp32", action="store_true", help="keep fp32 weights")
    p.set_defaults(func=_cmd_export, output_kinds={"out": "file"})

    p = subparsers.add_parser(
        "collect", help="drive the simulated robot and record world-model training data"
    )
    p.add_argument("--split", default="train", help="scene split (train, val_seen, val_unseen, test)")
    p.add_argument("--out", default="", help="output data directory (default data/wm/<split>)")
    p.add_argument("--frames", type=int, default=10000)
    p.add_argument("--resolution", type=int, default=64, help="[px] square frame size stored")
    p.add_argument("--frames-per-shard", type=int, default=2048)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--chunks", type=int, default=1, help="disjoint scene chunks (default 1: one process)")
    p.add_argument(
        "--backend", choices=("local", "ray"), default="local", help="run the chunks here or as Ray tasks"
    )
    p.add_argument("--ray-address", default=None, help="Ray cluster to join (default: a local Ray instance)")
    p.add_argument(
        "--workers", type=int, default=1, help="local backend: chunks collected at once, one process each"
    )
    p.add_argument(
        "--traj-frames", type=int, nargs=2, default=(40, 160), metavar=("MIN", "MAX"),
        help="[frames] trajectory length range (a model of --stride s needs windows of 7 s + 1 frames)",
    )  # fmt: skip
    p.set_defaults(func=_cmd_collect, output_kinds={"out": "dir"})

    p = subparsers.add_parser("eval-wm", help="evaluate the world model against simulator ground truth")
    p.add_argument("--split", default="val_unseen", help="split label in the JSON (default val_unseen)")
    p.add_argument("--data", default="", help="data directory (default data/wm/<split>)")
    p.add_argument("--ckpt", default=None, help="world-model checkpoint (default: the agent's)")
    p.add_argument("--teacher", default="", help="also evaluate this teacher checkpoint (default: none)")
    p.add_argument("--teacher-steps", type=int, default=50, help="DDIM steps of --teacher (default 50)")
    p.add_argument(
        "--ckpt-steps",
        type=int,
        default=None,
        help="DDIM steps of --ckpt (default: the checkpoint's; the same --seed gives every run the same "
        "windows and noise, so runs that differ only here are paired)",
    )
    p.add_argument("--windows", type=int, default=64, help="windows drawn from --data (default 64)")
    p.add_argument(
        "--samples", type=int, default=2, help="noise samples per rollout, for sigma_A (default 2)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the window draw and the noise (default 0)")
    p.add_argument("--json", default="", help="write the results JSON here")
    p.add_argument("--rrd", default="", help="Rerun recording: imagined vs true future frames per window")
    p.add_argument("--rrd-windows", type=int, default=8, help="windows written to --rrd")
    p.add_argument(
        "--attention",
        default="sdpa",
        help="CDiT attention kernel: sdpa (default: the trained model's) or bmm (faster, not bit-identical)",
    )
    p.set_defaults(func=_cmd_eval)
