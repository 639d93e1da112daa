"""Multi-rollout aggregation, uncertainty gating and score fusion of VISTAv2's value maps.

    V_img(u, v) = LSE_beta over decoded tau { gamma^tau * Pi(v_tau)(u, v) }             (`lse_aggregate`)
                = (1 / beta) * log( mean_{tau observed at (u, v)} exp(beta * gamma^tau * Pi_tau(u, v)) )

The log-mean-exp (LSE minus log n) keeps V_img in [0, 1] and between the mean (beta -> 0) and the max
(beta -> inf) of the discounted frames that saw the cell; cells no decoded frame saw stay masked (0).

    gate_A = [sigma_A <= percentile_theta(sigma over the K candidates)]                  (`gate`)
    S_img(A) = l1 * ( sum_tau gamma^tau V_img(x_tau, y_tau)   over the candidate's poses  (`fusion_scores`)
                    + l_path * mean V_img along its grid path up to `path_lookahead` beyond x_end )
                                                                                         (`path_scores`)

The path part plays the role of `PriorTermConfig.l_target` for V_prior: the n*H poses of a candidate
cover well under a metre, largely in the camera's blind zone, while the imagined frames see metres ahead
along the route; `l_path = 0` gives the bare formula.

A gated-out candidate's imagination term is dropped (set to the neutral value, see `FusionConfig.center`).

`FusionConfig.reading` chooses where V_img is read. "poses" is the formula above. It reads V_img where
no imagined frame can see: the camera of the shipped robot (0.90 m up, level, 79 deg vertical field of
view) first sees the floor 1.09 m ahead of itself (`projection.floor_view`), while a candidate's n*H poses
lie within ~0.7 m of the robot, so the pose sum is ~0 and what is left of the path part mostly
says whether the route lies in the imagined field of view (unobserved cells count 0). "route" reads the
region the imagined frames observe along the candidate's route toward its target, with observed cells only:

    S_img(A) = l1 * sum_{c in R_A, observed} w(c) V_img_A(c) / sum_{c in R_A, observed} w(c)  (`route_scores`)
    R_A = the grid cells within `corridor` of A's route (robot -> x_1..x_T -> its grid path to the target
          -> `route_beyond` further along the last segment), w(c) = route_gamma ** s(c), s(c) the arc
          length [m] at which the route first passes within `corridor` of c;

a candidate whose region has fewer than `min_cells` observed cells carries no imagination term (like a gated
one). `target_scale = "gap"` rescales the centred term so that its spread over the scored candidates is l1
times the pre-score gap between the best and the second-best target (`scale_to_gap`), so that l1 = 1 lets
the imagination's favourite overturn the planner's choice when it prefers it strongly enough.

    python -c "from robot_nav.value.fusion import FusionConfig; print(FusionConfig())"
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robot_nav.errors import ConfigError
from robot_nav.value.projection import EgoGridConfig, sample_ego

READINGS = ("poses", "route")  # FusionConfig.reading
TARGET_SCALES = ("none", "gap")  # FusionConfig.target_scale


@dataclass(frozen=True)
class FusionConfig:
    l1: float = 1.0  # [-] weight of the imagination term in S_fused
    gamma: float = 0.9  # [-] discount per candidate action step tau in the fusion sum
    gamma_img: float = 0.9  # [-] discount per model step tau in the LSE aggregation
    beta: float = 8.0  # [-] LSE sharpness (-> max as beta grows)
    theta: float = 0.6  # [-] gate percentile of sigma_A over the candidates; 1.0 = never gate
    center: bool = True  # subtract the mean term of the scored, ungated candidates (gated/unscored = 0)
    concentration_radius: float = 1.5  # [m] radius around the robot of the value-concentration stop cue
    l_path: float = 1.0  # [-] weight of mean V_img along the grid path beyond x_end; 0 = the bare formula
    path_lookahead: float = 1.5  # [m] how far along the candidate's path beyond x_end that mean reaches
    # where V_img is read (READINGS): "poses" = sum over x_tau + l_path part (the formula above; the term
    # before 2026-12-20); "route" = weighted mean over the observed cells of the corridor along the route
    reading: str = "poses"
    corridor: float = 0.45  # [m] "route": half-width of the region read along the route
    route_gamma: float = 1.0  # [1/m] "route": weight route_gamma ** s of a cell s metres along the route
    route_beyond: float = 1.0  # [m] "route": the route continues this far past the target (what lies beyond)
    min_cells: int = 3  # [cells] "route": fewer observed region cells -> no imagination term (neutral)
    # scale of the term (TARGET_SCALES): "none" = l1 * (raw - mean); "gap" = that, normalised to a spread
    # of l1 * (pre-score gap between the best and the second-best target)
    target_scale: str = "none"
    spread_floor: float = 0.05  # [-] "gap": raw spreads below this are not blown up to the gap

    def __post_init__(self) -> None:
        if self.reading not in READINGS:
            raise ConfigError(f"FusionConfig.reading must be one of {READINGS}, got {self.reading!r}")
        if self.target_scale not in TARGET_SCALES:
            raise ConfigError(
                f"FusionConfig.target_scale must be one of {TARGET_SCALES}, got {self.target_scale!r}"
            )
        if not (isinstance(self.min_cells, int) and self.min_cells >= 1):
            raise ConfigError(f"FusionConfig.min_cells must be an int >= 1, got {self.min_cells!r}")
        for name in ("corridor", "spread_floor"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"FusionConfig.{name} must be finite and > 0, got {value!r}")
        for name in ("l1", "beta", "concentration_radius", "l_path", "path_lookahead", "route_beyond"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"FusionConfig.{name} must be finite and >= 0, got {value!r}")
        for name in ("gamma", "gamma_img", "route_gamma"):
            value = getattr(self, name)
            if not (0.0 < value <= 1.0):
                raise ConfigError(f"FusionConfig.{name} must be in (0, 1], got {value!r}")
        if not (0.0 <= self.theta <= 1.0):
            raise ConfigError(f"FusionConfig.theta must be in [0, 1], got {self.theta!r}")


def lse_aggregate(
    pi: np.ndarray, observed: np.ndarray, taus: np.ndarray, beta: float, gamma: float
) -> tuple[np.ndarray, np.ndarray]:
    """pi (..., T, G, G) in [0, 1], observed (..., T, G, G) bool, taus (T,) decoded model steps (1-based).

    Returns (V_img (..., G, G) float32 in [0, 1], observed_any (..., G, G) bool).
    """
    pi = np.asarray(pi, dtype=np.float64)
    obs = np.asarray(observed, dtype=bool)
    disc = (gamma ** np.asarray(taus, dtype=np.float64))[:, None, None]  # (T, 1, 1)
    x = disc * pi  # (..., T, G, G)
    n = obs.sum(axis=-3)  # (..., G, G)
    any_obs = n > 0
    if beta <= 1e-9:  # the beta -> 0 limit: the mean
        v = np.where(obs, x, 0.0).sum(axis=-3) / np.maximum(n, 1)
    else:
        m = np.where(obs, x, -np.inf).max(axis=-3)  # (..., G, G) stabiliser
        m = np.where(any_obs, m, 0.0)
        s = np.where(obs, np.exp(beta * (x - m[..., None, :, :])), 0.0).sum(axis=-3)
        v = m + np.log(np.maximum(s, 1e-300) / np.maximum(n, 1)) / beta
    return np.where(any_obs, np.clip(v, 0.0, 1.0), 0.0).astype(np.float32), any_obs


def gate(sigma: np.ndarray, theta: float) -> tuple[np.ndarray, float]:
    """Hard gate: (keep (K,) bool — sigma_A at or below the theta percentile of sigma, threshold)."""
    sigma = np.asarray(sigma, dtype=np.float64).reshape(-1)
    if sigma.size == 0:
        return np.zeros(0, dtype=bool), math.inf
    if not np.all(np.isfinite(sigma)):
        raise ValueError(f"sigma_A must be finite, got {sigma}")
    thr = float(np.quantile(sigma, theta)) if theta < 1.0 else math.inf
    return sigma <= thr + 1e-12, thr


def fusion_scores(
    v_img: np.ndarray,
    observed: np.ndarray,
    poses_ego: np.ndarray,
    grid: EgoGridConfig,
    gamma: float,
) -> np.ndarray:
    """sum_tau gamma^tau V_img_k(x_tau, y_tau) per candidate k (unweighted, not gated).

    v_img, observed (K, G, G): each candidate's own value map; poses_ego (K, T, 3) egocentric poses x_tau.
    Returns (K,).
    """
    K, T = poses_ego.shape[:2]
    disc = gamma ** np.arange(1, T + 1, dtype=np.float64)  # (T,)
    out = np.zeros(K)
    for k in range(K):
        out[k] = float(disc @ sample_ego(v_img[k], observed[k], poses_ego[k, :, :2], grid))
    return out


def path_points(path: np.ndarray, end_xy: np.ndarray, lookahead: float, spacing: float) -> np.ndarray:
    """Points (P', 2) every `spacing` [m] along `path` (P, 2) from its point nearest `end_xy` onward,
    up to `lookahead` [m] of arc length (the part of the candidate's route its poses do not reach)."""
    path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    if len(path) == 0 or lookahead <= 0:
        return np.zeros((0, 2))
    j0 = int(np.argmin(np.hypot(path[:, 0] - end_xy[0], path[:, 1] - end_xy[1])))
    rest = path[j0:]
    if len(rest) < 2:
        return rest[:1]
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(rest, axis=0).T))])
    s = np.arange(0.0, min(lookahead, cum[-1]) + 1e-9, spacing)
    return np.column_stack([np.interp(s, cum, rest[:, 0]), np.interp(s, cum, rest[:, 1])])


