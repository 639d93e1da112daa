"""Fit the I2V head (its cue weights, bias, temperature) on TRAINING scenes against a simulator target.

    robot-nav train i2v --out weights/i2v_head.safetensors --inputs true_frames --target goal_region

Views are taken at random points of training episodes' reference paths (heading along the path, with
noise). Every pixel is back-projected with the true depth (true frames) or the imagined depth at the true
future pose (imagined frames) to the map cell it shows. Two per-pixel targets exist (`I2VFitConfig.target`):

- `goal_region` (default): 1 where the cell lies within `region_radius` of the goal, geodesically
  (a non-navigable cell, e.g. the goal object itself, takes the geodesic of the free cells within
  `approach_radius`); 0 elsewhere. "Does the goal region come into view here": only the goal-bearing
  language cues can predict it, so their weights cannot fit to ~0 the way they do against progress.
- `progress`: geodesic progress toward the goal,
  y = clip(0.5 + (d_geo(p) - d_geo(cell)) / (2 * progress_scale), 0, 1)
  (1 = reaching the cell brings the robot `progress_scale` metres closer, 0.5 = none, 0 = away); cells
  with no free cell within `approach_radius` get 0. A four-cue head fitted against it is mostly a floor
  detector (docs/value.md).

Both targets are stored with every view (`ViewSample.region`, `ViewSample.progress`) so that `head_metrics`
scores any head against both. The fit is a per-pixel binary cross-entropy (soft targets), full batch,
Adam: Pi(u, v) is what splatting averages into each cell. Scenes are split (by scene) into a fitting part
and a held-out part of the training split; val/test scenes are never read by a fit (`render_views` reads
them only when asked for an evaluation split explicitly, for `head_metrics`).

With true frames the per-pixel spread is 0, so the uncertainty weight is not identifiable: its gradient is
masked and it keeps its initial share. Imagined frames fit every weight.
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
from robot_nav.value.head import (
    CUE_NAMES,
    GOAL_CUES,
    CueConfig,
    HeadInit,
    HeadMeta,
    I2VHead,
    alignment_cues,
    dense_cues,
    head_init,
    save_head,
)
from robot_nav.value.projection import points_in_base, scale_intrinsics

TARGETS = ("goal_region", "progress", "blend")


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
    max_pixels: int = 400_000  # [pixels] the fit uses a seeded random subset of at most this many pixels
    lr: float = 0.05  # [-] Adam learning rate
    time_limit: float = 480.0  # [s] rendering + fitting stop here (whatever is done is used)
    seed: int = 0
    target: str = "goal_region"  # per-pixel target: "goal_region" or "progress" (module docstring)
    region_radius: float = 1.0  # [m] geodesic radius around the goal that counts as the goal region
    headings: int = 1  # [views] per sampled true-frame pose: headings evenly spaced around the path heading
    head_cues: tuple[str, ...] = GOAL_CUES  # cues the fitted head uses (names from head.CUE_NAMES)
    init: HeadInit | None = None  # initial head parameters; None = equal shares over head_cues
    cues: CueConfig = field(default_factory=CueConfig)

    def __post_init__(self) -> None:
        if self.split.startswith(("val", "test")):
            raise ConfigError(f"I2VFitConfig.split must be a training split, got {self.split!r}")
        for name in ("scenes", "views", "resolution", "steps", "samples", "headings", "max_pixels"):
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
        if self.target not in TARGETS:
            raise ConfigError(f"I2VFitConfig.target must be one of {', '.join(TARGETS)}, got {self.target!r}")
        if not (math.isfinite(self.region_radius) and self.region_radius > 0):
            raise ConfigError(
                f"I2VFitConfig.region_radius must be finite and > 0, got {self.region_radius!r}"
            )
        bad = [c for c in self.head_cues if c not in CUE_NAMES]
        if not self.head_cues or bad or len(set(self.head_cues)) != len(self.head_cues):
            raise ConfigError(
                f"I2VFitConfig.head_cues must be distinct names from {', '.join(CUE_NAMES)}, "
                f"got {self.head_cues!r}"
            )
        if self.init is not None and tuple(self.init.cues) != tuple(self.head_cues):
            raise ConfigError(
                f"I2VFitConfig.init.cues {self.init.cues!r} differ from head_cues {self.head_cues!r}"
            )

    def head_start(self) -> HeadInit:
        return self.init or head_init(tuple(self.head_cues))


@dataclass(frozen=True)
class ViewSample:
    """One rendered view: its cues, the per-pixel fit target and mask (and both targets, for metrics)."""

    scene: str
    cues: np.ndarray  # (7, R, R) float32 in CUE_NAMES order (or (C, R, R) in the fitted head's cue order)
    target: np.ndarray  # (R, R) float32 in [0, 1]: the fit target (I2VFitConfig.target)
    valid: np.ndarray  # (R, R) bool
    progress: np.ndarray | None = None  # (R, R) float32 geodesic-progress target
    region: np.ndarray | None = None  # (R, R) float32 in {0, 1}: the pixel shows the goal region
    native_alignment: np.ndarray | None = None  # (4, R, R) language cues of the full-resolution render
    group: int = -1  # views rendered at one pose with different headings share a group (-1: none)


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


def region_targets(
    depth: np.ndarray,
    intrinsics,
    T_base_camera: np.ndarray,
    pose: Pose2D,
    grid,
    field_m: np.ndarray,
    radius: float,
) -> np.ndarray:
    """Goal-region label (R, R) float32 in {0, 1}: the pixel's cell (true / imagined depth at `pose`) has an
    (approach) geodesic distance to the goal <= `radius` [m]; cells outside the grid are 0."""
    pts = points_in_base(depth[None], intrinsics, T_base_camera)[0]
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    wx = pose.x + c * pts[..., 0] - s * pts[..., 1]
    wy = pose.y + s * pts[..., 0] + c * pts[..., 1]
    cells = grid.world_to_cell(np.stack([wx, wy], axis=-1))
    h, w = field_m.shape
    ix, iy = cells[..., 0], cells[..., 1]
    inside = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
    d_cell = np.full(depth.shape, np.inf)
    d_cell[inside] = field_m[iy[inside], ix[inside]]
    return (d_cell <= radius).astype(np.float32)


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


def render_views(
    cfg: I2VFitConfig, deadline: float, log=print, split: str | None = None
) -> tuple[list[ViewSample], str]:
    """Views on `split`'s episodes (default: the fit's training split); returns (samples, inputs used).

    true_frames: one simulator render per view. imagined: the last m frames before the view (spaced
    `frame_stride` decisions of `step_length` along the reference path) are rendered, the world model
    imagines the next H model steps along the path, and every decoded imagined frame (sample mean, with
    the per-pixel spreads) is a sample whose targets use the imagined depth at the true future pose.
    An evaluation split (`split="val_seen"`, ...) is for `head_metrics` only; `fit_head` never sees it
    through `run_fit`.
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
    episodes = load_split(split or cfg.split).episodes
    by_scene: dict[str, list] = {}
    for e in episodes:
        by_scene.setdefault(e.scene_id, []).append(e)
    names = sorted(by_scene)
    if not names:
        raise RobotNavError(f"split {split or cfg.split!r} has no episodes on available scenes")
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
                targets_of = functools.partial(
                    view_targets,
                    grid=grid,
                    raw=raw,
                    field_m=field_m,
                    scale=cfg.progress_scale,
                    radius=cfg.region_radius,
                    target=cfg.target,
                )
                cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(ref, axis=0).T))])
                noise = float(rng.normal(0.0, cfg.heading_noise))
                if wm is None:
                    base = _path_pose(ref, cum, rng.random() * cum[-1], noise)
                    group = len(out) if cfg.headings > 1 else -1
                    for h in range(cfg.headings):
                        yaw = base.yaw + 2.0 * math.pi * h / cfg.headings
                        rgb, depth, obs, gt = frame(sim, Pose2D(base.x, base.y, yaw))
                        k = scale_intrinsics(obs.intrinsics, R, R)
                        align = alignment_cues(scorer, rgb[None], text)  # (1, 4, R, R)
                        native = alignment_cues(scorer, obs.rgb[None], text)  # full-resolution render
                        native = np.stack(
                            [cv2.resize(c, (R, R), interpolation=cv2.INTER_AREA) for c in native[0]]
                        )
                        cues, valid = dense_cues(align, depth[None], k, obs.T_base_camera, config=cfg.cues)
                        tgt, prog, reg = targets_of(depth, k, obs.T_base_camera, gt)
                        out.append(
                            ViewSample(
                                name, cues[0], tgt, valid[0], prog, reg, native.astype(np.float32), group
                            )
                        )
                    continue
                out.extend(
                    _imagined_samples(
                        cfg, wm, text_enc, scorer, sim, frame, ref, cum, noise, rng, text, name, targets_of
                    )
                )
        finally:
            sim.close()
        log(f"scene {si + 1}/{len(pick)} {name}: {len(out)} samples")
    return out, inputs


