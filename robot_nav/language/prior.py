"""V_prior: language alignment splatted onto the agent's odom-frame grid, fused across views; goal grounding.

Per frame (`splat_frame`):
  1. pixels (strided) with valid depth are back-projected with the pinhole intrinsics, `T_base_camera`
     and the odometry pose into the odom frame (x, y), exactly like the mapper;
  2. each pixel's confidence is VLFM's `cos^2(theta / (hfov / 2) * pi / 2)`, theta = horizontal angle
     from the optical axis;
  3. per cell the frame value is the confidence-weighted Lehmer mean (sum w s^2 / sum w s, which leans
     to the high values, so a landmark covering part of a wall column is not averaged away) of s(u, v)
     over the pixels that land there, then smoothed by a confidence-weighted Gaussian of `splat_sigma`;
     per-cell confidence = mean pixel confidence x coverage (blurred pixel count / `full_coverage`);
     optionally the free space along each ray also receives the pixel's value (`ray_weight`), so that
     paths towards a seen landmark score high, not only the landmark's obstacle cells.
Fusion across frames (VLFM): v <- (c v + c_f v_f) / (c + c_f), c <- (c^2 + c_f^2) / (c + c_f).

The goal landmark's probability map is splatted the same way (hit points only) and gives
`GoalGrounding`: the fused goal probability at its best cell, where that cell is, and how far it is from
the robot — the stop rule's signal. `splat_frame_pair` splats both maps of a frame from one
back-projection of its pixels; each map's grid work runs on the rows the frame touches (the same numbers
as on the whole grid).

`LanguageReasoner` is the `Reasoner` of the agent: `reset(instruction)`, `prior(instruction, obs, map)`.

    python -m robot_nav.language.prior   # splats a synthetic frame and prints where the value lands
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import cv2
import numpy as np

from robot_nav.errors import ConfigError
from robot_nav.language.goal_signal import GoalSignal
from robot_nav.robot.types import CameraIntrinsics, Observation, Pose2D

# values of PriorConfig.goal_signal (and of `robot-nav run/eval --goal-signal`)
GOAL_SIGNALS: tuple[str, ...] = ("margin", "ratio", "typed")


@dataclass(frozen=True)
class PriorConfig:
    pixel_stride: int = 2  # [px] use every n-th pixel in u and v
    min_depth: float = 0.1  # [m] depth below this (and 0) is invalid
    max_range: float = 5.0  # [m] pixels farther (horizontally) are not splatted
    max_height: float = 2.2  # [m] points above this (ceiling) are not splatted
    splat_sigma: float = 0.05  # [m] Gaussian splat radius per frame (<= 0.3 cells: none)
    support_min: float = 0.02  # [pixels] blurred pixel count below which a cell gets no frame value
    full_coverage: float = 1.0  # [pixels] blurred pixel count at which a cell's confidence is not reduced
    conf_power: float = 2.0  # [-] exponent of the cos fall-off with angle (VLFM: 2)
    ray_weight: float = 0.5  # [-] confidence factor of free-space cells along a ray (0 = hit points only)
    ray_samples: int = 4  # [-] free-space samples per ray, evenly spaced before the hit point
    goal_top_k: int = 3  # [patches] frame goal confidence = mean of the top-k patch goal probabilities
    goal_min_confidence: float = 0.1  # [-] fused confidence a cell needs to be a goal candidate
    goal_near_fraction: float = 0.8  # [-] goal distance = nearest cell of the best cell's blob with >= this x
    # goal channel: "margin" (p_goal vs best rival phrase), "ratio" (p_goal / max p) or "typed" (margin
    # against rivals of the goal's own kind: a room goal competes with the other room types only, never
    # with walls/floors/furniture; the grounded goal is text.grounding_goal, so "the picture in the
    # corridor" grounds the picture). "typed" is opt-in: closed loop on 35 val_seen R2R episodes it changed
    # no success (benchmarks/results/closed_loop/goal_signal/README.md) and costs one more encoder pass per
    # frame
    goal_signal: str = "margin"
    room_match_similarity: float = 0.5  # [-] text cosine for mapping an unlisted room word to a room class
    view_min_value: float = 0.55  # [-] frame goal value a cell needs for the frame to count as a view of it
    view_baseline: float = 0.3  # [m] camera displacement between two views of a cell to count as distinct

    def __post_init__(self) -> None:
        if self.pixel_stride < 1:
            raise ConfigError(f"PriorConfig.pixel_stride must be >= 1, got {self.pixel_stride}")
        for name in ("min_depth", "max_range", "max_height"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"PriorConfig.{name} must be finite and > 0, got {v!r}")
        if not (math.isfinite(self.splat_sigma) and self.splat_sigma >= 0):
            raise ConfigError(f"PriorConfig.splat_sigma must be >= 0, got {self.splat_sigma!r}")
        if not (self.conf_power > 0):
            raise ConfigError(f"PriorConfig.conf_power must be > 0, got {self.conf_power!r}")
        if not (0.0 <= self.ray_weight <= 1.0):
            raise ConfigError(f"PriorConfig.ray_weight must be in [0, 1], got {self.ray_weight!r}")
        if self.ray_samples < 0 or self.goal_top_k < 1:
            raise ConfigError(
                "PriorConfig.ray_samples must be >= 0 and goal_top_k >= 1, got "
                f"{self.ray_samples}, {self.goal_top_k}"
            )
        if not (0.0 < self.goal_near_fraction <= 1.0):
            raise ConfigError(
                f"PriorConfig.goal_near_fraction must be in (0, 1], got {self.goal_near_fraction}"
            )
        if self.goal_signal not in GOAL_SIGNALS:
            raise ConfigError(
                f"PriorConfig.goal_signal must be one of {', '.join(GOAL_SIGNALS)}, got {self.goal_signal!r}"
            )
        if not (-1.0 <= self.room_match_similarity <= 1.0):
            raise ConfigError(
                f"PriorConfig.room_match_similarity must be in [-1, 1], got {self.room_match_similarity!r}"
            )
        if not (0.0 <= self.view_min_value <= 1.0):
            raise ConfigError(f"PriorConfig.view_min_value must be in [0, 1], got {self.view_min_value!r}")
        if not (math.isfinite(self.view_baseline) and self.view_baseline >= 0):
            raise ConfigError(
                f"PriorConfig.view_baseline must be finite and >= 0, got {self.view_baseline!r}"
            )
        if not (self.full_coverage >= self.support_min):
            raise ConfigError(f"PriorConfig.full_coverage must be >= support_min, got {self.full_coverage}")
        if not (self.support_min > 0 and 0 <= self.goal_min_confidence <= 1):
            raise ConfigError(
                f"PriorConfig.support_min must be > 0 and goal_min_confidence in [0, 1], got "
                f"{self.support_min}, {self.goal_min_confidence}"
            )


@dataclass(frozen=True)
class GridGeometry:
    resolution: float  # [m] cell edge
    origin: tuple[float, float]  # [m] odom (x, y) of the corner of cell (0, 0)
    shape: tuple[int, int]  # (H, W) cells, indexed [iy, ix]

    def __post_init__(self) -> None:
        if not (self.resolution > 0 and math.isfinite(self.resolution)):
            raise ConfigError(f"GridGeometry.resolution must be > 0, got {self.resolution!r}")
        if len(self.shape) != 2 or min(self.shape) < 1:
            raise ConfigError(f"GridGeometry.shape must be two positive ints, got {self.shape!r}")

    @classmethod
    def of(cls, grid_map: object) -> GridGeometry:
        """Geometry of any map with `resolution`, `origin` and `shape` (e.g. mapping.MapState, NavGrid)."""
        if isinstance(grid_map, GridGeometry):
            return grid_map
        try:
            shape = getattr(grid_map, "shape", None)
            if shape is None:
                shape = grid_map.free.shape  # type: ignore[attr-defined]
            return cls(
                float(grid_map.resolution),
                (float(grid_map.origin[0]), float(grid_map.origin[1])),
                tuple(int(s) for s in shape[:2]),
            )  # type: ignore[attr-defined]
        except AttributeError as exc:
            raise ConfigError(
                f"cannot read grid geometry (resolution, origin, shape) from {type(grid_map).__name__}"
            ) from exc


@dataclass(frozen=True)
class GoalGrounding:
    """The stop rule's language signal."""

    confidence: float  # [-] fused goal-landmark probability at the best goal cell (0 if none)
    distance: float  # [m] from base_link to that cell (inf if none)
    position: tuple[float, float] | None  # [m] odom (x, y) of the best goal cell
    frame_confidence: float  # [-] goal probability in the latest frame (mean of the top-k patches)
    frame_distance: float  # [m] median range of the latest frame's goal pixels (inf if none)
    views: int = 0  # [-] distinct viewpoints (>= view_baseline apart) that saw the grounded goal blob
    region: bool = False  # the goal is a room (a region to be in, not a point to drive to)