def path_scores(
    v_img: np.ndarray, observed: np.ndarray, paths_ego: list[np.ndarray], grid: EgoGridConfig
) -> np.ndarray:
    """Mean V_img_k over each candidate's egocentric path points (K,); 0 for an empty path."""
    out = np.zeros(len(paths_ego))
    for k, pts in enumerate(paths_ego):
        if len(pts):
            out[k] = float(sample_ego(v_img[k], observed[k], pts, grid).mean())
    return out


def route_polyline(
    poses_xy: np.ndarray, path: np.ndarray, target_xy: np.ndarray | None = None, beyond: float = 0.0
) -> np.ndarray:
    """A candidate's route (P, 2) in one frame: its poses x_1..x_T (preceded by whatever the caller puts
    first, e.g. the robot), then its grid path from the path point nearest x_T to the end, then `beyond`
    [m] further along the direction of the route's last metre (the space past a frontier)."""
    poses_xy = np.asarray(poses_xy, dtype=np.float64).reshape(-1, 2)
    path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    parts = [poses_xy]
    if len(path):
        end = poses_xy[-1] if len(poses_xy) else path[0]
        j0 = int(np.argmin(np.hypot(path[:, 0] - end[0], path[:, 1] - end[1])))
        parts.append(path[j0 + 1 :] if j0 + 1 < len(path) else path[-1:])
    if target_xy is not None:
        parts.append(np.asarray(target_xy, dtype=np.float64).reshape(1, 2))
    route = np.vstack(parts) if any(len(p) for p in parts) else np.zeros((0, 2))
    if beyond > 0 and len(route) >= 2:
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(route, axis=0).T))])
        back = np.interp(max(cum[-1] - 1.0, 0.0), cum, np.arange(len(route)))  # 1 m back along the route
        i = int(np.floor(back))
        f = back - i
        ref = route[i] * (1 - f) + route[min(i + 1, len(route) - 1)] * f
        d = route[-1] - ref
        n = float(np.hypot(*d))
        if n > 1e-6:
            route = np.vstack([route, route[-1] + d / n * beyond])
    return route