def view_targets(
    depth: np.ndarray,
    k: object,
    T: np.ndarray,
    pose: Pose2D,
    *,
    grid,
    raw,
    field_m,
    scale: float,
    radius: float,
    target: str,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(fit target, progress target, goal-region label), each (R, R), of a view at `pose`."""
    pc = grid.world_to_cell(np.array([pose.x, pose.y]))
    inside = 0 <= pc[0] < raw.shape[1] and 0 <= pc[1] < raw.shape[0]
    d0 = float(raw[pc[1], pc[0]]) if inside else math.inf
    d = depth.astype(np.float64)
    prog = pixel_targets(d, k, T, pose, grid, field_m, scale, d0)
    reg = region_targets(d, k, T, pose, grid, field_m, radius)
    return target_of(target, prog, reg), prog, reg


def target_of(target: str, progress: np.ndarray, region: np.ndarray) -> np.ndarray:
    """The fit target: "goal_region" (the label), "progress", or "blend" (their mean: progress toward the
    goal plus a bonus where the goal region is in view)."""
    if target == "goal_region":
        return region
    if target == "progress":
        return progress
    return (0.5 * (progress + region)).astype(np.float32)


def _imagined_samples(cfg, wm, text_enc, scorer, sim, frame, ref, cum, noise, rng, text, name, targets_of):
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
    align = alignment_cues(scorer, rgb_m, text)  # (H', 4, R, R)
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
        tgt, prog, reg = targets_of(depth_m[j], k_int, obs.T_base_camera, pose)
        out.append(ViewSample(name, cues[j], tgt, valid[j], prog, reg))
    return out


def save_views(samples: list[ViewSample], path: str | Path, inputs: str) -> None:
    """Cache rendered views (npz, float16 cues) so that fits and ablations reuse one rendering."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, np.ndarray] = {
        "scene": np.array([s.scene for s in samples]),
        "cues": np.stack([s.cues for s in samples]).astype(np.float16),
        "target": np.stack([s.target for s in samples]).astype(np.float16),
        "valid": np.stack([s.valid for s in samples]),
        "progress": np.stack([s.progress for s in samples]).astype(np.float16),
        "region": np.stack([s.region for s in samples]).astype(np.uint8),
        "group": np.array([s.group for s in samples], dtype=np.int64),
        "inputs": np.array(inputs),
    }
    if all(s.native_alignment is not None for s in samples):
        arrays["native_alignment"] = np.stack([s.native_alignment for s in samples]).astype(np.float16)
    np.savez_compressed(path, **arrays)


