"""NavGrid: geodesics vs straight lines, unreachable -> inf, geodesic >= euclidean, paths."""

from __future__ import annotations

import math

import numpy as np

from robot_nav.scenes.navgrid import build_navgrid
from robot_nav.scenes.spec import DoorOpening, Floor, SceneObject, SceneSpec, Wall

SQ = ((0.0, 0.0), (6.0, 0.0), (6.0, 4.0), (0.0, 4.0))


DOOR = (DoorOpening(3.2, 0.9),)


def _spec(doors=DOOR, objects=()) -> SceneSpec:
    walls = (
        *tuple(Wall(SQ[i], SQ[(i + 1) % 4]) for i in range(4)),
        Wall((3.0, 0.0), (3.0, 4.0), doors=doors),
    )
    return SceneSpec(name="g", source="builtin", walls=walls, floor=Floor(SQ), objects=objects)


def test_empty_room_geodesic_is_straight_line():
    g = build_navgrid(_spec(), 0.2)
    for a, b in (((0.6, 0.6), (2.4, 3.3)), ((1.0, 2.0), (2.5, 2.0)), ((0.5, 3.5), (2.5, 0.5))):
        d = g.geodesic_distance(a, b)
        e = math.dist(a, b)
        assert abs(d - e) < 0.04 * e + 0.03, (a, b, d, e)


def test_geodesic_through_door_longer_than_euclidean():
    g = build_navgrid(_spec(), 0.2)
    a, b = (1.0, 1.0), (5.0, 1.0)
    d = g.geodesic_distance(a, b)
    via_door = math.dist(a, (3.0, 3.2)) + math.dist((3.0, 3.2), b)
    assert d >= math.dist(a, b)
    assert abs(d - via_door) < 0.15
    path = g.shortest_path(a, b)
    assert np.allclose(path[0], a) and np.allclose(path[-1], b)
    assert all(g.is_navigable(p) for p in path[1:-1])
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    assert d - 0.15 < length < d + 0.15


def test_unreachable_is_inf():
    g = build_navgrid(_spec(doors=()), 0.2)
    assert g.geodesic_distance((1.0, 1.0), (5.0, 1.0)) == math.inf
    assert np.isinf(
        g.geodesic_field((5.0, 1.0))[g.world_to_cell((1.0, 1.0))[::-1][0], g.world_to_cell((1.0, 1.0))[0]]
    )
    assert len(g.shortest_path((1.0, 1.0), (5.0, 1.0))) == 0
    n, _ = g.components()
    assert n == 2


def test_door_narrower_than_robot_blocks():
    g = build_navgrid(_spec(doors=(DoorOpening(3.2, 0.35),)), 0.2)
    assert g.geodesic_distance((1.0, 1.0), (5.0, 1.0)) == math.inf


def test_geodesic_at_least_euclidean_random():
    rng = np.random.default_rng(0)
    obj = (SceneObject("t", "table", (1.5, 2.0, 0.0), 0.3, (1.0, 0.6, 0.7)),)
    g = build_navgrid(_spec(objects=obj), 0.2)
    ys, xs = np.nonzero(g.free)
    pts = g.cell_to_world(np.stack([xs, ys], 1))
    for _ in range(20):
        a, b = pts[rng.integers(len(pts))], pts[rng.integers(len(pts))]
        d = g.geodesic_distance(a, b)
        if math.isfinite(d):
            assert d >= math.dist(a, b) - 0.03


def test_objects_block_and_rugs_do_not():
    table = SceneObject("t", "table", (1.5, 2.0, 0.0), 0.0, (1.0, 0.6, 0.7))
    rug = SceneObject("r", "rug", (1.5, 2.0, 0.0), 0.0, (1.0, 0.6, 0.01))
    assert not build_navgrid(_spec(objects=(table,)), 0.2).is_navigable((1.5, 2.0))
    assert build_navgrid(_spec(objects=(rug,)), 0.2).is_navigable((1.5, 2.0))


def test_cached_per_radius():
    s = _spec()
    assert build_navgrid(s, 0.2) is build_navgrid(s, 0.2)
    assert build_navgrid(s, 0.2) is not build_navgrid(s, 0.3)
    assert build_navgrid(s, 0.3).free.sum() < build_navgrid(s, 0.2).free.sum()
