"""Fit the I2V head (4 cue weights, bias, temperature) on TRAINING scenes against a simulator target.

    robot-nav train i2v --out weights/i2v_head.safetensors --scenes 24 --views 8 --time-limit 480

Target: geodesic progress toward the episode goal. For a view taken at a pose p on a training episode's
reference path (heading towards the path ahead, with noise), every pixel is back-projected with the true
depth to the map cell it shows; its target is

    y = clip(0.5 + (d_geo(p) - d_geo(cell)) / (2 * progress_scale), 0, 1)

(1 = reaching the cell brings the robot `progress_scale` metres closer to the goal, 0.5 = no progress,
0 = away from it). A non-navigable cell (wall, furniture, the goal object itself) takes the geodesic of
the free cells within `approach_radius` (a min filter), i.e. the progress of driving up to it; cells with
no free cell that close get 0. The head is fitted
per pixel with a binary cross-entropy (soft targets), full batch, Adam: Pi(u, v) is what splatting
averages into each cell, so the per-pixel fit is the cell-level fit without the averaging.

Inputs: the TRUE frames rendered by the simulator at those poses (`inputs="true_frames"` in the weights'
metadata). The world-model weights did not exist when this was written; with true frames the per-pixel
spread is 0, so the uncertainty weight is not identifiable and stays at its initial share (its gradient
is masked). Scenes are split (by scene) into a fitting part and a held-out part of the training split;
the held-out loss/correlation are in the summary. val/test scenes are never read.
"""

from __future__ import annotations

import functools
import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch

from robot_nav.errors import ConfigError, RobotNavError
from robot_nav.robot.types import Pose2D
from robot_nav.value.head import CueConfig, HeadInit, HeadMeta, I2VHead, dense_cues, save_head
from robot_nav.value.projection import points_in_base, scale_intrinsics