@dataclass(frozen=True)
class LandmarkEvidence:
    """How clearly, and how near, the latest frame shows one landmark phrase of the instruction."""

    phrase: str  # the landmark noun phrase ("hall", "dining table")
    confidence: float  # [-] mean of the top-k patch margins p_k / (p_k + best rival) in [0, 1]
    distance: float  # [m] median horizontal range of the pixels where the phrase clearly wins (inf: none)
    coverage: float  # [-] fraction of the frame's patches where the phrase wins (margin >= 0.5)


@dataclass(frozen=True, eq=False)
class LanguagePrior:
    """V_prior on the map's grid, plus the goal-landmark map and grounding."""

    geometry: GridGeometry
    value: np.ndarray  # (H, W) float32 in [0, 1], fused instruction alignment (0 where unseen)
    confidence: np.ndarray  # (H, W) float32 in [0, 1], fused confidence of `value`
    goal_value: np.ndarray  # (H, W) float32 in [0, 1], fused goal-landmark probability
    goal_confidence: np.ndarray  # (H, W) float32 in [0, 1]
    grounding: GoalGrounding
    frame_score: float  # [-] frame-level alignment of the latest image

    def value_at(self, xy: np.ndarray, fill: float = 0.0) -> np.ndarray:
        """Nearest-cell V_prior at odom points (..., 2) [m]; `fill` outside the grid."""
        xy = np.asarray(xy, dtype=np.float64)
        g = self.geometry
        ix = np.floor((xy[..., 0] - g.origin[0]) / g.resolution).astype(np.int64)
        iy = np.floor((xy[..., 1] - g.origin[1]) / g.resolution).astype(np.int64)
        inside = (ix >= 0) & (iy >= 0) & (ix < g.shape[1]) & (iy < g.shape[0])
        out = np.full(xy.shape[:-1], fill, dtype=np.float64)
        out[inside] = self.value[iy[inside], ix[inside]]
        return out


