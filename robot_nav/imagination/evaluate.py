"""World-model evaluation against ground truth: metrics, baselines and `robot-nav eval-wm`.

    robot-nav eval-wm --data data/val_unseen --ckpt weights/wm_student_2step.pt --teacher wm.pt \
        --json wm_eval.json

For each window of held-out data (m context frames, H true future frames rendered by the simulator at the
true future poses, and the H executed actions), per rollout step tau = 1..H:
  RGB PSNR and SSIM, depth AbsRel and delta < 1.25 for the model (student; teacher if given) and two
  baselines: copy-last-frame, and forward-warp reprojection of the last RGB-D frame into the future camera.
Action discrimination: the fraction of windows where the prediction for the true actions is closer (RGB-D
MSE over all steps) to the true future than the prediction for a different candidate, for two kinds of
alternative: `other_window` (the executed actions of another window: a real, feasible motion) and `mirrored`
(the same window's actions turning the other way, dtheta and dy negated: the planner's situation of two arcs
from one start; only windows that turn by more than 0.1 rad in total). sigma-error correlation: Pearson and
Spearman between sigma_A (spread across samples) and the actual error of the mean prediction.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import cv2
import numpy as np
import torch
from scipy import ndimage
from scipy import stats as sstats

from robot_nav.errors import ConfigError
from robot_nav.imagination.data import CameraInfo, WindowDataset, collate_windows, load_manifest
from robot_nav.outputs import dumps_strict, write_text_atomic
from robot_nav.paths import default_wm_weights

# ------------------------------------------------------------------------------------------- metrics


def psnr(pred: np.ndarray, target: np.ndarray, data_range: float = 1.0) -> float:
    """Peak signal-to-noise ratio [dB] of two images of equal shape, values in [0, data_range]."""
    mse = float(np.mean((np.asarray(pred, np.float64) - np.asarray(target, np.float64)) ** 2))
    if mse == 0.0:
        return math.inf
    return 10.0 * math.log10(data_range**2 / mse)


def ssim(pred: np.ndarray, target: np.ndarray, data_range: float = 1.0) -> float:
    """Structural similarity (Wang et al. 2004: 11x11 Gaussian window, sigma 1.5, K1 0.01, K2 0.03) of two
    (H, W) or (H, W, C) images; mean over pixels and channels."""
    x = np.asarray(pred, np.float64)
    y = np.asarray(target, np.float64)
    if x.shape != y.shape:
        raise ConfigError(f"ssim: shapes differ {x.shape} vs {y.shape}")
    c1, c2 = (0.01 * data_range) ** 2, (0.03 * data_range) ** 2

    def blur(a: np.ndarray) -> np.ndarray:
        return cv2.GaussianBlur(a, (11, 11), 1.5, borderType=cv2.BORDER_REFLECT)

    mx, my = blur(x), blur(y)
    sxx = blur(x * x) - mx * mx
    syy = blur(y * y) - my * my
    sxy = blur(x * y) - mx * my
    s = ((2 * mx * my + c1) * (2 * sxy + c2)) / ((mx * mx + my * my + c1) * (sxx + syy + c2))
    return float(s.mean())


def depth_abs_rel(pred: np.ndarray, gt: np.ndarray, min_depth: float = 1e-3) -> float:
    """mean |pred - gt| / gt over pixels with a valid ground truth (gt > min_depth)."""
    valid = gt > min_depth
    if not valid.any():
        return math.nan
    return float(np.mean(np.abs(pred[valid] - gt[valid]) / gt[valid]))


def depth_delta(pred: np.ndarray, gt: np.ndarray, threshold: float = 1.25, min_depth: float = 1e-3) -> float:
    """Fraction of valid pixels with max(pred / gt, gt / pred) < threshold (pred <= 0 counts as wrong)."""
    valid = gt > min_depth
    if not valid.any():
        return math.nan
    p = np.maximum(pred[valid], 1e-6)
    ratio = np.maximum(p / gt[valid], gt[valid] / p)
    return float(np.mean(ratio < threshold))


# ------------------------------------------------------------------------------------------ baselines


def pose_to_matrix(pose: np.ndarray, z: float = 0.0) -> np.ndarray:
    """(x, y, yaw) -> 4x4 SE(3) of base_link in the map frame (z up)."""
    x, y, yaw = (float(v) for v in pose)
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = [x, y, z]
    return T


def forward_warp(
    rgb: np.ndarray,
    depth: np.ndarray,
    camera: CameraInfo,
    pose_src: np.ndarray,
    pose_tgt: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reproject an RGB-D frame seen at base pose `pose_src` into the camera at `pose_tgt` (both (x, y, yaw)
    in the map frame) by forward splatting with a z-buffer (nearest pixel, closest point wins).

    rgb (H, W, 3) any dtype, depth (H, W) [m] (0 = invalid) -> warped rgb, warped depth (0 = hole), valid.
    """
    H, W = depth.shape
    K = camera.matrix()
    b_T_c = camera.base_T_cam()
    c_T_b = np.linalg.inv(b_T_c)
    # target camera <- source camera: c_T_b @ inv(w_T_bt) @ w_T_bs @ b_T_c
    T = c_T_b @ np.linalg.inv(pose_to_matrix(pose_tgt)) @ pose_to_matrix(pose_src) @ b_T_c
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    d = depth.astype(np.float64)
    ok = d > 0
    X = np.stack([(u - K[0, 2]) / K[0, 0] * d, (v - K[1, 2]) / K[1, 1] * d, d], -1)[ok]  # (P, 3)
    Xt = X @ T[:3, :3].T + T[:3, 3]  # (P, 3) in the target optical frame
    z = Xt[:, 2]
    front = z > 1e-3
    ut = np.round(K[0, 0] * Xt[front, 0] / z[front] + K[0, 2]).astype(np.int64)
    vt = np.round(K[1, 1] * Xt[front, 1] / z[front] + K[1, 2]).astype(np.int64)
    zt = z[front]
    cols = rgb[ok][front]
    inside = (ut >= 0) & (ut < W) & (vt >= 0) & (vt < H)
    ut, vt, zt, cols = ut[inside], vt[inside], zt[inside], cols[inside]
    order = np.argsort(-zt)  # far first, so nearer points overwrite them
    out_rgb = np.zeros_like(rgb)
    out_d = np.zeros((H, W), np.float64)
    out_rgb[vt[order], ut[order]] = cols[order]
    out_d[vt[order], ut[order]] = zt[order]
    return out_rgb, out_d.astype(depth.dtype), out_d > 0


