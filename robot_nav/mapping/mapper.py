"""Occupancy / explored / navigable / frontier grids in the odom frame, from depth + noisy odometry only.

One `Mapper.update(observation)` call:

1. back-projects the metric z-depth image with the pinhole intrinsics and `T_base_camera` into base_link,
   then into the odom frame with the (noisy) odometry pose — vectorised numpy, no per-pixel loop;
2. marks obstacle hits: points whose height above the floor is inside `[obstacle_z_min, obstacle_z_max]`
   and whose horizontal range is <= `max_range` + footprint (log-odds evidence, so that noise and moved
   things clear); the nearest hits of adjacent columns are joined by line drawing, so that walls seen at
   grazing angles have no holes;
3. marks explored free space: per image column the free range is the distance to the nearest obstacle
   point of that column, or — when the column sees no obstacle — the farthest distance up to which the
   column's rays are known to stay inside the floor-to-band-top slab (floor returns, band exits and
   no-return pixels), clipped to `max_range`; the visible fan (camera + one vertex per column) is filled
   with one `cv2.fillPoly` call. All of the fan becomes explored, but cells nearer than where a column's
   steepest ray reaches `obstacle_z_min` (the blind zone below the camera) get no free evidence, so an
   obstacle seen from afar is not erased when the robot comes close;
4. navigable = explored, not obstacle, not within `robot_radius` (+ `inflation`) of an obstacle
   (`cv2.dilate` with a disk), plus the *trail*: the cells within `trail_radius` of the odometry path the
   robot has driven. The robot was there, so in the odom frame the way back exists even when drifted
   re-observations of a door frame (heading drift, no loop closure) later narrow the gap below twice the
   inflation; without the trail, the rooms behind such a door drop out of the reachable map;
5. frontiers = explored free cells (not obstacle, at least `frontier_clearance` from one) 4-adjacent to
   unexplored cells, grouped with `cv2.connectedComponentsWithStats`, components smaller than
   `min_frontier_cells` dropped. Frontier cells need not be navigable: the boundary of what was seen often
   lies inside the inflated zone (door gaps, rays ending beside furniture), and the planner reaches such a
   frontier through the nearest reachable navigable cell (`PlannerConfig.frontier_approach`). With
   `frontier_on_free=False` only navigable cells count (8-adjacency).

Grids are indexed `[iy, ix]`; `origin` is the odom-frame (x, y) of the corner of cell (0, 0), the same
convention as `robot_nav.scenes.navgrid.NavGrid`. The window grows (by `grow_chunk` metres) when the
robot's sensing disk would leave it, so `origin` and `shape` can change between snapshots; every
`MapState` carries its own geometry.

    python -c "from robot_nav.mapping import Mapper, MapperConfig; print(MapperConfig())"
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from robot_nav.errors import ConfigError
from robot_nav.robot.types import CameraIntrinsics, Observation, Pose2D


@dataclass(frozen=True)
class MapperConfig:
    resolution: float = 0.05  # [m] cell edge length
    initial_size: float = 12.0  # [m] edge of the square window allocated at the first update
    grow_chunk: float = 4.0  # [m] the window grows by at least this much on the side it is left
    max_size: float = 200.0  # [m] largest allowed window edge (a guard against runaway odometry)
    floor_z: float = 0.0  # [m] height of the floor in base_link (0 when base_link sits on the floor)
    obstacle_z_min: float = 0.10  # [m] above the floor: lower edge of the obstacle height band
    obstacle_z_max: float = 1.50  # [m] above the floor: upper edge of the obstacle height band
    max_range: float = 5.0  # [m] horizontal range beyond which depth is not used
    min_depth: float = 0.05  # [m] depth below this (and 0) is an invalid pixel
    robot_radius: float = 0.18  # [m] footprint radius used to dilate obstacles
    inflation: float = 0.03  # [m] safety margin added to robot_radius for the navigable grid
    log_odds_hit: float = 0.85  # [-] evidence added to a cell with an obstacle return
    log_odds_free: float = -0.4  # [-] evidence added to a cell seen free
    log_odds_min: float = -2.0  # [-] clamp
    log_odds_max: float = 3.5  # [-] clamp
    occupied_threshold: float = 0.5  # [-] log-odds above which a cell is an obstacle
    min_frontier_cells: int = 6  # [cells] frontier components smaller than this are dropped
    connect_gap: float = 0.3  # [m] nearest obstacle points of adjacent columns closer than this are joined
    gain_radius: float = (
        1.0  # [m] half-width of the square around a frontier target whose unexplored area is its gain
    )
    frontier_on_free: bool = True  # frontiers on explored free cells (False: navigable cells only)
    frontier_clearance: float = 0.10  # [m] free frontier cells at least this far from obstacle cells
    trail_radius: float = 0.05  # [m] cells this close to the odometry path driven stay navigable (< 0: off)

    def __post_init__(self) -> None:
        positive = ("resolution", "initial_size", "grow_chunk", "max_size", "max_range", "gain_radius")
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"MapperConfig.{name} must be finite and > 0, got {value!r}")
        if not (math.isfinite(self.frontier_clearance) and self.frontier_clearance >= 0.0):
            raise ConfigError(
                f"MapperConfig.frontier_clearance must be finite and >= 0, got {self.frontier_clearance!r}"
            )
        for name in ("floor_z", "obstacle_z_min", "obstacle_z_max", "min_depth", "robot_radius", "inflation"):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ConfigError(f"MapperConfig.{name} must be finite, got {value!r}")
        if self.obstacle_z_max <= self.obstacle_z_min:
            raise ConfigError(
                f"MapperConfig.obstacle_z_max ({self.obstacle_z_max}) must exceed "
                f"obstacle_z_min ({self.obstacle_z_min})"
            )
        if self.robot_radius < 0 or self.inflation < 0 or self.min_depth < 0:
            raise ConfigError(
                "MapperConfig.robot_radius, inflation and min_depth must be >= 0, got "
                f"{self.robot_radius!r}, {self.inflation!r}, {self.min_depth!r}"
            )
        if self.initial_size > self.max_size:
            raise ConfigError(
                f"MapperConfig.initial_size {self.initial_size} exceeds max_size {self.max_size}"
            )
        if not (self.log_odds_hit > 0 > self.log_odds_free):
            raise ConfigError(
                f"MapperConfig needs log_odds_hit > 0 > log_odds_free, got {self.log_odds_hit}, "
                f"{self.log_odds_free}"
            )
        if not (self.log_odds_min < self.occupied_threshold < self.log_odds_max):
            raise ConfigError(
                f"MapperConfig.occupied_threshold {self.occupied_threshold} must lie in "
                f"({self.log_odds_min}, {self.log_odds_max})"
            )
        if self.min_frontier_cells < 1:
            raise ConfigError(f"MapperConfig.min_frontier_cells must be >= 1, got {self.min_frontier_cells}")


@dataclass(frozen=True, eq=False)
class Frontier:
    """One connected frontier component (explored free cells bordering unexplored space; see module doc)."""

    id: int  # index in MapState.frontiers (stable only within one snapshot)
    cells: np.ndarray  # (N, 2) int, [iy, ix] of the member cells
    centroid: tuple[float, float]  # [m] odom (x, y) mean of the member cells
    target: tuple[float, float]  # [m] odom (x, y) of the member cell nearest the centroid
    size: int  # [cells] number of member cells
    gain: float  # [m^2] unexplored area in the square of half-width MapperConfig.gain_radius around `target`


@dataclass(frozen=True, eq=False)
class MapState:
    """A read-only snapshot of the map after one update. All grids are (H, W) bool, indexed [iy, ix]."""

    resolution: float  # [m]
    origin: tuple[float, float]  # [m] odom (x, y) of the corner of cell (0, 0)
    explored: np.ndarray  # seen (free or obstacle) at least once
    obstacle: np.ndarray  # occupied (log-odds above threshold)
    navigable: np.ndarray  # explored, free, and farther than robot_radius + inflation from obstacles
    frontiers: tuple[Frontier, ...]
    pose: Pose2D  # odom pose of base_link at this update
    step: int  # number of updates integrated so far (1 after the first)
    clearance: np.ndarray = field(repr=False)  # (H, W) float32 [m] distance to the nearest obstacle cell
    trail: np.ndarray | None = field(default=None, repr=False)  # (H, W) bool: on the driven odom path

    @property
    def shape(self) -> tuple[int, int]:
        return self.explored.shape  # type: ignore[return-value]

    @property
    def explored_area(self) -> float:  # [m^2]
        return float(self.explored.sum()) * self.resolution**2

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) odom (x, y) [m] -> (..., 2) int [iy, ix] (may be outside the grid)."""
        xy = np.asarray(xy, dtype=np.float64)
        ix = np.floor((xy[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        iy = np.floor((xy[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return np.stack([iy, ix], axis=-1)

    def cell_to_world(self, cells: np.ndarray) -> np.ndarray:
        """(..., 2) [iy, ix] -> (..., 2) odom (x, y) [m] of the cell centres."""
        cells = np.asarray(cells)
        x = self.origin[0] + (cells[..., 1] + 0.5) * self.resolution
        y = self.origin[1] + (cells[..., 0] + 0.5) * self.resolution
        return np.stack([x, y], axis=-1)

    def in_bounds(self, cells: np.ndarray) -> np.ndarray:
        cells = np.asarray(cells)
        h, w = self.shape
        return (cells[..., 0] >= 0) & (cells[..., 0] < h) & (cells[..., 1] >= 0) & (cells[..., 1] < w)

    def sample(self, grid: np.ndarray, xy: np.ndarray, fill: float = 0.0) -> np.ndarray:
        """Nearest-cell lookup of a grid aligned with this map at odom points (..., 2); `fill` outside."""
        if grid.shape[:2] != self.shape:
            raise ValueError(f"grid shape {grid.shape} is not aligned with the map shape {self.shape}")
        cells = self.world_to_cell(xy)
        inside = self.in_bounds(cells)
        out = np.full(cells.shape[:-1], fill, dtype=np.float64)
        out[inside] = grid[cells[inside][:, 0], cells[inside][:, 1]]
        return out


def _disk(radius_cells: int) -> np.ndarray:
    r = max(int(radius_cells), 0)
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))


@dataclass(frozen=True, eq=False)
class _PixelRays:
    a: np.ndarray  # (H, W) (u - cx) / fx
    b: np.ndarray  # (H, W) (v - cy) / fy


class Mapper:
    """Integrates observations into odom-frame grids. Stateful; call `reset()` at episode start."""

    def __init__(self, config: MapperConfig | None = None) -> None:
        self.config = config or MapperConfig()
        self._rays: dict[CameraIntrinsics, _PixelRays] = {}
        self.reset()

    def reset(self) -> None:
        self._log_odds: np.ndarray | None = None  # (H, W) float32
        self._explored: np.ndarray | None = None  # (H, W) bool
        self._trail: np.ndarray | None = None  # (H, W) bool, cells on the odometry path driven
        self._last_xy: tuple[float, float] | None = None  # [m] odom position of the previous update
        self._origin = (0.0, 0.0)
        self._step = 0
        self._state: MapState | None = None

    @property
    def state(self) -> MapState | None:
        return self._state

    # ----------------------------------------------------------------------------------------- geometry
    def _pixel_rays(self, intr: CameraIntrinsics) -> _PixelRays:
        rays = self._rays.get(intr)
        if rays is None:
            u = np.arange(intr.width, dtype=np.float64)
            v = np.arange(intr.height, dtype=np.float64)
            uu, vv = np.meshgrid(u, v)  # (H, W)
            rays = _PixelRays((uu - intr.cx) / intr.fx, (vv - intr.cy) / intr.fy)
            self._rays[intr] = rays
        return rays

    def _ensure_window(self, x: float, y: float) -> None:
        """Allocate or grow the grids so the disk of radius max_range (+1 m) around (x, y) is inside."""
        cfg = self.config
        res = cfg.resolution
        reach = cfg.max_range + 1.0
        if self._log_odds is None:
            n = math.ceil(max(cfg.initial_size, 2 * reach) / res)
            self._origin = (x - n * res / 2.0, y - n * res / 2.0)
            self._log_odds = np.zeros((n, n), dtype=np.float32)
            self._explored = np.zeros((n, n), dtype=bool)
            self._trail = np.zeros((n, n), dtype=bool)
            return
        h, w = self._log_odds.shape
        x0, y0 = self._origin
        chunk = math.ceil(cfg.grow_chunk / res)
        need = math.ceil(reach / res)
        cx, cy = math.floor((x - x0) / res), math.floor((y - y0) / res)
        left = max(0, need - cx)
        bottom = max(0, need - cy)
        right = max(0, cx + need - (w - 1))
        top = max(0, cy + need - (h - 1))
        if not (left or bottom or right or top):
            return
        left, bottom, right, top = (max(v, chunk) if v else 0 for v in (left, bottom, right, top))
        new_w, new_h = w + left + right, h + bottom + top
        if max(new_w, new_h) * res > cfg.max_size:
            raise ConfigError(
                f"map window would grow to {max(new_w, new_h) * res:.1f} m > MapperConfig.max_size "
                f"{cfg.max_size} m (odometry pose ({x:.2f}, {y:.2f}) is far from the start)"
            )
        assert self._explored is not None
        self._log_odds = np.pad(self._log_odds, ((bottom, top), (left, right)))
        self._explored = np.pad(self._explored, ((bottom, top), (left, right)))
        assert self._trail is not None
        self._trail = np.pad(self._trail, ((bottom, top), (left, right)))
        self._origin = (x0 - left * res, y0 - bottom * res)

    # ------------------------------------------------------------------------------------------- update
    def update(self, obs: Observation, integrate: bool = True) -> MapState:
        """Integrate one observation; returns the new snapshot (also available as `state`). With
        `integrate=False` only the pose (and the driven trail) move: the depth is not mapped (the
        localizer does not trust the pose)."""
        cfg = self.config
        depth = np.asarray(obs.depth, dtype=np.float64)
        intr = obs.intrinsics
        if depth.shape != (intr.height, intr.width):
            raise ValueError(
                f"depth shape {depth.shape} does not match intrinsics {(intr.height, intr.width)}"
            )
        T = np.asarray(obs.T_base_camera, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ValueError(f"T_base_camera must be a finite 4x4 matrix, got shape {T.shape}")
        pose = obs.odom
        if not all(math.isfinite(v) for v in (pose.x, pose.y, pose.yaw)):
            raise ValueError(f"odometry pose must be finite, got {pose}")
        self._ensure_window(pose.x, pose.y)
        assert self._log_odds is not None and self._explored is not None
        if not integrate:
            self._add_trail(pose)
            self._step += 1
            self._state = self._snapshot(pose)
            return self._state
        res = cfg.resolution
        x0, y0 = self._origin
        h_grid, w_grid = self._log_odds.shape

        # Pixel rays in the odom frame: point(t) = cam + t * d, t = z-depth.      (H, W) arrays
        rays = self._pixel_rays(intr)
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        R_ob = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        R = R_ob @ T[:3, :3]  # camera optical -> odom rotation
        cam = R_ob @ T[:3, 3] + np.array([pose.x, pose.y, 0.0])  # camera centre in odom (z in base frame)
        dx = R[0, 0] * rays.a + R[0, 1] * rays.b + R[0, 2]
        dy = R[1, 0] * rays.a + R[1, 1] * rays.b + R[1, 2]
        dz = R[2, 0] * rays.a + R[2, 1] * rays.b + R[2, 2]
        dxy = np.hypot(dx, dy)  # horizontal length per unit depth

        finite = np.isfinite(depth)
        safe_depth = np.where(finite, depth, 0.0)
        valid = finite & (safe_depth > max(cfg.min_depth, 1e-6))
        no_return = valid & (safe_depth >= intr.far * 0.999)
        t = np.where(valid, np.minimum(safe_depth, intr.far), 0.0)
        cam_h = cam[2] - cfg.floor_z  # camera height above the floor
        z = cam_h + t * dz  # point height above the floor
        r = t * dxy  # horizontal range of the point
        # Obstacles are kept a footprint beyond max_range, so free space ending at max_range never touches
        # an unmapped obstacle.
        obstacle_range = cfg.max_range + cfg.robot_radius + cfg.inflation + cfg.resolution
        obstacle_px = (
            valid & ~no_return & (z >= cfg.obstacle_z_min) & (z <= cfg.obstacle_z_max) & (r <= obstacle_range)
        )
        # Free evidence along each ray: up to the point, but not past the top of the band.
        with np.errstate(divide="ignore", invalid="ignore"):
            t_exit = np.where(dz > 1e-9, (cfg.obstacle_z_max - cam_h) / dz, np.inf)
        t_exit = np.where(t_exit < 0, 0.0, t_exit)
        r_free = np.where(valid, np.minimum(t, t_exit) * dxy, 0.0)
        col_free = r_free.max(axis=0)  # (W,)
        col_obst = np.where(obstacle_px, r, np.inf).min(axis=0)  # (W,)
        col_range = np.minimum(np.minimum(col_free, col_obst), cfg.max_range)  # (W,)
        # Blind zone: closer than where the steepest ray of a column reaches the band bottom, low obstacles
        # are not seen; cells there become explored but get no free evidence (obstacles seen before stay).
        with np.errstate(divide="ignore", invalid="ignore"):
            t_low = np.where(dz < -1e-9, (cfg.obstacle_z_min - cam_h) / dz, np.inf)
        t_low = np.where(t_low < 0, 0.0, t_low)
        col_near = np.minimum((t_low * dxy).min(axis=0), col_range)  # (W,)

        # Column azimuths from the principal row's rays (exact for a level camera).
        row = round(min(max(intr.cy, 0.0), intr.height - 1))
        az_x, az_y = dx[row], dy[row]
        norm = np.maximum(np.hypot(az_x, az_y), 1e-9)
        shift = 4

        def fill_fan(col_r: np.ndarray) -> np.ndarray:
            fan_x = cam[0] + col_r * az_x / norm
            fan_y = cam[1] + col_r * az_y / norm
            poly = np.stack([np.concatenate([[cam[0]], fan_x]), np.concatenate([[cam[1]], fan_y])], axis=-1)
            pix = np.round(((poly - np.array([x0, y0])) / res - 0.5) * (1 << shift)).astype(np.int32)
            out = np.zeros((h_grid, w_grid), dtype=np.uint8)
            cv2.fillPoly(out, [pix.reshape(-1, 1, 2)], 1, lineType=cv2.LINE_8, shift=shift)
            return out.astype(bool)

        fan = fill_fan(col_range)
        blind = fill_fan(col_near) if np.any(col_near > res) else np.zeros_like(fan)

        # Obstacle hits (one count per cell per frame).
        hit = np.zeros((h_grid, w_grid), dtype=np.uint8)
        if obstacle_px.any():
            px = cam[0] + t[obstacle_px] * dx[obstacle_px]
            py = cam[1] + t[obstacle_px] * dy[obstacle_px]
            ix = np.floor((px - x0) / res).astype(np.int64)
            iy = np.floor((py - y0) / res).astype(np.int64)
            inside = (ix >= 0) & (ix < w_grid) & (iy >= 0) & (iy < h_grid)
            hit[iy[inside], ix[inside]] = 1
            # Surfaces seen at grazing angles are sampled sparsely (one azimuth per column): join the nearest
            # obstacle points of neighbouring columns when they are close, so walls have no false gaps.
            nearest_row = np.argmin(np.where(obstacle_px, r, np.inf), axis=0)  # (W,)
            cols = np.arange(intr.width)
            has = obstacle_px[nearest_row, cols]
            tn = t[nearest_row, cols]
            nx = cam[0] + tn * dx[nearest_row, cols]
            ny = cam[1] + tn * dy[nearest_row, cols]
            pair = has[:-1] & has[1:] & (np.hypot(np.diff(nx), np.diff(ny)) <= cfg.connect_gap)
            if pair.any():
                ends = np.stack([np.stack([nx[:-1], ny[:-1]], -1), np.stack([nx[1:], ny[1:]], -1)], axis=1)[
                    pair
                ]
                seg = np.round(((ends - np.array([x0, y0])) / res - 0.5) * (1 << shift)).astype(np.int32)
                cv2.polylines(hit, list(seg), False, 1, lineType=cv2.LINE_8, shift=shift)
        # The robot's own footprint is free and known.
        body = np.zeros((h_grid, w_grid), dtype=np.uint8)
        rc = (
            round((pose.x - x0) / res - 0.5),
            round((pose.y - y0) / res - 0.5),
        )
        cv2.circle(body, rc, max(round(cfg.robot_radius / res), 1), 1, thickness=-1)

        hit_b = hit.astype(bool)
        near_hit = cv2.dilate(hit, np.ones((3, 3), np.uint8)).astype(bool)
        body_b = body.astype(bool)
        free_b = (fan & ~blind & ~near_hit) | (body_b & ~hit_b)
        lo = self._log_odds
        lo[free_b] += cfg.log_odds_free
        lo[hit_b] += cfg.log_odds_hit
        np.clip(lo, cfg.log_odds_min, cfg.log_odds_max, out=lo)
        self._explored |= fan | hit_b | body_b
        self._add_trail(pose)
        self._step += 1
        self._state = self._snapshot(pose)
        return self._state

    def _add_trail(self, pose: Pose2D) -> None:
        """Mark the cells within trail_radius of the segment driven since the previous update."""
        cfg = self.config
        if cfg.trail_radius >= 0.0:
            assert self._trail is not None
            res, shift = cfg.resolution, 4
            x0, y0 = self._origin
            trail = np.zeros(self._trail.shape, dtype=np.uint8)
            prev = self._last_xy if self._last_xy is not None else (pose.x, pose.y)
            ends = np.array([prev, (pose.x, pose.y)])
            pix = np.round(((ends - np.array([x0, y0])) / res - 0.5) * (1 << shift)).astype(np.int32)
            thick = 2 * round(cfg.trail_radius / res) + 1
            cv2.line(
                trail, tuple(pix[0]), tuple(pix[1]), 1, thickness=thick, lineType=cv2.LINE_8, shift=shift
            )
            self._trail |= trail.astype(bool)
        self._last_xy = (pose.x, pose.y)

    # ----------------------------------------------------------------------------------------- snapshot
    def _snapshot(self, pose: Pose2D) -> MapState:
        cfg = self.config
        assert self._log_odds is not None and self._explored is not None
        res = cfg.resolution
        explored = self._explored.copy()
        obstacle = self._log_odds > cfg.occupied_threshold
        obstacle_u8 = obstacle.astype(np.uint8)
        clearance = cv2.distanceTransform((1 - obstacle_u8), cv2.DIST_L2, 5).astype(np.float32) * res
        if not obstacle.any():
            clearance[:] = np.float32(1e6)
        radius_cells = math.ceil((cfg.robot_radius + cfg.inflation) / res - 1e-9)
        inflated = cv2.dilate(obstacle_u8, _disk(radius_cells)).astype(bool)
        navigable = explored & ~obstacle & ~inflated
        trail = None
        if cfg.trail_radius >= 0.0 and self._trail is not None:
            trail = self._trail.copy()
            navigable |= trail
        unknown_u8 = (~explored).astype(np.uint8)
        if cfg.frontier_on_free:
            # 4-adjacency: an 8-connected wall line cannot leak; the clearance keeps wall cells that lost
            # their obstacle evidence (and gaps too narrow to see through) from becoming frontiers
            cross = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
            free = explored & ~obstacle & (clearance >= cfg.frontier_clearance - 1e-6)
            frontier_mask = free & cv2.dilate(unknown_u8, cross).astype(bool)
        else:
            frontier_mask = navigable & cv2.dilate(unknown_u8, np.ones((3, 3), np.uint8)).astype(bool)
        frontiers = self._frontiers(frontier_mask, unknown_u8)
        for arr in (explored, obstacle, navigable, clearance, trail):
            if arr is not None:
                arr.setflags(write=False)
        return MapState(
            resolution=res,
            origin=self._origin,
            explored=explored,
            obstacle=obstacle,
            navigable=navigable,
            frontiers=frontiers,
            pose=pose,
            step=self._step,
            clearance=clearance,
            trail=trail,
        )

    def _frontiers(self, frontier_mask: np.ndarray, unknown_u8: np.ndarray) -> tuple[Frontier, ...]:
        cfg = self.config
        res = cfg.resolution
        if not frontier_mask.any():
            return ()
        n, labels, stats, _ = cv2.connectedComponentsWithStats(frontier_mask.astype(np.uint8), connectivity=8)
        keep = [i for i in range(1, n) if stats[i, cv2.CC_STAT_AREA] >= cfg.min_frontier_cells]
        if not keep:
            return ()
        integral = cv2.integral(unknown_u8)  # (H+1, W+1)
        h, w = unknown_u8.shape
        g = math.ceil(cfg.gain_radius / res)
        ys, xs = np.nonzero(labels)
        lab = labels[ys, xs]
        order = np.argsort(lab, kind="stable")
        ys, xs, lab = ys[order], xs[order], lab[order]
        bounds = np.searchsorted(lab, np.arange(n + 1))
        out: list[Frontier] = []
        x0, y0 = self._origin
        for comp in keep:
            cy_, cx_ = ys[bounds[comp] : bounds[comp + 1]], xs[bounds[comp] : bounds[comp + 1]]
            cells = np.stack([cy_, cx_], axis=-1)
            mx, my = float(cx_.mean()), float(cy_.mean())
            k = int(np.argmin((cx_ - mx) ** 2 + (cy_ - my) ** 2))
            ty, tx = int(cy_[k]), int(cx_[k])
            ya, yb = max(ty - g, 0), min(ty + g + 1, h)
            xa, xb = max(tx - g, 0), min(tx + g + 1, w)
            unknown_cells = integral[yb, xb] - integral[ya, xb] - integral[yb, xa] + integral[ya, xa]
            out.append(
                Frontier(
                    id=len(out),
                    cells=cells,
                    centroid=(x0 + (mx + 0.5) * res, y0 + (my + 0.5) * res),
                    target=(x0 + (tx + 0.5) * res, y0 + (ty + 0.5) * res),
                    size=len(cells),
                    gain=float(unknown_cells) * res * res,
                )
            )
        return tuple(out)
