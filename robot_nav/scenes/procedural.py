"""Seeded procedural apartments: a living room, a corridor spine with rooms on both sides, doors, furniture.

Layout (before a random rotation/mirror): a living room spans the full depth at one end; a corridor runs
from it to the far end; the strips above and below the corridor are cut into 1-3 rooms each (kitchen,
bathroom, bedrooms, dining room, office, ...). Every room has a door (0.8-1.0 m) to the corridor or to a
neighbour; the kitchen often opens to the living room too. Interior walls are two half-thickness layers,
each in its room's wall colour; floors are coloured per room type. Furniture follows room-type rules:
against walls (back to the wall), groups (bed + nightstands, sofa + coffee table + rug facing a TV, table +
chairs, desk + chair), never inside a door's keep-out zone, never overlapping. The result is checked on a
NavGrid: all rooms must be reachable from each other; furniture that disconnects anything is removed.

    python -c "from robot_nav.scenes.procedural import generate_apartment; s = generate_apartment(3); \
print(s.name, len(s.rooms), len(s.objects), round(s.area_m2, 1))"
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace

import numpy as np
import shapely.geometry

from robot_nav.errors import SceneError
from robot_nav.scenes import furniture as F
from robot_nav.scenes.navgrid import build_navgrid
from robot_nav.scenes.spec import (
    RGB,
    DoorOpening,
    Floor,
    Room,
    SceneMetadata,
    SceneObject,
    SceneSpec,
    Wall,
)

GENERATOR = "robot_nav.scenes.procedural v1"


@dataclass(frozen=True)
class ProceduralConfig:
    width_range: tuple[float, float] = (8.5, 13.5)  # [m] apartment extent along the corridor
    depth_range: tuple[float, float] = (6.5, 9.5)  # [m] extent across the corridor
    corridor_width_range: tuple[float, float] = (1.2, 1.6)  # [m]
    door_width_range: tuple[float, float] = (0.8, 1.0)  # [m]
    wall_thickness: float = 0.12  # [m] full thickness (interior walls: two layers of half this)
    wall_height: float = 2.6  # [m]
    door_height: float = 2.05  # [m]
    check_radius: float = 0.22  # [m] robot radius for the connectivity check
    door_keepout: float = 1.0  # [m] free depth in front of each door, both sides

    def __post_init__(self) -> None:
        for name in ("width_range", "depth_range", "corridor_width_range", "door_width_range"):
            lo, hi = getattr(self, name)
            if not (0 < lo <= hi):
                raise SceneError(f"{name}: must be 0 < lo <= hi, got {(lo, hi)}")
        if self.door_width_range[0] <= 2 * self.check_radius:
            raise SceneError(f"door_width_range: doors narrower than the robot ({self.door_width_range})")


@dataclass
class Rect:
    """An axis-aligned room rectangle [m] (optionally its true polygon `poly`) that furniture is placed in."""

    name: str
    type: str
    x0: float
    y0: float
    x1: float
    y1: float
    poly: shapely.geometry.Polygon | None = None  # non-rectangular rooms (imported plans)

    @property
    def w(self) -> float:
        return self.x1 - self.x0

    @property
    def h(self) -> float:
        return self.y1 - self.y0


WALL_COLORS: tuple[RGB, ...] = (
    (0.93, 0.92, 0.88),
    (0.90, 0.86, 0.78),
    (0.82, 0.88, 0.92),
    (0.86, 0.92, 0.84),
    (0.95, 0.88, 0.82),
    (0.88, 0.84, 0.90),
    (0.80, 0.80, 0.78),
    (0.96, 0.94, 0.80),
    (0.75, 0.82, 0.86),
    (0.92, 0.80, 0.76),
)
WOOD_FLOORS: tuple[RGB, ...] = ((0.62, 0.45, 0.28), (0.72, 0.56, 0.38), (0.48, 0.33, 0.2), (0.8, 0.7, 0.55))
TILE_FLOORS: tuple[RGB, ...] = ((0.85, 0.85, 0.83), (0.6, 0.62, 0.65), (0.78, 0.72, 0.62), (0.45, 0.5, 0.55))
CARPET_FLOORS: tuple[RGB, ...] = ((0.55, 0.55, 0.6), (0.65, 0.58, 0.5), (0.45, 0.5, 0.42))
FLOOR_BY_TYPE = {
    "kitchen": TILE_FLOORS,
    "bathroom": TILE_FLOORS,
    "corridor": WOOD_FLOORS + TILE_FLOORS,
    "bedroom": WOOD_FLOORS + CARPET_FLOORS,
    "office": WOOD_FLOORS + CARPET_FLOORS,
}


def jitter(c: RGB, rng: np.random.Generator, s: float = 0.04) -> RGB:
    """`c` with Gaussian noise of std `s` per channel, clipped to [0, 1] (per-scene colour variation)."""
    return tuple(float(v) for v in np.round(np.clip(np.asarray(c) + rng.normal(0, s, 3), 0, 1), 3))  # type: ignore[return-value]


# ----------------------------------------------------------------------------------------------------------
# Layout.


def _split(length: float, n: int, rng: np.random.Generator, min_w: float) -> list[float]:
    w = rng.dirichlet(np.full(n, 4.0)) * (length - n * min_w) + min_w
    return list(np.cumsum(np.concatenate([[0.0], w])))


def _layout(rng: np.random.Generator, cfg: ProceduralConfig) -> list[Rect]:
    W = float(rng.uniform(*cfg.width_range))
    D = float(rng.uniform(*cfg.depth_range))
    cw = float(rng.uniform(*cfg.corridor_width_range))
    xl = float(np.clip(rng.uniform(0.3, 0.42) * W, 3.6, 6.0))
    yc = float(rng.uniform(0.42, 0.58) * (D - cw))
    rest = W - xl
    cap = max(1, int(rest // 2.4))
    n_top = int(rng.integers(1, min(3, cap) + 1))
    n_bot = int(rng.integers(1, min(3, cap) + 1))
    if n_top + n_bot < 3 and cap >= 2:
        n_top = 2
    rects = [
        Rect("living_room_0", "living_room", 0, 0, xl, D),
        Rect("corridor_0", "corridor", xl, yc, W, yc + cw),
    ]
    slots = []
    xs = _split(rest, n_bot, rng, 2.2)
    for i in range(n_bot):
        slots.append((xl + xs[i], 0.0, xl + xs[i + 1], yc))
    xs = _split(rest, n_top, rng, 2.2)
    for i in range(n_top):
        slots.append((xl + xs[i], yc + cw, xl + xs[i + 1], D))
    # types: kitchen next to the living room (first slot of a strip), smallest slot = bathroom
    areas = [(x1 - x0) * (y1 - y0) for x0, y0, x1, y1 in slots]
    order = list(np.argsort(areas))
    types: list[str | None] = [None] * len(slots)
    types[order[0]] = "bathroom"
    first = [i for i, s in enumerate(slots) if abs(s[0] - xl) < 1e-9 and types[i] is None]
    types[int(rng.choice(first)) if first else order[-1]] = "kitchen"
    extra = ["bedroom", "bedroom", "office", "dining_room", "bedroom", "bathroom"]
    extra = [extra[0]] + [str(e) for e in rng.permutation(extra[1:])]
    for i in range(len(slots)):
        if types[i] is None:
            types[i] = extra.pop(0)
    counts: dict[str, int] = {}
    for s, t in zip(slots, types, strict=True):
        k = counts.get(t, 0)
        counts[t] = k + 1
        rects.append(Rect(f"{t}_{k}", t, *s))  # type: ignore[arg-type]
    # random rotation by k*90 deg and mirror, then shift to the positive quadrant
    k = int(rng.integers(4))
    mirror = bool(rng.integers(2))
    out = []
    for r in rects:
        pts = np.array([[r.x0, r.y0], [r.x1, r.y1]])
        if mirror:
            pts[:, 0] = W - pts[:, 0]
        for _ in range(k):
            pts = np.stack([-pts[:, 1], pts[:, 0]], axis=1)
        out.append((r, pts))
    allp = np.concatenate([p for _, p in out])
    lo = allp.min(axis=0)
    res = []
    for r, p in out:
        p = np.round(p - lo, 3)
        res.append(Rect(r.name, r.type, *np.minimum(p[0], p[1]), *np.maximum(p[0], p[1])))
    return res


def _boundaries(
    rects: list[Rect],
) -> list[tuple[tuple[float, float], tuple[float, float], str | None, str | None]]:
    """Merged boundary segments (start, end, room on the left, room on the right) of axis-aligned rooms."""
    segs = []
    for horizontal in (True, False):
        lines: dict[float, list[float]] = {}
        for r in rects:
            for c in (r.y0, r.y1) if horizontal else (r.x0, r.x1):
                lines.setdefault(round(c, 3), []).extend([r.x0, r.x1] if horizontal else [r.y0, r.y1])
        for c, brk in lines.items():
            bs = sorted(set(round(b, 3) for b in brk))
            cur = None
            for a, b in itertools.pairwise(bs):
                m = (a + b) / 2
                # "left" of a segment going in +x (horizontal) is +y; going in +y (vertical) it is -x
                left = right = None
                for r in rects:
                    if horizontal and r.x0 <= m <= r.x1:
                        if abs(r.y0 - c) < 1e-6:
                            left = r.name
                        if abs(r.y1 - c) < 1e-6:
                            right = r.name
                    if not horizontal and r.y0 <= m <= r.y1:
                        if abs(r.x1 - c) < 1e-6:
                            left = r.name
                        if abs(r.x0 - c) < 1e-6:
                            right = r.name
                if left is None and right is None:
                    if cur:
                        segs.append(cur)
                    cur = None
                    continue
                p0 = (a, c) if horizontal else (c, a)
                p1 = (b, c) if horizontal else (c, b)
                if cur and cur[2] == left and cur[3] == right:
                    cur = (cur[0], p1, left, right)
                else:
                    if cur:
                        segs.append(cur)
                    cur = (p0, p1, left, right)
            if cur:
                segs.append(cur)
    return segs


# ----------------------------------------------------------------------------------------------------------
# Furniture.


class Placer:
    """Places furniture in rooms without overlaps, wall intersections or blocked doors (`keepouts`)."""

    def __init__(self, rng: np.random.Generator, wall_half: float, keepouts: list[shapely.geometry.Polygon]):
        self.rng = rng
        self.wall_half = wall_half
        self.keepouts = keepouts
        self.objects: list[SceneObject] = []
        self.polys: list[tuple[shapely.geometry.Polygon, float, float]] = []  # footprint, z0, z1
        self.counts: dict[str, int] = {}

    def new_id(self, cat: str) -> str:
        k = self.counts.get(cat, 0)
        self.counts[cat] = k + 1
        return f"{cat}_{k}"

    def fits(self, room: Rect, obj: SceneObject, *, floor_check: bool = True) -> bool:
        poly = shapely.geometry.Polygon(obj.footprint())
        if room.poly is not None:
            inner = room.poly.buffer(-self.wall_half + 1e-3)
        else:
            inner = shapely.geometry.box(
                room.x0 + self.wall_half - 1e-3,
                room.y0 + self.wall_half - 1e-3,
                room.x1 - self.wall_half + 1e-3,
                room.y1 - self.wall_half + 1e-3,
            )
        if not inner.contains(poly):
            return False
        z0, z1 = obj.position[2], obj.position[2] + obj.size[2]
        for k in self.keepouts:
            if k.intersects(poly):
                return False
        for p, a0, a1 in self.polys:
            if z0 < a1 and a0 < z1 and p.buffer(0.02).intersects(poly):
                if obj.category == "rug" or self._is_rug(p):
                    continue
                return False
        return True

    def _is_rug(self, poly: shapely.geometry.Polygon) -> bool:
        for o, (p, _, _) in zip(self.objects, self.polys, strict=True):
            if p is poly:
                return o.category == "rug"
        return False

    def add(self, obj: SceneObject) -> None:
        self.objects.append(obj)
        z0 = obj.position[2]
        self.polys.append((shapely.geometry.Polygon(obj.footprint()), z0, z0 + obj.size[2]))

    def make(self, cat: str, room: Rect, x: float, y: float, yaw: float, size=None, z: float | None = None):
        size = size or F.sample_size(cat, self.rng)
        z = F.category(cat).bottom_z if z is None else z
        return SceneObject(
            id=self.new_id(cat),
            category=cat,
            position=(round(x, 3), round(y, 3), round(z, 3)),
            yaw=round(yaw, 4),
            size=size,
            color=F.sample_color(cat, self.rng),
            room=room.name,
        )

    def against_wall(
        self, cat: str, room: Rect, tries: int = 30, side: int | None = None, size=None, gap: float = 0.01
    ) -> SceneObject | None:
        """Place `cat` with its back to one of the room's walls; side 0..3 = south, east, north, west."""
        size = size or F.sample_size(cat, self.rng)
        for _ in range(tries):
            s = int(self.rng.integers(4)) if side is None else side
            d = size[1] / 2 + self.wall_half + gap
            # yaw so that local -y (the back) points at the wall
            if s == 0:
                yaw, lo, hi = 0.0, room.x0, room.x1
            elif s == 1:
                yaw, lo, hi = math.pi / 2, room.y0, room.y1
            elif s == 2:
                yaw, lo, hi = math.pi, room.x0, room.x1
            else:
                yaw, lo, hi = -math.pi / 2, room.y0, room.y1
            half = size[0] / 2 + self.wall_half
            if hi - lo < 2 * half:
                continue
            t = float(self.rng.uniform(lo + half, hi - half))
            x, y = {0: (t, room.y0 + d), 1: (room.x1 - d, t), 2: (t, room.y1 - d), 3: (room.x0 + d, t)}[s]
            obj = self.make(cat, room, x, y, yaw, size=size)
            if self.fits(room, obj):
                self.add(obj)
                return obj
        return None

    def free_spot(self, cat: str, room: Rect, tries: int = 30, size=None, margin: float = 0.45):
        size = size or F.sample_size(cat, self.rng)
        for _ in range(tries):
            m = self.wall_half + margin + max(size[0], size[1]) / 2
            if room.w < 2 * m or room.h < 2 * m:
                m = self.wall_half + 0.05 + max(size[0], size[1]) / 2
                if room.w < 2 * m or room.h < 2 * m:
                    return None
            x = float(self.rng.uniform(room.x0 + m, room.x1 - m))
            y = float(self.rng.uniform(room.y0 + m, room.y1 - m))
            yaw = float(self.rng.choice([0.0, math.pi / 2])) + float(self.rng.normal(0, 0.05))
            obj = self.make(cat, room, x, y, yaw, size=size)
            if self.fits(room, obj):
                self.add(obj)
                return obj
        return None

    def corner(self, cat: str, room: Rect, tries: int = 8):
        size = F.sample_size(cat, self.rng)
        for _ in range(tries):
            cx = room.x0 + self.wall_half + size[0] / 2 + 0.05 if self.rng.random() < 0.5 else None
            x = cx if cx is not None else room.x1 - self.wall_half - size[0] / 2 - 0.05
            y = (
                (room.y0 + self.wall_half + size[1] / 2 + 0.05)
                if self.rng.random() < 0.5
                else (room.y1 - self.wall_half - size[1] / 2 - 0.05)
            )
            obj = self.make(cat, room, x, y, float(self.rng.uniform(-math.pi, math.pi)), size=size)
            if self.fits(room, obj):
                self.add(obj)
                return obj
        return None

    def in_front(
        self,
        anchor: SceneObject,
        cat: str,
        room: Rect,
        dist: float,
        size=None,
        facing: bool = True,
        lateral: float = 0.0,
        z: float | None = None,
    ):
        """Place `cat` at `dist` [m] in front of `anchor` (along its +y), facing it if `facing`."""
        size = size or F.sample_size(cat, self.rng)
        c, s = math.cos(anchor.yaw), math.sin(anchor.yaw)
        fy = anchor.size[1] / 2 + dist + size[1] / 2
        x = anchor.position[0] - s * fy + c * lateral
        y = anchor.position[1] + c * fy + s * lateral
        yaw = anchor.yaw + (math.pi if facing else 0.0)
        obj = self.make(cat, room, x, y, yaw, size=size, z=z)
        if self.fits(room, obj):
            self.add(obj)
            return obj
        self.counts[cat] -= 1
        return None

    def beside(self, anchor: SceneObject, cat: str, room: Rect, right: bool, gap: float = 0.05):
        size = F.sample_size(cat, self.rng)
        c, s = math.cos(anchor.yaw), math.sin(anchor.yaw)
        off = (anchor.size[0] / 2 + gap + size[0] / 2) * (1 if right else -1)
        back = -anchor.size[1] / 2 + size[1] / 2  # align backs
        x = anchor.position[0] + c * off - s * back
        y = anchor.position[1] + s * off + c * back
        obj = self.make(cat, room, x, y, anchor.yaw, size=size)
        if self.fits(room, obj):
            self.add(obj)
            return obj
        self.counts[cat] -= 1
        return None

    def painting(self, room: Rect):
        return self.against_wall("painting", room, tries=12, gap=0.0)


