"""Depth-aware splatting of per-pixel values onto a fixed egocentric grid (VISTAv2's projection Pi).

Every pixel of an (imagined) frame with a valid depth is back-projected with the camera intrinsics and
`T_base_camera` into the imagined base pose c_tau, moved into the *egocentric* frame (base_link of the robot
at decision time, x forward, y left) and splatted with bilinear weights onto an `EgoGridConfig` grid
(80 x 80 cells over a 12 m window centred on the robot, as in the paper). Per cell the value is the
weight-normalised mean of the pixels that landed there; cells no pixel reached are masked (outside the
field of view). A light morphological closing (OpenCV, disk of the robot's footprint radius) fills the
gaps between the sparse far-range pixels and gives every value the robot's footprint.

`floor_view(intrinsics, T_base_camera)` is the camera's floor geometry: how far ahead of its own pose a
camera of that height / pitch / vertical field of view first sees the floor (the blind zone) and how far
it sees it. For the shipped robot (optical centre 0.90 m up, 0.045 m ahead of base_link, no pitch, 79 deg
vertical field of view) the floor is first seen 1.09 m ahead of the camera (1.14 m ahead of base_link):
a value read at an imagined pose x_tau, or anywhere within ~1.1 m of it, was never observed by that
pose's own frame (docs/imagination_decisions.md).

    python -c "from robot_nav.value.projection import EgoGridConfig; print(EgoGridConfig())"
    python -c "from robot_nav.robot.spec import load_robot_spec as L; from robot_nav.value.projection \
import floor_view; s = L(); print(floor_view(s.intrinsics, s.T_base_camera))"
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from robot_nav.errors import ConfigError
from robot_nav.robot.types import CameraIntrinsics, Pose2D


@dataclass(frozen=True)
class EgoGridConfig:
    cells: int = 80  # [cells] per side of the square egocentric grid
    size: float = 12.0  # [m] side of the window, centred on the robot
    min_weight: float = 0.05  # [-] summed bilinear weight below which a cell counts as unobserved
    footprint_radius: float = 0.18  # [m] disk radius of the morphological closing (robot footprint)
    max_range: float = 5.5  # [m] pixels farther than this (horizontally) are not splatted

    def __post_init__(self) -> None:
        if not (isinstance(self.cells, int) and self.cells >= 2):
            raise ConfigError(f"EgoGridConfig.cells must be an int >= 2, got {self.cells!r}")
        for name in ("size", "min_weight", "max_range"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"EgoGridConfig.{name} must be finite and > 0, got {value!r}")
        if not (math.isfinite(self.footprint_radius) and self.footprint_radius >= 0):
            raise ConfigError(
                f"EgoGridConfig.footprint_radius must be finite and >= 0, got {self.footprint_radius!r}"
            )

    @property
    def resolution(self) -> float:  # [m] per cell
        return self.size / self.cells

    def cell_centres(self) -> np.ndarray:
        """(cells, cells, 2) egocentric (x, y) [m] of the cell centres, indexed [iy, ix]."""
        c = (np.arange(self.cells) + 0.5) * self.resolution - 0.5 * self.size
        xx, yy = np.meshgrid(c, c)
        return np.stack([xx, yy], axis=-1)


@dataclass(frozen=True)
class FloorView:
    """Where a camera sees a flat floor (base_link on the floor, z up): from `floor_view`."""

    height: float  # [m] optical centre above the floor
    ahead: float  # [m] optical centre ahead of base_link (x)
    pitch_down: float  # [rad] optical axis below the horizontal (0: level)
    vfov: float  # [rad] vertical field of view (bottom edge to top edge of the image)
    blind: float  # [m] horizontal distance camera -> nearest floor point in view (centre of the bottom edge)
    far: float  # [m] farthest floor point in view (centre of the top edge; inf when it looks above horizon)

    @property
    def blind_from_base(self) -> float:  # [m] the blind zone measured from base_link
        return self.ahead + self.blind


def floor_view(k: CameraIntrinsics, T_base_camera: np.ndarray) -> FloorView:
    """The floor geometry of a camera with intrinsics `k` at `T_base_camera` (REP-103 optical frame in
    base_link, base_link on the floor): the nearest and farthest floor points seen along the image's centre
    column. A camera of height h whose lowest ray points alpha below the horizontal first sees the floor
    h / tan(alpha) ahead (alpha = pitch + the lower half of the vertical field of view)."""
    T = np.asarray(T_base_camera, dtype=np.float64).reshape(4, 4)
    R, t = T[:3, :3], T[:3, 3]
    h = float(t[2])
    axis = R @ np.array([0.0, 0.0, 1.0])
    down = R @ np.array([0.0, 1.0, 0.0])  # the image's "down" direction in base_link
    ahead = axis[:2] if math.hypot(axis[0], axis[1]) > 1e-9 else -down[:2]  # the camera's horizontal heading
    ahead = ahead / math.hypot(ahead[0], ahead[1])
    pitch = math.atan2(-axis[2], float(axis[:2] @ ahead))

    def down_angle(v: float) -> float:  # angle below the horizontal of the centre-column ray at row v,
        ray = R @ np.array(
            [0.0, (v - k.cy) / k.fy, 1.0]
        )  # measured from the heading (> 90 deg: past vertical)
        return math.atan2(-ray[2], float(ray[:2] @ ahead))

    low, high = down_angle(k.height - 0.5), down_angle(-0.5)  # bottom and top image edges
    blind = h / math.tan(low) if 1e-9 < low < 0.5 * math.pi else math.inf
    if low >= 0.5 * math.pi:  # its lowest ray points straight down or beyond: the floor below is seen
        blind = 0.0
    far = h / math.tan(high) if 1e-9 < high < 0.5 * math.pi else (0.0 if high >= 0.5 * math.pi else math.inf)
    return FloorView(h, float(t[0]), pitch, low - high, blind, far)


def _bilinear_corners(
    x0: np.ndarray, y0: np.ndarray, ax: np.ndarray, ay: np.ndarray, G: int
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """The 4 cells around points (x0 + ax, y0 + ay): (ix, iy, bilinear weight, inside the G x G grid)."""
    out = []
    for dx, dy, w in (
        (0, 0, (1 - ax) * (1 - ay)),
        (1, 0, ax * (1 - ay)),
        (0, 1, (1 - ax) * ay),
        (1, 1, ax * ay),
    ):
        xi, yi = x0 + dx, y0 + dy
        out.append((xi, yi, w, (xi >= 0) & (xi < G) & (yi >= 0) & (yi < G)))
    return out


def scale_intrinsics(k: CameraIntrinsics, width: int, height: int) -> CameraIntrinsics:
    """Intrinsics of the same camera resampled to (width, height) px (pixel-centre convention)."""
    sx, sy = width / k.width, height / k.height
    return CameraIntrinsics(
        width, height, k.fx * sx, k.fy * sy, (k.cx + 0.5) * sx - 0.5, (k.cy + 0.5) * sy - 0.5, k.near, k.far
    )


def pixel_rays(k: CameraIntrinsics) -> np.ndarray:
    """(H, W, 3) optical-frame rays [(u - cx) / fx, (v - cy) / fy, 1] (z-depth scaling)."""
    u, v = np.meshgrid(np.arange(k.width, dtype=np.float64), np.arange(k.height, dtype=np.float64))
    return np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], axis=-1)


def points_in_base(depth: np.ndarray, k: CameraIntrinsics, T_base_camera: np.ndarray) -> np.ndarray:
    """depth (..., H, W) [m] z-depth -> (..., H, W, 3) points in base_link [m] (x fwd, y left, z up)."""
    if depth.shape[-2:] != (k.height, k.width):
        raise ValueError(f"depth of shape {depth.shape} does not match intrinsics {k.width}x{k.height}")
    rays = pixel_rays(k)  # (H, W, 3)
    T = np.asarray(T_base_camera, dtype=np.float64).reshape(4, 4)
    p_cam = depth[..., None] * rays  # (..., H, W, 3)
    return p_cam @ T[:3, :3].T + T[:3, 3]


def _disk(radius_cells: int) -> np.ndarray:
    r = max(int(radius_cells), 0)
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))


def splat(
    values: np.ndarray,
    depth: np.ndarray,
    poses_ego: np.ndarray,
    intrinsics: CameraIntrinsics,
    T_base_camera: np.ndarray,
    grid: EgoGridConfig,
    valid: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear splatting of N frames onto the egocentric grid.

    values (N, H, W) per-pixel values; depth (N, H, W) [m]; poses_ego (N, 3) the imagined base pose c_tau of
    each frame in the egocentric frame (see `relative_poses`); valid (N, H, W) optional pixel mask.
    Returns (value (N, G, G) float32 — weight-normalised, closed with the footprint disk, 0 where masked,
    observed (N, G, G) bool — cells some pixel reached, closed with the same disk).
    """
    values = np.asarray(values, dtype=np.float64)
    depth = np.asarray(depth, dtype=np.float64)
    if values.shape != depth.shape or values.ndim != 3:
        raise ValueError(f"values {values.shape} and depth {depth.shape} must both be (N, H, W)")
    n = values.shape[0]
    poses_ego = np.asarray(poses_ego, dtype=np.float64).reshape(n, 3)
    pts = points_in_base(depth, intrinsics, T_base_camera)  # (N, H, W, 3) in the imagined base frame
    ok = np.isfinite(depth) & (depth > intrinsics.near) & np.isfinite(values)
    ok &= np.hypot(pts[..., 0], pts[..., 1]) <= grid.max_range
    if valid is not None:
        ok &= np.asarray(valid, dtype=bool)
    c, s = np.cos(poses_ego[:, 2]), np.sin(poses_ego[:, 2])  # (N,)
    ex = c[:, None, None] * pts[..., 0] - s[:, None, None] * pts[..., 1] + poses_ego[:, 0, None, None]
    ey = s[:, None, None] * pts[..., 0] + c[:, None, None] * pts[..., 1] + poses_ego[:, 1, None, None]
    G, res = grid.cells, grid.resolution
    fx = (ex + 0.5 * grid.size) / res - 0.5  # continuous cell coordinates (cell centres at integers)
    fy = (ey + 0.5 * grid.size) / res - 0.5
    frame = np.broadcast_to(np.arange(n)[:, None, None], fx.shape)
    fx, fy, v, frame = fx[ok], fy[ok], values[ok], frame[ok]
    x0, y0 = np.floor(fx).astype(np.int64), np.floor(fy).astype(np.int64)
    ax, ay = fx - x0, fy - y0
    acc_w = np.zeros(n * G * G)
    acc_v = np.zeros(n * G * G)
    for xi, yi, w, inside in _bilinear_corners(x0, y0, ax, ay, G):
        idx = (frame[inside] * G + yi[inside]) * G + xi[inside]
        acc_w += np.bincount(idx, weights=w[inside], minlength=n * G * G)
        acc_v += np.bincount(idx, weights=w[inside] * v[inside], minlength=n * G * G)
    acc_w, acc_v = acc_w.reshape(n, G, G), acc_v.reshape(n, G, G)
    observed = acc_w >= grid.min_weight
    value = np.where(observed, acc_v / np.maximum(acc_w, 1e-12), 0.0).astype(np.float32)
    r = math.ceil(grid.footprint_radius / res) if grid.footprint_radius > 0 else 0
    if r > 0:
        kernel = _disk(r)
        for i in range(n):
            m = observed[i].astype(np.uint8)
            grown = cv2.morphologyEx(m, cv2.MORPH_CLOSE, kernel).astype(bool)  # gaps between far pixels
            closed = cv2.morphologyEx(value[i], cv2.MORPH_CLOSE, kernel)  # >= value (closing is extensive)
            value[i] = np.where(grown, closed, 0.0)
            observed[i] = grown
    return value, observed


