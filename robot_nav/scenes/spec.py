"""Versioned JSON scene spec: walls with door openings, floor, rooms, objects, metadata.

A `SceneSpec` is the single source of truth of a scene. Everything else (meshes for PyBullet, the
navigable grid, top-down renders, episodes) is derived from it deterministically, keyed by `spec_hash`.

Frames and units: map frame, z up, metres, yaw in radians counter-clockwise from +x (REP-103).

    python -c "from robot_nav.scenes.spec import load_scene_spec as l; print(l('scenes/specs/apt_demo.json'))"

JSON layout (version 1)::

    {"version": 1, "name": "...", "source": "procedural|floorplan|builtin", "split": "train|...|null",
     "walls": [{"start": [x, y], "end": [x, y], "thickness": 0.1, "height": 2.5, "color": [r, g, b],
                "doors": [{"offset": 1.2, "width": 0.9, "height": 2.05}]}],
     "floor": {"polygon": [[x, y], ...], "color": [r, g, b], "texture": null},
     "rooms": [{"name": "bedroom_0", "type": "bedroom", "polygon": [[x, y], ...],
                "floor_color": [r, g, b] | null, "floor_texture": null}],
     "objects": [{"id": "bed_0", "category": "bed", "position": [x, y, z], "yaw": 0.0,
                  "size": [sx, sy, sz], "color": [r, g, b], "room": "bedroom_0"}],
     "metadata": {"source_file": null, "scale_m_per_px": null, "seed": 3, "generator": "...", "notes": ""},
     "start_hint": [x, y, yaw] | null}

A door opening is a gap in its wall: `offset` is the distance [m] from the wall's start point to the
door's centre along the wall, `width` the gap [m]; above `height` the wall continues (a header).
An object's `position` is the centre of its footprint at its bottom (z = height of its lowest point,
0 for things standing on the floor); `size` is its (length along its own x, width along its own y,
height) [m] before rotating by `yaw`.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from robot_nav.errors import SceneError

SCENE_SPEC_VERSION = 1
SOURCES: tuple[str, ...] = ("procedural", "floorplan", "builtin")
SPLITS: tuple[str, ...] = ("train", "val_seen", "val_unseen", "test")

MAX_COORD = 1000.0  # [m] largest |x| or |y| of any point of a scene (a building fits with margin)
MAX_SIZE = 100.0  # [m] largest object dimension, wall thickness or wall height
INSIDE_TOL = 0.05  # [m] how far an object centre, spawn hint or room corner may lie outside the floor
CLOSED_TOL = 0.15  # [m] gap between the floor outline and the nearest wall counted as closed
GENERATED_SOURCES: tuple[str, ...] = ("procedural", "floorplan")  # make rooms and closed outlines

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]
RGB = tuple[float, float, float]


# ----------------------------------------------------------------------------------------------------------
# Validation helpers: each names the field path it checks.


def _num(value: Any, where: str, *, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SceneError(f"{where}: must be a number, got {value!r}")
    try:
        v = float(value)
    except OverflowError as exc:
        raise SceneError(f"{where}: must be finite, got an integer of {len(str(value))} digits") from exc
    if not math.isfinite(v):
        raise SceneError(f"{where}: must be finite, got {value!r}")
    if positive and v <= 0:
        raise SceneError(f"{where}: must be positive, got {value!r}")
    if nonneg and v < 0:
        raise SceneError(f"{where}: must be >= 0, got {value!r}")
    return v


def _vec(value: Any, n: int, where: str, *, positive: bool = False) -> tuple[float, ...]:
    what = f"{n} positive numbers" if positive else f"{n} numbers"
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) != n:
        raise SceneError(f"{where}: must be {what}, got {_short(value)}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
            raise SceneError(f"{where}: must be {what}, got {_short(value)}")
        if positive and float(v) <= 0:
            raise SceneError(f"{where}: must be {what}, got {_short(value)}")
        out.append(float(v))
    return tuple(out)


def _rgb(value: Any, where: str) -> RGB:
    v = _vec(value, 3, where)
    if any(c < 0.0 or c > 1.0 for c in v):
        raise SceneError(f"{where}: colour components must be in [0, 1], got {_short(value)}")
    return v  # type: ignore[return-value]


def _polygon(value: Any, where: str) -> tuple[Vec2, ...]:
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) < 3:
        raise SceneError(f"{where}: must be a polygon of >= 3 [x, y] points, got {_short(value)}")
    pts = tuple(_vec(p, 2, f"{where}[{i}]") for i, p in enumerate(value))
    if abs(polygon_area(pts)) < 1e-9:  # type: ignore[arg-type]
        raise SceneError(f"{where}: polygon has zero area")
    return pts  # type: ignore[return-value]


def _str(value: Any, where: str, *, allow_empty: bool = False) -> str:
    if not isinstance(value, str) or (not allow_empty and not value):
        raise SceneError(f"{where}: must be a non-empty string, got {value!r}")
    return value


def _short(value: Any) -> str:
    s = json.dumps(value) if _jsonable(value) else repr(value)
    return s if len(s) <= 80 else s[:77] + "..."


def _jsonable(value: Any) -> bool:
    try:
        json.dumps(value)
    except (TypeError, ValueError):
        return False
    return True


def polygon_area(points: Sequence[Sequence[float]]) -> float:
    """Signed area [m^2] (shoelace; positive for counter-clockwise)."""
    a = 0.0
    n = len(points)
    for i in range(n):
        x0, y0 = points[i]
        x1, y1 = points[(i + 1) % n]
        a += x0 * y1 - x1 * y0
    return 0.5 * a


# ----------------------------------------------------------------------------------------------------------
# The spec.


@dataclass(frozen=True)
class DoorOpening:
    offset: float  # [m] from the wall's start point to the door centre, along the wall
    width: float = 0.9  # [m] clear width of the gap
    height: float = 2.05  # [m] top of the gap; the wall continues above it as a header

    def __post_init__(self) -> None:
        _num(self.offset, "offset", nonneg=True)
        _num(self.width, "width", positive=True)
        _num(self.height, "height", positive=True)


@dataclass(frozen=True)
class Wall:
    start: Vec2  # [m] centre-line start (x, y)
    end: Vec2  # [m] centre-line end (x, y)
    thickness: float = 0.1  # [m]
    height: float = 2.5  # [m]
    color: RGB = (0.9, 0.9, 0.88)  # rgb in [0, 1]
    doors: tuple[DoorOpening, ...] = ()

    @property
    def length(self) -> float:
        return math.hypot(self.end[0] - self.start[0], self.end[1] - self.start[1])

    def __post_init__(self) -> None:
        _validate_wall(self, "wall")


@dataclass(frozen=True)
class Floor:
    polygon: tuple[Vec2, ...]  # [m] outline of the whole walkable floor, any orientation
    color: RGB = (0.6, 0.5, 0.4)  # rgb in [0, 1]
    texture: str | None = None  # optional texture name (see robot_nav.scenes.build)

    def __post_init__(self) -> None:
        _polygon(self.polygon, "floor.polygon")
        _rgb(self.color, "floor.color")


@dataclass(frozen=True)
class Room:
    name: str  # unique, e.g. "bedroom_0"
    type: str  # bedroom, kitchen, living_room, bathroom, corridor, dining_room, office, ...
    polygon: tuple[Vec2, ...]  # [m]
    floor_color: RGB | None = None  # rgb in [0, 1]; None: the scene floor's colour
    floor_texture: str | None = None

    @property
    def area(self) -> float:
        return abs(polygon_area(self.polygon))


@dataclass(frozen=True)
class SceneObject:
    id: str  # unique within the scene, e.g. "sofa_0"
    category: str  # semantic category, see robot_nav.scenes.furniture.CATEGORIES
    position: Vec3  # [m] centre of the footprint at the object's bottom
    yaw: float = 0.0  # [rad] CCW about z
    size: Vec3 = (1.0, 1.0, 1.0)  # [m] (along own x, along own y, height)
    color: RGB = (0.5, 0.5, 0.5)  # main colour, rgb in [0, 1]
    room: str | None = None  # name of the room it stands in

    def footprint(self) -> tuple[Vec2, Vec2, Vec2, Vec2]:
        """The four corners [m] of its rotated footprint rectangle (CCW)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        hx, hy = self.size[0] / 2, self.size[1] / 2
        x, y = self.position[0], self.position[1]
        out = []
        for dx, dy in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)):
            out.append((x + c * dx - s * dy, y + s * dx + c * dy))
        return tuple(out)  # type: ignore[return-value]


