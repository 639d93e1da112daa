"""`build_test_room()`: the built-in furnished test room (6 m x 5 m, two rooms joined by a doorway).

Layout (map frame, z up; x in [0, 6], y in [0, 5]):

- outer walls 0.1 m thick, 2.5 m high, along the floor boundary;
- a partition wall at x in [4.0, 4.1] with a 0.9 m doorway at y in [0.8, 1.7] (lintel above 2.1 m): the main
  room (x < 4) and a side room (x > 4.1);
- furniture: sofa, table (top + four legs, a concave mesh), chair, plant (cylinder) in the main room; bed and
  cabinet in the side room; a visual-only floor slab (category "floor").

The start hint (1.5, 2.5, 0) faces the partition wall 2.5 m ahead with nothing in between. Meshes are
written once as .obj under `robot_nav.paths.cache_dir()/scenes/test_room_v2/`.

    python -c "from robot_nav.scenes.test_room import build_test_room; print(build_test_room())"
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from robot_nav.paths import cache_dir
from robot_nav.scenes.types import BuiltScene, SceneBody

TEST_ROOM_NAME = "test_room"
_VERSION = "v2"  # bump when the geometry below changes (the cache is keyed by it)
WALL_HEIGHT = 2.5  # [m]
WALL_T = 0.1  # [m]


def _box(x0: float, y0: float, z0: float, x1: float, y1: float, z1: float):
    import trimesh

    box = trimesh.creation.box(extents=[x1 - x0, y1 - y0, z1 - z0])
    box.apply_translation([(x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2])
    return box


def _geometry() -> list[tuple[str, str, object, tuple[float, float, float, float], bool]]:
    """(name, category, trimesh mesh, rgba, collide) of every body."""
    import trimesh

    h, t = WALL_HEIGHT, WALL_T
    wall_rgba = (0.85, 0.83, 0.78, 1.0)
    partition = trimesh.util.concatenate(
        [
            _box(4.0, t, 0.0, 4.1, 0.8, h),  # below the doorway
            _box(4.0, 1.7, 0.0, 4.1, 5.0 - t, h),  # above the doorway
            _box(4.0, 0.8, 2.1, 4.1, 1.7, h),  # lintel
        ]
    )
    legs = [
        _box(x - 0.03, y - 0.03, 0.0, x + 0.03, y + 0.03, 0.72) for x in (1.95, 3.05) for y in (3.45, 4.15)
    ]
    table = trimesh.util.concatenate([_box(1.9, 3.4, 0.72, 3.1, 4.2, 0.76), *legs])
    plant = trimesh.creation.cylinder(radius=0.2, height=1.0, sections=24)
    plant.apply_translation([0.5, 0.5, 0.5])
    return [
        ("floor", "floor", _box(0.0, 0.0, -0.02, 6.0, 5.0, 0.0), (0.62, 0.52, 0.40, 1.0), False),
        ("wall_south", "wall", _box(0.0, 0.0, 0.0, 6.0, t, h), wall_rgba, True),
        ("wall_north", "wall", _box(0.0, 5.0 - t, 0.0, 6.0, 5.0, h), wall_rgba, True),
        ("wall_west", "wall", _box(0.0, t, 0.0, t, 5.0 - t, h), wall_rgba, True),
        ("wall_east", "wall", _box(6.0 - t, t, 0.0, 6.0, 5.0 - t, h), wall_rgba, True),
        ("wall_partition", "wall", partition, (0.80, 0.80, 0.86, 1.0), True),
        ("sofa_0", "sofa", _box(0.2, 3.0, 0.0, 0.95, 4.8, 0.8), (0.20, 0.35, 0.65, 1.0), True),
        ("table_0", "table", table, (0.55, 0.35, 0.18, 1.0), True),
        ("chair_0", "chair", _box(2.3, 2.85, 0.0, 2.75, 3.3, 0.9), (0.80, 0.20, 0.20, 1.0), True),
        ("plant_0", "plant", plant, (0.15, 0.60, 0.20, 1.0), True),
        ("bed_0", "bed", _box(4.3, 3.0, 0.0, 5.9, 4.9, 0.5), (0.90, 0.90, 0.95, 1.0), True),
        ("cabinet_0", "cabinet", _box(5.4, 0.2, 0.0, 5.9, 0.8, 1.8), (0.45, 0.30, 0.25, 1.0), True),
    ]


def _write_atomic(mesh, path: Path) -> None:
    fd, tmp = tempfile.mkstemp(suffix=".obj", dir=path.parent)
    os.close(fd)
    try:
        mesh = mesh.copy()
        mesh.unmerge_vertices()  # per-face vertices: flat shading (sharp edges), not averaged normals
        mesh.export(tmp, file_type="obj", include_normals=True)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def build_test_room() -> BuiltScene:
    """Build (or reuse from the cache) the built-in test room."""
    out = cache_dir() / "scenes" / f"{TEST_ROOM_NAME}_{_VERSION}"
    out.mkdir(parents=True, exist_ok=True)
    bodies = []
    for name, category, mesh, rgba, collide in _geometry():
        path = out / f"{name}.obj"
        if not path.is_file():
            _write_atomic(mesh, path)
        bodies.append(SceneBody(name=name, category=category, mesh_path=path, rgba=rgba, collide=collide))
    return BuiltScene(
        name=TEST_ROOM_NAME, bodies=tuple(bodies), bounds=(0.0, 0.0, 6.0, 5.0), start_hint=(1.5, 2.5, 0.0)
    )


def room_free_points() -> np.ndarray:
    """A few known free (x, y) points [m] of the test room (for tests and examples), shape (N, 2)."""
    return np.array([[1.5, 2.5], [3.0, 2.0], [3.0, 1.2], [5.0, 1.5], [5.0, 2.5]], dtype=np.float64)
