"""Import real apartment floor plans in the R2V vector format (see ../shared/floorplans/README.md).

Each line: `x_min y_min x_max y_max category n1 n2` (tab-separated, image pixels, y down). Pipeline:

1. scale: median door length -> 0.8 m (`DOOR_WIDTH_M`); if that leaves under `min_m2_per_room` of
   bounding box per room label (wide double doors/arches inflate the median), the 25th-percentile door is
   used instead (recorded in `metadata.notes`). y is flipped so the map is z-up and right-handed.
2. walls: near-axis-aligned segments are snapped to exact horizontals/verticals, collinear overlapping
   segments merged (coordinates clustered within `snap_px`); door segments lying on a wall are cut as
   openings (overlapping doors merged); doors on no wall are ignored; doors with no room space on one
   side (the entrance, balcony doors onto unenclosed space) are closed, since nothing exists out there.
3. rooms: on a 5 cm raster of the walls with doors closed (and small gaps closed by a dilation), each room
   label's point is flood-filled (OpenCV connected components); the region's contour is the room polygon.
   Regions connected to the image border are outside. The floor is the inside of the outer outline.
4. fixtures (cooking_counter, toilet, bathtub, washing_basin, closet, stairs) become objects whose back is
   turned to the nearest wall; furniture is added by room type (the procedural rules).
5. checks on a NavGrid (robot radius 0.22 m): all rooms >= 2 m^2 (closets, balconies excepted) must be
   reachable from one another; furniture that disconnects them (or shrinks the free space) is removed.
   Failing plans raise `FloorplanSkip(reason)`.

    robot-nav scenes import --floorplan ../shared/floorplans/r2v/00_02_09a30b61b563f93faf6a6466ffab.txt \
        --out /tmp/fp
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np
import shapely.geometry

from robot_nav.errors import SceneError
from robot_nav.scenes import furniture as F
from robot_nav.scenes.navgrid import build_navgrid
from robot_nav.scenes.procedural import (
    FLOOR_BY_TYPE,
    WALL_COLORS,
    WOOD_FLOORS,
    Placer,
    Rect,
    furnish,
    jitter,
)
from robot_nav.scenes.spec import DoorOpening, Floor, Room, SceneMetadata, SceneObject, SceneSpec, Wall

GENERATOR = "robot_nav.scenes.floorplan v1"
DOOR_WIDTH_M = 0.8  # [m] the median door of a plan is scaled to this

ROOM_LABELS: dict[str, str] = {  # R2V label -> our room type
    "bedroom": "bedroom",
    "kitchen": "kitchen",
    "living_room": "living_room",
    "bathroom": "bathroom",
    "restroom": "bathroom",
    "washing_room": "washing_room",
    "corridor": "corridor",
    "balcony": "balcony",
    "entrance": "entrance",
    "dining_room": "dining_room",
    "office": "office",
    "storage": "closet",
}
FIXTURES: dict[str, str] = {  # R2V icon -> our object category
    "cooking_counter": "counter",
    "toilet": "toilet",
    "bathtub": "bathtub",
    "washing_basin": "sink",
    "closet": "closet",
    "stairs": "stairs",
}
EXEMPT_ROOMS = frozenset({"closet", "balcony"})  # may be unreachable (balcony doors are often not drawn)
FURNISH_TYPES = {
    "bedroom": "bedroom",
    "living_room": "living_room",
    "corridor": "corridor",
    "kitchen": "kitchen",
}


class FloorplanSkip(SceneError):
    """A plan that cannot become one connected navigable scene; `reason` is a short code for histograms."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


@dataclass(frozen=True)
class FloorplanConfig:
    wall_thickness: float = 0.12  # [m]
    wall_height: float = 2.6  # [m]
    door_height: float = 2.05  # [m]
    raster_resolution: float = 0.05  # [m] for room flood fill
    snap_px: float = 4.0  # [px] coordinates closer than this are merged; also the axis-snap tolerance
    check_radius: float = 0.22  # [m] robot radius for the connectivity check
    min_room_m2: float = 2.0  # [m^2] rooms at least this large must be reachable
    min_free_m2: float = 8.0  # [m^2] less navigable area than this: skipped as too small
    furnish: bool = True  # add furniture by room type
    close_exterior_doors: bool = True  # doors with no room space on one side become wall
    min_m2_per_room: float = 7.0  # [m^2] bounding-box area per room label below which the scale is suspect

    def __post_init__(self) -> None:
        for k in (
            "wall_thickness",
            "wall_height",
            "door_height",
            "raster_resolution",
            "snap_px",
            "check_radius",
        ):
            if not getattr(self, k) > 0:
                raise SceneError(f"{k}: must be positive, got {getattr(self, k)!r}")