def pixel_confidence(intrinsics: CameraIntrinsics, u: np.ndarray, power: float = 2.0) -> np.ndarray:
    """VLFM confidence cos^p(theta / (hfov/2) * pi/2), theta = horizontal angle of pixel column u."""
    theta = np.arctan2(np.asarray(u, dtype=np.float64) - intrinsics.cx, intrinsics.fx)
    half = intrinsics.hfov / 2.0
    x = np.clip(np.abs(theta) / half, 0.0, 1.0) * (math.pi / 2.0)
    return np.cos(x) ** power


def backproject(
    depth: np.ndarray, intrinsics: CameraIntrinsics, T_base_camera: np.ndarray, pose: Pose2D, stride: int = 1
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Strided pixels -> odom points. Returns (points (N, 3) odom [m], u (N,), v (N,), camera xy (2,)).

    Only pixels with finite depth > 0 are returned; z of the points is height above base_link's plane.
    """
    h, w = depth.shape
    vv, uu = np.mgrid[0:h:stride, 0:w:stride]
    z = depth[vv, uu].astype(np.float64)
    ok = np.isfinite(z) & (z > 0)
    uu, vv, z = uu[ok], vv[ok], z[ok]
    pc = np.stack([(uu - intrinsics.cx) / intrinsics.fx * z, (vv - intrinsics.cy) / intrinsics.fy * z, z], 1)
    T = np.asarray(T_base_camera, dtype=np.float64)
    pb = pc @ T[:3, :3].T + T[:3, 3]  # (N, 3) base_link
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    xo = pose.x + c * pb[:, 0] - s * pb[:, 1]
    yo = pose.y + s * pb[:, 0] + c * pb[:, 1]
    cam = np.array([pose.x + c * T[0, 3] - s * T[1, 3], pose.y + s * T[0, 3] + c * T[1, 3]])
    return np.stack([xo, yo, pb[:, 2]], 1), uu, vv, cam


def _blur(grid: np.ndarray, sigma_cells: float) -> np.ndarray:
    if sigma_cells <= 0.3:
        return grid
    k = int(2 * math.ceil(3 * sigma_cells) + 1)
    return cv2.GaussianBlur(grid, (k, k), sigma_cells, borderType=cv2.BORDER_CONSTANT)


def _blur_radius(sigma_cells: float) -> int:
    """[cells] how far `_blur` spreads a cell (0: no blur)."""
    return 0 if sigma_cells <= 0.3 else math.ceil(3 * sigma_cells)


@dataclass(frozen=True, eq=False)
class _FramePixels:
    """One frame's splatted pixels (strided, valid depth, in range, below the ceiling): computed once per
    frame and shared by every map splatted from it (alignment and goal)."""

    xy: np.ndarray  # (N, 2) odom hit points [m]
    u: np.ndarray  # (N,) pixel columns
    v: np.ndarray  # (N,) pixel rows
    conf: np.ndarray  # (N,) VLFM pixel confidence
    cam: np.ndarray  # (2,) odom camera xy [m]


def _frame_pixels(
    depth: np.ndarray,
    intrinsics: CameraIntrinsics,
    T_base_camera: np.ndarray,
    pose: Pose2D,
    cfg: PriorConfig,
) -> _FramePixels:
    depth = np.where(np.isfinite(depth) & (depth >= cfg.min_depth), depth, 0.0)
    pts, uu, vv, cam = backproject(depth, intrinsics, T_base_camera, pose, cfg.pixel_stride)
    rng = np.hypot(pts[:, 0] - cam[0], pts[:, 1] - cam[1])
    keep = (rng <= cfg.max_range) & (pts[:, 2] <= cfg.max_height)
    pts, uu, vv = pts[keep], uu[keep], vv[keep]
    return _FramePixels(pts[:, :2], uu, vv, pixel_confidence(intrinsics, uu, cfg.conf_power), cam)


def _cells(xy: np.ndarray, g: GridGeometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grid cells (iy, ix) of odom points and the mask of the points inside the grid."""
    ix = np.floor((xy[:, 0] - g.origin[0]) / g.resolution).astype(np.int64)
    iy = np.floor((xy[:, 1] - g.origin[1]) / g.resolution).astype(np.int64)
    inside = (ix >= 0) & (iy >= 0) & (ix < g.shape[1]) & (iy < g.shape[0])
    return iy[inside], ix[inside], inside


def _splat_cells(
    iy: np.ndarray, ix: np.ndarray, w: np.ndarray, v: np.ndarray, g: GridGeometry, cfg: PriorConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Per-cell value and confidence of weighted samples at cells (iy, ix) (inside the grid).

    Computed on the rows the samples hit, grown by the blur's radius, at the grid's full width; every cell
    outside them has no support (value and confidence 0). Bit-identical to the whole grid: the blur's
    arithmetic per cell depends on the row's width and position in it (a cropped width changes the
    last bits), not on the number of rows.
    """
    value_full = np.zeros(g.shape, np.float32)
    conf_full = np.zeros(g.shape, np.float32)
    if iy.size == 0:
        return value_full, conf_full
    sigma = cfg.splat_sigma / g.resolution
    r = _blur_radius(sigma)
    y0, y1 = max(int(iy.min()) - r, 0), min(int(iy.max()) + r + 1, g.shape[0])
    shape = (y1 - y0, g.shape[1])
    flat = (iy - y0) * shape[1] + ix
    n = shape[0] * shape[1]
    # Lehmer mean (p = 2) of the pixel values per cell: sum w s^2 / sum w s. A landmark that covers only
    # part of a cell's pixels (a picture on a wall column) is not averaged away by the wall around it.
    num = np.bincount(flat, weights=w * v * v, minlength=n).reshape(shape).astype(np.float32)
    mid = np.bincount(flat, weights=w * v, minlength=n).reshape(shape).astype(np.float32)
    den = np.bincount(flat, weights=w, minlength=n).reshape(shape).astype(np.float32)
    cnt = np.bincount(flat, minlength=n).reshape(shape).astype(np.float32)
    lehmer = np.where(mid > 1e-12, num / np.maximum(mid, 1e-12), 0.0).astype(np.float32)  # per-cell value
    vden, den, cnt = _blur(lehmer * den, sigma), _blur(den, sigma), _blur(cnt, sigma)
    support = cnt >= cfg.support_min
    value = np.where(support, vden / np.maximum(den, 1e-12), 0.0).astype(np.float32)
    coverage = np.clip(cnt / cfg.full_coverage, 0.0, 1.0)  # fades out at the splat's rim
    confidence = np.where(support, den / np.maximum(cnt, 1e-12) * coverage, 0.0).astype(np.float32)
    np.clip(value, 0, 1, out=value_full[y0:y1])
    np.clip(confidence, 0, 1, out=conf_full[y0:y1])
    return value_full, conf_full


def _splat_pixels(
    values: np.ndarray, px: _FramePixels, geometry: GridGeometry, cfg: PriorConfig, rays: bool
) -> tuple[np.ndarray, np.ndarray]:
    """`splat_frame` on the frame's pixels `px`."""
    val = np.clip(values[px.v, px.u].astype(np.float64), 0.0, 1.0)
    conf = px.conf
    xy, ww, vals = [px.xy], [conf], [val]
    if rays and cfg.ray_weight > 0 and cfg.ray_samples > 0 and len(px.xy):
        # deterministic per-pixel jitter (golden-ratio sequence) so the samples of many pixels cover the ray
        jitter = np.mod(px.v * 0.6180339887 + px.u * 0.7548776662, 1.0)
        for k in range(cfg.ray_samples):
            t = (k + jitter) / (cfg.ray_samples + 0.5)
            xy.append(px.cam + t[:, None] * (px.xy - px.cam))
            ww.append(conf * cfg.ray_weight)
            vals.append(val)
    iy, ix, inside = _cells(np.concatenate(xy), geometry)
    return _splat_cells(iy, ix, np.concatenate(ww)[inside], np.concatenate(vals)[inside], geometry, cfg)


def splat_frame(
    values: np.ndarray,
    depth: np.ndarray,
    intrinsics: CameraIntrinsics,
    T_base_camera: np.ndarray,
    pose: Pose2D,
    geometry: GridGeometry,
    config: PriorConfig | None = None,
    rays: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """One frame's per-cell value and confidence: values (H, W) in [0, 1] at the depth image's resolution.

    Returns (value (Hg, Wg) float32, confidence (Hg, Wg) float32); confidence 0 where the frame saw nothing.
    """
    cfg = config or PriorConfig()
    if values.shape != depth.shape:
        raise ConfigError(f"alignment map {values.shape} and depth {depth.shape} differ in shape")
    px = _frame_pixels(depth, intrinsics, T_base_camera, pose, cfg)
    return _splat_pixels(values, px, geometry, cfg, rays)


def splat_frame_pair(
    values: np.ndarray,
    goal: np.ndarray,
    depth: np.ndarray,
    intrinsics: CameraIntrinsics,
    T_base_camera: np.ndarray,
    pose: Pose2D,
    geometry: GridGeometry,
    config: PriorConfig | None = None,
) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """`splat_frame` of the alignment map (with rays) and of the goal map (hit points only) of one frame,
    back-projecting its pixels once: ((value, confidence), (goal value, goal confidence)), each equal to
    its own `splat_frame` call."""
    cfg = config or PriorConfig()
    for m in (values, goal):
        if m.shape != depth.shape:
            raise ConfigError(f"alignment map {m.shape} and depth {depth.shape} differ in shape")
    px = _frame_pixels(depth, intrinsics, T_base_camera, pose, cfg)
    return _splat_pixels(values, px, geometry, cfg, True), _splat_pixels(goal, px, geometry, cfg, False)


def fuse(
    value: np.ndarray, confidence: np.ndarray, frame_value: np.ndarray, frame_confidence: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """VLFM weighted running average: returns the new (value, confidence) grids (new arrays; the inputs
    are not written)."""
    c_sum = confidence + frame_confidence
    unseen = ~(c_sum > 1e-9)
    np.copyto(c_sum, 1.0, where=unseen)  # the divisor, 1 where nothing was seen
    v = confidence * value
    v += frame_confidence * frame_value
    v /= c_sum
    np.copyto(v, value, where=unseen)
    c = np.square(confidence)
    c += np.square(frame_confidence)
    c /= c_sum
    np.copyto(c, confidence, where=unseen)
    return v.astype(np.float32, copy=False), c.astype(np.float32, copy=False)


def _rewindow(grid: np.ndarray, old: GridGeometry, new: GridGeometry) -> np.ndarray:
    """Copy a grid onto a new window (same resolution: exact overlap copy; else nearest-cell resample)."""
    out = np.zeros(new.shape, dtype=np.float32)
    if abs(old.resolution - new.resolution) < 1e-9:
        dx = round((old.origin[0] - new.origin[0]) / new.resolution)
        dy = round((old.origin[1] - new.origin[1]) / new.resolution)
        y0, x0 = max(0, dy), max(0, dx)
        y1, x1 = min(new.shape[0], dy + old.shape[0]), min(new.shape[1], dx + old.shape[1])
        if y1 > y0 and x1 > x0:
            out[y0:y1, x0:x1] = grid[y0 - dy : y1 - dy, x0 - dx : x1 - dx]
        return out
    iy, ix = np.mgrid[0 : new.shape[0], 0 : new.shape[1]]
    x = new.origin[0] + (ix + 0.5) * new.resolution
    y = new.origin[1] + (iy + 0.5) * new.resolution
    ox = np.floor((x - old.origin[0]) / old.resolution).astype(np.int64)
    oy = np.floor((y - old.origin[1]) / old.resolution).astype(np.int64)
    ok = (ox >= 0) & (oy >= 0) & (ox < old.shape[1]) & (oy < old.shape[0])
    out[ok] = grid[oy[ok], ox[ok]]
    return out


class PriorMap:
    """Fused value + goal maps on a window that follows the agent's map geometry."""

    def __init__(self, config: PriorConfig | None = None) -> None:
        self.config = config or PriorConfig()
        self.geometry: GridGeometry | None = None
        self.value = self.confidence = self.goal_value = self.goal_confidence = np.zeros((0, 0), np.float32)
        # per cell: number of distinct viewpoints whose frame showed the goal there, and the camera (x, y)
        # of the last counted view (meaningful where views > 0)
        self.goal_views = self.view_x = self.view_y = np.zeros((0, 0), np.float32)

    def ensure(self, geometry: GridGeometry) -> None:
        if self.geometry == geometry:
            return
        if self.geometry is None:
            z = np.zeros(geometry.shape, np.float32)
            self.value, self.confidence, self.goal_value, self.goal_confidence = (
                z,
                z.copy(),
                z.copy(),
                z.copy(),
            )
            self.goal_views, self.view_x, self.view_y = z.copy(), z.copy(), z.copy()
        else:
            old = self.geometry
            grids = (self.value, self.confidence, self.goal_value, self.goal_confidence)
            grids += (self.goal_views, self.view_x, self.view_y)
            (
                self.value,
                self.confidence,
                self.goal_value,
                self.goal_confidence,
                self.goal_views,
                self.view_x,
                self.view_y,
            ) = (_rewindow(g, old, geometry) for g in grids)
        self.geometry = geometry

    def integrate(
        self,
        s: np.ndarray,
        goal: np.ndarray,
        depth: np.ndarray,
        intrinsics: CameraIntrinsics,
        T_base_camera: np.ndarray,
        pose: Pose2D,
    ) -> None:
        assert self.geometry is not None, "call ensure(geometry) first"
        (fv, fc), (gv, gc) = splat_frame_pair(
            s, goal, depth, intrinsics, T_base_camera, pose, self.geometry, self.config
        )
        self.value, self.confidence = fuse(self.value, self.confidence, fv, fc)
        self.goal_value, self.goal_confidence = fuse(self.goal_value, self.goal_confidence, gv, gc)
        # multi-view evidence: a frame is a new view of a cell when it shows the goal there and its camera
        # is >= view_baseline from the camera of the cell's last counted view (turning in place is one view)
        T = np.asarray(T_base_camera, dtype=np.float64)
        c, s_ = math.cos(pose.yaw), math.sin(pose.yaw)
        cx, cy = pose.x + c * T[0, 3] - s_ * T[1, 3], pose.y + s_ * T[0, 3] + c * T[1, 3]
        seen = np.flatnonzero(
            (gv >= self.config.view_min_value) & (gc >= self.config.goal_min_confidence)
        )  # the cells the frame shows the goal in: a few, so the test runs on those only
        if seen.size:
            vx, vy = self.view_x.ravel(), self.view_y.ravel()  # views of the map's own (contiguous) grids
            far = np.hypot(vx[seen] - cx, vy[seen] - cy) >= self.config.view_baseline
            views = self.goal_views.ravel()
            new = seen[(views[seen] < 0.5) | far]
            views[new] += 1.0
            vx[new] = np.float32(cx)
            vy[new] = np.float32(cy)

    def best_goal(self, pose: Pose2D) -> tuple[float, float, tuple[float, float] | None, int]:
        """(fused goal probability, distance [m] from pose, odom xy, views) of the goal, or (0, inf, None, 0).

        The confidence is the goal probability of the cell maximising probability x confidence (among
        cells with confidence >= goal_min_confidence). The grounded object is that cell's blob: the
        8-connected cells whose probability is within `goal_near_fraction` of the best one. Distance and
        position are those of the blob cell nearest the robot (the goal's near surface, not the wall
        behind it, and never a high cell of some other, unconnected blob); `views` is the largest number
        of distinct viewpoints that saw any blob cell.
        """
        if self.geometry is None or self.goal_value.size == 0:
            return 0.0, math.inf, None, 0
        ok = self.goal_confidence >= self.config.goal_min_confidence
        score = np.where(ok, self.goal_value * self.goal_confidence, -1.0)
        idx = int(np.argmax(score))
        if score.flat[idx] <= 0:
            return 0.0, math.inf, None, 0
        value = float(self.goal_value.flat[idx])
        g = self.geometry
        mask = ok & (self.goal_value >= self.config.goal_near_fraction * value)
        # the blob's components on the bounding box of the mask (the same components, a smaller image)
        rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
        y0, x0 = int(rows[0]), int(cols[0])
        sub = mask[y0 : int(rows[-1]) + 1, x0 : int(cols[-1]) + 1].astype(np.uint8)
        _, labels = cv2.connectedComponents(sub, connectivity=8)
        by, bx = divmod(idx, g.shape[1])
        iy, ix = np.nonzero(labels == labels[by - y0, bx - x0])
        iy, ix = iy + y0, ix + x0
        x = g.origin[0] + (ix + 0.5) * g.resolution
        y = g.origin[1] + (iy + 0.5) * g.resolution
        d = np.hypot(x - pose.x, y - pose.y)
        k = int(np.argmin(d))
        views = round(float(self.goal_views[iy, ix].max())) if len(iy) else 0
        return value, float(d[k]), (float(x[k]), float(y[k])), views


class LanguageReasoner:
    """The agent's language `Reasoner`: V_prior, goal grounding and frame scores for one instruction.

    Implements `robot_nav.agent.interfaces.Reasoner`. Usage per episode: `reset(instruction)`, then each
    step `prior(instruction, obs, map_state)` and `goal_confidence(instruction, obs, map_state)`.
    `map_state` is anything with `resolution`, `origin`, `shape` (mapping.MapState); the prior follows
    its window when it grows.
    """

    def __init__(self, scorer, config: PriorConfig | None = None) -> None:
        self.scorer = scorer  # vision.LanguageScorer
        self.config = config or PriorConfig()
        self._instruction: str | None = None
        self._map = PriorMap(self.config)
        self._last_frame = (0.0, math.inf)
        self._last: LanguagePrior | None = None
        self._last_key: tuple | None = None
        self._goal_spec: GoalSpec | None = None
        self._evidence: tuple[LandmarkEvidence, ...] = ()
        self._evidence_input: tuple | None = None  # (alignment, query, obs) of the latest frame, until read

    @classmethod
    def from_weights(cls, path=None, config: PriorConfig | None = None) -> LanguageReasoner:
        from robot_nav.language.vision import LanguageScorer

        return cls(LanguageScorer.from_weights(path), config)

    def reset(self, instruction: str) -> None:
        self._instruction = instruction
        self._map = PriorMap(self.config)
        self._last_frame = (0.0, math.inf)
        self._last = None
        self._last_key = None
        self._evidence, self._evidence_input = (), None
        self.scorer.query(instruction)  # parse + encode once
        self._goal_spec = self._typed_goal(instruction) if self.config.goal_signal == "typed" else None

    def _room_class(self, phrase: str) -> int | None:
        """Index of the model's room class a room phrase names (vocabulary phrasings, then text cosine)."""
        from robot_nav.language.vocab import phrases_for

        rooms = tuple(getattr(self.scorer.meta, "room_classes", ()))
        words = phrase.lower().split()
        for i, name in enumerate(rooms):
            for ph in (name.replace("_", " "), *phrases_for(name, room=True)):
                w = ph.lower().split()
                w = w[1:] if w and w[0] in ("a", "an", "the") else w
                if w and words[-len(w) :] == w:
                    return i
        if not rooms:
            return None
        emb = self.scorer.text.encode([phrase, *(phrases_for(n, room=True)[0] for n in rooms)])
        sim = emb[1:] @ emb[0]
        k = int(np.argmax(sim))
        return k if float(sim[k]) >= self.config.room_match_similarity else None

    def _typed_goal(self, instruction: str) -> GoalSpec | None:
        """The goal channel's phrase set for goal_signal="typed"; None = the scorer's own goal margin."""
        from robot_nav.language.text import grounding_goal, is_room_phrase
        from robot_nav.language.vocab import phrases_for

        q = self.scorer.query(instruction)
        parsed = getattr(q, "parsed", None)
        if parsed is None or not all(hasattr(self.scorer, a) for a in ("model", "meta", "text")):
            return None  # a scorer without patch features (a test double): its own goal channel
        lm = grounding_goal(parsed)
        if lm is None:
            return None
        if is_room_phrase(lm.phrase):
            k = self._room_class(lm.phrase)
            if k is None:
                return None
            rooms = self.scorer.meta.room_classes
            emb = self.scorer.text.encode([phrases_for(n, room=True)[0] for n in rooms])
            return GoalSpec(lm.phrase, np.asarray(emb, np.float32), k, region=True)
        if lm is q.parsed.goal or lm.phrase not in q.phrases:
            return None  # the scorer's goal (phrase 0) already is this landmark
        return GoalSpec(lm.phrase, q.embeddings, q.phrases.index(lm.phrase), region=False)

    def _typed_margin(self, rgb: np.ndarray, spec: GoalSpec) -> tuple[np.ndarray, np.ndarray]:
        """Goal margin p_goal / (p_goal + best rival of `spec`) -> (per pixel (H, W), per patch (h, w))."""
        import torch
        import torch.nn.functional as F

        from robot_nav.language.vision import prepare_images

        model = self.scorer.model
        temp = self.scorer.config.temperature
        with torch.inference_mode():
            feats = model(prepare_images(rgb[None], model.config.image_size))  # (1, D, h, w)
            scale = 1.0 / temp if temp else float(model.scale())
            emb = torch.from_numpy(np.ascontiguousarray(spec.embeddings))
            p = (scale * torch.einsum("bdhw,kd->bkhw", feats, emb)).softmax(dim=1)[0]  # (K, h, w)
            g = p[spec.index]
            rival = torch.cat([p[: spec.index], p[spec.index + 1 :]]).amax(dim=0) if len(p) > 1 else 0 * g
            margin = g / (g + rival).clamp_min(1e-12)
            up = F.interpolate(margin[None, None], size=rgb.shape[:2], mode="bilinear", align_corners=False)
        return up[0, 0].clamp(0, 1).numpy(), margin.numpy()

    @property
    def parsed(self):
        return self.scorer.query(self._instruction or "").parsed

    def update(self, instruction: str, obs: Observation, grid_map: object) -> LanguagePrior:
        """Integrate `obs` (once per observation) and return the full prior on `grid_map`'s window.

        Resets when the instruction changes. Calling it again with the same observation object does not
        integrate the frame twice (so `prior` and `goal_confidence` can both be called per decision).
        """
        if instruction != self._instruction:
            self.reset(instruction)
        geometry = GridGeometry.of(grid_map)
        key = (id(obs), obs.stamp, geometry)
        if self._last is not None and self._last_key == key:
            return self._last
        self._map.ensure(geometry)
        frame_score = 0.0
        if obs.frame_ok:
            a = self.scorer.align(obs.rgb[None], instruction)
            s = a.s[0]
            use_margin = self.config.goal_signal == "margin" and a.goal_margin is not None
            use_margin = use_margin or (self.config.goal_signal == "typed" and a.goal_margin is not None)
            goal = a.goal_margin[0] if use_margin else a.goal[0]
            goal_patch = a.goal_margin_patch[0] if use_margin else a.goal_patch[0]
            if self._goal_spec is not None:
                goal, goal_patch = self._typed_margin(obs.rgb, self._goal_spec)
            if s.shape != obs.depth.shape:
                s = cv2.resize(s, obs.depth.shape[::-1], interpolation=cv2.INTER_LINEAR)
                goal = cv2.resize(goal, obs.depth.shape[::-1], interpolation=cv2.INTER_LINEAR)
            self._map.integrate(s, goal, obs.depth, obs.intrinsics, obs.T_base_camera, obs.odom)
            k = min(self.config.goal_top_k, goal_patch.size)
            flat = np.sort(goal_patch.ravel())
            frame_score = float(
                np.sort(a.s_patch[0].ravel())[-max(1, int(0.05 * a.s_patch[0].size)) :].mean()
            )
            self._last_frame = (float(flat[-k:].mean()), _goal_range(goal, obs, self.config))
            # computed when read (only instruction-progress tracking reads it)
            self._evidence, self._evidence_input = (), (a, self.scorer.query(instruction), obs)
        else:
            self._evidence, self._evidence_input = (), None
        conf, dist, xy, views = self._map.best_goal(obs.odom)
        region = self._goal_spec is not None and self._goal_spec.region
        grounding = GoalGrounding(conf, dist, xy, self._last_frame[0], self._last_frame[1], views, region)
        m = self._map
        # the map replaces these grids (fuse, rewindow) and never writes into them: the prior holds them
        # read-only instead of copying them
        grids = (m.value, m.confidence, m.goal_value, m.goal_confidence)
        for grid in grids:
            grid.setflags(write=False)
        self._last = LanguagePrior(geometry, *grids, grounding, frame_score)
        self._last_key = key
        return self._last

    @property
    def landmark_evidence(self) -> tuple[LandmarkEvidence, ...]:
        """Per landmark phrase of the instruction (goal first, then the others in order of mention): how
        clearly and how near the latest frame shows it (() before the first frame or after a dropped one).
        `robot_nav.agent.route` reads it to follow the instruction clause by clause."""
        if self._evidence_input is not None:
            self._evidence = _landmark_evidence(*self._evidence_input, self.config)
            self._evidence_input = None
        return self._evidence

    @property
    def goal_spec(self) -> GoalSpec | None:
        """The goal the typed goal signal grounds for the current instruction (None with "margin")."""
        return self._goal_spec

    @property
    def last(self) -> LanguagePrior | None:
        """The latest `update` result (for logging V_prior, goal map and grounding)."""
        return self._last

    def prior(self, instruction: str, obs: Observation, map_state: object) -> np.ndarray:
        """`Reasoner.prior`: V_prior (H, W) float32 in [0, 1] aligned with `map_state`."""
        return self.update(instruction, obs, map_state).value

    def goal_confidence(self, instruction: str, obs: Observation, map_state: object):
        """`Reasoner.goal_confidence` -> GoalSignal(confidence, distance [m], odom xy)."""
        g = self.update(instruction, obs, map_state).grounding
        conf = float(np.clip(g.confidence, 0.0, 1.0)) if math.isfinite(g.confidence) else 0.0
        # a room is a region to be in, not a point: no xy, so the agent never plans to a room "position"
        # (its blob's nearest cell is wherever the robot stands) and the stop rule's consistency test,
        # which is about a point that jumps, does not apply
        return GoalSignal(conf, g.distance, None if g.region else g.position, views=g.views)

    def frame_scores(self, images, instruction: str | None = None) -> np.ndarray:
        """Frame-level alignment (B,) of any images (B, 3, H, W), e.g. imagined frames."""
        return self.scorer.frame_scores(
            images, instruction if instruction is not None else (self._instruction or "")
        )


@dataclass(frozen=True, eq=False)
class GoalSpec:
    """Phrase set of the typed goal channel: the goal is row `index` of `embeddings`, the rest are rivals."""

    phrase: str  # the grounded landmark
    embeddings: np.ndarray  # (K, 384) float32 unit rows
    index: int  # row of the goal
    region: bool  # True: a room type against the other room types


def _goal_range(goal: np.ndarray, obs: Observation, cfg: PriorConfig) -> float:
    """Median horizontal range [m] of the pixels whose goal probability is within 80% of the frame's max."""
    d = obs.depth
    ok = np.isfinite(d) & (d >= cfg.min_depth)
    if not ok.any():
        return math.inf
    peak = float(goal[ok].max())
    if peak <= 0:
        return math.inf
    sel = ok & (goal >= 0.8 * peak)
    _, u = np.nonzero(sel)
    z = d[sel].astype(np.float64)
    x = (u - obs.intrinsics.cx) / obs.intrinsics.fx * z
    return float(np.median(np.hypot(x, z)))


def _landmark_evidence(a, query, obs: Observation, cfg: PriorConfig) -> tuple[LandmarkEvidence, ...]:
    """`LandmarkEvidence` of every landmark phrase of `query` in one frame from its alignment `a`."""
    margins = getattr(a, "landmark_margin_patch", None)
    if margins is None:
        return ()
    d = obs.depth.astype(np.float64)
    ok = np.isfinite(d) & (d >= cfg.min_depth)
    u = np.arange(d.shape[1], dtype=np.float64)[None, :]
    rng = np.where(ok, np.hypot((u - obs.intrinsics.cx) / obs.intrinsics.fx * d, d), np.nan)  # (H, W)
    out = []
    for k, phrase in enumerate(query.phrases[: margins.shape[1]]):
        m = margins[0, k]  # (h, w)
        top = np.sort(m.ravel())[-min(cfg.goal_top_k, m.size) :]
        peak = float(m.max())
        dist = math.inf
        if peak >= 0.5:
            up = cv2.resize(m.astype(np.float32), d.shape[::-1], interpolation=cv2.INTER_NEAREST)
            sel = ok & (up >= max(0.5, 0.8 * peak))
            if sel.any():
                dist = float(np.median(rng[sel]))
        out.append(LandmarkEvidence(phrase, float(top.mean()), dist, float((m >= 0.5).mean())))
    return tuple(out)


def _demo() -> int:
    intr = CameraIntrinsics.from_hfov(128, 128, 79.0)
    T = np.array([[0, 0, 1, 0.1], [-1, 0, 0, 0], [0, -1, 0, 0.3], [0, 0, 0, 1]], dtype=np.float64)
    depth = np.full((128, 128), 2.0, np.float32)
    s = np.zeros((128, 128), np.float32)
    s[60:68, 60:68] = 1.0
    geo = GridGeometry(0.05, (-5.0, -5.0), (200, 200))
    v, c = splat_frame(s, depth, intr, T, Pose2D(0, 0, 0), geo, rays=False)
    iy, ix = np.unravel_index(np.argmax(v * c), v.shape)
    print(
        f"peak value {v[iy, ix]:.2f} at odom ({-5 + (ix + 0.5) * 0.05:.2f}, {-5 + (iy + 0.5) * 0.05:.2f}) m"
    )
    return 0


if __name__ == "__main__":
    sys.exit(_demo())
