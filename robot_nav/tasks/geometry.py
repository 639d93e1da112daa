"""Polyline helpers for episodes and instructions: arc-length resampling, simplification, headings, rooms.

python -c "from robot_nav.tasks.geometry import resample_polyline as r; print(r([[0, 0], [1, 0]], 0.25))"
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np

from robot_nav.errors import EpisodeError
from robot_nav.scenes.spec import SceneObject


def _as_xy(points: Sequence[Sequence[float]] | np.ndarray) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] < 2 or len(p) == 0:
        raise EpisodeError(f"path: must be an (N>=1, 2|3) array, got shape {p.shape}")
    return p[:, :2]


def cumulative_length(points: Sequence[Sequence[float]] | np.ndarray) -> np.ndarray:
    """(N,) [m] arc length at each vertex (0 at the first)."""
    p = _as_xy(points)
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def resample_polyline(points: Sequence[Sequence[float]] | np.ndarray, step: float) -> np.ndarray:
    """(M, 2) [m] points every `step` [m] of arc length along the polyline, both end points included.

    The last interval is shorter than `step` unless the length is a multiple of it.
    """
    if not (math.isfinite(step) and step > 0):
        raise EpisodeError(f"step: must be > 0 [m], got {step!r}")
    p = _as_xy(points)
    s = cumulative_length(p)
    total = float(s[-1])
    if total <= 1e-9:
        return p[:1].copy()
    ts = np.arange(0.0, total, step)
    if total - ts[-1] > 1e-6:
        ts = np.append(ts, total)
    else:
        ts[-1] = total
    x = np.interp(ts, s, p[:, 0])
    y = np.interp(ts, s, p[:, 1])
    return np.stack([x, y], axis=1)


def simplify_polyline(points: Sequence[Sequence[float]] | np.ndarray, epsilon: float) -> np.ndarray:
    """Douglas-Peucker simplification (OpenCV approxPolyDP) with tolerance `epsilon` [m]; keeps end points."""
    p = _as_xy(points)
    if len(p) <= 2:
        return p.copy()
    scale = 1000.0  # approxPolyDP works on float32 points; keep mm precision
    approx = cv2.approxPolyDP((p * scale).astype(np.float32).reshape(-1, 1, 2), epsilon * scale, closed=False)
    out = approx.reshape(-1, 2).astype(float) / scale
    out[0], out[-1] = p[0], p[-1]
    return out


def wrap_angle(a: float) -> float:
    """Angle [rad] wrapped to (-pi, pi]."""
    a = (float(a) + math.pi) % (2 * math.pi) - math.pi
    return math.pi if a == -math.pi else a


def segment_headings(points: Sequence[Sequence[float]] | np.ndarray) -> np.ndarray:
    """(N-1,) [rad] heading (CCW from +x) of each segment."""
    d = np.diff(_as_xy(points), axis=0)
    return np.arctan2(d[:, 1], d[:, 0])


def point_in_polygon(xy: Sequence[float], polygon: Sequence[Sequence[float]]) -> bool:
    """True if `xy` lies inside or on the border of `polygon` (OpenCV pointPolygonTest)."""
    contour = np.asarray(polygon, dtype=np.float32).reshape(-1, 1, 2)
    return cv2.pointPolygonTest(contour, (float(xy[0]), float(xy[1])), False) >= 0


def distance_to_polyline(xy: np.ndarray, points: np.ndarray) -> tuple[float, float, int]:
    """(distance [m], arc length [m] of the closest point, index of its segment) of `xy` to a polyline."""
    p = _as_xy(points)
    q = np.asarray(xy, dtype=float)[:2]
    if len(p) == 1:
        return float(np.linalg.norm(q - p[0])), 0.0, 0
    a, b = p[:-1], p[1:]
    ab = b - a
    L2 = np.maximum((ab**2).sum(axis=1), 1e-12)
    t = np.clip(((q - a) * ab).sum(axis=1) / L2, 0.0, 1.0)
    c = a + t[:, None] * ab
    d = np.linalg.norm(c - q, axis=1)
    k = int(np.argmin(d))
    s = cumulative_length(p)
    return float(d[k]), float(s[k] + t[k] * math.sqrt(L2[k])), k


def footprint_distance(obj: SceneObject, xy: Sequence[float] | np.ndarray) -> float:
    """[m] from `xy` to the object's rotated footprint rectangle (0 inside)."""
    c, s = math.cos(obj.yaw), math.sin(obj.yaw)
    d = np.asarray(xy, dtype=float)[:2] - np.array(obj.position[:2])
    lx, ly = c * d[0] + s * d[1], -s * d[0] + c * d[1]
    ex = max(abs(lx) - obj.size[0] / 2, 0.0)
    ey = max(abs(ly) - obj.size[1] / 2, 0.0)
    return math.hypot(ex, ey)
