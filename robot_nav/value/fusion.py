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

    python -c "from robot_nav.value.fusion import FusionConfig; print(FusionConfig())"
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robot_nav.errors import ConfigError
from robot_nav.value.projection import EgoGridConfig, sample_ego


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

    def __post_init__(self) -> None:
        for name in ("l1", "beta", "concentration_radius", "l_path", "path_lookahead"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"FusionConfig.{name} must be finite and >= 0, got {value!r}")
        for name in ("gamma", "gamma_img"):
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
