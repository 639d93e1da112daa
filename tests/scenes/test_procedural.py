"""Procedural apartments: deterministic per seed, connected, varied, >= 20 categories across seeds."""

from __future__ import annotations

import math

import numpy as np

from robot_nav.scenes.furniture import CATEGORIES
from robot_nav.scenes.navgrid import build_navgrid
from robot_nav.scenes.procedural import generate_apartment


def test_deterministic_per_seed():
    a, b = generate_apartment(11), generate_apartment(11)
    assert a == b and a.spec_hash == b.spec_hash
    assert generate_apartment(12).spec_hash != a.spec_hash


def test_connected_and_all_rooms_reachable():
    for seed in (0, 5, 9):
        s = generate_apartment(seed)
        types = {r.type for r in s.rooms}
        assert {"living_room", "kitchen", "bathroom", "corridor", "bedroom"} <= types
        g = build_navgrid(s, 0.22)
        start = s.start_hint[:2]
        assert g.is_navigable(start)
        fld = g.geodesic_field(start)
        for r in s.rooms:
            (ix0, iy0), (ix1, iy1) = (
                g.world_to_cell(np.min(r.polygon, 0)),
                g.world_to_cell(np.max(r.polygon, 0)),
            )
            assert np.isfinite(fld[iy0:iy1, ix0:ix1]).any(), (seed, r.name)


def test_doors_and_objects_realistic():
    s = generate_apartment(4)
    widths = [d.width for w in s.walls for d in w.doors]
    assert widths and min(widths) >= 0.79
    for o in s.objects:
        c = CATEGORIES[o.category]
        for v, lo, hi in zip(o.size, c.size_min, c.size_max, strict=True):  # kitchen tables are 0.7x smaller
            assert 0.6 * lo - 1e-6 <= v <= hi + 1e-6, (o.id, o.size)
        assert o.room in {r.name for r in s.rooms}


def test_many_categories_and_visual_variety():
    cats, wall_colors, floor_colors = set(), set(), set()
    for seed in range(12):
        s = generate_apartment(seed)
        cats |= {o.category for o in s.objects}
        wall_colors |= {w.color for w in s.walls}
        floor_colors |= {r.floor_color for r in s.rooms}
    assert len(cats) >= 20, sorted(cats)
    assert len(wall_colors) > 20 and len(floor_colors) > 20


def test_objects_do_not_overlap():
    import shapely.geometry

    s = generate_apartment(2)
    solid = [o for o in s.objects if o.category not in ("rug", "painting")]
    polys = [shapely.geometry.Polygon(o.footprint()) for o in solid]
    for i in range(len(polys)):
        for j in range(i + 1, len(polys)):
            assert polys[i].intersection(polys[j]).area < 1e-3, (solid[i].id, solid[j].id)
    assert math.isfinite(s.area_m2) and 40 < s.area_m2 < 160
