"""Navigable occupancy grid of a scene and geodesic distances on it (fast marching, scikit-fmm).

`build_navgrid(spec, robot_radius)` rasterises the floor polygon, the walls (door openings left free) and
the footprints of the objects that block the floor (OpenCV `fillPoly`), then erodes the free space by the
robot radius (OpenCV distance transform). A cell is free when a disc of the robot radius centred on the
cell centre touches no obstacle and stays on the floor.

Geodesics: `geodesic_field(goal)` solves the eikonal equation |grad T| = 1 on the free cells with
scikit-fmm (first-order fast marching, sub-cell initialisation at the goal point), so distances are
Euclidean-consistent rather than 8-connected-Dijkstra-biased; unreachable cells are `inf`.
`shortest_path(a, b)` descends the field cell by cell and then shortens the chain by line-of-sight
(string pulling) on the free grid.

    python -c "from robot_nav.scenes.registry import load_named_spec; from robot_nav.scenes.navgrid import \
build_navgrid; g = build_navgrid(load_named_spec('apt_demo'), 0.18); print(g.free.shape, g.free.mean())"
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, field

import cv2
import numpy as np
import skfmm

from robot_nav.errors import SceneError
from robot_nav.scenes.furniture_table import blocks_floor
from robot_nav.scenes.spec import SceneSpec, Wall

_GRID_CACHE_SIZE = 32


@dataclass(frozen=True, eq=False)
class NavGrid:
    resolution: float  # [m] cell side
    origin: tuple[float, float]  # [m] (x0, y0) of the corner of cell (0, 0); cell (iy, ix) spans x0+ix*res..
    free: np.ndarray  # (H, W) bool, indexed [iy, ix]: robot centre may be there
    obstacle: np.ndarray  # (H, W) bool: walls/objects/outside-floor before dilation by the robot radius
    robot_radius: float = 0.0  # [m] the dilation used
    spec_hash: str = ""  # hash of the SceneSpec it was built from
    snap_radius: float = 0.3  # [m] geodesic queries move endpoints up to this far onto the nearest free cell
    _fields: OrderedDict = field(default_factory=OrderedDict, repr=False)  # goal cell -> field cache

    def __post_init__(self) -> None:
        if not (self.resolution > 0 and math.isfinite(self.resolution)):
            raise SceneError(f"resolution: must be a positive number, got {self.resolution!r}")
        if self.free.ndim != 2 or self.free.dtype != bool:
            raise SceneError(f"free: must be a 2-D bool array, got {self.free.dtype} {self.free.shape}")
        if self.obstacle.shape != self.free.shape:
            raise SceneError(f"obstacle: shape {self.obstacle.shape} differs from free {self.free.shape}")

    # -- coordinates ----------------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        return self.free.shape  # type: ignore[return-value]

    def world_to_cell(self, xy: np.ndarray | tuple[float, float]) -> np.ndarray:
        """(..., 2) [m] -> (..., 2) int (ix, iy) of the containing cell (may lie outside the grid)."""
        p = np.asarray(xy, dtype=float)
        return np.floor((p - np.asarray(self.origin)) / self.resolution).astype(int)

    def cell_to_world(self, ixy: np.ndarray | tuple[int, int]) -> np.ndarray:
        """(..., 2) int (ix, iy) -> (..., 2) [m] cell centre."""
        c = np.asarray(ixy, dtype=float)
        return np.asarray(self.origin) + (c + 0.5) * self.resolution

    def _inside(self, ix: int, iy: int) -> bool:
        h, w = self.free.shape
        return 0 <= ix < w and 0 <= iy < h

    def is_navigable(self, xy: np.ndarray | tuple[float, float]) -> bool | np.ndarray:
        """True where the robot centre may be at `xy` [m]; (2,) -> bool, (N, 2) -> (N,) bool."""
        c = self.world_to_cell(xy)
        h, w = self.free.shape
        ix, iy = c[..., 0], c[..., 1]
        ok = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
        out = np.zeros(ok.shape, dtype=bool)
        out[ok] = self.free[iy[ok], ix[ok]]
        return bool(out) if out.ndim == 0 else out

    def nearest_free_cell(self, xy: tuple[float, float] | np.ndarray, max_dist: float | None = None):
        """(ix, iy) of the free cell nearest to `xy` within `max_dist` [m] (default snap_radius), or None."""
        max_dist = self.snap_radius if max_dist is None else max_dist
        ix, iy = (int(v) for v in self.world_to_cell(xy))
        if self._inside(ix, iy) and self.free[iy, ix]:
            return ix, iy
        r = math.ceil(max_dist / self.resolution)
        h, w = self.free.shape
        x0, x1, y0, y1 = max(ix - r, 0), min(ix + r + 1, w), max(iy - r, 0), min(iy + r + 1, h)
        if x0 >= x1 or y0 >= y1:
            return None
        sub = self.free[y0:y1, x0:x1]
        ys, xs = np.nonzero(sub)
        if len(xs) == 0:
            return None
        centres = self.cell_to_world(np.stack([xs + x0, ys + y0], axis=1))
        d = np.hypot(centres[:, 0] - xy[0], centres[:, 1] - xy[1])
        k = int(np.argmin(d))
        if d[k] > max_dist + 1e-9:
            return None
        return int(xs[k] + x0), int(ys[k] + y0)

    # -- connectivity ---------------------------------------------------------------------------------
    def components(self) -> tuple[int, np.ndarray]:
        """(number of free components, (H, W) int32 labels; 0 = not free), 8-connected."""
        n, labels = cv2.connectedComponents(self.free.astype(np.uint8), connectivity=8)
        return n - 1, labels

    def largest_component(self) -> np.ndarray:
        """(H, W) bool mask of the largest 8-connected free component (all False if nothing is free)."""
        n, labels = self.components()
        if n == 0:
            return np.zeros_like(self.free)
        counts = np.bincount(labels.ravel())[1:]
        return labels == (1 + int(np.argmax(counts)))

    @property
    def free_area_m2(self) -> float:
        return float(self.free.sum()) * self.resolution**2

    # -- geodesics ------------------------------------------------------------------------------------
    def geodesic_field(self, goal_xy: tuple[float, float] | np.ndarray) -> np.ndarray:
        """(H, W) float [m]: geodesic distance of every cell centre to `goal_xy`; inf = unreachable.

        A goal off the free space is snapped to the nearest free cell within `snap_radius` (all inf if none).
        """
        goal = np.asarray(goal_xy, dtype=float).reshape(2)
        cell = self.nearest_free_cell(goal)
        if cell is None:
            return np.full(self.free.shape, np.inf)
        gx, gy = (float(v) for v in goal)
        if not self.free[cell[1], cell[0]] or not bool(self.is_navigable(goal)):
            gx, gy = (float(v) for v in self.cell_to_world(cell))
        key = (round(gx, 4), round(gy, 4))
        if key in self._fields:
            self._fields.move_to_end(key)
            return self._fields[key]
        fld = self._solve(gx, gy)
        fld.setflags(write=False)
        self._fields[key] = fld
        while len(self._fields) > 16:
            self._fields.popitem(last=False)
        return fld

    def _solve(self, gx: float, gy: float) -> np.ndarray:
        h, w = self.free.shape
        res = self.resolution
        xs = self.origin[0] + (np.arange(w) + 0.5) * res
        ys = self.origin[1] + (np.arange(h) + 0.5) * res
        dist_goal = np.hypot(xs[None, :] - gx, ys[:, None] - gy)  # (H, W) [m]
        r0 = 0.75 * res  # zero level set: a small circle around the goal point (sub-cell initialisation)
        phi = np.ma.MaskedArray(dist_goal - r0, mask=~self.free)
        out = np.full((h, w), np.inf)
        try:
            d = skfmm.distance(phi, dx=res)
        except ValueError:  # no zero contour inside the free space
            return out
        d_filled = np.ma.filled(d.astype(float), np.inf)
        reach = self.free & ~np.ma.getmaskarray(d)
        out[reach] = d_filled[reach] + r0
        inner = reach & (dist_goal <= r0)
        out[inner] = dist_goal[inner]
        # Cells not connected to the goal cell keep finite values from other zero contours only if the
        # circle intersects them; restrict to the goal's component.
        _n, labels = cv2.connectedComponents(self.free.astype(np.uint8), connectivity=8)
        gix, giy = (int(v) for v in self.world_to_cell((gx, gy)))
        if self._inside(gix, giy) and labels[giy, gix] > 0:
            out[labels != labels[giy, gix]] = np.inf
        return out

    def geodesic_distance(
        self, a_xy: tuple[float, float] | np.ndarray, b_xy: tuple[float, float] | np.ndarray
    ) -> float:
        """Geodesic distance [m] from `a_xy` to `b_xy` (inf if unreachable or off the free space)."""
        fld = self.geodesic_field(b_xy)
        cell = self.nearest_free_cell(a_xy)
        if cell is None:
            return math.inf
        v = float(fld[cell[1], cell[0]])
        if not math.isfinite(v):
            return math.inf
        centre = self.cell_to_world(cell)
        # distance of a to the cell centre is below one cell; correct with the local field gradient
        return max(v + _offset_correction(fld, cell, np.asarray(a_xy, float) - centre, self.resolution), 0.0)

    def shortest_path(
        self, a_xy: tuple[float, float] | np.ndarray, b_xy: tuple[float, float] | np.ndarray
    ) -> np.ndarray:
        """(N, 2) [m] waypoints from `a_xy` to `b_xy` through free space; (0, 2) if unreachable."""
        fld = self.geodesic_field(b_xy)
        start = self.nearest_free_cell(a_xy)
        goal = self.nearest_free_cell(b_xy)
        if start is None or goal is None or not math.isfinite(fld[start[1], start[0]]):
            return np.zeros((0, 2))
        chain = [start]
        ix, iy = start
        h, w = fld.shape
        seen = {start}
        for _ in range(h * w):
            if (ix, iy) == goal:
                break
            best, best_v = None, fld[iy, ix]
            for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)):
                jx, jy = ix + dx, iy + dy
                if 0 <= jx < w and 0 <= jy < h and (jx, jy) not in seen:
                    if dx and dy and not (self.free[iy, jx] and self.free[jy, ix]):
                        continue  # no corner cutting
                    v = fld[jy, jx]
                    if v < best_v:
                        best, best_v = (jx, jy), v
            if best is None:
                break
            ix, iy = best
            seen.add(best)
            chain.append(best)
        if chain[-1] != goal and fld[chain[-1][1], chain[-1][0]] > 2 * self.resolution:
            return np.zeros((0, 2))
        cells = self._string_pull(chain)
        pts = self.cell_to_world(np.asarray(cells))
        a = np.asarray(a_xy, float).reshape(1, 2)
        b = np.asarray(b_xy, float).reshape(1, 2)
        pts = np.concatenate([a, pts[1:-1], b], axis=0) if len(pts) > 2 else np.concatenate([a, b], axis=0)
        return pts

    def _line_free(self, c0: tuple[int, int], c1: tuple[int, int]) -> bool:
        n = int(max(abs(c1[0] - c0[0]), abs(c1[1] - c0[1])) * 2) + 1
        xs = np.rint(np.linspace(c0[0], c1[0], n + 1)).astype(int)
        ys = np.rint(np.linspace(c0[1], c1[1], n + 1)).astype(int)
        return bool(self.free[ys, xs].all())

    def _string_pull(self, chain: list[tuple[int, int]]) -> list[tuple[int, int]]:
        out = [chain[0]]
        i = 0
        while i < len(chain) - 1:
            j = len(chain) - 1
            while j > i + 1 and not self._line_free(chain[i], chain[j]):
                # binary-ish back-off keeps this fast on long chains
                j = i + 1 + (j - i - 1) // 2 if j - i > 64 else j - 1
            out.append(chain[j])
            i = j
        return out


def _offset_correction(fld: np.ndarray, cell: tuple[int, int], delta: np.ndarray, res: float) -> float:
    ix, iy = cell
    h, w = fld.shape

    def diff(a: float, b: float, c: float) -> float:  # central/one-sided difference ignoring inf
        if math.isfinite(a) and math.isfinite(c):
            return (c - a) / (2 * res)
        if math.isfinite(c):
            return (c - b) / res
        if math.isfinite(a):
            return (b - a) / res
        return 0.0

    v = fld[iy, ix]
    gx = diff(fld[iy, ix - 1] if ix > 0 else np.inf, v, fld[iy, ix + 1] if ix + 1 < w else np.inf)
    gy = diff(fld[iy - 1, ix] if iy > 0 else np.inf, v, fld[iy + 1, ix] if iy + 1 < h else np.inf)
    return float(gx * delta[0] + gy * delta[1])


# ----------------------------------------------------------------------------------------------------------
# Rasterisation.

_CACHE: OrderedDict[tuple[str, float, float], NavGrid] = OrderedDict()


def wall_solid_segments(wall: Wall) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """The parts [m] of a wall's centre line that are not door openings (as (start, end) pairs)."""
    (x0, y0), (x1, y1) = wall.start, wall.end
    length = wall.length
    ux, uy = (x1 - x0) / length, (y1 - y0) / length
    cuts = sorted((d.offset - d.width / 2, d.offset + d.width / 2) for d in wall.doors)
    out, t = [], 0.0
    for lo, hi in cuts:
        if lo > t + 1e-6:
            out.append(((x0 + ux * t, y0 + uy * t), (x0 + ux * lo, y0 + uy * lo)))
        t = max(t, hi)
    if length > t + 1e-6:
        out.append(((x0 + ux * t, y0 + uy * t), (x1, y1)))
    return out