@dataclass(frozen=True)
class SceneMetadata:
    source_file: str | None = None  # floor-plan file name (not a path), if imported
    scale_m_per_px: float | None = None  # [m/px] of an imported plan
    seed: int | None = None  # generator seed, if procedural
    generator: str = ""  # e.g. "robot_nav.scenes.procedural v1"
    notes: str = ""


@dataclass(frozen=True)
class SceneSpec:
    name: str
    source: str  # "procedural" | "floorplan" | "builtin"
    walls: tuple[Wall, ...]
    floor: Floor
    rooms: tuple[Room, ...] = ()
    objects: tuple[SceneObject, ...] = ()
    metadata: SceneMetadata = field(default_factory=SceneMetadata)
    split: str | None = None  # "train" | "val_seen" | "val_unseen" | "test" | None
    start_hint: tuple[float, float, float] | None = None  # (x [m], y [m], yaw [rad]) a free spawn pose
    version: int = SCENE_SPEC_VERSION

    def __post_init__(self) -> None:
        validate_spec(self)

    # -- derived ---------------------------------------------------------------------------------------
    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) [m] of the floor polygon."""
        xs = [p[0] for p in self.floor.polygon]
        ys = [p[1] for p in self.floor.polygon]
        return (min(xs), min(ys), max(xs), max(ys))

    @property
    def area_m2(self) -> float:
        return abs(polygon_area(self.floor.polygon))

    def room(self, name: str) -> Room:
        for r in self.rooms:
            if r.name == name:
                return r
        raise SceneError(f"scene {self.name!r} has no room {name!r}")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        return _listify(d)

    def to_json(self, indent: int | None = 1) -> str:
        return json.dumps(self.to_dict(), indent=indent, sort_keys=False)

    @property
    def spec_hash(self) -> str:
        """16 hex digits of sha256 of the canonical JSON (without `split`, which changes no geometry)."""
        d = _floatify(self.to_dict())  # 1 and 1.0 hash alike, so a JSON round trip keeps the hash
        d.pop("split", None)
        canon = json.dumps(d, sort_keys=True, separators=(",", ":"), allow_nan=False)
        return hashlib.sha256(canon.encode()).hexdigest()[:16]


def _floatify(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _floatify(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_floatify(v) for v in x]
    if isinstance(x, int) and not isinstance(x, bool):
        return float(x)
    return x


def _listify(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _listify(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_listify(v) for v in x]
    if isinstance(x, float):
        return round(x, 6)
    return x


# ----------------------------------------------------------------------------------------------------------
# Validation of whole specs (dataclass instances) with field paths.


def _validate_wall(w: Wall, where: str) -> None:
    _vec(w.start, 2, f"{where}.start")
    _vec(w.end, 2, f"{where}.end")
    _num(w.thickness, f"{where}.thickness", positive=True)
    _num(w.height, f"{where}.height", positive=True)
    _rgb(w.color, f"{where}.color")
    length = math.hypot(w.end[0] - w.start[0], w.end[1] - w.start[1])
    if length < 1e-6:
        raise SceneError(f"{where}: start and end coincide ({list(w.start)})")
    spans = []
    for j, d in enumerate(w.doors):
        dw = f"{where}.doors[{j}]"
        if not isinstance(d, DoorOpening):
            raise SceneError(f"{dw}: must be a DoorOpening, got {type(d).__name__}")
        lo, hi = d.offset - d.width / 2, d.offset + d.width / 2
        if lo < -1e-6 or hi > length + 1e-6:
            raise SceneError(
                f"{dw}: opening [{lo:.3f}, {hi:.3f}] m lies outside the wall (length {length:.3f} m)"
            )
        if d.height > w.height + 1e-9:
            raise SceneError(f"{dw}.height: {d.height} exceeds the wall height {w.height}")
        spans.append((lo, hi, j))
    spans.sort()
    for (_, hi0, j0), (lo1, _, j1) in itertools.pairwise(spans):
        if lo1 < hi0 - 1e-6:
            raise SceneError(f"{where}.doors[{j1}]: overlaps {where}.doors[{j0}]")


def validate_spec(spec: SceneSpec) -> None:
    """Raise SceneError naming the first bad field of `spec`."""
    if spec.version != SCENE_SPEC_VERSION:
        raise SceneError(
            f"version: unsupported scene spec version {spec.version!r} (expected {SCENE_SPEC_VERSION})"
        )
    _str(spec.name, "name")
    if spec.source not in SOURCES:
        raise SceneError(f"source: must be one of {list(SOURCES)}, got {spec.source!r}")
    if spec.split is not None and spec.split not in SPLITS:
        raise SceneError(f"split: must be one of {list(SPLITS)} or null, got {spec.split!r}")
    if not spec.walls:
        raise SceneError("walls: a scene needs at least one wall")
    for i, w in enumerate(spec.walls):
        if not isinstance(w, Wall):
            raise SceneError(f"walls[{i}]: must be a Wall, got {type(w).__name__}")
        _validate_wall(w, f"walls[{i}]")
    _polygon(spec.floor.polygon, "floor.polygon")
    _rgb(spec.floor.color, "floor.color")
    names: set[str] = set()
    for i, r in enumerate(spec.rooms):
        _str(r.name, f"rooms[{i}].name")
        _str(r.type, f"rooms[{i}].type")
        if r.name in names:
            raise SceneError(f"rooms[{i}].name: duplicate room name {r.name!r}")
        names.add(r.name)
        _polygon(r.polygon, f"rooms[{i}].polygon")
        if r.floor_color is not None:
            _rgb(r.floor_color, f"rooms[{i}].floor_color")
    ids: set[str] = set()
    for i, o in enumerate(spec.objects):
        where = f"objects[{i}]"
        _str(o.id, f"{where}.id")
        if o.id in ids:
            raise SceneError(f"{where}.id: duplicate object id {o.id!r}")
        ids.add(o.id)
        _str(o.category, f"{where}.category")
        _vec(o.position, 3, f"{where}.position")
        _num(o.yaw, f"{where}.yaw")
        _vec(o.size, 3, f"{where}.size", positive=True)
        _rgb(o.color, f"{where}.color")
        if o.room is not None and o.room not in names:
            raise SceneError(f"{where}.room: unknown room {o.room!r}")
    if spec.metadata.scale_m_per_px is not None:
        _num(spec.metadata.scale_m_per_px, "metadata.scale_m_per_px", positive=True)
    if spec.start_hint is not None:
        _vec(spec.start_hint, 3, "start_hint")
    check_geometry(spec)


def _inside(point: Sequence[float], polygon: Sequence[Sequence[float]]) -> bool:
    """Even-odd point-in-polygon test."""
    x, y = float(point[0]), float(point[1])
    inside = False
    n = len(polygon)
    for i in range(n):
        (x0, y0), (x1, y1) = polygon[i - 1][:2], polygon[i][:2]
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


def _segment_distance(p: Sequence[float], a: Sequence[float], b: Sequence[float]) -> float:
    ax, ay, bx, by = float(a[0]), float(a[1]), float(b[0]), float(b[1])
    dx, dy = bx - ax, by - ay
    L2 = dx * dx + dy * dy
    t = 0.0 if L2 == 0 else min(1.0, max(0.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / L2))
    return math.hypot(p[0] - ax - t * dx, p[1] - ay - t * dy)


def _boundary_distance(point: Sequence[float], polygon: Sequence[Sequence[float]]) -> float:
    return min(_segment_distance(point, polygon[i - 1], polygon[i]) for i in range(len(polygon)))


def _in_floor(point: Sequence[float], polygon: Sequence[Sequence[float]]) -> bool:
    return _inside(point, polygon) or _boundary_distance(point, polygon) <= INSIDE_TOL


def check_geometry(spec: SceneSpec) -> None:
    """Geometric sanity of a spec, SceneError naming the first offending field: every coordinate within
    MAX_COORD and every size within MAX_SIZE; each room's corners, each object's centre and the spawn hint
    inside the floor polygon (INSIDE_TOL); for sources in GENERATED_SOURCES at least one room and the floor
    outline closed by walls (every point of it within CLOSED_TOL of a wall's outer face; door openings
    count as wall)."""
    points: list[tuple[str, Sequence[float]]] = [
        (f"floor.polygon[{i}]", p) for i, p in enumerate(spec.floor.polygon)
    ]
    for i, w in enumerate(spec.walls):
        points += [(f"walls[{i}].start", w.start), (f"walls[{i}].end", w.end)]
        for name, value in (("thickness", w.thickness), ("height", w.height)):
            if value > MAX_SIZE:
                raise SceneError(f"walls[{i}].{name}: {value} m exceeds {MAX_SIZE:g} m")
    for i, r in enumerate(spec.rooms):
        points += [(f"rooms[{i}].polygon[{j}]", p) for j, p in enumerate(r.polygon)]
    for i, o in enumerate(spec.objects):
        points.append((f"objects[{i}].position", o.position))
        if max(o.size) > MAX_SIZE or abs(o.position[2]) > MAX_SIZE:
            raise SceneError(
                f"objects[{i}]: size {list(o.size)} / height {o.position[2]} beyond {MAX_SIZE:g} m"
            )
    if spec.start_hint is not None:
        points.append(("start_hint", spec.start_hint))
    for where, p in points:
        if abs(p[0]) > MAX_COORD or abs(p[1]) > MAX_COORD:
            raise SceneError(f"{where}: {list(p[:2])} is beyond {MAX_COORD:g} m from the origin")
    if not spec.rooms and spec.source in GENERATED_SOURCES:
        raise SceneError(f"rooms: a {spec.source} scene needs at least one room")
    floor = spec.floor.polygon
    for i, r in enumerate(spec.rooms):
        for j, p in enumerate(r.polygon):
            if not _in_floor(p, floor):
                raise SceneError(f"rooms[{i}].polygon[{j}]: {list(p)} lies outside the floor polygon")
    for i, o in enumerate(spec.objects):
        if not _in_floor(o.position, floor):
            raise SceneError(
                f"objects[{i}].position: {o.id!r} at {list(o.position[:2])} lies outside the floor polygon"
            )
    if spec.start_hint is not None and not _in_floor(spec.start_hint, floor):
        raise SceneError(f"start_hint: {list(spec.start_hint[:2])} lies outside the floor polygon")
    if spec.source in GENERATED_SOURCES:
        _check_closed(spec)


def _check_closed(spec: SceneSpec) -> None:
    import numpy as np

    floor = np.asarray(spec.floor.polygon, dtype=float)
    starts = np.asarray([w.start for w in spec.walls], dtype=float)  # (M, 2)
    ends = np.asarray([w.end for w in spec.walls], dtype=float)
    half = np.asarray([w.thickness / 2.0 for w in spec.walls], dtype=float)
    d = ends - starts
    L2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    for i in range(len(floor)):
        a, b = floor[i - 1], floor[i]
        n = max(2, math.ceil(float(np.hypot(*(b - a))) / 0.1) + 1)
        pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)  # (N, 2)
        rel = pts[:, None, :] - starts[None, :, :]  # (N, M, 2)
        t = np.clip(np.einsum("nmk,mk->nm", rel, d) / L2, 0.0, 1.0)
        gap = np.linalg.norm(rel - t[..., None] * d[None], axis=2) - half[None, :]
        nearest = gap.min(axis=1)
        worst = int(np.argmax(nearest))
        if nearest[worst] > CLOSED_TOL:
            p = pts[worst]
            raise SceneError(
                f"walls: the floor outline is open at ({p[0]:.2f}, {p[1]:.2f}) (floor.polygon edge "
                f"{i - 1 if i else len(floor) - 1}-{i}: nearest wall {nearest[worst]:.2f} m away); a "
                f"{spec.source} scene must be enclosed by its walls"
            )


# ----------------------------------------------------------------------------------------------------------
# JSON (de)serialisation.


def _get(d: dict[str, Any], key: str, where: str, default: Any = ..., *, required: bool = True) -> Any:
    if key in d:
        return d[key]
    if default is not ... or not required:
        return None if default is ... else default
    raise SceneError(f"{where}{key}: missing")


def _obj(d: Any, where: str) -> dict[str, Any]:
    if not isinstance(d, dict):
        raise SceneError(f"{where}: must be an object, got {_short(d)}")
    return d


def _list(d: Any, where: str) -> list[Any]:
    if not isinstance(d, list):
        raise SceneError(f"{where}: must be a list, got {_short(d)}")
    return d


def _known(d: dict[str, Any], allowed: set[str], where: str) -> None:
    extra = sorted(set(d) - allowed)
    if extra:
        raise SceneError(f"{where}{extra[0]}: unknown field (allowed: {sorted(allowed)})")


def spec_from_dict(data: Any) -> SceneSpec:
    """Build and validate a SceneSpec from parsed JSON; errors name the field path."""
    d = _obj(data, "<root>")
    _known(
        d,
        {
            "version",
            "name",
            "source",
            "split",
            "walls",
            "floor",
            "rooms",
            "objects",
            "metadata",
            "start_hint",
        },
        "",
    )
    version = _get(d, "version", "")
    if version != SCENE_SPEC_VERSION:
        raise SceneError(
            f"version: unsupported scene spec version {version!r} (expected {SCENE_SPEC_VERSION})"
        )
    walls = []
    for i, wd in enumerate(_list(_get(d, "walls", ""), "walls")):
        w = f"walls[{i}]"
        wd = _obj(wd, w)
        _known(wd, {"start", "end", "thickness", "height", "color", "doors"}, f"{w}.")
        doors = []
        for j, dd in enumerate(_list(wd.get("doors", []), f"{w}.doors")):
            dw = f"{w}.doors[{j}]"
            dd = _obj(dd, dw)
            _known(dd, {"offset", "width", "height"}, f"{dw}.")
            doors.append(
                DoorOpening(
                    offset=_num(_get(dd, "offset", f"{dw}."), f"{dw}.offset", nonneg=True),
                    width=_num(dd.get("width", 0.9), f"{dw}.width", positive=True),
                    height=_num(dd.get("height", 2.05), f"{dw}.height", positive=True),
                )
            )
        start = _vec(_get(wd, "start", f"{w}."), 2, f"{w}.start")
        end = _vec(_get(wd, "end", f"{w}."), 2, f"{w}.end")
        thickness = _num(wd.get("thickness", 0.1), f"{w}.thickness", positive=True)
        height = _num(wd.get("height", 2.5), f"{w}.height", positive=True)
        color = _rgb(wd.get("color", [0.9, 0.9, 0.88]), f"{w}.color")
        try:
            wall = Wall(
                start=start, end=end, thickness=thickness, height=height, color=color, doors=tuple(doors)
            )
        except SceneError as exc:  # re-name "wall..." as "walls[i]..."
            raise SceneError(w + str(exc)[len("wall") :]) from exc
        walls.append(wall)
    fd = _obj(_get(d, "floor", ""), "floor")
    _known(fd, {"polygon", "color", "texture"}, "floor.")
    floor = Floor(
        polygon=_polygon(_get(fd, "polygon", "floor."), "floor.polygon"),
        color=_rgb(fd.get("color", [0.6, 0.5, 0.4]), "floor.color"),
        texture=fd.get("texture"),
    )
    rooms = []
    for i, rd in enumerate(_list(d.get("rooms", []), "rooms")):
        w = f"rooms[{i}]"
        rd = _obj(rd, w)
        _known(rd, {"name", "type", "polygon", "floor_color", "floor_texture"}, f"{w}.")
        fc = rd.get("floor_color")
        rooms.append(
            Room(
                name=_str(_get(rd, "name", f"{w}."), f"{w}.name"),
                type=_str(_get(rd, "type", f"{w}."), f"{w}.type"),
                polygon=_polygon(_get(rd, "polygon", f"{w}."), f"{w}.polygon"),
                floor_color=None if fc is None else _rgb(fc, f"{w}.floor_color"),
                floor_texture=rd.get("floor_texture"),
            )
        )
    objects = []
    for i, od in enumerate(_list(d.get("objects", []), "objects")):
        w = f"objects[{i}]"
        od = _obj(od, w)
        _known(od, {"id", "category", "position", "yaw", "size", "color", "room"}, f"{w}.")
        objects.append(
            SceneObject(
                id=_str(_get(od, "id", f"{w}."), f"{w}.id"),
                category=_str(_get(od, "category", f"{w}."), f"{w}.category"),
                position=_vec(_get(od, "position", f"{w}."), 3, f"{w}.position"),  # type: ignore[arg-type]
                yaw=_num(od.get("yaw", 0.0), f"{w}.yaw"),
                size=_vec(_get(od, "size", f"{w}."), 3, f"{w}.size", positive=True),  # type: ignore[arg-type]
                color=_rgb(od.get("color", [0.5, 0.5, 0.5]), f"{w}.color"),
                room=od.get("room"),
            )
        )
    md = _obj(d.get("metadata", {}), "metadata")
    _known(md, {"source_file", "scale_m_per_px", "seed", "generator", "notes"}, "metadata.")
    seed = md.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        raise SceneError(f"metadata.seed: must be an integer or null, got {seed!r}")
    scale = md.get("scale_m_per_px")
    meta = SceneMetadata(
        source_file=md.get("source_file"),
        scale_m_per_px=None if scale is None else _num(scale, "metadata.scale_m_per_px", positive=True),
        seed=seed,
        generator=str(md.get("generator", "")),
        notes=str(md.get("notes", "")),
    )
    sh = d.get("start_hint")
    return SceneSpec(
        name=_str(_get(d, "name", ""), "name"),
        source=_get(d, "source", ""),
        split=d.get("split"),
        walls=tuple(walls),
        floor=floor,
        rooms=tuple(rooms),
        objects=tuple(objects),
        metadata=meta,
        start_hint=None if sh is None else _vec(sh, 3, "start_hint"),  # type: ignore[arg-type]
        version=version,
    )


def load_scene_spec(path: str | Path) -> SceneSpec:
    """Read a scene spec JSON file; SceneError names the file and the bad field."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise SceneError(f"{p}: cannot read scene spec ({exc.strerror or exc})") from exc
    except UnicodeDecodeError as exc:
        raise SceneError(f"{p}: not UTF-8 text (byte {exc.start})") from exc
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise SceneError(f"{p}: not valid JSON (line {exc.lineno}: {exc.msg})") from exc
    try:
        return spec_from_dict(data)
    except SceneError as exc:
        raise SceneError(f"{p}: {exc}") from exc


def save_scene_spec(spec: SceneSpec, path: str | Path) -> Path:
    """Write `spec` as JSON (creating parent folders); returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(spec.to_json() + "\n")
    return p