def route_region(route: np.ndarray, grid: EgoGridConfig, corridor: float) -> tuple[np.ndarray, np.ndarray]:
    """Cells of the egocentric grid within `corridor` [m] of the polyline `route` (P, 2) (egocentric
    metres): (region (G, G) bool, s (G, G) [m] the smallest arc length at which the route passes within
    `corridor` of the cell centre, inf outside the region). The route is resampled every half cell."""
    G, res = grid.cells, grid.resolution
    s_grid = np.full((G, G), np.inf)
    route = np.asarray(route, dtype=np.float64).reshape(-1, 2)
    if len(route) == 0:
        return np.zeros((G, G), dtype=bool), s_grid
    if len(route) >= 2:
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(route, axis=0).T))])
        s = np.arange(0.0, cum[-1] + 1e-9, 0.5 * res)
        pts = np.column_stack([np.interp(s, cum, route[:, 0]), np.interp(s, cum, route[:, 1])])
    else:
        s, pts = np.zeros(1), route[:1]
    r = math.ceil(corridor / res) + 1
    oy, ox = np.mgrid[-r : r + 1, -r : r + 1]
    cx = np.floor((pts[:, 0] + 0.5 * grid.size) / res).astype(np.int64)  # cell of each route point
    cy = np.floor((pts[:, 1] + 0.5 * grid.size) / res).astype(np.int64)
    ix = cx[:, None] + ox.reshape(1, -1)
    iy = cy[:, None] + oy.reshape(1, -1)
    centre_x = (ix + 0.5) * res - 0.5 * grid.size
    centre_y = (iy + 0.5) * res - 0.5 * grid.size
    near = np.hypot(centre_x - pts[:, 0:1], centre_y - pts[:, 1:2]) <= corridor
    near &= (ix >= 0) & (ix < G) & (iy >= 0) & (iy < G)
    ss = np.broadcast_to(s[:, None], near.shape)
    np.minimum.at(s_grid, (iy[near], ix[near]), ss[near])
    return np.isfinite(s_grid), s_grid