def furnish(p: Placer, room: Rect, rng: np.random.Generator) -> None:
    """Furnish `room` by its type with `p` (procedural apartments and imported floor plans alike)."""
    t = room.type
    if t == "bedroom":
        bed = p.against_wall("bed", room, tries=40)
        if bed is not None:
            p.beside(bed, "nightstand", room, right=True)
            p.beside(bed, "nightstand", room, right=False)
        p.against_wall("wardrobe", room)
        if rng.random() < 0.6:
            p.against_wall("dresser", room)
        if rng.random() < 0.5:
            p.corner("plant", room)
        if rng.random() < 0.3:
            p.against_wall("desk", room)
        if rng.random() < 0.4:
            p.free_spot("rug", room, margin=0.2)
        p.painting(room)
    elif t == "living_room":
        sofa = p.against_wall("sofa", room, tries=40)
        if sofa is not None:
            p.in_front(sofa, "rug", room, dist=0.05, facing=False)
            p.in_front(sofa, "table", room, dist=0.45, facing=False, z=0.0)
            side = {0.0: 2, round(math.pi / 2, 4): 3, round(math.pi, 4): 0, round(-math.pi / 2, 4): 1}.get(
                sofa.yaw
            )
            if side is not None:
                p.against_wall("tv", room, side=side, tries=15)
            p.beside(sofa, "lamp", room, right=bool(rng.integers(2)), gap=0.1)
        for _ in range(int(rng.integers(1, 3))):
            p.against_wall("armchair", room)
        p.against_wall("bookshelf", room)
        if rng.random() < 0.5:
            p.against_wall("cabinet", room)
        for _ in range(int(rng.integers(1, 3))):
            p.corner("plant", room)
        if rng.random() < 0.15:
            p.against_wall("stairs", room)
        for _ in range(int(rng.integers(1, 3))):
            p.painting(room)
        if rng.random() < 0.5 and room.w * room.h > 22:  # dining corner in a big living room
            _dining(p, room, rng)
    elif t == "kitchen":
        counter = p.against_wall("counter", room, tries=40, size=_counter_size(room, p))
        right = bool(rng.integers(2))
        if counter is None or (
            p.beside(counter, "fridge", room, right=right) is None
            and p.beside(counter, "fridge", room, right=not right) is None
        ):
            p.against_wall("fridge", room)
        if counter is None or (
            p.beside(counter, "oven", room, right=not right) is None
            and p.beside(counter, "oven", room, right=right) is None
        ):
            p.against_wall("oven", room)
        if rng.random() < 0.6:
            p.against_wall("washing_machine", room)
        area = room.w * room.h
        if area > 9 and rng.random() < 0.85:
            _dining(p, room, rng, small=area < 16)
        if area > 16:  # big kitchens: a second counter run and a cabinet
            p.against_wall("counter", room, size=_counter_size(room, p))
            p.against_wall("cabinet", room)
        if rng.random() < 0.4:
            p.corner("plant", room)
        if rng.random() < 0.5:
            p.painting(room)
    elif t == "bathroom":
        p.against_wall("toilet", room, tries=40)
        p.against_wall("sink", room, tries=40)
        if not p.against_wall("bathtub", room, tries=25):
            p.against_wall("shower", room, tries=25)
        if rng.random() < 0.5:
            p.against_wall("washing_machine", room)
        if rng.random() < 0.3:
            p.free_spot("rug", room, margin=0.1)
    elif t == "office":
        desk = p.against_wall("desk", room, tries=40)
        if desk is not None:
            p.in_front(desk, "office_chair", room, dist=0.03, facing=True)
        p.against_wall("bookshelf", room)
        if rng.random() < 0.6:
            p.against_wall("bookshelf", room)
        if rng.random() < 0.5:
            p.against_wall("armchair", room)
        p.corner("plant", room)
        p.corner("lamp", room)
        p.painting(room)
    elif t == "dining_room":
        _dining(p, room, rng)
        p.against_wall("cabinet", room)
        if rng.random() < 0.5:
            p.against_wall("bookshelf", room)
        p.corner("plant", room)
        for _ in range(int(rng.integers(1, 3))):
            p.painting(room)
    elif t == "corridor":
        if rng.random() < 0.6:
            p.against_wall("cabinet", room, tries=20)
        if rng.random() < 0.5:
            p.corner("plant", room)
        if rng.random() < 0.5:
            p.free_spot("rug", room, margin=0.0)
        for _ in range(int(rng.integers(1, 4))):
            p.painting(room)