@dataclass(frozen=True)
class R2VElement:
    x0: float
    y0: float
    x1: float
    y1: float
    category: str
    line: int  # 1-based line number in the file


def parse_r2v(path: str | Path) -> list[R2VElement]:
    """Parse an R2V annotation file; SceneError names the file and line of a malformed entry."""
    p = Path(path)
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(f"{p}: cannot read floor plan ({exc})") from exc
    out = []
    for i, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) < 5:
            raise SceneError(f"{p}:{i}: expected 'x_min y_min x_max y_max category ...', got {line[:60]!r}")
        try:
            x0, y0, x1, y1 = (float(v) for v in parts[:4])
        except ValueError:
            raise SceneError(f"{p}:{i}: coordinates must be numbers, got {parts[:4]}") from None
        if not all(math.isfinite(v) for v in (x0, y0, x1, y1)):
            raise SceneError(f"{p}:{i}: coordinates must be finite, got {parts[:4]}")
        out.append(R2VElement(x0, y0, x1, y1, parts[4], i))
    return out


# ----------------------------------------------------------------------------------------------------------


def _cluster(values: list[float], tol: float) -> dict[float, float]:
    """Map each value to the mean of its cluster (sorted chain with gaps <= tol)."""
    out: dict[float, float] = {}
    vs = sorted(set(values))
    group: list[float] = []
    for v in vs:
        if group and v - group[-1] > tol:
            m = float(np.mean(group))
            out.update({g: m for g in group})
            group = []
        group.append(v)
    if group:
        m = float(np.mean(group))
        out.update({g: m for g in group})
    return out


def _merge_intervals(iv: list[tuple[float, float]], tol: float) -> list[tuple[float, float]]:
    iv = sorted((min(a, b), max(a, b)) for a, b in iv)
    out: list[list[float]] = []
    for a, b in iv:
        if out and a <= out[-1][1] + tol:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return [(a, b) for a, b in out]


@dataclass
class _WallLine:
    horizontal: bool
    c: float  # the constant coordinate [px]
    a: float  # interval start [px]
    b: float  # interval end [px]
    doors: list[tuple[float, float]]


def _walls_and_doors(walls_px: list[R2VElement], doors_px: list[R2VElement], tol: float):
    """Snap, merge and cut: list of _WallLine in px (with door intervals), and the oblique walls."""
    hs, vs, oblique = [], [], []
    for w in walls_px:
        dx, dy = abs(w.x1 - w.x0), abs(w.y1 - w.y0)
        if dx < 1e-9 and dy < 1e-9:
            continue
        if dy <= max(tol, 0.05 * dx):
            hs.append(((w.y0 + w.y1) / 2, w.x0, w.x1))
        elif dx <= max(tol, 0.05 * dy):
            vs.append(((w.x0 + w.x1) / 2, w.y0, w.y1))
        else:
            oblique.append(w)
    # cluster all x (vertical wall positions and horizontal endpoints) and all y likewise
    xmap = _cluster([c for c, _, _ in vs] + [v for _, a, b in hs for v in (a, b)], tol)
    ymap = _cluster([c for c, _, _ in hs] + [v for _, a, b in vs for v in (a, b)], tol)
    lines: list[_WallLine] = []
    for horizontal, segs, cmap, amap in ((True, hs, ymap, xmap), (False, vs, xmap, ymap)):
        by_c: dict[float, list[tuple[float, float]]] = {}
        for c, a, b in segs:
            by_c.setdefault(cmap[c], []).append((amap[a], amap[b]))
        for c, iv in by_c.items():
            for a, b in _merge_intervals(iv, tol):
                if b - a > tol:
                    lines.append(_WallLine(horizontal, c, a, b, []))
    door_lengths = []
    for d in doors_px:
        dx, dy = abs(d.x1 - d.x0), abs(d.y1 - d.y0)
        horizontal = dx >= dy
        c = (d.y0 + d.y1) / 2 if horizontal else (d.x0 + d.x1) / 2
        a, b = (min(d.x0, d.x1), max(d.x0, d.x1)) if horizontal else (min(d.y0, d.y1), max(d.y0, d.y1))
        door_lengths.append(b - a)
        best = None
        for ln in lines:
            if ln.horizontal != horizontal or abs(ln.c - c) > 2 * tol:
                continue
            ov = min(b, ln.b) - max(a, ln.a)
            if ov > 0.5 * (b - a) and (best is None or ov > best[0]):
                best = (ov, ln)
        if best is not None:
            ln = best[1]
            best[1].doors.append((max(a, ln.a), min(b, ln.b)))
    for ln in lines:
        ln.doors = _merge_intervals(ln.doors, 0.0)
    return lines, oblique, door_lengths