@dataclass(frozen=True)
class I2VFitConfig:
    out: str = "weights/i2v_head.safetensors"  # output safetensors file
    split: str = "train"  # episode split the views come from (must be a training split)
    scenes: int = 24  # [scenes] distinct training scenes (evenly spread over the split's scene list)
    views: int = 8  # [views] per scene (each on one of its episodes' reference paths)
    resolution: int = 64  # R [px] frames are resized to the world model's resolution
    progress_scale: float = 3.0  # [m] geodesic progress that maps to target 1 (and -scale to 0)
    approach_radius: float = 0.6  # [m] a non-navigable cell takes the geodesic of free cells this close
    inputs: str = "auto"  # "auto" (imagined if the world model exists), "imagined" or "true_frames"
    wm_weights: str | None = None  # world model of imagined inputs; None = paths.default_wm_weights()
    samples: int = 2  # S [rollouts] per imagined sequence (per-pixel spreads)
    step_length: float = 0.045  # [m] path length per agent decision (~ v_max * kappa * dt of the robot)
    kappa: float = 2.0  # [control periods] per agent decision (the planner's kappa)
    heading_noise: float = 0.5  # [rad] std of the view heading around the path direction
    holdout: float = 0.25  # [-] fraction of the scenes held out for the summary
    steps: int = 400  # [-] Adam steps (full batch)
    lr: float = 0.05  # [-] Adam learning rate
    time_limit: float = 480.0  # [s] rendering + fitting stop here (whatever is done is used)
    seed: int = 0
    init: HeadInit = field(default_factory=HeadInit)
    cues: CueConfig = field(default_factory=CueConfig)

    def __post_init__(self) -> None:
        if self.split.startswith(("val", "test")):
            raise ConfigError(f"I2VFitConfig.split must be a training split, got {self.split!r}")
        for name in ("scenes", "views", "resolution", "steps", "samples"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ConfigError(f"I2VFitConfig.{name} must be an int >= 1, got {value!r}")
        if self.inputs not in ("auto", "imagined", "true_frames"):
            raise ConfigError(f"I2VFitConfig.inputs must be auto/imagined/true_frames, got {self.inputs!r}")
        for name in ("progress_scale", "lr", "time_limit", "approach_radius", "step_length", "kappa"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"I2VFitConfig.{name} must be finite and > 0, got {value!r}")
        if not (0.0 <= self.holdout < 1.0):
            raise ConfigError(f"I2VFitConfig.holdout must be in [0, 1), got {self.holdout!r}")
        if not (math.isfinite(self.heading_noise) and self.heading_noise >= 0):
            raise ConfigError(f"I2VFitConfig.heading_noise must be >= 0, got {self.heading_noise!r}")


@dataclass(frozen=True)
class ViewSample:
    """One rendered view: its cues, the per-pixel target and mask."""

    scene: str
    cues: np.ndarray  # (4, R, R) float32
    target: np.ndarray  # (R, R) float32 in [0, 1]
    valid: np.ndarray  # (R, R) bool


def approach_field(field_m: np.ndarray, resolution: float, radius: float) -> np.ndarray:
    """Geodesic field where every cell takes the smallest distance of the cells within `radius` [m]
    (a min filter: the bed's cells get the distance of the free cells beside it); inf stays inf far away."""
    big = 1e6
    f = np.where(np.isfinite(field_m), field_m, big).astype(np.float32)
    r = max(math.ceil(radius / resolution), 0)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    out = cv2.erode(f, kernel).astype(np.float64)
    return np.where(out < 0.5 * big, out, np.inf)


def pixel_targets(
    depth: np.ndarray,
    intrinsics,
    T_base_camera: np.ndarray,
    pose: Pose2D,
    grid,
    field_m: np.ndarray,
    scale: float,
    d0: float,
) -> np.ndarray:
    """Geodesic-progress target (R, R) of every pixel (see the module docstring); grid = NavGrid,
    field_m its (approach) geodesic field of the goal, d0 [m] the geodesic distance of the view's pose."""
    pts = points_in_base(depth[None], intrinsics, T_base_camera)[0]  # (R, R, 3) base frame
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    wx = pose.x + c * pts[..., 0] - s * pts[..., 1]
    wy = pose.y + s * pts[..., 0] + c * pts[..., 1]
    cells = grid.world_to_cell(np.stack([wx, wy], axis=-1))  # (R, R, 2) (ix, iy)
    h, w = field_m.shape
    ix, iy = cells[..., 0], cells[..., 1]
    inside = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
    d_cell = np.full(depth.shape, np.inf)
    d_cell[inside] = field_m[iy[inside], ix[inside]]
    if not math.isfinite(d0):
        return np.zeros(depth.shape, dtype=np.float32)
    prog = np.where(np.isfinite(d_cell), d0 - d_cell, -np.inf)
    return np.clip(0.5 + prog / (2.0 * scale), 0.0, 1.0).astype(np.float32)


def _path_pose(ref: np.ndarray, cum: np.ndarray, s_arc: float, yaw_offset: float) -> Pose2D:
    """Pose at arc length `s_arc` [m] along the polyline `ref` (N, 2), heading along the segment + offset."""
    s_arc = float(np.clip(s_arc, 0.0, cum[-1]))
    j = int(np.clip(np.searchsorted(cum, s_arc, side="right") - 1, 0, len(ref) - 2))
    seg = ref[j + 1] - ref[j]
    length = max(float(cum[j + 1] - cum[j]), 1e-9)
    p = ref[j] + seg * (s_arc - cum[j]) / length
    return Pose2D(float(p[0]), float(p[1]), float(math.atan2(seg[1], seg[0]) + yaw_offset))


def _relative_motion(a: Pose2D, b: Pose2D) -> tuple[float, float, float]:
    """(dx, dy, dtheta) of b in a's body frame."""
    c, s_ = math.cos(a.yaw), math.sin(a.yaw)
    dx, dy = b.x - a.x, b.y - a.y
    dth = math.atan2(math.sin(b.yaw - a.yaw), math.cos(b.yaw - a.yaw))
    return c * dx + s_ * dy, -s_ * dx + c * dy, dth


def resolve_inputs(cfg: I2VFitConfig) -> tuple[str, Path]:
    """("imagined" | "true_frames", world-model path) for `cfg.inputs` ("auto": imagined if weights exist)."""
    from robot_nav.paths import default_wm_weights

    wm = Path(cfg.wm_weights) if cfg.wm_weights else default_wm_weights()
    if cfg.inputs == "auto":
        return ("imagined" if wm.is_file() else "true_frames"), wm
    if cfg.inputs == "imagined" and not wm.is_file():
        from robot_nav.errors import CheckpointError

        raise CheckpointError(f"world-model weights {wm} do not exist (needed for --inputs imagined)")
    return cfg.inputs, wm


def render_views(cfg: I2VFitConfig, deadline: float, log=print) -> tuple[list[ViewSample], str]:
    """Views on the training split's episodes; returns (samples, inputs used).

    true_frames: one simulator render per view. imagined: the last m frames before the view (spaced
    `frame_stride` decisions of `step_length` along the reference path) are rendered, the world model
    imagines the next H model steps along the path, and every decoded imagined frame (sample mean, with
    the per-pixel spreads) is a sample whose targets use the imagined depth at the true future pose.
    """
    from robot_nav.language.vision import LanguageScorer
    from robot_nav.robot.spec import load_robot_spec
    from robot_nav.scenes.registry import resolve_scene_and_spec
    from robot_nav.sim.config import SimConfig
    from robot_nav.sim.sim_robot import SimRobot
    from robot_nav.tasks.metrics import metric_grid
    from robot_nav.tasks.splits import load_split

    inputs, wm_path = resolve_inputs(cfg)
    wm = text_enc = None
    if inputs == "imagined":
        from robot_nav.imagination.checkpoint import load_world_model
        from robot_nav.language.text import shared_text_encoder

        wm = load_world_model(wm_path, dtype=torch.bfloat16)
        text_enc = shared_text_encoder()
    episodes = load_split(cfg.split).episodes
    by_scene: dict[str, list] = {}
    for e in episodes:
        by_scene.setdefault(e.scene_id, []).append(e)
    names = sorted(by_scene)
    if not names:
        raise RobotNavError(f"split {cfg.split!r} has no episodes on available scenes")
    pick = [names[int(i)] for i in np.linspace(0, len(names) - 1, min(cfg.scenes, len(names))).round()]
    pick = list(dict.fromkeys(pick))
    rng = np.random.default_rng(cfg.seed)
    scorer = LanguageScorer.from_weights()
    spec = load_robot_spec(None)
    R = cfg.resolution
    out: list[ViewSample] = []

    def frame(sim: SimRobot, pose: Pose2D) -> tuple[np.ndarray, np.ndarray, object, Pose2D]:
        obs = sim.reset(pose, seed=int(rng.integers(1 << 30)))
        rgb = cv2.resize(obs.rgb, (R, R), interpolation=cv2.INTER_AREA)
        depth = cv2.resize(obs.depth.astype(np.float32), (R, R), interpolation=cv2.INTER_NEAREST)
        return rgb, depth, obs, sim.ground_truth_pose()

    for si, name in enumerate(pick):
        if time.perf_counter() > deadline:
            log(f"time limit reached after {si} scenes")
            break
        scene, _ = resolve_scene_and_spec(name)
        grid = metric_grid(name)
        sim = SimRobot(spec, scene, SimConfig(seed=cfg.seed))
        try:
            sim.connect()
            for _ in range(cfg.views):
                ep = by_scene[name][int(rng.integers(len(by_scene[name])))]
                ref = ep.reference_path_array()[:, :2]
                if len(ref) < 2:
                    continue
                text = ep.instruction.instruction_text
                raw = grid.geodesic_field(tuple(ep.goals_xy()[0]))
                field_m = approach_field(raw, grid.resolution, cfg.approach_radius)

                target_of = functools.partial(
                    _view_target, grid=grid, raw=raw, field_m=field_m, scale=cfg.progress_scale
                )
                cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(ref, axis=0).T))])
                noise = float(rng.normal(0.0, cfg.heading_noise))
                if wm is None:
                    rgb, depth, obs, gt = frame(sim, _path_pose(ref, cum, rng.random() * cum[-1], noise))
                    k = scale_intrinsics(obs.intrinsics, R, R)
                    align = scorer.align(rgb[None], text).s  # (1, R, R)
                    cues, valid = dense_cues(align, depth[None], k, obs.T_base_camera, config=cfg.cues)
                    out.append(
                        ViewSample(name, cues[0], target_of(depth, k, obs.T_base_camera, gt), valid[0])
                    )
                    continue
                out.extend(
                    _imagined_samples(
                        cfg, wm, text_enc, scorer, sim, frame, ref, cum, noise, rng, text, name, target_of
                    )
                )
        finally:
            sim.close()
        log(f"scene {si + 1}/{len(pick)} {name}: {len(out)} samples")
    return out, inputs


