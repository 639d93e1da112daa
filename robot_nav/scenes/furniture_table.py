"""Which object categories block the robot (used by the navigable grid and by scene building).

Kept apart from `robot_nav.scenes.furniture` (the meshes) so that the grid does not import trimesh.
"""

from __future__ import annotations

# Flat on the floor or hung on a wall: visible, but not an obstacle.
NON_COLLIDING_CATEGORIES: frozenset[str] = frozenset({"rug", "painting", "door_mat", "mirror", "curtain"})

# Objects whose bottom is at least this high leave the floor free beneath them (wall shelves, paintings).
HANGING_MIN_Z = 0.6  # [m]


def category_collides(category: str) -> bool:
    """True if instances of `category` are physical obstacles (unknown categories are)."""
    return category not in NON_COLLIDING_CATEGORIES


def blocks_floor(category: str, bottom_z: float) -> bool:
    """True if an object of `category` whose lowest point is at `bottom_z` [m] blocks the floor."""
    return category_collides(category) and bottom_z < HANGING_MIN_Z
