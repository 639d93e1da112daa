"""A small hand-made apartment (bedroom - hallway - kitchen) used by the tasks tests.

bedroom [0,4]x[0,4] --door x=4,y=0.8-- hallway [4,10]x[0,1.6] --door y=1.6,x=8-- kitchen [6,10]x[1.6,6]
"""

from __future__ import annotations

import pytest

from robot_nav.scenes.spec import DoorOpening, Floor, Room, SceneObject, SceneSpec, Wall


def make_apartment(name: str = "tasks_test_apt", split: str | None = "val_unseen") -> SceneSpec:
    outline = [(0, 0), (10, 0), (10, 6), (6, 6), (6, 1.6), (4, 1.6), (4, 4), (0, 4)]
    walls = [
        Wall((0, 0), (10, 0)),
        Wall((10, 0), (10, 6)),
        Wall((10, 6), (6, 6)),
        Wall((6, 6), (6, 1.6)),
        Wall((6, 1.6), (4, 1.6)),
        Wall((4, 4), (0, 4)),
        Wall((0, 4), (0, 0)),
        Wall((4, 0), (4, 4), doors=(DoorOpening(offset=0.8, width=0.9),)),
        Wall((6, 1.6), (10, 1.6), doors=(DoorOpening(offset=2.0, width=0.9),)),
    ]
    rooms = (
        Room("bedroom_0", "bedroom", ((0, 0), (4, 0), (4, 4), (0, 4))),
        Room("corridor_0", "corridor", ((4, 0), (10, 0), (10, 1.6), (4, 1.6))),
        Room("kitchen_0", "kitchen", ((6, 1.6), (10, 1.6), (10, 6), (6, 6))),
    )
    objects = (
        SceneObject("bed_0", "bed", (1.2, 2.9, 0.0), 0.0, (2.0, 1.6, 0.5), (0.8, 0.1, 0.1), "bedroom_0"),
        SceneObject(
            "wardrobe_0", "wardrobe", (3.5, 3.6, 0.0), 0.0, (0.8, 0.5, 2.0), (0.5, 0.3, 0.1), "bedroom_0"
        ),
        SceneObject("plant_0", "plant", (5.0, 0.3, 0.0), 0.0, (0.4, 0.4, 1.0), (0.1, 0.6, 0.1), "corridor_0"),
        SceneObject(
            "fridge_0", "fridge", (9.6, 5.5, 0.0), 0.0, (0.7, 0.7, 1.8), (0.95, 0.95, 0.95), "kitchen_0"
        ),
        SceneObject("sink_0", "sink", (7.0, 5.6, 0.0), 0.0, (1.5, 0.6, 0.9), (0.7, 0.7, 0.7), "kitchen_0"),
        SceneObject(
            "table_0", "table", (8.0, 3.8, 0.0), 0.0, (1.2, 0.8, 0.75), (0.4, 0.25, 0.1), "kitchen_0"
        ),
    )
    return SceneSpec(
        name=name,
        source="procedural",
        walls=tuple(walls),
        floor=Floor(tuple((float(x), float(y)) for x, y in outline)),
        rooms=rooms,
        objects=objects,
        split=split,
    )


@pytest.fixture(scope="session")
def apartment() -> SceneSpec:
    return make_apartment()