def _view_target(
    depth: np.ndarray, k: object, T: np.ndarray, pose: Pose2D, *, grid, raw, field_m, scale: float
) -> np.ndarray:
    """`pixel_targets` with d0 = the raw geodesic distance of `pose`'s cell."""
    pc = grid.world_to_cell(np.array([pose.x, pose.y]))
    inside = 0 <= pc[0] < raw.shape[1] and 0 <= pc[1] < raw.shape[0]
    d0 = float(raw[pc[1], pc[0]]) if inside else math.inf
    return pixel_targets(depth.astype(np.float64), k, T, pose, grid, field_m, scale, d0)


def _imagined_samples(cfg, wm, text_enc, scorer, sim, frame, ref, cum, noise, rng, text, name, target_of):
    """Samples of one imagined rollout along the reference path (see `render_views`)."""
    from robot_nav.imagination.data import frames_to_tensor

    m = wm.cdit.config.context_frames
    stride = int(getattr(wm.cdit.config, "frame_stride", 1))
    H = wm.cdit.config.horizon
    step = cfg.step_length
    back, ahead = (m - 1) * stride * step, H * stride * step
    s0 = back + rng.random() * max(cum[-1] - back - ahead, 0.0)
    ks = range(-(m - 1) * stride, H * stride + 1)
    poses = {k: _path_pose(ref, cum, s0 + k * step, noise) for k in ks}
    ctx_rgb, ctx_depth = [], []
    obs = None
    for k in range(-(m - 1) * stride, 1, stride):
        rgb, depth, obs, _ = frame(sim, poses[k])
        ctx_rgb.append(rgb)
        ctx_depth.append(depth)
    ctx = frames_to_tensor(np.stack(ctx_rgb), np.stack(ctx_depth))  # (m, 4, R, R)
    acts = np.zeros((1, H, 4), dtype=np.float32)
    for t in range(H):
        a, b = poses[t * stride], poses[(t + 1) * stride]
        acts[0, t, :3] = _relative_motion(a, b)
        acts[0, t, 3] = cfg.kappa * stride
    emb = torch.from_numpy(np.asarray(text_enc.encode_one(text), dtype=np.float32))
    gen = torch.Generator().manual_seed(int(rng.integers(1 << 30)))
    res = wm.rollout(ctx, torch.from_numpy(acts), emb, samples=cfg.samples, decode_every=2, generator=gen)
    R = cfg.resolution
    k_int = scale_intrinsics(obs.intrinsics, R, R)
    rgb_m = res.rgb.float().mean(dim=1)[0]  # (H', 3, R, R)
    depth_m = res.depth.float().mean(dim=1)[0].numpy()  # (H', R, R)
    align = np.asarray(scorer.align(rgb_m, text).s, dtype=np.float32)  # (H', R, R)
    cues, valid = dense_cues(
        align,
        depth_m,
        k_int,
        obs.T_base_camera,
        res.depth_spread.float()[0].numpy(),
        res.rgb_spread.float()[0].numpy(),
        cfg.cues,
    )
    out = []
    for j, tau in enumerate(res.decoded_steps):
        pose = poses[int(tau) * stride]  # the true future pose c_tau
        out.append(ViewSample(name, cues[j], target_of(depth_m[j], k_int, obs.T_base_camera, pose), valid[j]))
    return out