def _segment_rect(p0, p1, thickness: float) -> np.ndarray:
    (x0, y0), (x1, y1) = p0, p1
    length = math.hypot(x1 - x0, y1 - y0)
    ux, uy = (x1 - x0) / length, (y1 - y0) / length
    nx, ny = -uy * thickness / 2, ux * thickness / 2
    return np.array([[x0 + nx, y0 + ny], [x1 + nx, y1 + ny], [x1 - nx, y1 - ny], [x0 - nx, y0 - ny]])


def rasterise_obstacles(spec: SceneSpec, resolution: float, margin: float = 0.25):
    """((H, W) bool obstacle, origin (x0, y0) [m]): walls, floor-blocking objects, and off-floor cells."""
    bx0, by0, bx1, by1 = spec.bounds
    x0, y0 = bx0 - margin, by0 - margin
    w = math.ceil((bx1 - bx0 + 2 * margin) / resolution)
    h = math.ceil((by1 - by0 + 2 * margin) / resolution)
    if w * h > 4000 * 4000:
        raise SceneError(f"floor.polygon: scene of {bx1 - bx0:.1f} x {by1 - by0:.1f} m is too large to grid")
    shift = 4  # sub-pixel precision for fillPoly
    scale = (1 << shift) / resolution

    def px(poly: np.ndarray) -> np.ndarray:
        q = (np.asarray(poly, float) - np.array([x0, y0])) * scale - 0.5 * (1 << shift)
        return np.rint(q).astype(np.int32).reshape(-1, 1, 2)

    floor = np.zeros((h, w), np.uint8)
    cv2.fillPoly(floor, [px(spec.floor.polygon)], 1, lineType=cv2.LINE_8, shift=shift)
    obst = np.zeros((h, w), np.uint8)
    rects = []
    for wall in spec.walls:
        for a, b in wall_solid_segments(wall):
            if math.hypot(b[0] - a[0], b[1] - a[1]) > 1e-6:
                rects.append(px(_segment_rect(a, b, wall.thickness)))
    for o in spec.objects:
        if blocks_floor(o.category, o.position[2]):
            rects.append(px(np.array(o.footprint())))
    if rects:
        cv2.fillPoly(obst, rects, 1, lineType=cv2.LINE_8, shift=shift)
    return (obst > 0) | (floor == 0), (x0, y0)