def sample_ego(grid_values: np.ndarray, observed: np.ndarray, xy_ego: np.ndarray, grid: EgoGridConfig):
    """Bilinear lookup of a (G, G) egocentric map at egocentric points (T, 2); unobserved cells count 0.

    Returns (T,) values; points outside the window are 0.
    """
    G, res = grid.cells, grid.resolution
    xy = np.asarray(xy_ego, dtype=np.float64).reshape(-1, 2)
    fx = (xy[:, 0] + 0.5 * grid.size) / res - 0.5
    fy = (xy[:, 1] + 0.5 * grid.size) / res - 0.5
    x0, y0 = np.floor(fx).astype(np.int64), np.floor(fy).astype(np.int64)
    ax, ay = fx - x0, fy - y0
    vals = np.where(observed, grid_values, 0.0)
    out = np.zeros(len(xy))
    for xi, yi, w, inside in _bilinear_corners(x0, y0, ax, ay, G):
        out[inside] += w[inside] * vals[yi[inside], xi[inside]]
    return out


def ego_from_map(grid_map: np.ndarray, map_state: object, ego: Pose2D, grid: EgoGridConfig) -> np.ndarray:
    """Resample an odom-frame grid aligned with `map_state` (e.g. V_prior) onto the egocentric grid
    (nearest cell; 0 outside the map)."""
    centres = grid.cell_centres()  # (G, G, 2) ego
    c, s = math.cos(ego.yaw), math.sin(ego.yaw)
    ox = ego.x + c * centres[..., 0] - s * centres[..., 1]
    oy = ego.y + s * centres[..., 0] + c * centres[..., 1]
    return np.asarray(
        map_state.sample(grid_map, np.stack([ox, oy], axis=-1), fill=0.0),  # type: ignore[attr-defined]
        dtype=np.float32,
    )