def load_views(path: str | Path, target: str = "goal_region") -> tuple[list[ViewSample], str]:
    """(samples, inputs) of a `save_views` cache; the fit target is chosen here (`target`)."""
    if target not in TARGETS:
        raise ConfigError(f"target must be one of {', '.join(TARGETS)}, got {target!r}")
    try:
        with np.load(Path(path)) as npz:
            z = {k: npz[k] for k in npz.files}  # each npz[k] decompresses: read every array once
    except (OSError, ValueError) as exc:
        raise RobotNavError(f"view cache {path} cannot be read: {exc}") from exc
    nat = z.get("native_alignment")
    groups = z["group"] if "group" in z else np.full(len(z["scene"]), -1)
    cues, valid = z["cues"].astype(np.float32), z["valid"].astype(bool)
    progress, region = z["progress"].astype(np.float32), z["region"].astype(np.float32)
    out = []
    for i in range(len(z["scene"])):
        out.append(
            ViewSample(
                str(z["scene"][i]),
                cues[i],
                target_of(target, progress[i], region[i]),
                valid[i],
                progress[i],
                region[i],
                None if nat is None else nat[i].astype(np.float32),
                int(groups[i]),
            )
        )
    return out, str(z["inputs"])


def fit_head(
    samples: list[ViewSample], cfg: I2VFitConfig, fit_uncertainty: bool = False
) -> tuple[I2VHead, dict]:
    """Full-batch Adam on the per-pixel BCE; returns the head and a summary (losses, correlations)."""
    prev_threads = torch.get_num_threads()
    torch.set_num_threads(1)  # a handful of parameters: threads only add synchronisation
    try:
        return _fit_head(samples, cfg, fit_uncertainty)
    finally:
        torch.set_num_threads(prev_threads)