def route_scores(
    v_img: np.ndarray,
    observed: np.ndarray,
    routes_ego: list[np.ndarray],
    grid: EgoGridConfig,
    corridor: float,
    gamma: float = 1.0,
    min_cells: int = 1,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weighted mean V_img_k over the observed cells of each candidate's route region (the "route" reading).

    v_img, observed (K, G, G); routes_ego: K egocentric polylines (P_k, 2) (`route_polyline`).
    Returns (raw (K,) — nan where fewer than `min_cells` region cells are observed, observed region cells
    (K,) int, region (K, G, G) bool — the cells of the corridor, observed or not)."""
    K = len(routes_ego)
    raw = np.full(K, np.nan)
    cells = np.zeros(K, dtype=np.int64)
    regions = np.zeros((K, grid.cells, grid.cells), dtype=bool)
    for k, route in enumerate(routes_ego):
        region, s = route_region(route, grid, corridor)
        regions[k] = region
        seen = region & np.asarray(observed[k], dtype=bool)
        cells[k] = int(seen.sum())
        if cells[k] >= min_cells:
            w = np.power(gamma, s[seen])
            raw[k] = float((w * np.asarray(v_img[k], dtype=np.float64)[seen]).sum() / max(w.sum(), 1e-12))
    return raw, cells, regions


def scale_to_gap(raw: np.ndarray, keep: np.ndarray, l1: float, center: bool, gap: float, floor: float):
    """`apply_gate(raw, keep, l1, center)` rescaled to the gap between targets (`target_scale = "gap"`):
    l1 * (raw - mean) * gap / max(spread of raw over the kept candidates, floor), so that a spread of raw
    values of at least `floor` becomes a spread of l1 * `gap` in the fused score (gap: the pre-score gap
    between the best and the second-best target). Without a finite gap (one target) the term is 0: there is
    no target choice to change. Returns (K,)."""
    raw = np.asarray(raw, dtype=np.float64)
    keep = np.asarray(keep, dtype=bool)
    out = apply_gate(raw, keep, l1, center)
    if not math.isfinite(gap):
        return np.zeros_like(out)
    if keep.sum() < 2:
        return out * 0.0 if center else out
    spread = float(raw[keep].max() - raw[keep].min())
    return out * (gap / max(spread, floor))


def apply_gate(raw: np.ndarray, keep: np.ndarray, l1: float, center: bool) -> np.ndarray:
    """Weighted, gated term (K,): l1 * raw for kept candidates, minus the kept mean when `center`; gated 0."""
    raw = np.asarray(raw, dtype=np.float64)
    keep = np.asarray(keep, dtype=bool)
    out = np.zeros_like(raw)
    if not keep.any():
        return out
    ref = float(raw[keep].mean()) if center else 0.0
    out[keep] = l1 * (raw[keep] - ref)
    return out


def value_concentration(v: np.ndarray, observed: np.ndarray, grid: EgoGridConfig, radius: float) -> float:
    """Fraction in [0, 1] of the value mass of an egocentric map within `radius` [m] of the robot."""
    vals = np.where(observed, np.asarray(v, dtype=np.float64), 0.0)
    total = float(vals.sum())
    if total <= 1e-12:
        return 0.0
    c = grid.cell_centres()
    near = np.hypot(c[..., 0], c[..., 1]) <= radius
    return float(np.clip(vals[near].sum() / total, 0.0, 1.0))