def _counter_size(room: Rect, p: Placer) -> tuple[float, float, float]:
    cat = F.category("counter")
    longest = max(room.w, room.h) - 2 * p.wall_half - 0.8
    sx = float(np.clip(p.rng.uniform(0.5, 0.85) * longest, cat.size_min[0], cat.size_max[0]))
    return (round(sx, 3), 0.62, 0.91)


def _dining(p: Placer, room: Rect, rng: np.random.Generator, small: bool = False) -> None:
    size = F.sample_size("dining_table", rng)
    if small:
        size = (round(size[0] * 0.7, 3), round(size[1] * 0.85, 3), size[2])
    table = p.free_spot("dining_table", room, size=size, margin=0.6 if small else 0.75)
    if table is None:
        return
    n_side = 2 if table.size[0] > 1.3 else 1
    for sign in (1, -1):  # chairs on both long sides, facing the table (their front towards it)
        for k in range(n_side):
            lat = (k - (n_side - 1) / 2) * 0.6
            yaw = table.yaw + (0.0 if sign > 0 else math.pi)
            dummy = SceneObject("tmp", "chair", table.position, yaw, table.size, table.color)
            p.in_front(dummy, "chair", room, dist=0.03, facing=True, lateral=lat)


# ----------------------------------------------------------------------------------------------------------