def _pixels(sel: list[ViewSample], head: I2VHead, attr: str = "target") -> tuple[torch.Tensor, torch.Tensor]:
    """(cues (P, C) in the head's cue order, values (P,)) over the valid pixels of `sel`."""
    if not sel:
        return torch.zeros(0, len(head.cue_names)), torch.zeros(0)
    cues = torch.from_numpy(np.stack([s.cues for s in sel]))  # (N, 7 or C, R, R)
    with torch.no_grad():
        cues = head.select(cues)
    val = torch.from_numpy(np.stack([s.valid for s in sel]))
    tgt = torch.from_numpy(np.stack([getattr(s, attr) for s in sel]).astype(np.float32))
    return cues.permute(0, 2, 3, 1)[val], tgt[val]


def _fit_head(samples: list[ViewSample], cfg: I2VFitConfig, fit_uncertainty: bool) -> tuple[I2VHead, dict]:
    if not samples:
        raise RobotNavError("no views to fit the I2V head on")
    scenes = sorted({s.scene for s in samples})
    n_hold = round(cfg.holdout * len(scenes)) if len(scenes) > 1 else 0
    order = np.random.default_rng(cfg.seed).permutation(len(scenes))  # mixes procedural and floor plans
    held = {scenes[int(i)] for i in order[:n_hold]}
    torch.manual_seed(cfg.seed)
    head = I2VHead(cfg.head_start())
    x_fit, y_fit = _pixels([s for s in samples if s.scene not in held], head)
    x_hold, y_hold = _pixels([s for s in samples if s.scene in held], head)
    sub = np.random.default_rng(cfg.seed)
    if len(y_fit) > cfg.max_pixels:
        keep = torch.from_numpy(np.sort(sub.choice(len(y_fit), cfg.max_pixels, replace=False)))
        x_fit, y_fit = x_fit[keep], y_fit[keep]
    if len(y_hold) > cfg.max_pixels:
        keep = torch.from_numpy(np.sort(sub.choice(len(y_hold), cfg.max_pixels, replace=False)))
        x_hold, y_hold = x_hold[keep], y_hold[keep]
    opt = torch.optim.Adam(head.parameters(), lr=cfg.lr)
    frozen = [i for i, n in enumerate(head.cue_names) if n == "uncertainty" and not fit_uncertainty]

    def loss_of(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        z = head.logits(x.T[None, :, :, None])[0, :, 0]  # (P,)
        return torch.nn.functional.binary_cross_entropy_with_logits(z, y)

    with torch.no_grad():
        init_loss = float(loss_of(x_fit, y_fit))
    for _ in range(cfg.steps):
        opt.zero_grad()
        loss = loss_of(x_fit, y_fit)
        loss.backward()
        if frozen and head.w_raw.grad is not None:
            head.w_raw.grad[frozen] = 0.0  # uncertainty cue is 0 in true frames: keep its initial share
        opt.step()

    @torch.no_grad()
    def corr(x: torch.Tensor, y: torch.Tensor) -> float:
        if len(y) < 2:
            return float("nan")
        p = head(x.T[None, :, :, None])[0, :, 0]
        return _pearson(p.numpy(), y.numpy())

    def cue_corr(x: torch.Tensor, y: torch.Tensor) -> dict[str, float]:
        return {n: _pearson(x[:, i].numpy(), y.numpy()) for i, n in enumerate(head.cue_names)}

    head.source = "fitted"
    with torch.no_grad():
        summary = {
            "target": cfg.target,
            "cues": list(head.cue_names),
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


def _pearson(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if len(a) < 2 or a.std() == 0 or b.std() == 0:
        return float("nan")
    return float(np.corrcoef(a, b)[0, 1])


def auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """ROC AUC (Mann-Whitney, ties counted half) of `scores` for binary `labels`; nan without both classes."""
    scores = np.asarray(scores, np.float64).ravel()
    labels = np.asarray(labels).ravel() > 0.5
    n_pos, n_neg = int(labels.sum()), int((~labels).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    order = np.argsort(scores, kind="mergesort")
    s = scores[order]
    ranks = np.empty(len(s), np.float64)
    # average ranks over ties
    edges = np.flatnonzero(np.diff(s)) + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [len(s)]])
    avg = (starts + ends - 1) / 2.0 + 1.0
    ranks[order] = np.repeat(avg, ends - starts)
    return float((ranks[labels].sum() - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg))


@torch.no_grad()
def head_metrics(head: I2VHead, samples: list[ViewSample], min_region: float = 0.02) -> dict[str, float]:
    """How well Pi carries the goal on `samples` (an evaluation split's views):

    auc_region: pixel ROC AUC of Pi for the goal-region label; corr_progress: pixel Pearson of Pi with the
    geodesic-progress target; view_auc_region: AUC of the view's mean Pi for "the view shows the goal
    region" (>= `min_region` of its valid pixels); view_corr_progress: Pearson of the view's mean Pi with
    its mean progress target (across views this mostly measures how far from the goal a view was taken:
    near the goal little progress is left); within_view_corr_progress: the mean over views of the pixel
    correlation inside each view. Views rendered at one pose with several headings (`ViewSample.group`)
    add the decision-like scores: heading_top1 (the heading with the highest mean Pi is the one whose
    pixels show the most progress; chance = 1 / headings), heading_regret (mean progress target given up
    by that choice) and heading_spearman (rank correlation of mean Pi and mean progress over the headings).
    Views without valid pixels are skipped.
    """
    sel = [s for s in samples if s.valid.any()]
    if not sel:
        raise RobotNavError("no views with valid pixels to score the head on")
    pi = head.confidence(np.stack([s.cues for s in sel]))  # (N, R, R)
    val = np.stack([s.valid for s in sel])
    reg = np.stack([s.region for s in sel])
    prog = np.stack([s.progress for s in sel])
    v_pi = np.array([p[m].mean() for p, m in zip(pi, val, strict=True)])
    v_reg = np.array([r[m].mean() for r, m in zip(reg, val, strict=True)])
    v_prog = np.array([g[m].mean() for g, m in zip(prog, val, strict=True)])
    within = [
        _pearson(p[m], g[m]) for p, g, m in zip(pi, prog, val, strict=True) if m.sum() > 2 and g[m].std() > 0
    ]
    within = [w for w in within if math.isfinite(w)]
    # headings rendered at one pose: does the view with the highest mean Pi show the most progress?
    by_group: dict[int, list[int]] = {}
    for i, s in enumerate(sel):
        if s.group >= 0:
            by_group.setdefault(s.group, []).append(i)
    picks, best, ranks = [], [], []
    for idx in by_group.values():
        if len(idx) < 2:
            continue
        j = idx[int(np.argmax(v_pi[idx]))]
        picks.append(v_prog[j])
        best.append(v_prog[idx].max())
        ranks.append(_pearson(np.argsort(np.argsort(v_pi[idx])), np.argsort(np.argsort(v_prog[idx]))))
    heading = {}
    if picks:
        heading = {
            "heading_groups": len(picks),
            "heading_top1": float(np.mean(np.isclose(picks, best))),
            "heading_regret": float(np.mean(np.subtract(best, picks))),
            "heading_spearman": float(np.nanmean(ranks)) if np.isfinite(ranks).any() else float("nan"),
        }
    return {
        "views": len(sel),
        "pixels": int(val.sum()),
        "region_fraction": float(reg[val].mean()),
        "auc_region": auc(pi[val], reg[val]),
        "corr_progress": _pearson(pi[val], prog[val]),
        "view_auc_region": auc(v_pi, v_reg >= min_region),
        "view_corr_progress": _pearson(v_pi, v_prog),
        "within_view_corr_progress": float(np.mean(within)) if within else float("nan"),
        **heading,
    }


def run_fit(cfg: I2VFitConfig, log=print, views_cache: str | Path | None = None) -> dict:
    """Render (or read `views_cache` when it exists; write it when it does not), fit, save; returns the
    summary written into the weights' metadata."""
    t0 = time.perf_counter()
    cache = Path(views_cache) if views_cache else None
    if cache is not None and cache.is_file():
        samples, inputs = load_views(cache, cfg.target)
        log(f"read {len(samples)} views ({inputs}) from {cache}")
    else:
        samples, inputs = render_views(cfg, t0 + 0.8 * cfg.time_limit, log)
        if cache is not None:
            save_views(samples, cache, inputs)
    t_render = time.perf_counter() - t0
    head, summary = fit_head(samples, cfg, fit_uncertainty=inputs == "imagined")
    head.source = f"fitted ({inputs})"
    summary["head"] = head.describe()
    summary.update(render_s=round(t_render, 1), total_s=round(time.perf_counter() - t0, 1))
    if cfg.target == "goal_region":
        target = (
            f"goal region: the pixel's cell lies within {cfg.region_radius} m (geodesic, approach field "
            f"{cfg.approach_radius} m) of the episode goal"
        )
    elif cfg.target == "blend":
        target = (
            f"blend: mean of the goal-region label ({cfg.region_radius} m) and geodesic progress "
            f"clip(0.5 + progress / {2 * cfg.progress_scale} m, 0, 1)"
        )
    else:
        target = (
            "geodesic progress toward the episode goal, "
            f"clip(0.5 + progress / {2 * cfg.progress_scale} m, 0, 1); non-navigable 0"
        )
    meta = HeadMeta(
        inputs=inputs,
        target=target,
        cue_config=json.dumps(asdict(cfg.cues)),
        fit_config=json.dumps(asdict(cfg), default=str),
        summary=json.dumps(summary),
        cues=json.dumps(list(head.cue_names)),
    )
    save_head(head, meta, Path(cfg.out))
    Path(cfg.out).chmod(0o644)
    log(json.dumps(summary, indent=1))
    return summary
