"""`build_scene(spec) -> BuiltScene`: trimesh meshes (.obj) of a SceneSpec, cached by spec hash.

Bodies: one `walls` body (all wall segments, door openings as gaps with a header above each door), one
`floor` body (per-room floor polygons in their room colours, over a base floor), one `ceiling` body, and
one body per object instance (its composite furniture mesh). Colours travel as one small palette texture
per scene: every part's UVs point at its colour's texel block, so a multi-coloured object is still one
body (one segmentation instance) and bodies carry rgba = white.

Cache: `robot_nav.paths.cache_dir()/scenes/<name>-<key>/` where key hashes the spec hash and
`BUILD_VERSION`; a built folder is reused until either changes.

    python -c "from robot_nav.scenes.registry import load_named_spec; from robot_nav.scenes.build import \
build_scene; print(len(build_scene(load_named_spec('apt_demo')).bodies))"
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import shapely
import shapely.geometry
import trimesh

from robot_nav.errors import SceneError
from robot_nav.paths import cache_dir
from robot_nav.scenes.furniture import Part, object_parts, object_transform
from robot_nav.scenes.furniture_table import category_collides
from robot_nav.scenes.navgrid import wall_solid_segments
from robot_nav.scenes.spec import RGB, SceneSpec, Wall
from robot_nav.scenes.types import BuiltScene, SceneBody

BUILD_VERSION = 5  # bump when meshes change for the same spec
_BLOCK = 4  # [px] texel block per palette colour
WHITE_RGBA = (1.0, 1.0, 1.0, 1.0)


@dataclass(frozen=True)
class BuildConfig:
    ceiling: bool = True  # add a (non-colliding) ceiling at the wall height
    floor_z: float = 0.002  # [m] height of the visual floor (above the sim's ground plane)


def scene_cache_dir(spec: SceneSpec, config: BuildConfig | None = None) -> Path:
    cfg = config or BuildConfig()
    key = hashlib.sha256(f"{spec.spec_hash}:{BUILD_VERSION}:{cfg!r}".encode()).hexdigest()[:16]
    safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in spec.name)
    return cache_dir() / "scenes" / f"{safe}-{key}"


def _drop_hidden(mesh: trimesh.Trimesh, ceiling_z: float | None) -> trimesh.Trimesh:
    """Remove faces nobody can see: downward faces lying on the floor, upward faces at the ceiling.
    (TinyRenderer's cost grows with the triangle count; ~15 % of a box's faces are such.)"""
    n = mesh.face_normals
    z = mesh.triangles[:, :, 2]
    hidden = (n[:, 2] < -0.999) & (np.abs(z).max(axis=1) < 1e-4)
    if ceiling_z is not None:
        hidden |= (n[:, 2] > 0.999) & (np.abs(z - ceiling_z).max(axis=1) < 1e-4)
    if not hidden.any() or hidden.all():
        return mesh
    out = mesh.copy()
    out.update_faces(~hidden)
    out.remove_unreferenced_vertices()
    return out


# ----------------------------------------------------------------------------------------------------------
# Geometry.


def _oriented_box(
    p0, p1, thickness: float, z0: float, z1: float, extend: tuple[float, float]
) -> trimesh.Trimesh:
    (x0, y0), (x1, y1) = p0, p1
    length = math.hypot(x1 - x0, y1 - y0)
    ux, uy = (x1 - x0) / length, (y1 - y0) / length
    e0, e1 = extend
    cx = (x0 + x1) / 2 + ux * (e1 - e0) / 2
    cy = (y0 + y1) / 2 + uy * (e1 - e0) / 2
    m = trimesh.creation.box(extents=(length + e0 + e1, thickness, z1 - z0))
    T = trimesh.transformations.rotation_matrix(math.atan2(uy, ux), (0, 0, 1))
    T[:3, 3] = (cx, cy, (z0 + z1) / 2)
    m.apply_transform(T)
    return m


def wall_parts(wall: Wall) -> list[trimesh.Trimesh]:
    """Boxes of one wall: its solid stretches (ends extended by half a thickness) and door headers."""
    out = []
    length = wall.length
    for a, b in wall_solid_segments(wall):
        ta = math.hypot(a[0] - wall.start[0], a[1] - wall.start[1])
        tb = math.hypot(b[0] - wall.start[0], b[1] - wall.start[1])
        e0 = wall.thickness / 2 if ta < 1e-6 else 0.0
        e1 = wall.thickness / 2 if tb > length - 1e-6 else 0.0
        out.append(_oriented_box(a, b, wall.thickness, 0.0, wall.height, (e0, e1)))
    (x0, y0), (x1, y1) = wall.start, wall.end
    ux, uy = (x1 - x0) / length, (y1 - y0) / length
    for d in wall.doors:
        if wall.height - d.height > 1e-3:
            lo, hi = d.offset - d.width / 2, d.offset + d.width / 2
            a = (x0 + ux * lo, y0 + uy * lo)
            b = (x0 + ux * hi, y0 + uy * hi)
            out.append(_oriented_box(a, b, wall.thickness, d.height, wall.height, (0.0, 0.0)))
    return out


def _flat_polygon(poly, z: float) -> trimesh.Trimesh | None:
    shp = poly if isinstance(poly, shapely.geometry.Polygon) else shapely.geometry.Polygon(poly)
    if not shp.is_valid:
        shp = shapely.make_valid(shp)
    geoms = [
        g for g in getattr(shp, "geoms", [shp]) if isinstance(g, shapely.geometry.Polygon) and g.area > 1e-6
    ]
    meshes = []
    for g in geoms:
        verts, faces = trimesh.creation.triangulate_polygon(g)
        if len(faces) == 0:
            continue
        v3 = np.column_stack([verts, np.full(len(verts), z)])
        m = trimesh.Trimesh(v3, faces, process=False)
        if m.face_normals[:, 2].mean() < 0:
            m.invert()
        meshes.append(m)
    if not meshes:
        return None
    return trimesh.util.concatenate(meshes)


# ----------------------------------------------------------------------------------------------------------
# Palette texture and OBJ writing.


class _Palette:
    def __init__(self) -> None:
        self.index: dict[tuple[int, int, int], int] = {}

    def uv_of(self, rgb: RGB) -> int:
        key = tuple(round(float(c) * 255) for c in rgb)
        if key not in self.index:
            self.index[key] = len(self.index)
        return self.index[key]

    def side(self) -> int:
        n = max(1, len(self.index))
        blocks = 1 << max(2, math.ceil(math.log2(math.ceil(math.sqrt(n)))))
        return blocks

    def uv(self, k: int) -> tuple[float, float]:
        b = self.side()
        bx, by = k % b, k // b
        return ((bx + 0.5) / b, 1.0 - (by + 0.5) / b)  # OBJ v grows upwards

    def write(self, path: Path) -> None:
        b = self.side()
        img = np.zeros((b * _BLOCK, b * _BLOCK, 3), np.uint8)
        for (r, g, bl), k in self.index.items():
            bx, by = k % b, k // b
            img[by * _BLOCK : (by + 1) * _BLOCK, bx * _BLOCK : (bx + 1) * _BLOCK] = (bl, g, r)  # BGR
        cv2.imwrite(str(path), img)


def _write_obj(path: Path, parts: list[tuple[trimesh.Trimesh, int]], palette: _Palette) -> None:
    """Wavefront OBJ with one texcoord per part (its palette texel) and one flat normal per face."""
    lines = [f"# robot_nav scene mesh (build v{BUILD_VERSION})"]
    vbase, nbase = 1, 1
    for k, (mesh, cidx) in enumerate(parts):
        u, v = palette.uv(cidx)
        t = k + 1
        lines.append(f"vt {u:.6f} {v:.6f}")
        lines.extend(f"v {x:.5f} {y:.5f} {z:.5f}" for x, y, z in mesh.vertices)
        lines.extend(f"vn {x:.4f} {y:.4f} {z:.4f}" for x, y, z in mesh.face_normals)
        for fi, (a, b, c) in enumerate(mesh.faces):
            n = nbase + fi
            lines.append(f"f {a + vbase}/{t}/{n} {b + vbase}/{t}/{n} {c + vbase}/{t}/{n}")
        vbase += len(mesh.vertices)
        nbase += len(mesh.faces)
    path.write_text("\n".join(lines) + "\n")


# ----------------------------------------------------------------------------------------------------------


def scene_parts(
    spec: SceneSpec, config: BuildConfig | None = None
) -> list[tuple[str, str, list[Part], bool, str | None]]:
    """(body name, category, coloured parts in map frame, collide, room) of every body of `spec`."""
    cfg = config or BuildConfig()
    bodies: list[tuple[str, str, list[Part], bool, str | None]] = []
    wall_parts_all: list[Part] = []
    ceiling_z = max(w.height for w in spec.walls) if cfg.ceiling else None
    for w in spec.walls:
        wall_parts_all.extend((_drop_hidden(m, ceiling_z), w.color) for m in wall_parts(w))
    bodies.append(("walls", "wall", wall_parts_all, True, None))
    floor_parts: list[Part] = []
    # A base floor under the rooms only where rooms leave some floor uncovered (imported plans: the wall
    # bands and unlabelled spaces). It is the whole outline (few triangles) with the rooms 1 mm above it:
    # the floor minus the rooms would be a polygon with holes whose long sliver triangles each cost a
    # full-screen scan in TinyRenderer, more than the overdraw.
    outline = shapely.geometry.Polygon(spec.floor.polygon).buffer(0)
    rest = outline
    for r in spec.rooms:
        rest = rest.difference(shapely.geometry.Polygon(r.polygon).buffer(0))
    room_z = cfg.floor_z
    if rest.area > 1e-3:
        base = _flat_polygon(outline, cfg.floor_z)
        if base is not None:
            floor_parts.append((base, spec.floor.color))
            room_z = cfg.floor_z + 0.001
    for r in spec.rooms:
        col = r.floor_color or spec.floor.color
        m = _flat_polygon(r.polygon, room_z)
        if m is not None:
            floor_parts.append((m, col))
    if not floor_parts:
        raise SceneError("floor.polygon: cannot be triangulated")
    bodies.append(("floor", "floor", floor_parts, False, None))
    if cfg.ceiling:
        h = max(w.height for w in spec.walls)
        ceil = _flat_polygon(spec.floor.polygon, h)
        if ceil is not None:
            ceil.invert()  # faces down
            bodies.append(("ceiling", "ceiling", [(ceil, (0.96, 0.96, 0.95))], False, None))
    for o in spec.objects:
        T = object_transform(o)
        parts = []
        for m, c in object_parts(o):
            if o.position[2] < 1e-6:  # standing on the floor: its downward faces at z = 0 are hidden
                m = _drop_hidden(m, None)
            m.apply_transform(T)
            parts.append((m, c))
        bodies.append((o.id, o.category, parts, category_collides(o.category), o.room))
    return bodies


def build_scene(spec: SceneSpec, config: BuildConfig | None = None, *, force: bool = False) -> BuiltScene:
    """Meshes of `spec` as a BuiltScene, written under the cache (reused unless the spec changed)."""
    out_dir = scene_cache_dir(spec, config)
    index = out_dir / "bodies.json"
    if index.is_file() and not force:
        try:
            return _load_index(index, spec)
        except (OSError, KeyError, ValueError, SceneError):
            pass  # corrupt or partial cache: rebuild
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=out_dir.name + ".", dir=out_dir.parent))
    try:
        palette = _Palette()
        records = []
        bodies = scene_parts(spec, config)
        indexed = [
            (name, cat, [(m, palette.uv_of(c)) for m, c in parts], col, room)
            for name, cat, parts, col, room in bodies
        ]
        for name, cat, parts, collide, room in indexed:
            if not parts:
                continue
            fname = f"{name}.obj"
            _write_obj(tmp / fname, parts, palette)
            records.append({"name": name, "category": cat, "mesh": fname, "collide": collide, "room": room})
        palette.write(tmp / "palette.png")
        meta = {
            "scene": spec.name,
            "spec_hash": spec.spec_hash,
            "build_version": BUILD_VERSION,
            "bodies": records,
        }
        (tmp / "bodies.json").write_text(json.dumps(meta, indent=1))
        if out_dir.exists():
            if not force:  # another process finished first: keep theirs, it may be read right now
                try:
                    built = _load_index(index, spec)
                except (OSError, KeyError, ValueError, SceneError):
                    built = None  # stale or partial: replaced below
                if built is not None:
                    shutil.rmtree(tmp, ignore_errors=True)
                    return built
            shutil.rmtree(out_dir, ignore_errors=True)
        try:
            os.replace(tmp, out_dir)
        except OSError:  # another process won the race: use theirs
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return _load_index(index, spec)


def _load_index(index: Path, spec: SceneSpec) -> BuiltScene:
    meta = json.loads(index.read_text())
    if meta.get("spec_hash") != spec.spec_hash or meta.get("build_version") != BUILD_VERSION:
        raise SceneError("stale cache")
    folder = index.parent
    tex = folder / "palette.png"
    bodies = []
    for r in meta["bodies"]:
        mesh = folder / r["mesh"]
        if not mesh.is_file():
            raise SceneError(f"missing {mesh}")
        bodies.append(
            SceneBody(
                name=r["name"],
                category=r["category"],
                mesh_path=mesh,
                rgba=WHITE_RGBA,
                collide=bool(r["collide"]),
                texture_path=tex,
                room=r["room"],
            )
        )
    return BuiltScene(name=spec.name, bodies=tuple(bodies), bounds=spec.bounds, start_hint=spec.start_hint)
