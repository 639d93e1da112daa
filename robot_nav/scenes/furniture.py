"""Furniture: composite trimesh primitives per category, recognisable at 128x128, with realistic sizes.

Local frame of every object: origin at the centre of its footprint on the floor, x along its length,
y along its depth, z up; its back is the -y side (the side that goes against a wall) and its front +y.
`object_parts(obj)` returns the coloured parts in that frame; `object_mesh(obj)` places them in the map.

    python -c "from robot_nav.scenes.furniture import CATEGORIES; print(len(CATEGORIES), sorted(CATEGORIES))"
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import trimesh

from robot_nav.errors import SceneError
from robot_nav.scenes.furniture_table import blocks_floor
from robot_nav.scenes.spec import RGB, SceneObject

Part = tuple[trimesh.Trimesh, RGB]


@dataclass(frozen=True)
class Category:
    name: str
    size_min: tuple[float, float, float]  # [m] smallest (length, depth, height)
    size_max: tuple[float, float, float]  # [m] largest (length, depth, height)
    palette: tuple[RGB, ...]  # main colours to pick from (then jittered per instance)
    against_wall: bool = True  # placement hint: back to a wall
    bottom_z: float = 0.0  # [m] height of its lowest point (paintings hang)
    builder: Callable[[np.ndarray, RGB], list[Part]] | None = None


# ----------------------------------------------------------------------------------------------------------
# Primitive helpers (all in the object frame, z = 0 at the floor).


def _box(cx: float, cy: float, z0: float, sx: float, sy: float, sz: float, color: RGB) -> Part:
    m = trimesh.creation.box(extents=(sx, sy, sz))
    m.apply_translation((cx, cy, z0 + sz / 2))
    return m, color


def _cyl(cx: float, cy: float, z0: float, r: float, h: float, color: RGB, sections: int = 12) -> Part:
    m = trimesh.creation.cylinder(radius=r, height=h, sections=sections)
    m.apply_translation((cx, cy, z0 + h / 2))
    return m, color


def _sphere(cx: float, cy: float, cz: float, r: float, color: RGB, sz: float = 1.0) -> Part:
    m = trimesh.creation.icosphere(subdivisions=1, radius=r)
    m.apply_scale((1.0, 1.0, sz))
    m.apply_translation((cx, cy, cz))
    return m, color


def _shade(c: RGB, f: float) -> RGB:
    return tuple(float(np.clip(v * f, 0.0, 1.0)) for v in c)  # type: ignore[return-value]


WHITE: RGB = (0.93, 0.93, 0.92)
BLACK: RGB = (0.06, 0.06, 0.07)
STEEL: RGB = (0.72, 0.73, 0.75)
WOOD: RGB = (0.55, 0.38, 0.22)
DARK_WOOD: RGB = (0.33, 0.22, 0.13)
GREEN: RGB = (0.20, 0.55, 0.22)
TERRACOTTA: RGB = (0.70, 0.36, 0.22)


def _legs(sx: float, sy: float, h: float, t: float, color: RGB, inset: float = 0.03) -> list[Part]:
    out = []
    for ux in (-1, 1):
        for uy in (-1, 1):
            out.append(_box(ux * (sx / 2 - inset - t / 2), uy * (sy / 2 - inset - t / 2), 0, t, t, h, color))
    return out


# ----------------------------------------------------------------------------------------------------------
# Builders: size = (length x, depth y, height z) [m], c = main colour.


def _bed(s: np.ndarray, c: RGB) -> list[Part]:
    sx, sy, sz = s
    frame = DARK_WOOD if sum(c) > 1.2 else WOOD
    return [
        _box(0, 0, 0, sx, sy, 0.3, frame),  # base
        _box(0, 0.05, 0.3, sx - 0.06, sy - 0.16, 0.2, WHITE),  # mattress
        _box(0, 0.2, 0.5, sx - 0.04, sy - 0.45, 0.05, c),  # duvet
        _box(-sx / 4, -sy / 2 + 0.3, 0.5, sx / 2 - 0.15, 0.35, 0.12, (0.96, 0.96, 0.96)),  # pillows
        _box(sx / 4, -sy / 2 + 0.3, 0.5, sx / 2 - 0.15, 0.35, 0.12, (0.96, 0.96, 0.96)),
        _box(0, -sy / 2 + 0.04, 0, sx, 0.08, sz, frame),  # headboard
    ]


def _sofa(s: np.ndarray, c: RGB) -> list[Part]:
    sx, sy, sz = s
    arm = 0.18
    return [
        _box(0, 0, 0.08, sx, sy, 0.32, c),  # seat base
        _box(0, -sy / 2 + 0.1, 0.4, sx, 0.2, sz - 0.4, _shade(c, 0.85)),  # back
        _box(-sx / 2 + arm / 2, 0.05, 0.4, arm, sy - 0.1, 0.22, _shade(c, 0.9)),  # arms
        _box(sx / 2 - arm / 2, 0.05, 0.4, arm, sy - 0.1, 0.22, _shade(c, 0.9)),
        _box(-sx / 4 + arm / 4, 0.08, 0.4, sx / 2 - arm - 0.03, sy - 0.3, 0.1, _shade(c, 1.12)),  # cushions
        _box(sx / 4 - arm / 4, 0.08, 0.4, sx / 2 - arm - 0.03, sy - 0.3, 0.1, _shade(c, 1.12)),
        *_legs(sx, sy, 0.08, 0.05, BLACK),
    ]


def _armchair(s: np.ndarray, c: RGB) -> list[Part]:
    sx, sy, sz = s
    return [
        _box(0, 0, 0.1, sx, sy, 0.32, c),
        _box(0, -sy / 2 + 0.09, 0.42, sx, 0.18, sz - 0.42, _shade(c, 0.85)),
        _box(-sx / 2 + 0.08, 0.04, 0.42, 0.16, sy - 0.08, 0.2, _shade(c, 0.9)),
        _box(sx / 2 - 0.08, 0.04, 0.42, 0.16, sy - 0.08, 0.2, _shade(c, 0.9)),
        *_legs(sx, sy, 0.1, 0.05, DARK_WOOD),
    ]


def _chair(s: np.ndarray, c: RGB) -> list[Part]:
    sx, sy, sz = s
    seat = 0.45
    return [
        *_legs(sx, sy, seat - 0.04, 0.04, _shade(c, 0.7), inset=0.01),
        _box(0, 0, seat - 0.04, sx, sy, 0.04, c),
        _box(0, -sy / 2 + 0.02, seat, sx, 0.04, sz - seat, _shade(c, 0.9)),
    ]


def _office_chair(s: np.ndarray, c: RGB) -> list[Part]:
    sx, sy, sz = s
    return [
        _box(0, 0, 0.0, sx * 0.9, 0.06, 0.05, BLACK),  # star base (two crossed bars)
        _box(0, 0, 0.0, 0.06, sy * 0.9, 0.05, BLACK),
        _cyl(0, 0, 0.05, 0.03, 0.38, STEEL),
        _box(0, 0, 0.43, sx * 0.85, sy * 0.85, 0.08, c),
        _box(0, -sy / 2 + 0.05, 0.55, sx * 0.8, 0.06, sz - 0.55, c),
    ]


def _table(s: np.ndarray, c: RGB) -> list[Part]:  # coffee / side table
    sx, sy, sz = s
    return [_box(0, 0, sz - 0.04, sx, sy, 0.04, c), *_legs(sx, sy, sz - 0.04, 0.05, _shade(c, 0.75))]


def _dining_table(s: np.ndarray, c: RGB) -> list[Part]:
    sx, sy, sz = s
    return [_box(0, 0, sz - 0.05, sx, sy, 0.05, c), *_legs(sx, sy, sz - 0.05, 0.07, _shade(c, 0.7), 0.06)]


def _desk(s: np.ndarray, c: RGB) -> list[Part]:
    sx, sy, sz = s
    return [
        _box(0, 0, sz - 0.04, sx, sy, 0.04, c),
        _box(sx / 2 - 0.22, 0, 0, 0.4, sy - 0.04, sz - 0.04, _shade(c, 0.85)),  # drawer block
        _box(-sx / 2 + 0.03, 0, 0, 0.04, sy - 0.04, sz - 0.04, _shade(c, 0.85)),  # side panel
        _box(-0.1, -sy / 2 + 0.12, sz, 0.5, 0.04, 0.32, BLACK),  # monitor
        _box(-0.1, -sy / 2 + 0.14, sz, 0.12, 0.1, 0.06, STEEL),
    ]


def _fridge(s: np.ndarray, c: RGB) -> list[Part]:
    sx, sy, sz = s
    return [
        _box(0, 0, 0, sx, sy, sz, c),
        _box(0, sy / 2 + 0.005, sz * 0.62, sx - 0.02, 0.01, 0.006, _shade(c, 0.6)),  # door gap
        _box(sx / 2 - 0.08, sy / 2 + 0.025, sz * 0.7, 0.025, 0.03, 0.3, STEEL),  # handles
        _box(sx / 2 - 0.08, sy / 2 + 0.025, sz * 0.3, 0.025, 0.03, 0.25, STEEL),
    ]


def _tv(s: np.ndarray, c: RGB) -> list[Part]:  # a TV on a low stand
    sx, sy, sz = s
    stand_h = 0.5
    screen_w = sx * 0.85
    return [
        _box(0, 0, 0, sx, sy, stand_h, c),  # stand
        _box(0, 0, stand_h, 0.3, 0.2, 0.03, BLACK),
        _box(0, -0.02, stand_h + 0.05, screen_w, 0.05, sz - stand_h - 0.05, BLACK),  # screen
        _box(0, 0.01, stand_h + 0.09, screen_w - 0.06, 0.01, sz - stand_h - 0.13, (0.12, 0.16, 0.25)),
    ]


def _toilet(s: np.ndarray, c: RGB) -> list[Part]:
    sx, sy, sz = s
    return [
        _box(0, -sy / 2 + 0.1, 0.38, sx, 0.2, sz - 0.38, c),  # tank
        _cyl(0, 0.06, 0, sx * 0.28, 0.38, c),  # pedestal
        _sphere(0, sy * 0.14, 0.38, sx * 0.5, c, sz=0.25),  # bowl
        _box(0, sy * 0.12, 0.4, sx * 0.85, sy * 0.55, 0.03, WHITE),  # seat
    ]


def _sink(s: np.ndarray, c: RGB) -> list[Part]:  # washbasin on a vanity cabinet
    sx, sy, sz = s
    return [
        _box(0, 0, 0, sx, sy, sz - 0.12, c),
        _box(0, 0, sz - 0.12, sx, sy, 0.12, WHITE),
        _box(0, 0.04, sz - 0.01, sx * 0.6, sy * 0.55, 0.012, (0.55, 0.6, 0.65)),  # basin hollow (visual)
        _cyl(0, -sy / 2 + 0.07, sz, 0.018, 0.2, STEEL, sections=8),  # tap
        _box(0, -sy / 2 + 0.02, sz + 0.2, sx * 0.8, 0.02, 0.6, (0.75, 0.85, 0.9)),  # mirror
    ]


def _bathtub(s: np.ndarray, c: RGB) -> list[Part]:
    sx, sy, sz = s
    t = 0.08
    return [
        _box(0, 0, 0, sx, sy, 0.12, c),
        _box(0, -sy / 2 + t / 2, 0.12, sx, t, sz - 0.12, c),
        _box(0, sy / 2 - t / 2, 0.12, sx, t, sz - 0.12, c),
        _box(-sx / 2 + t / 2, 0, 0.12, t, sy - 2 * t, sz - 0.12, c),
        _box(sx / 2 - t / 2, 0, 0.12, t, sy - 2 * t, sz - 0.12, c),
        _box(0, 0, 0.12, sx - 2 * t, sy - 2 * t, 0.2, (0.55, 0.75, 0.85)),  # water
        _cyl(-sx / 2 + 0.12, -sy / 2 + 0.05, sz, 0.02, 0.15, STEEL, sections=8),
    ]


def _shower(s: np.ndarray, c: RGB) -> list[Part]:
    sx, sy, sz = s
    glass = (0.75, 0.88, 0.92)
    return [
        _box(0, 0, 0, sx, sy, 0.08, WHITE),
        _box(0, sy / 2 - 0.01, 0.08, sx, 0.02, sz - 0.08, glass),
        _box(sx / 2 - 0.01, 0, 0.08, 0.02, sy, sz - 0.08, glass),
        _cyl(0, -sy / 2 + 0.05, sz - 0.3, 0.02, 0.3, STEEL, sections=8),
        _cyl(0, -sy / 2 + 0.12, sz - 0.32, 0.08, 0.02, c),
    ]


def _plant(s: np.ndarray, c: RGB) -> list[Part]:
    sx, sy, sz = s
    r = min(sx, sy) / 2
    pot_h = min(0.35, sz * 0.3)
    return [
        _cyl(0, 0, 0, r * 0.55, pot_h, TERRACOTTA),
        _cyl(0, 0, pot_h, 0.02, sz * 0.3, DARK_WOOD, sections=6),
        _sphere(0, 0, pot_h + (sz - pot_h) * 0.55, r, c, sz=(sz - pot_h) / (2 * r) * 0.95),
        _sphere(r * 0.35, r * 0.2, pot_h + (sz - pot_h) * 0.75, r * 0.6, _shade(c, 1.2)),
    ]


def _bookshelf(s: np.ndarray, c: RGB) -> list[Part]:
    sx, sy, sz = s
    parts = [
        _box(-sx / 2 + 0.02, 0, 0, 0.04, sy, sz, c),
        _box(sx / 2 - 0.02, 0, 0, 0.04, sy, sz, c),
        _box(0, -sy / 2 + 0.01, 0, sx, 0.02, sz, _shade(c, 0.8)),
    ]
    n = max(3, int(sz / 0.38))
    book_cols = ((0.7, 0.15, 0.12), (0.15, 0.3, 0.6), (0.85, 0.7, 0.2), (0.2, 0.5, 0.3), (0.9, 0.9, 0.85))
    for k in range(n + 1):
        z = k * (sz - 0.03) / n
        parts.append(_box(0, 0, z, sx - 0.08, sy, 0.03, c))
        if k < n:
            bw = (sx - 0.1) / 3
            for j in range(3):
                h = (sz / n) * (0.55 + 0.1 * ((k + j) % 3))
                col = book_cols[(k * 3 + j) % len(book_cols)]
                parts.append(
                    _box(-sx / 2 + 0.05 + bw * (j + 0.5), 0.02, z + 0.03, bw - 0.01, sy - 0.06, h, col)
                )
    return parts


def _lamp(s: np.ndarray, c: RGB) -> list[Part]:  # floor lamp
    sx, sy, sz = s
    r = min(sx, sy) / 2
    return [
        _cyl(0, 0, 0, r * 0.6, 0.03, BLACK),
        _cyl(0, 0, 0.03, 0.015, sz - 0.35, STEEL, sections=6),
        _cyl(0, 0, sz - 0.35, r, 0.35, c),  # shade
    ]


def _wardrobe(s: np.ndarray, c: RGB) -> list[Part]:
    sx, sy, sz = s
    return [
        _box(0, 0, 0, sx, sy, sz, c),
        _box(0, sy / 2 + 0.004, 0.05, 0.012, 0.008, sz - 0.1, _shade(c, 0.55)),  # door gap
        _box(-0.06, sy / 2 + 0.015, sz * 0.45, 0.02, 0.03, 0.25, STEEL),
        _box(0.06, sy / 2 + 0.015, sz * 0.45, 0.02, 0.03, 0.25, STEEL),
        _box(0, 0, sz - 0.04, sx + 0.02, sy + 0.02, 0.04, _shade(c, 0.8)),  # crown
    ]


def _dresser(s: np.ndarray, c: RGB) -> list[Part]:
    sx, sy, sz = s
    parts = [_box(0, 0, 0.05, sx, sy, sz - 0.05, c)]
    for k in range(3):
        z = 0.05 + (k + 0.5) * (sz - 0.05) / 3
        parts.append(
            _box(0, sy / 2 + 0.004, z - (sz - 0.05) / 6 + 0.01, sx - 0.04, 0.008, 0.012, _shade(c, 0.5))
        )
        parts.append(_box(0, sy / 2 + 0.015, z, 0.2, 0.03, 0.03, STEEL))
    return parts


def _nightstand(s: np.ndarray, c: RGB) -> list[Part]:
    _sx, _sy, sz = s
    return [
        *_dresser(s, c),
        _cyl(0.05, -0.02, sz, 0.06, 0.04, BLACK, sections=8),  # bedside lamp
        _cyl(0.05, -0.02, sz + 0.04, 0.012, 0.18, STEEL, sections=6),
        _cyl(0.05, -0.02, sz + 0.2, 0.1, 0.14, (0.95, 0.9, 0.75)),
    ]


def _oven(s: np.ndarray, c: RGB) -> list[Part]:  # stove with oven
    sx, sy, sz = s
    parts = [
        _box(0, 0, 0, sx, sy, sz, c),
        _box(0, sy / 2 + 0.005, 0.12, sx * 0.75, 0.01, sz * 0.5, BLACK),  # oven window
        _box(0, sy / 2 + 0.02, sz * 0.68, sx * 0.7, 0.03, 0.025, STEEL),  # handle
        _box(0, 0, sz, sx, sy, 0.01, BLACK),  # cooktop
    ]
    for ux in (-1, 1):
        for uy in (-1, 1):
            parts.append(_cyl(ux * sx / 4, uy * sy / 4, sz + 0.01, 0.09, 0.01, (0.25, 0.25, 0.27)))
    return parts


def _washing_machine(s: np.ndarray, c: RGB) -> list[Part]:
    sx, sy, sz = s
    door = trimesh.creation.cylinder(radius=sx * 0.32, height=0.03, sections=16)
    door.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, (1, 0, 0)))
    door.apply_translation((0, sy / 2 + 0.01, sz * 0.45))
    glass = trimesh.creation.cylinder(radius=sx * 0.24, height=0.04, sections=16)
    glass.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, (1, 0, 0)))
    glass.apply_translation((0, sy / 2 + 0.015, sz * 0.45))
    return [
        _box(0, 0, 0, sx, sy, sz, c),
        (door, STEEL),
        (glass, (0.15, 0.2, 0.3)),
        _box(0, sy / 2 + 0.005, sz - 0.12, sx - 0.06, 0.01, 0.08, (0.3, 0.3, 0.33)),  # panel
    ]


def _rug(s: np.ndarray, c: RGB) -> list[Part]:
    sx, sy, sz = s
    return [_box(0, 0, 0, sx, sy, sz, c), _box(0, 0, sz, sx * 0.7, sy * 0.6, 0.002, _shade(c, 0.7))]


def _painting(s: np.ndarray, c: RGB) -> list[Part]:  # hung on a wall: bottom_z ~ 1.1 m
    sx, sy, sz = s
    return [
        _box(0, 0, 0, sx, sy, sz, DARK_WOOD),
        _box(0, sy / 2, 0.05, sx - 0.1, 0.004, sz * 0.45, c),
        _box(0, sy / 2, 0.05 + sz * 0.45, sx - 0.1, 0.004, sz * 0.45 - 0.1, _shade(c, 1.5)),
    ]


def _stairs(s: np.ndarray, c: RGB) -> list[Part]:  # a staircase going up along +x
    sx, sy, sz = s
    n = max(4, int(sz / 0.18))
    parts = []
    for k in range(n):
        h = (k + 1) * sz / n
        parts.append(_box(-sx / 2 + (k + 0.5) * sx / n, 0, 0, sx / n, sy, h, c if k % 2 else _shade(c, 0.85)))
    parts.append(_box(0, -sy / 2 - 0.02, 0, sx, 0.04, sz + 0.9, _shade(c, 0.6)))  # side panel/rail
    return parts


def _counter(s: np.ndarray, c: RGB) -> list[Part]:  # kitchen counter with cabinets and a worktop
    sx, sy, sz = s
    parts = [
        _box(0, -0.02, 0.1, sx, sy - 0.04, sz - 0.14, c),
        _box(0, -0.06, 0, sx, sy - 0.12, 0.1, BLACK),  # plinth
        _box(0, 0, sz - 0.04, sx, sy, 0.04, (0.85, 0.84, 0.8)),  # worktop
        _box(0, -sy / 2 + 0.02, sz, sx, 0.04, 0.5, (0.9, 0.9, 0.92)),  # backsplash
    ]
    n = max(1, int(sx / 0.6))
    for k in range(n):
        x = -sx / 2 + (k + 0.5) * sx / n
        parts.append(_box(x, sy / 2 - 0.035, sz - 0.25, 0.15, 0.03, 0.02, STEEL))
    return parts


def _cabinet(s: np.ndarray, c: RGB) -> list[Part]:  # low sideboard / shoe cabinet
    sx, sy, sz = s
    return [
        _box(0, 0, 0.06, sx, sy, sz - 0.06, c),
        *_legs(sx, sy, 0.06, 0.04, BLACK),
        _box(0, sy / 2 + 0.004, 0.1, 0.01, 0.008, sz - 0.16, _shade(c, 0.5)),
        _cyl(-0.25 * sx, 0, sz, 0.08, 0.25, (0.2, 0.35, 0.6), sections=10),  # vase
    ]


def _plain_box(s: np.ndarray, c: RGB) -> list[Part]:
    return [_box(0, 0, 0, *s, c)]


def _cat(
    name: str, smin, smax, palette, builder, against_wall: bool = True, bottom_z: float = 0.0
) -> Category:
    return Category(name, tuple(smin), tuple(smax), tuple(palette), against_wall, bottom_z, builder)


FABRIC = ((0.35, 0.42, 0.55), (0.55, 0.25, 0.22), (0.45, 0.45, 0.47), (0.25, 0.4, 0.3), (0.75, 0.65, 0.5))
WOODS = ((0.55, 0.38, 0.22), (0.68, 0.52, 0.34), (0.35, 0.23, 0.14), (0.85, 0.78, 0.65))
APPLIANCE = ((0.92, 0.92, 0.92), (0.75, 0.76, 0.78), (0.2, 0.2, 0.22))

CATEGORIES: dict[str, Category] = {
    c.name: c
    for c in (
        _cat(
            "bed",
            (1.4, 2.0, 0.9),
            (1.8, 2.1, 1.1),
            ((0.3, 0.45, 0.7), (0.75, 0.3, 0.35), (0.5, 0.6, 0.4), (0.85, 0.75, 0.5)),
            _bed,
        ),
        _cat("sofa", (1.8, 0.85, 0.8), (2.4, 0.95, 0.9), FABRIC, _sofa),
        _cat("armchair", (0.8, 0.8, 0.8), (0.95, 0.9, 0.95), FABRIC, _armchair),
        _cat(
            "chair",
            (0.42, 0.45, 0.85),
            (0.48, 0.5, 0.95),
            (*WOODS, (0.8, 0.2, 0.15)),
            _chair,
            against_wall=False,
        ),
        _cat(
            "office_chair",
            (0.6, 0.6, 0.95),
            (0.65, 0.65, 1.1),
            ((0.1, 0.1, 0.12), (0.2, 0.25, 0.45), (0.6, 0.1, 0.1)),
            _office_chair,
            against_wall=False,
        ),
        _cat(
            "table", (0.9, 0.5, 0.4), (1.2, 0.7, 0.48), (*WOODS, (0.1, 0.1, 0.1)), _table, against_wall=False
        ),
        _cat("dining_table", (1.4, 0.8, 0.74), (1.8, 1.0, 0.78), WOODS, _dining_table, against_wall=False),
        _cat("desk", (1.2, 0.6, 0.74), (1.6, 0.75, 0.76), (*WOODS, (0.9, 0.9, 0.9)), _desk),
        _cat("fridge", (0.6, 0.65, 1.75), (0.75, 0.72, 1.95), APPLIANCE, _fridge),
        _cat("tv", (1.2, 0.4, 1.2), (1.8, 0.45, 1.45), ((0.2, 0.2, 0.22), *WOODS), _tv),
        _cat("toilet", (0.4, 0.65, 0.78), (0.45, 0.72, 0.82), ((0.96, 0.96, 0.96),), _toilet),
        _cat(
            "sink",
            (0.6, 0.45, 0.85),
            (0.9, 0.55, 0.9),
            (*WOODS, (0.95, 0.95, 0.95), (0.3, 0.35, 0.45)),
            _sink,
        ),
        _cat("bathtub", (1.5, 0.7, 0.55), (1.75, 0.8, 0.6), ((0.97, 0.97, 0.97),), _bathtub),
        _cat("shower", (0.8, 0.8, 2.0), (0.95, 0.95, 2.1), ((0.8, 0.8, 0.82),), _shower),
        _cat(
            "plant",
            (0.4, 0.4, 0.8),
            (0.6, 0.6, 1.5),
            ((0.2, 0.5, 0.2), (0.3, 0.6, 0.25), (0.15, 0.4, 0.2)),
            _plant,
            against_wall=False,
        ),
        _cat("bookshelf", (0.8, 0.3, 1.8), (1.2, 0.38, 2.1), (*WOODS, (0.95, 0.95, 0.95)), _bookshelf),
        _cat(
            "lamp",
            (0.35, 0.35, 1.5),
            (0.45, 0.45, 1.75),
            ((0.95, 0.9, 0.75), (0.95, 0.95, 0.95), (0.85, 0.5, 0.2)),
            _lamp,
            against_wall=False,
        ),
        _cat("wardrobe", (1.0, 0.58, 1.95), (2.0, 0.62, 2.2), (*WOODS, (0.95, 0.95, 0.93)), _wardrobe),
        _cat("dresser", (0.9, 0.45, 0.8), (1.3, 0.5, 0.95), WOODS, _dresser),
        _cat("nightstand", (0.42, 0.38, 0.5), (0.5, 0.42, 0.6), WOODS, _nightstand),
        _cat("oven", (0.6, 0.6, 0.88), (0.62, 0.62, 0.92), APPLIANCE, _oven),
        _cat(
            "washing_machine", (0.6, 0.6, 0.85), (0.62, 0.62, 0.88), ((0.95, 0.95, 0.95),), _washing_machine
        ),
        _cat(
            "counter",
            (1.2, 0.6, 0.9),
            (3.0, 0.65, 0.92),
            ((0.95, 0.95, 0.95), (0.3, 0.4, 0.5), (0.6, 0.45, 0.3), (0.25, 0.35, 0.3)),
            _counter,
        ),
        _cat("cabinet", (0.8, 0.4, 0.75), (1.6, 0.45, 0.9), (*WOODS, (0.2, 0.2, 0.2)), _cabinet),
        _cat(
            "rug",
            (1.4, 1.0, 0.01),
            (2.4, 1.8, 0.015),
            ((0.6, 0.2, 0.2), (0.2, 0.3, 0.55), (0.8, 0.75, 0.6), (0.35, 0.45, 0.35)),
            _rug,
            against_wall=False,
        ),
        _cat(
            "painting",
            (0.6, 0.03, 0.45),
            (1.2, 0.04, 0.85),
            ((0.8, 0.5, 0.2), (0.2, 0.45, 0.7), (0.7, 0.25, 0.4), (0.35, 0.6, 0.35)),
            _painting,
            bottom_z=1.2,
        ),
        _cat("stairs", (2.0, 0.9, 1.4), (3.0, 1.1, 1.8), WOODS, _stairs),
        _cat("closet", (0.8, 0.55, 2.0), (2.0, 0.65, 2.3), (*WOODS, (0.95, 0.95, 0.93)), _wardrobe),
    )
}


def category(name: str) -> Category:
    try:
        return CATEGORIES[name]
    except KeyError:
        raise SceneError(f"unknown furniture category {name!r} (known: {sorted(CATEGORIES)})") from None


def sample_size(name: str, rng: np.random.Generator) -> tuple[float, float, float]:
    c = category(name)
    lo, hi = np.asarray(c.size_min), np.asarray(c.size_max)
    return tuple(float(v) for v in np.round(lo + rng.random(3) * (hi - lo), 3))  # type: ignore[return-value]


def sample_color(name: str, rng: np.random.Generator, jitter: float = 0.06) -> RGB:
    """A palette colour of `name` with per-instance jitter of about `jitter` per channel."""
    c = category(name)
    base = np.asarray(c.palette[int(rng.integers(len(c.palette)))])
    col = np.clip(base * (1.0 + rng.normal(0, jitter)) + rng.normal(0, jitter / 2, 3), 0.0, 1.0)
    return tuple(float(v) for v in np.round(col, 3))  # type: ignore[return-value]


def object_parts(obj: SceneObject) -> list[Part]:
    """Coloured parts of `obj` in its local frame (see module docstring); unknown categories -> a box."""
    cat = CATEGORIES.get(obj.category)
    size = np.asarray(obj.size, dtype=float)
    builder = cat.builder if cat is not None and cat.builder is not None else _plain_box
    return builder(size, obj.color)


def category_blocks(obj: SceneObject) -> bool:
    """True if `obj` blocks the floor (an obstacle for the navigable grid)."""
    return blocks_floor(obj.category, obj.position[2])


def object_transform(obj: SceneObject) -> np.ndarray:
    """4x4 local -> map transform of `obj`."""
    T = trimesh.transformations.rotation_matrix(obj.yaw, (0, 0, 1))
    T[:3, 3] = obj.position
    return T
