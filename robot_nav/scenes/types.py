"""The contract between scene building (trimesh, this room) and scene loading (PyBullet, `robot_nav.sim`).

A `BuiltScene` is a list of static bodies whose meshes are already in map-frame coordinates (identity
pose), each with a category so that instance segmentation maps to categories.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class SceneBody:
    name: str  # unique within the scene, e.g. "wall_3", "sofa_0"
    category: str  # semantic category: "wall", "floor", "door_frame", "sofa", "bed", ...
    mesh_path: Path  # Wavefront .obj in map coordinates [m], z-up
    rgba: tuple[float, float, float, float]  # base colour, each in [0, 1]
    collide: bool = True  # False for purely visual bodies (floor decals, rugs, paintings)
    texture_path: Path | None = None  # optional PNG applied with the mesh's UVs
    room: str | None = None  # room name the body belongs to, if any


@dataclass(frozen=True)
class BuiltScene:
    name: str
    bodies: tuple[SceneBody, ...]
    bounds: tuple[float, float, float, float]  # (x_min, y_min, x_max, y_max) [m] of the floor
    start_hint: tuple[float, float, float] | None = None  # (x, y, yaw) a free spawn pose, if known