def reprojection_baseline(
    rgb: np.ndarray, depth: np.ndarray, camera: CameraInfo, pose_src: np.ndarray, pose_tgt: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Forward warp, then every hole (disocclusion, magnification gap, out-of-view) takes the value of the
    nearest warped pixel (exact Euclidean nearest neighbour, scipy.ndimage), so each pixel has a prediction.
    rgb (H, W, 3), depth (H, W) [m]."""
    w_rgb, w_d, valid = forward_warp(rgb, depth, camera, pose_src, pose_tgt)
    if valid.all():
        return w_rgb, w_d
    if not valid.any():
        return rgb, depth
    _, (iy, ix) = ndimage.distance_transform_edt(~valid, return_indices=True)
    return w_rgb[iy, ix], w_d[iy, ix]


def copy_last_baseline(rgb: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return rgb, depth


# -------------------------------------------------------------------------------------- aggregation


def action_discrimination(err_true: np.ndarray, err_other: np.ndarray) -> float:
    """Fraction of cases where the prediction for the true action has the smaller error (ties count half)."""
    a, b = np.asarray(err_true), np.asarray(err_other)
    return float(np.mean((a < b) + 0.5 * (a == b)))


def sigma_error_correlation(sigma: np.ndarray, err: np.ndarray) -> tuple[float, float]:
    """(Pearson r, Spearman rho) between rollout uncertainty and actual error (nan if undefined)."""
    s, e = np.asarray(sigma, np.float64), np.asarray(err, np.float64)
    if len(s) < 3 or np.std(s) == 0 or np.std(e) == 0:
        return math.nan, math.nan
    return float(sstats.pearsonr(s, e)[0]), float(sstats.spearmanr(s, e)[0])


@dataclass(frozen=True)
class FrameMetrics:
    psnr: float  # [dB]
    ssim: float
    abs_rel: float
    delta_125: float


def frame_metrics(rgb_p: np.ndarray, d_p: np.ndarray, rgb_t: np.ndarray, d_t: np.ndarray) -> FrameMetrics:
    """rgb (H, W, 3) in [0, 1], depth (H, W) [m]."""
    return FrameMetrics(
        psnr(rgb_p, rgb_t), ssim(rgb_p, rgb_t), depth_abs_rel(d_p, d_t), depth_delta(d_p, d_t)
    )


def _mean_metrics(ms: list[FrameMetrics]) -> dict[str, float]:
    out = {}
    for k in FrameMetrics.__dataclass_fields__:
        v = np.array([getattr(m, k) for m in ms], np.float64)
        v = v[np.isfinite(v)] if k != "psnr" else np.minimum(v, 100.0)  # identical frames: cap PSNR
        out[k] = float(v.mean()) if len(v) else math.nan
    return out


# ----------------------------------------------------------------------------------------- eval-wm


@dataclass(frozen=True)
class EvalConfig:
    data: str = "data/val_unseen"  # data directory of held-out scenes
    # world-model checkpoint; default: the agent's (paths.default_wm_weights)
    ckpt: str = field(default_factory=lambda: str(default_wm_weights()))
    teacher: str = ""  # optional teacher checkpoint, evaluated with teacher_steps DDIM steps
    teacher_steps: int = 50
    ckpt_steps: int | None = None  # DDIM steps of `ckpt`; None = the checkpoint's own (the agent's: 2)
    split: str = "val_unseen"  # label written into the JSON
    windows: int = 64  # number of evaluation windows
    samples: int = 2  # S noise samples per rollout (sigma_A)
    json_out: str = ""  # where to write the JSON ("" = print only)
    seed: int = 0
    bf16: bool | None = None  # inference dtype: bf16 / fp32; None = bf16 only where the CPU has bf16 hardware
    rrd: str = ""  # Rerun recording of imagined vs true frames ("" = none)
    rrd_windows: int = 8  # [windows] written to the recording
    attention: str = "sdpa"  # CDiT attention kernel (cdit.ATTENTION_KERNELS) of every evaluated model

    def __post_init__(self) -> None:
        from robot_nav.imagination.cdit import check_attention

        check_attention(self.attention)
        if self.windows < 2 or self.samples < 1 or self.teacher_steps < 1:
            raise ConfigError(f"windows >= 2, samples >= 1, teacher_steps >= 1 required, got {self}")
        if self.ckpt_steps is not None and self.ckpt_steps < 1:
            raise ConfigError(f"ckpt_steps must be None or >= 1, got {self.ckpt_steps}")


def _predict(wm, frames: torch.Tensor, actions: torch.Tensor, text: torch.Tensor, S: int, steps: int, gen):
    """frames (B, m, 4, R, R), actions (B, H, 4) -> mean rgb (B, H, R, R, 3), depth (B, H, R, R), sigma."""
    B, H = actions.shape[:2]
    m = wm.m
    ctx = wm.encode_frames(frames[:, :m])  # (B, m, C, h, w)
    ctx_b = ctx.repeat_interleave(S, 0)
    lat = wm.rollout_latents(ctx_b, actions.repeat_interleave(S, 0), text.repeat_interleave(S, 0), steps, gen)
    lat = lat.view(B, S, H, *lat.shape[2:])
    sigma = lat.std(1).mean(dim=(1, 2, 3, 4)) if S > 1 else torch.zeros(B)
    rgb, depth = wm.decode_latents(lat.flatten(0, 2))
    rgb = rgb.view(B, S, H, *rgb.shape[1:]).mean(1).permute(0, 1, 3, 4, 2)  # (B, H, R, R, 3)
    depth = depth.view(B, S, H, *depth.shape[1:]).mean(1)
    return rgb.numpy(), depth.numpy(), sigma.numpy()


def _log_rrd(cfg: EvalConfig, b, m: int, rgb_p, d_p, rgb_t, d_t) -> None:
    """Imagined (student) vs true future frames, one time step per (window, tau)."""
    from robot_nav.viz.recorder import import_rerun

    rr = import_rerun()
    rec = rr.RecordingStream("robot_nav_eval_wm")
    rec.save(cfg.rrd)
    ctx = ((b.frames[:, :m, :3] + 1) * 0.5).permute(0, 1, 3, 4, 2).numpy()
    for i in range(min(cfg.rrd_windows, rgb_p.shape[0])):
        for k in range(rgb_p.shape[1]):
            rec.set_time("window", sequence=i)
            rec.set_time("tau", sequence=k + 1)
            rec.log("context/last_rgb", rr.Image((ctx[i, -1] * 255).astype(np.uint8)))
            rec.log("future/true/rgb", rr.Image((rgb_t[i, k] * 255).astype(np.uint8)))
            rec.log("future/imagined/rgb", rr.Image((np.clip(rgb_p[i, k], 0, 1) * 255).astype(np.uint8)))
            rec.log("future/true/depth", rr.DepthImage(d_t[i, k].astype(np.float32), meter=1.0))
            rec.log("future/imagined/depth", rr.DepthImage(d_p[i, k].astype(np.float32), meter=1.0))
            rec.log("actions", rr.TextDocument(str(np.round(b.actions[i].numpy(), 3).tolist())))
    rec.flush()


def run_eval_wm(cfg: EvalConfig) -> dict:
    from robot_nav.imagination.checkpoint import load_world_model
    from robot_nav.imagination.rollout import inference_dtype

    man = load_manifest(cfg.data)
    dtype = inference_dtype(cfg.bf16)
    student = load_world_model(cfg.ckpt, sample_steps=cfg.ckpt_steps, dtype=dtype, attention=cfg.attention)
    m, H = student.m, student.cdit.config.horizon
    ds = WindowDataset(cfg.data, m, H, seed=cfg.seed, epochs=1, stride=student.cdit.config.frame_stride)
    wins = [w for _, w in zip(range(cfg.windows), ds, strict=False)]
    if len(wins) < 2:
        raise ConfigError(f"{cfg.data} has fewer than 2 windows of {m + H} frames")
    b = collate_windows(wins)
    B = len(wins)
    gen = torch.Generator().manual_seed(cfg.seed)
    # the "other" candidate: actions of another window (rolled by one), so it is a real, feasible motion
    other = torch.roll(b.actions, 1, 0)
    models = {"student": (student, student.sample_steps)}
    if cfg.teacher:
        models["teacher"] = (
            load_world_model(cfg.teacher, dtype=dtype, attention=cfg.attention),
            cfg.teacher_steps,
        )
    rgb_t = ((b.frames[:, m:, :3] + 1) * 0.5).permute(0, 1, 3, 4, 2).numpy()  # (B, H, R, R, 3)
    d_t = b.depth[:, m:].numpy()
    rgb_last = ((b.frames[:, m - 1, :3] + 1) * 0.5).permute(0, 2, 3, 1).numpy()
    d_last = b.depth[:, m - 1].numpy()
    poses = b.poses.numpy()
    result: dict = {
        "split": cfg.split,
        "windows": B,
        "tau": list(range(1, H + 1)),
        "model": {},
        "baselines": {},
    }
    latency = {}
    errs_true = {}
    for name, (wm, steps) in models.items():
        t0 = time.perf_counter()
        rgb_p, d_p, sigma = _predict(wm, b.frames, b.actions, b.text, cfg.samples, steps, gen)
        latency[name] = {
            "seconds_per_window": (time.perf_counter() - t0) / B,
            "steps": steps,
            "samples": cfg.samples,
        }
        rgb_o, d_o, _ = _predict(wm, b.frames, other, b.text, 1, steps, gen)
        per_tau = [
            [frame_metrics(rgb_p[i, k], d_p[i, k], rgb_t[i, k], d_t[i, k]) for i in range(B)]
            for k in range(H)
        ]
        result["model"][name] = [_mean_metrics(ms) for ms in per_tau]
        dn = man.camera.far

        def err(rgb: np.ndarray, d: np.ndarray, dn: float = dn) -> np.ndarray:
            return ((rgb - rgb_t) ** 2).mean(axis=(1, 2, 3, 4)) + (((d - d_t) / dn) ** 2).mean(axis=(1, 2, 3))

        def err_sub(rgb: np.ndarray, d: np.ndarray, sel: np.ndarray, dn: float) -> np.ndarray:
            return ((rgb - rgb_t[sel]) ** 2).mean(axis=(1, 2, 3, 4)) + (((d - d_t[sel]) / dn) ** 2).mean(
                axis=(1, 2, 3)
            )

        e_true, e_other = err(rgb_p, d_p), err(rgb_o, d_o)
        errs_true[name] = e_true
        moved = ((b.actions - other).abs().sum(dim=(1, 2)) > 1e-6).numpy()
        mirrored = b.actions.clone()
        mirrored[..., 1:3] *= -1.0  # dy, dtheta -> the mirror-image arc from the same start
        turns = (b.actions[..., 2].sum(1).abs() > 0.1).numpy()
        disc = {"other_window": action_discrimination(e_true[moved], e_other[moved])}
        if turns.sum() >= 2:
            rgb_m, d_m, _ = _predict(wm, b.frames[turns], mirrored[turns], b.text[turns], 1, steps, gen)
            disc["mirrored"] = action_discrimination(e_true[turns], err_sub(rgb_m, d_m, turns, dn))
            disc["mirrored_windows"] = int(turns.sum())
        result.setdefault("action_discrimination", {})[name] = disc
        if cfg.rrd and name == "student":
            _log_rrd(cfg, b, m, rgb_p, d_p, rgb_t, d_t)
        r, rho = sigma_error_correlation(sigma, e_true)
        result.setdefault("sigma_error_correlation", {})[name] = {"pearson": r, "spearman": rho}
    # the VAE's own reconstruction of the true future frames: the ceiling of any latent model
    with torch.no_grad():
        fut = b.frames[:, m:]  # (B, H, 4, R, R)
        rec_rgb, rec_d = student.decode_latents(student.encode_frames(fut).flatten(0, 1))
    rec_rgb = rec_rgb.view(B, H, *rec_rgb.shape[1:]).permute(0, 1, 3, 4, 2).numpy()
    rec_d = rec_d.view(B, H, *rec_d.shape[1:]).numpy()
    result["vae_reconstruction"] = [
        _mean_metrics([frame_metrics(rec_rgb[i, k], rec_d[i, k], rgb_t[i, k], d_t[i, k]) for i in range(B)])
        for k in range(H)
    ]
    base: dict[str, list] = {"copy_last": [], "reprojection": []}
    for k in range(H):
        cl, rp = [], []
        for i in range(B):
            cl.append(frame_metrics(rgb_last[i], d_last[i], rgb_t[i, k], d_t[i, k]))
            wr, wd = reprojection_baseline(
                rgb_last[i], d_last[i], man.camera, poses[i, m - 1], poses[i, m + k]
            )
            rp.append(frame_metrics(wr, wd, rgb_t[i, k], d_t[i, k]))
        base["copy_last"].append(_mean_metrics(cl))
        base["reprojection"].append(_mean_metrics(rp))
    result["baselines"] = base
    result["latency"] = latency
    result["config"] = asdict(cfg)
    if cfg.json_out:
        write_text_atomic(cfg.json_out, dumps_strict(result, indent=1))
    return result