def generate_apartment(
    seed: int, config: ProceduralConfig | None = None, name: str | None = None, split: str | None = None
) -> SceneSpec:
    """A connected, furnished apartment, deterministic in `seed` (raises SceneError if none is found)."""
    cfg = config or ProceduralConfig()
    for attempt in range(8):
        rng = np.random.default_rng([int(seed), attempt])
        spec = _try_generate(rng, cfg, name or f"proc_{seed:05d}", seed, split)
        if spec is not None:
            return spec
    raise SceneError(f"seed {seed}: no connected apartment after 8 attempts")


def _try_generate(rng: np.random.Generator, cfg: ProceduralConfig, name: str, seed: int, split: str | None):
    rects = _layout(rng, cfg)
    {r.name: r for r in rects}
    t = cfg.wall_thickness
    segs = _boundaries(rects)
    # doors: every room to the corridor if adjacent, else to the living room; kitchen also to living room
    adj: dict[tuple[str, str], int] = {}
    min_len = cfg.door_width_range[0] + 0.3
    for i, (p0, p1, a, b) in enumerate(segs):
        if a and b:
            L = math.dist(p0, p1)
            key = tuple(sorted((a, b)))
            if L >= min_len and (key not in adj or L > math.dist(*segs[adj[key]][:2])):
                adj[key] = i  # type: ignore[index]
    doors: dict[int, list[DoorOpening]] = {}
    connected = {"living_room_0"}

    def add_door(key: tuple[str, str], archway: bool = False) -> None:
        i = adj[key]
        if i in doors:
            return
        L = math.dist(segs[i][0], segs[i][1])
        w = float(np.round(rng.uniform(*cfg.door_width_range), 3))
        w = min(w, L - 0.3)
        if archway:  # a corridor end opening onto a room: as wide as the corridor allows
            w = round(max(w, L - 0.3), 3)
        m = w / 2 + 0.15
        off = float(np.round(rng.uniform(m, L - m), 3)) if L > 2 * m else round(L / 2, 3)
        doors[i] = [DoorOpening(offset=off, width=w, height=cfg.door_height)]

    def pair(a: str, b: str) -> tuple[str, str]:
        return tuple(sorted((a, b)))  # type: ignore[return-value]

    if pair("corridor_0", "living_room_0") in adj:
        add_door(pair("corridor_0", "living_room_0"), archway=True)
        connected.add("corridor_0")
    for r in rects:
        if r.type in ("living_room", "corridor"):
            continue
        if pair(r.name, "corridor_0") in adj:
            add_door(pair(r.name, "corridor_0"))
            connected.add(r.name)
        if (
            r.type in ("kitchen", "dining_room")
            and pair(r.name, "living_room_0") in adj
            and (r.name not in connected or rng.random() < 0.6)
        ):
            add_door(pair(r.name, "living_room_0"))
            connected.add(r.name)
    for _ in range(len(rects)):  # anything left: a door to any connected neighbour
        for r in rects:
            if r.name in connected:
                continue
            for key in adj:
                if r.name in key and adj[key] not in doors and (key[0] in connected or key[1] in connected):
                    add_door(key)
                    connected.add(r.name)
                    break
    if len(connected) != len(rects):
        return None
    # walls: interior boundaries as two half-thickness layers coloured by their rooms
    wall_color = {r.name: jitter(WALL_COLORS[int(rng.integers(len(WALL_COLORS)))], rng, 0.02) for r in rects}
    walls: list[Wall] = []
    keepouts: list[shapely.geometry.Polygon] = []
    for i, (p0, p1, left, right) in enumerate(segs):
        ds = tuple(doors.get(i, ()))
        ux, uy = (p1[0] - p0[0]) / math.dist(p0, p1), (p1[1] - p0[1]) / math.dist(p0, p1)
        nx, ny = -uy, ux  # left normal
        for d in ds:
            cx, cy = p0[0] + ux * d.offset, p0[1] + uy * d.offset
            hw, k = d.width / 2 + 0.05, cfg.door_keepout
            keepouts.append(
                shapely.geometry.Polygon(
                    [
                        (cx - ux * hw - nx * k, cy - uy * hw - ny * k),
                        (cx + ux * hw - nx * k, cy + uy * hw - ny * k),
                        (cx + ux * hw + nx * k, cy + uy * hw + ny * k),
                        (cx - ux * hw + nx * k, cy - uy * hw + ny * k),
                    ]
                )
            )
        if left and right:
            for side, room in ((1, left), (-1, right)):
                o = side * t / 4
                walls.append(
                    Wall(
                        start=(round(p0[0] + nx * o, 4), round(p0[1] + ny * o, 4)),
                        end=(round(p1[0] + nx * o, 4), round(p1[1] + ny * o, 4)),
                        thickness=t / 2,
                        height=cfg.wall_height,
                        color=wall_color[room],
                        doors=ds,
                    )
                )
        else:
            room = left or right
            walls.append(
                Wall(start=p0, end=p1, thickness=t, height=cfg.wall_height, color=wall_color[room], doors=ds)
            )
    rooms = []
    for r in rects:
        palette = FLOOR_BY_TYPE.get(r.type, WOOD_FLOORS)
        fc = jitter(palette[int(rng.integers(len(palette)))], rng, 0.03)
        rooms.append(
            Room(r.name, r.type, ((r.x0, r.y0), (r.x1, r.y0), (r.x1, r.y1), (r.x0, r.y1)), floor_color=fc)
        )
    xs = [v for r in rects for v in (r.x0, r.x1)]
    ys = [v for r in rects for v in (r.y0, r.y1)]
    floor = Floor(
        ((min(xs), min(ys)), (max(xs), min(ys)), (max(xs), max(ys)), (min(xs), max(ys))),
        color=(0.5, 0.45, 0.4),
    )
    placer = Placer(rng, t / 2, keepouts)
    for r in rects:
        furnish(placer, r, rng)
    meta = SceneMetadata(seed=int(seed), generator=GENERATOR)
    objects = list(placer.objects)
    base = SceneSpec(
        name=name,
        source="procedural",
        walls=tuple(walls),
        floor=floor,
        rooms=tuple(rooms),
        objects=(),
        metadata=meta,
        split=split,
    )
    # connectivity: every room reachable; drop furniture (last placed first) that breaks it
    for _ in range(len(objects) + 1):
        spec = replace(base, objects=tuple(objects))
        ok, start = _check_connected(spec, cfg.check_radius)
        if ok:
            return replace(spec, start_hint=start)
        removable = [k for k, o in enumerate(objects) if F.category_blocks(o)]
        if not removable:
            return None
        objects.pop(removable[-1])
    return None


def _check_connected(spec: SceneSpec, radius: float):
    """(all rooms share one free component, start hint (x, y, yaw) near the first room's centre)."""
    g = build_navgrid(spec, radius, 0.05)
    comp = g.largest_component()
    if not comp.any():
        return False, None
    for r in spec.rooms:
        xs = [p[0] for p in r.polygon]
        ys = [p[1] for p in r.polygon]
        (ix0, iy0), (ix1, iy1) = g.world_to_cell((min(xs), min(ys))), g.world_to_cell((max(xs), max(ys)))
        if not comp[max(iy0, 0) : iy1 + 1, max(ix0, 0) : ix1 + 1].any():
            return False, None
    r0 = spec.rooms[0]
    cx = float(np.mean([p[0] for p in r0.polygon]))
    cy = float(np.mean([p[1] for p in r0.polygon]))
    ys, xs = np.nonzero(comp)
    pts = g.cell_to_world(np.stack([xs, ys], axis=1))
    k = int(np.argmin(np.hypot(pts[:, 0] - cx, pts[:, 1] - cy)))
    return True, (round(float(pts[k, 0]), 3), round(float(pts[k, 1]), 3), 0.0)