def build_navgrid(spec: SceneSpec, robot_radius: float, resolution: float = 0.05) -> NavGrid:
    """Navigable grid of `spec` for a robot of `robot_radius` [m] at `resolution` [m/cell] (cached)."""
    if not (robot_radius >= 0 and math.isfinite(robot_radius)):
        raise SceneError(f"robot_radius: must be a number >= 0, got {robot_radius!r}")
    if not (resolution > 0 and math.isfinite(resolution)):
        raise SceneError(f"resolution: must be a positive number, got {resolution!r}")
    key = (spec.spec_hash, round(float(robot_radius), 6), round(float(resolution), 6))
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    obstacle, origin = rasterise_obstacles(spec, resolution)
    # distance [m] from each cell centre to the nearest obstacle cell centre, minus half a cell for its edge
    dist = cv2.distanceTransform((~obstacle).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    free = (dist * resolution - 0.5 * resolution) >= robot_radius
    free &= ~obstacle
    grid = NavGrid(
        resolution=float(resolution),
        origin=(float(origin[0]), float(origin[1])),
        free=free,
        obstacle=obstacle,
        robot_radius=float(robot_radius),
        spec_hash=spec.spec_hash,
    )
    grid.free.setflags(write=False)
    grid.obstacle.setflags(write=False)
    _CACHE[key] = grid
    while len(_CACHE) > _GRID_CACHE_SIZE:
        _CACHE.popitem(last=False)
    return grid
