"""Top-down PNG of a SceneSpec (OpenCV drawing): rooms coloured by type and labelled, walls with door gaps,
object footprints with their category, and the navigable area (hatched green) for a robot radius.

    robot-nav scenes show proc_00003 --png /tmp/proc_00003.png
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from robot_nav.errors import SceneError
from robot_nav.scenes.navgrid import NavGrid, build_navgrid, wall_solid_segments
from robot_nav.scenes.spec import SceneSpec

ROOM_COLORS: dict[str, tuple[int, int, int]] = {  # RGB
    "living_room": (250, 220, 160),
    "kitchen": (170, 220, 250),
    "bedroom": (200, 180, 240),
    "bathroom": (160, 235, 220),
    "restroom": (160, 235, 220),
    "washing_room": (150, 220, 235),
    "corridor": (225, 225, 225),
    "entrance": (215, 215, 200),
    "dining_room": (250, 190, 170),
    "office": (205, 235, 170),
    "balcony": (190, 230, 190),
    "closet": (230, 210, 190),
}


def render_topdown(
    spec: SceneSpec, px_per_m: float = 50.0, robot_radius: float | None = 0.2, grid: NavGrid | None = None
) -> np.ndarray:
    """(H, W, 3) uint8 RGB top-down image of `spec`; x right, y up (map frame)."""
    if px_per_m <= 0:
        raise SceneError(f"px_per_m: must be positive, got {px_per_m}")
    x0, y0, x1, y1 = spec.bounds
    m = 0.5
    W = math.ceil((x1 - x0 + 2 * m) * px_per_m)
    H = math.ceil((y1 - y0 + 2 * m) * px_per_m)
    if W * H > 6000 * 6000:
        raise SceneError(f"px_per_m: image of {W}x{H} px is too large")

    def P(pts) -> np.ndarray:
        a = np.asarray(pts, float)
        u = (a[..., 0] - x0 + m) * px_per_m
        v = (y1 + m - a[..., 1]) * px_per_m
        return np.stack([u, v], axis=-1).round().astype(np.int32)

    img = np.full((H, W, 3), 255, np.uint8)
    cv2.fillPoly(img, [P(spec.floor.polygon)], (222, 222, 222))
    for r in spec.rooms:
        cv2.fillPoly(img, [P(r.polygon)], ROOM_COLORS.get(r.type, (210, 210, 210)))
    if robot_radius is not None:
        g = grid or build_navgrid(spec, robot_radius)
        ys, xs = np.nonzero(g.free)
        c = g.cell_to_world(np.stack([xs, ys], axis=1))
        uv = P(c)
        ok = (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
        uv = uv[ok]
        mask = np.zeros((H, W), np.uint8)
        half = max(1, round(g.resolution * px_per_m / 2))
        for du in range(-half, half + 1):  # cells are larger than pixels: fill each cell's square
            for dv in range(-half, half + 1):
                mask[np.clip(uv[:, 1] + dv, 0, H - 1), np.clip(uv[:, 0] + du, 0, W - 1)] = 1
        sel = mask.astype(bool)
        img[sel] = (0.65 * img[sel] + 0.35 * np.array([60, 170, 60])).astype(np.uint8)
    for o in spec.objects:
        poly = P(o.footprint())
        col = tuple(int(255 * c) for c in o.color)
        if o.category == "rug":
            cv2.polylines(img, [poly], True, col, 2)
            continue
        cv2.fillPoly(img, [poly], col)
        cv2.polylines(img, [poly], True, (40, 40, 40), 1)
        front = P(
            [o.position[0] - math.sin(o.yaw) * o.size[1] / 2, o.position[1] + math.cos(o.yaw) * o.size[1] / 2]
        )
        cv2.circle(img, tuple(int(v) for v in front), 2, (20, 20, 20), -1)
    for w in spec.walls:
        for a, b in wall_solid_segments(w):
            th = max(2, round(w.thickness * px_per_m))
            cv2.line(img, tuple(P(a)), tuple(P(b)), (50, 50, 60), th)
    fs = max(0.3, px_per_m / 140)
    for o in spec.objects:
        if o.category in ("rug", "painting"):
            continue
        u, v = P(o.position[:2])
        cv2.putText(
            img,
            o.category,
            (int(u) - 12, int(v) + 3),
            cv2.FONT_HERSHEY_SIMPLEX,
            fs * 0.7,
            (0, 0, 0),
            1,
            cv2.LINE_AA,
        )
    for r in spec.rooms:
        c = np.mean(np.asarray(r.polygon, float), axis=0)
        u, v = P(c)
        (tw, th), _ = cv2.getTextSize(r.type, cv2.FONT_HERSHEY_SIMPLEX, fs, 2)
        cv2.putText(
            img,
            r.type,
            (int(u) - tw // 2, int(v) - 14),
            cv2.FONT_HERSHEY_SIMPLEX,
            fs,
            (120, 20, 20),
            2,
            cv2.LINE_AA,
        )
    if spec.start_hint is not None:
        cv2.drawMarker(img, tuple(P(spec.start_hint[:2])), (220, 0, 0), cv2.MARKER_STAR, 14, 2)
    # scale bar: 1 m
    cv2.line(img, (10, H - 10), (10 + int(px_per_m), H - 10), (0, 0, 0), 3)
    cv2.putText(img, "1 m", (12, H - 16), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def write_topdown_png(spec: SceneSpec, path: str | Path, **kwargs) -> Path:
    img = render_topdown(spec, **kwargs)
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(p), cv2.cvtColor(img, cv2.COLOR_RGB2BGR)):
        raise SceneError(f"--png: cannot write {p}")
    return p