def fit_head(
    samples: list[ViewSample], cfg: I2VFitConfig, fit_uncertainty: bool = False
) -> tuple[I2VHead, dict]:
    """Full-batch Adam on the per-pixel BCE; returns the head and a summary (losses, correlations)."""
    prev_threads = torch.get_num_threads()
    torch.set_num_threads(1)  # 6 parameters: threads only add synchronisation
    try:
        return _fit_head(samples, cfg, fit_uncertainty)
    finally:
        torch.set_num_threads(prev_threads)


def _fit_head(samples: list[ViewSample], cfg: I2VFitConfig, fit_uncertainty: bool) -> tuple[I2VHead, dict]:
    if not samples:
        raise RobotNavError("no views to fit the I2V head on")
    scenes = sorted({s.scene for s in samples})
    n_hold = round(cfg.holdout * len(scenes)) if len(scenes) > 1 else 0
    order = np.random.default_rng(cfg.seed).permutation(len(scenes))  # mixes procedural and floor plans
    held = {scenes[int(i)] for i in order[:n_hold]}

    def stack(sel: list[ViewSample]) -> tuple[torch.Tensor, torch.Tensor]:
        if not sel:
            return torch.zeros(0, 4), torch.zeros(0)
        cues = np.stack([s.cues for s in sel])  # (N, 4, R, R)
        tgt = np.stack([s.target for s in sel])
        val = np.stack([s.valid for s in sel])
        x = torch.from_numpy(cues).permute(0, 2, 3, 1)[torch.from_numpy(val)]  # (P, 4)
        return x, torch.from_numpy(tgt)[torch.from_numpy(val)]

    x_fit, y_fit = stack([s for s in samples if s.scene not in held])
    x_hold, y_hold = stack([s for s in samples if s.scene in held])
    torch.manual_seed(cfg.seed)
    head = I2VHead(cfg.init)
    opt = torch.optim.Adam(head.parameters(), lr=cfg.lr)

    def loss_of(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        z = head.logits(x.T[None, :, :, None])[0, :, 0]  # (P,)
        return torch.nn.functional.binary_cross_entropy_with_logits(z, y)

    with torch.no_grad():
        init_loss = float(loss_of(x_fit, y_fit))
    for _ in range(cfg.steps):
        opt.zero_grad()
        loss = loss_of(x_fit, y_fit)
        loss.backward()
        if not fit_uncertainty and head.w_raw.grad is not None:
            head.w_raw.grad[3] = 0.0  # uncertainty cue is 0 in true frames: keep its initial share
        opt.step()

    @torch.no_grad()
    def corr(x: torch.Tensor, y: torch.Tensor) -> float:
        if len(y) < 2:
            return float("nan")
        p = head(x.T[None, :, :, None])[0, :, 0]
        return float(torch.corrcoef(torch.stack([p, y]))[0, 1])

    @torch.no_grad()
    def cue_corr(x: torch.Tensor, y: torch.Tensor) -> dict[str, float]:
        from robot_nav.value.head import CUE_NAMES

        out = {}
        for i, n in enumerate(CUE_NAMES):
            v = x[:, i]
            out[n] = float(torch.corrcoef(torch.stack([v, y]))[0, 1]) if float(v.std()) > 0 else float("nan")
        return out

    head.source = "fitted (true_frames)"
    with torch.no_grad():
        summary = {
            "pixels_fit": len(y_fit),
            "pixels_heldout": len(y_hold),
            "views": len(samples),
            "scenes_fit": [s for s in scenes if s not in held],
            "scenes_heldout": sorted(held),
            "bce_init": init_loss,
            "bce_fit": float(loss_of(x_fit, y_fit)),
            "bce_heldout": float(loss_of(x_hold, y_hold)) if len(y_hold) else None,
            "corr_fit": corr(x_fit, y_fit),
            "corr_heldout": corr(x_hold, y_hold) if len(y_hold) else None,
            "cue_target_corr_fit": cue_corr(x_fit, y_fit),
            "head": head.describe(),
        }
    return head.eval(), summary


def run_fit(cfg: I2VFitConfig, log=print) -> dict:
    """Render, fit, save; returns the summary written into the weights' metadata."""
    t0 = time.perf_counter()
    samples, inputs = render_views(cfg, t0 + 0.8 * cfg.time_limit, log)
    t_render = time.perf_counter() - t0
    head, summary = fit_head(samples, cfg, fit_uncertainty=inputs == "imagined")
    head.source = f"fitted ({inputs})"
    summary["head"] = head.describe()
    summary.update(render_s=round(t_render, 1), total_s=round(time.perf_counter() - t0, 1))
    meta = HeadMeta(
        inputs=inputs,
        target=(
            "geodesic progress toward the episode goal, "
            f"clip(0.5 + progress / {2 * cfg.progress_scale} m, 0, 1); non-navigable 0"
        ),
        cue_config=json.dumps(asdict(cfg.cues)),
        fit_config=json.dumps(asdict(cfg), default=str),
        summary=json.dumps(summary),
    )
    save_head(head, meta, Path(cfg.out))
    log(json.dumps(summary, indent=1))
    return summary
