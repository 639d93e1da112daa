"""`load_scene`: THE one function that puts a `BuiltScene` into a PyBullet client.

Every `SceneBody` becomes one static multibody (mass 0) at identity pose, since its mesh is already in map
coordinates: a visual shape (rgba, optional texture) and, unless `collide=False`, a collision shape. Meshes
that are convex (boxes, cylinders) get PyBullet's convex-hull collision; anything else (walls with door
openings, tables with legs) is loaded as a static concave triangle mesh (`GEOM_FORCE_CONCAVE_TRIMESH`),
which Bullet supports for static bodies only -- which is all scene bodies are.

A collision-only ground plane at z = 0 is always added (the robot drives on it); it is visible (grey) only
when the scene has no body of category "floor". Instance ids are the indices of `BuiltScene.bodies`
(stable across runs, independent of PyBullet's body ids); the ground plane, when visible, takes the next id.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pybullet as p

from robot_nav.errors import SceneError
from robot_nav.scenes.types import BuiltScene, SceneBody

GROUND_PLANE_NAME = "ground_plane"


@dataclass(frozen=True)
class LoadedScene:
    """A scene inside one PyBullet client: body ids ↔ scene bodies ↔ instance ids ↔ categories."""

    client_id: int
    scene: BuiltScene
    body_ids: tuple[int, ...]  # PyBullet body id of scene.bodies[i] (instance id i)
    ground_body_id: int  # PyBullet id of the added ground plane
    instance_categories: dict[int, str]  # instance id -> category (includes the ground plane if visible)
    instance_names: dict[int, str]  # instance id -> body name
    non_collision_body_ids: frozenset[int] = field(default_factory=frozenset)  # contacts that do not count
    _lut: np.ndarray = field(default_factory=lambda: np.full(1, -1, np.int32), repr=False)  # body id -> inst

    @property
    def categories(self) -> tuple[str, ...]:
        """Sorted unique category names of the loaded instances."""
        return tuple(sorted(set(self.instance_categories.values())))

    def instance_of_body(self, body_id: int) -> int:
        """Instance id of a PyBullet body id, -1 if it is not a (visible) scene body (e.g. the robot)."""
        return int(self._lut[body_id]) if 0 <= body_id < len(self._lut) else -1

    def body_of_instance(self, instance_id: int) -> SceneBody | None:
        if 0 <= instance_id < len(self.scene.bodies):
            return self.scene.bodies[instance_id]
        return None

    def instances_from_mask(self, mask: np.ndarray) -> np.ndarray:
        """PyBullet segmentation mask (body ids, -1 = background) -> (H, W) int32 instance ids (-1: none)."""
        mask = np.asarray(mask)
        valid = (mask >= 0) & (mask < len(self._lut))
        out = np.full(mask.shape, -1, dtype=np.int32)
        out[valid] = self._lut[mask[valid]]
        return out

    def category_mask(self, instances: np.ndarray, categories: tuple[str, ...] | None = None) -> np.ndarray:
        """(H, W) instance ids -> (H, W) int32 index into `categories` (default self.categories), -1 none."""
        cats = self.categories if categories is None else categories
        index = {c: i for i, c in enumerate(cats)}
        n = max(self.instance_categories, default=-1) + 2
        lut = np.full(n, -1, dtype=np.int32)  # lut[inst + 1]
        for inst, cat in self.instance_categories.items():
            lut[inst + 1] = index.get(cat, -1)
        inst = np.clip(np.asarray(instances, dtype=np.int64), -1, n - 2)
        return lut[inst + 1]


def _is_convex_mesh(path: Path) -> bool:
    stat = path.stat()
    return _is_convex_cached(str(path), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=4096)
def _is_convex_cached(path: str, mtime_ns: int, size: int) -> bool:  # keyed by the file's identity
    import trimesh

    try:
        mesh = trimesh.load(path, force="mesh", process=True)
    except Exception as exc:  # trimesh raises many types on a broken file
        raise SceneError(f"scene mesh {path} cannot be read: {exc}") from exc
    if len(mesh.faces) == 0:
        raise SceneError(f"scene mesh {path} has no faces")
    return bool(mesh.is_convex)


def _check_body(body: SceneBody) -> None:
    if not Path(body.mesh_path).is_file():
        raise SceneError(f"scene body {body.name!r}: mesh file {body.mesh_path} does not exist")
    if Path(body.mesh_path).suffix.lower() != ".obj":
        raise SceneError(f"scene body {body.name!r}: mesh must be a Wavefront .obj, got {body.mesh_path}")
    if len(body.rgba) != 4 or not all(0.0 <= float(c) <= 1.0 for c in body.rgba):
        raise SceneError(f"scene body {body.name!r}: rgba must be 4 values in [0, 1], got {body.rgba!r}")
    if body.texture_path is not None and not Path(body.texture_path).is_file():
        raise SceneError(f"scene body {body.name!r}: texture {body.texture_path} does not exist")


def load_scene(
    client_id: int,
    scene: BuiltScene,
    non_collision_categories: tuple[str, ...] = ("floor",),
    floor_rgba: tuple[float, float, float, float] = (0.55, 0.55, 0.55, 1.0),
) -> LoadedScene:
    """Load every body of `scene` (plus a ground plane) into PyBullet client `client_id`.

    Contacts with the ground plane and with bodies whose category is in `non_collision_categories` are not
    collisions (`LoadedScene.non_collision_body_ids`). Raises `SceneError` naming the bad body.
    """
    names = [b.name for b in scene.bodies]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise SceneError(f"scene {scene.name!r}: duplicate body names {dup}")
    has_floor = any(b.category == "floor" for b in scene.bodies)
    body_ids: list[int] = []
    instance_categories: dict[int, str] = {}
    instance_names: dict[int, str] = {}
    textures: dict[Path, int] = {}
    for i, body in enumerate(scene.bodies):
        _check_body(body)
        mesh = str(Path(body.mesh_path).resolve())
        vis = p.createVisualShape(
            p.GEOM_MESH, fileName=mesh, rgbaColor=[float(c) for c in body.rgba], physicsClientId=client_id
        )
        if vis < 0:
            raise SceneError(f"scene body {body.name!r}: PyBullet cannot load mesh {mesh}")
        col = -1
        if body.collide:
            flags = 0 if _is_convex_mesh(Path(mesh)) else p.GEOM_FORCE_CONCAVE_TRIMESH
            col = p.createCollisionShape(p.GEOM_MESH, fileName=mesh, flags=flags, physicsClientId=client_id)
            if col < 0:
                raise SceneError(
                    f"scene body {body.name!r}: PyBullet cannot build a collision shape from {mesh}"
                )
        bid = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=col,
            baseVisualShapeIndex=vis,
            basePosition=[0.0, 0.0, 0.0],
            physicsClientId=client_id,
        )
        if body.texture_path is not None:
            tex_path = Path(body.texture_path).resolve()
            if tex_path not in textures:
                textures[tex_path] = p.loadTexture(str(tex_path), physicsClientId=client_id)
            p.changeVisualShape(bid, -1, textureUniqueId=textures[tex_path], physicsClientId=client_id)
        body_ids.append(bid)
        instance_categories[i] = body.category
        instance_names[i] = body.name

    plane_col = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client_id)
    # PyBullet renders a body without a visual shape through its collision shape: with a scene floor, give
    # the plane a tiny visual far below the floor so it never shows (nor z-fights with the floor mesh).
    plane_vis = p.createVisualShape(
        p.GEOM_SPHERE, radius=1e-3, visualFramePosition=[0.0, 0.0, -50.0], physicsClientId=client_id
    )
    if not has_floor:
        x0, y0, x1, y1 = scene.bounds
        half = [max(abs(x1 - x0), 1.0) / 2 + 1.0, max(abs(y1 - y0), 1.0) / 2 + 1.0, 0.0005]
        plane_vis = p.createVisualShape(
            p.GEOM_BOX,
            halfExtents=half,
            visualFramePosition=[(x0 + x1) / 2, (y0 + y1) / 2, -0.0005],
            rgbaColor=list(floor_rgba),
            physicsClientId=client_id,
        )
    ground = p.createMultiBody(
        baseMass=0.0,
        baseCollisionShapeIndex=plane_col,
        baseVisualShapeIndex=plane_vis,
        physicsClientId=client_id,
    )
    for bid in [*body_ids, ground]:
        p.changeDynamics(bid, -1, lateralFriction=1.0, physicsClientId=client_id)

    lut = np.full(max([*body_ids, ground]) + 1, -1, dtype=np.int32)
    for i, bid in enumerate(body_ids):
        lut[bid] = i
    if not has_floor:
        g = len(scene.bodies)
        lut[ground] = g
        instance_categories[g] = "floor"
        instance_names[g] = GROUND_PLANE_NAME
    quiet = {ground} | {
        bid for bid, b in zip(body_ids, scene.bodies, strict=True) if b.category in non_collision_categories
    }
    return LoadedScene(
        client_id=client_id,
        scene=scene,
        body_ids=tuple(body_ids),
        ground_body_id=ground,
        instance_categories=instance_categories,
        instance_names=instance_names,
        non_collision_body_ids=frozenset(quiet),
        _lut=lut,
    )