def import_floorplan(
    path: str | Path,
    name: str | None = None,
    config: FloorplanConfig | None = None,
    split: str | None = None,
    seed: int = 0,
) -> SceneSpec:
    """SceneSpec of an R2V plan; raises FloorplanSkip(reason) if it cannot be one connected scene."""
    cfg = config or FloorplanConfig()
    p = Path(path)
    try:
        elems = parse_r2v(p)
    except SceneError as exc:
        raise FloorplanSkip("parse_error", str(exc)) from exc
    walls_px = [e for e in elems if e.category == "wall"]
    doors_px = [e for e in elems if e.category == "door"]
    if len(walls_px) < 3:
        raise FloorplanSkip("no_walls", f"{len(walls_px)} wall segments")
    if not doors_px:
        raise FloorplanSkip("no_doors", "no door to set the scale")
    lines, oblique, door_lengths = _walls_and_doors(walls_px, doors_px, cfg.snap_px)
    med = float(np.median(door_lengths))
    if med <= 1.0:
        raise FloorplanSkip("degenerate", f"median door length {med} px")
    xs = [v for e in walls_px for v in (e.x0, e.x1)]
    ys = [v for e in walls_px for v in (e.y0, e.y1)]
    n_labels = max(1, sum(1 for e in elems if e.category in ROOM_LABELS and e.category != "closet"))
    s = DOOR_WIDTH_M / med  # [m/px]
    scale_rule = "median door"
    box_px = (max(xs) - min(xs)) * (max(ys) - min(ys))
    if box_px * s * s / n_labels < cfg.min_m2_per_room:
        # wide openings (double doors, open arches) push the median up: use the 25th percentile
        p25 = float(np.percentile(door_lengths, 25))
        s = DOOR_WIDTH_M / max(min(p25, med), 1.0)
        scale_rule = f"25th-percentile door (the median gave < {cfg.min_m2_per_room:.0f} m^2 per room)"
    px0, py1 = min(xs), max(ys)

    def M(x: float, y: float) -> tuple[float, float]:  # px -> m (y flipped)
        return (round((x - px0) * s, 4), round((py1 - y) * s, 4))

    ext_w, ext_h = (max(xs) - px0) * s, (py1 - min(ys)) * s
    if ext_w > 80 or ext_h > 80:
        raise FloorplanSkip("too_large", f"{ext_w:.0f} x {ext_h:.0f} m at median door {DOOR_WIDTH_M} m")
    if ext_w < 2.5 or ext_h < 2.5:
        raise FloorplanSkip("too_small", f"{ext_w:.1f} x {ext_h:.1f} m")
    rng = np.random.default_rng(
        [seed, int.from_bytes(p.name.encode()[:8].ljust(8, b"\0"), "little") % (2**32)]
    )
    # ---- walls (metric), with door openings
    t = cfg.wall_thickness
    walls: list[Wall] = []
    wall_col = jitter(WALL_COLORS[int(rng.integers(len(WALL_COLORS)))], rng, 0.02)
    n_doors = 0
    for ln in lines:
        a0 = M(ln.a, ln.c) if ln.horizontal else M(ln.c, ln.a)
        b0 = M(ln.b, ln.c) if ln.horizontal else M(ln.c, ln.b)
        L = math.dist(a0, b0)
        if L < 1e-3:
            continue
        ds = []
        for da, db in ln.doors:
            lo, hi = (da - ln.a) * s, (db - ln.a) * s
            lo, hi = max(lo, 0.0), min(hi, L)
            if hi - lo > 0.2:
                ds.append(
                    DoorOpening(
                        offset=round((lo + hi) / 2, 4), width=round(hi - lo - 1e-4, 4), height=cfg.door_height
                    )
                )
        n_doors += len(ds)
        walls.append(
            Wall(start=a0, end=b0, thickness=t, height=cfg.wall_height, color=wall_col, doors=tuple(ds))
        )
    for w in oblique:
        a0, b0 = M(w.x0, w.y0), M(w.x1, w.y1)
        if math.dist(a0, b0) > 0.05:
            walls.append(Wall(start=a0, end=b0, thickness=t, height=cfg.wall_height, color=wall_col))
    if n_doors == 0:
        raise FloorplanSkip("no_doors", "no door lies on a wall")
    # ---- rooms on a raster with doors closed
    res = cfg.raster_resolution
    margin = 1.0
    W = math.ceil((ext_w + 2 * margin) / res)
    H = math.ceil((ext_h + 2 * margin) / res)

    def R(xy: tuple[float, float]) -> tuple[int, int]:
        return (round((xy[0] + margin) / res), round((xy[1] + margin) / res))

    closed = np.zeros((H, W), np.uint8)
    th = max(2, round(t / res))
    for w in walls:
        cv2.line(closed, R(w.start), R(w.end), 1, th)
    thin = closed.copy()
    closed = cv2.dilate(closed, np.ones((3, 3), np.uint8), iterations=2)  # close small gaps at corners
    _n_lab, labels = cv2.connectedComponents((closed == 0).astype(np.uint8), connectivity=4)
    border = set(np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]])).tolist())
    inside = (closed == 0) & ~np.isin(labels, list(border))
    k3 = np.ones((3, 3), np.uint8)
    grown = cv2.dilate(inside.astype(np.uint8), k3, iterations=2) & (thin == 0)
    interior = grown | (thin & cv2.dilate(grown, k3, iterations=th + 1))  # rooms + the walls around them
    cnts, _ = cv2.findContours(interior, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not cnts or not inside.any():
        raise FloorplanSkip("open_outline", "the walls enclose no region")
    outer = max(cnts, key=cv2.contourArea)

    def poly_m(cnt: np.ndarray, eps: float = 0.04) -> list[tuple[float, float]]:
        c = cv2.approxPolyDP(cnt, eps / res, True).reshape(-1, 2)
        return [(round(float(u) * res - margin, 3), round(float(v) * res - margin, 3)) for u, v in c]

    floor_poly = poly_m(outer)
    if len(floor_poly) < 3:
        raise FloorplanSkip("degenerate", "floor outline has < 3 corners")
    outer_mask = np.zeros((H, W), np.uint8)
    cv2.drawContours(outer_mask, [outer], -1, 1, -1)
    # doors to the outside (entrance, balcony doors onto unlabelled space) stay closed: nothing is out there
    if cfg.close_exterior_doors:
        walls = _close_exterior_doors(walls, lambda xy: _mask_at(grown, R(xy)))
    n_doors = sum(len(w.doors) for w in walls)
    if n_doors == 0:
        raise FloorplanSkip("no_doors", "no interior door")
    rooms: list[Room] = []
    room_rects: list[Rect] = []
    comp_room: dict[int, str] = {}
    counts: Counter[str] = Counter()
    for e in elems:
        rtype = ROOM_LABELS.get(e.category)
        if rtype is None or e.category == "closet":
            continue
        u, v = R(M((e.x0 + e.x1) / 2, (e.y0 + e.y1) / 2))
        if not (0 <= u < W and 0 <= v < H):
            continue
        lab = int(labels[v, u])
        if lab in border or closed[v, u] or not outer_mask[v, u]:
            continue
        if lab in comp_room:
            continue  # a second label in the same region
        # grow the region back over the gap-closing dilation, up to the (undilated) wall
        mask = cv2.dilate((labels == lab).astype(np.uint8), np.ones((3, 3), np.uint8), iterations=2) & (
            thin == 0
        )
        rc, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        if not rc:
            continue
        poly = poly_m(max(rc, key=cv2.contourArea))
        if len(poly) < 3:
            continue
        shp = shapely.geometry.Polygon(poly)
        if not shp.is_valid or shp.area < 0.3:
            continue
        rname = f"{rtype}_{counts[rtype]}"
        counts[rtype] += 1
        comp_room[lab] = rname
        palette = FLOOR_BY_TYPE.get(rtype, WOOD_FLOORS)
        rooms.append(
            Room(
                rname,
                rtype,
                tuple(poly),
                floor_color=jitter(palette[int(rng.integers(len(palette)))], rng, 0.03),
            )
        )
        bx0, by0, bx1, by1 = shp.bounds
        room_rects.append(Rect(rname, rtype, bx0, by0, bx1, by1, poly=shp))
    if not rooms:
        raise FloorplanSkip("no_rooms", "no room label inside the outline")
    # ---- fixtures
    placer = Placer(rng, 0.0, keepouts=_door_keepouts(walls))
    dist_to_wall = cv2.distanceTransform((closed == 0).astype(np.uint8), cv2.DIST_L2, 3) * res

    def wall_dist(xy: tuple[float, float]) -> float:
        u, v = R(xy)
        return float(dist_to_wall[min(max(v, 0), H - 1), min(max(u, 0), W - 1)])

    for e in elems:
        cat = FIXTURES.get(e.category)
        if cat is None:
            continue
        (ax, ay), (bx, by) = M(e.x0, e.y0), M(e.x1, e.y1)
        x0, x1, y0, y1 = min(ax, bx), max(ax, bx), min(ay, by), max(ay, by)
        wx, wy = x1 - x0, y1 - y0
        if wx < 0.15 or wy < 0.15:
            continue
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        u, v = R((cx, cy))
        if not (0 <= u < W and 0 <= v < H) or not outer_mask[v, u]:
            continue
        length, depth = (wx, wy) if wx >= wy else (wy, wx)
        base_yaw = 0.0 if wx >= wy else math.pi / 2
        # back (-y local) towards the closer wall
        bdir = (math.sin(base_yaw), -math.cos(base_yaw))
        back = wall_dist((cx + bdir[0] * depth / 2, cy + bdir[1] * depth / 2))
        front = wall_dist((cx - bdir[0] * depth / 2, cy - bdir[1] * depth / 2))
        yaw = base_yaw if back <= front else base_yaw + math.pi
        c = F.category(cat)
        height = float(np.mean([c.size_min[2], c.size_max[2]]))
        if cat == "stairs":
            length, depth = max(length, depth), min(length, depth)
        room = comp_room.get(int(labels[v, u]))
        obj = SceneObject(
            id=placer.new_id(cat),
            category=cat,
            position=(round(cx, 3), round(cy, 3), 0.0),
            yaw=round(yaw, 4),
            size=(round(length, 3), round(depth, 3), round(height, 3)),
            color=F.sample_color(cat, rng),
            room=room,
        )
        placer.add(obj)
    n_fixtures = len(placer.objects)
    if cfg.furnish:
        placer.wall_half = t / 2
        for r in room_rects:
            if r.type in FURNISH_TYPES and r.poly is not None and r.poly.area > 4.0:
                if r.type == "kitchen":
                    if not any(o.room == r.name and o.category == "counter" for o in placer.objects):
                        placer.against_wall("counter", r)
                    placer.against_wall("fridge", r)
                    continue
                furnish(placer, r, rng)
    spec = SceneSpec(
        name=name or f"fp_{p.stem}",
        source="floorplan",
        split=split,
        walls=tuple(walls),
        floor=Floor(tuple(floor_poly), color=(0.55, 0.5, 0.45)),
        rooms=tuple(rooms),
        objects=(),
        metadata=SceneMetadata(
            source_file=p.name,
            scale_m_per_px=round(s, 6),
            seed=seed,
            generator=GENERATOR,
            notes=f"{n_fixtures} fixtures from the plan; scale from the {scale_rule}",
        ),
    )
    objects = list(placer.objects)
    for _ in range(len(objects) + 1):
        cand = replace(spec, objects=tuple(objects))
        ok, reason, start = _check(cand, cfg)
        if ok:
            return replace(cand, start_hint=start)
        blockers = [k for k, o in enumerate(objects) if F.category_blocks(o)]
        if not blockers:
            raise FloorplanSkip(*reason.split(": ", 1))
        objects.pop(blockers[-1])
    raise FloorplanSkip("room_unreachable", "furniture removal did not help")


def _mask_at(mask: np.ndarray, uv: tuple[int, int]) -> bool:
    u, v = uv
    return bool(0 <= v < mask.shape[0] and 0 <= u < mask.shape[1] and mask[v, u])


def _close_exterior_doors(walls: list[Wall], inside) -> list[Wall]:
    """Walls whose door openings all have room space on both sides (`inside(xy) -> bool`)."""
    out = []
    for w in walls:
        if not w.doors:
            out.append(w)
            continue
        (x0, y0), (x1, y1) = w.start, w.end
        L = w.length
        ux, uy = (x1 - x0) / L, (y1 - y0) / L
        nx, ny = -uy, ux
        keep = []
        k = w.thickness / 2 + 0.3
        for d in w.doors:
            for f in np.linspace(-0.4, 0.4, 9):  # anywhere across its width (walls may meet the door)
                cx, cy = x0 + ux * (d.offset + f * d.width), y0 + uy * (d.offset + f * d.width)
                if inside((cx + nx * k, cy + ny * k)) and inside((cx - nx * k, cy - ny * k)):
                    keep.append(d)
                    break
        out.append(replace(w, doors=tuple(keep)))
    return out


def _door_keepouts(walls: list[Wall], depth: float = 0.9) -> list[shapely.geometry.Polygon]:
    out = []
    for w in walls:
        (x0, y0), (x1, y1) = w.start, w.end
        L = w.length
        ux, uy = (x1 - x0) / L, (y1 - y0) / L
        nx, ny = -uy, ux
        for d in w.doors:
            cx, cy = x0 + ux * d.offset, y0 + uy * d.offset
            hw = d.width / 2 + 0.05
            out.append(
                shapely.geometry.Polygon(
                    [
                        (cx - ux * hw - nx * depth, cy - uy * hw - ny * depth),
                        (cx + ux * hw - nx * depth, cy + uy * hw - ny * depth),
                        (cx + ux * hw + nx * depth, cy + uy * hw + ny * depth),
                        (cx - ux * hw + nx * depth, cy - uy * hw + ny * depth),
                    ]
                )
            )
    return out


def _check(spec: SceneSpec, cfg: FloorplanConfig):
    g = build_navgrid(spec, cfg.check_radius, 0.05)
    comp = g.largest_component()
    free_m2 = float(comp.sum()) * g.resolution**2
    if free_m2 < cfg.min_free_m2:
        return False, f"too_small: {free_m2:.1f} m^2 navigable", None
    n, _labels = g.components()
    del n
    big_label = None
    for r in spec.rooms:
        shp = shapely.geometry.Polygon(r.polygon)
        if shp.area < cfg.min_room_m2 or r.type in EXEMPT_ROOMS:
            continue
        mask = np.zeros(g.free.shape, np.uint8)
        pts = ((np.asarray(r.polygon) - np.asarray(g.origin)) / g.resolution - 0.5).round().astype(np.int32)
        cv2.fillPoly(mask, [pts.reshape(-1, 1, 2)], 1)
        inside = mask.astype(bool)
        if not (inside & comp).any():
            if not (inside & g.free).any():
                return False, f"room_too_narrow: {r.name} ({shp.area:.1f} m^2) has no navigable cell", None
            return False, f"room_unreachable: {r.name}", None
        big_label = big_label or r.name
    ys, xs = np.nonzero(comp)
    pts = g.cell_to_world(np.stack([xs, ys], axis=1))
    # start: the free cell farthest from obstacles near the first big room's centre
    r0 = next((r for r in spec.rooms if r.name == big_label), spec.rooms[0])
    c = np.asarray(shapely.geometry.Polygon(r0.polygon).representative_point().coords[0])
    k = int(np.argmin(np.hypot(pts[:, 0] - c[0], pts[:, 1] - c[1])))
    return True, "", (round(float(pts[k, 0]), 3), round(float(pts[k, 1]), 3), 0.0)
