"""Scene spec: JSON round trip and validation errors that name the bad field."""

from __future__ import annotations

import json

import pytest

from robot_nav.errors import SceneError
from robot_nav.scenes.spec import (
    DoorOpening,
    Floor,
    Room,
    SceneObject,
    SceneSpec,
    Wall,
    load_scene_spec,
    save_scene_spec,
    spec_from_dict,
)

SQ = ((0.0, 0.0), (6.0, 0.0), (6.0, 4.0), (0.0, 4.0))


def small_spec() -> SceneSpec:
    walls = (
        *tuple(Wall(SQ[i], SQ[(i + 1) % 4]) for i in range(4)),
        Wall((3.0, 0.0), (3.0, 4.0), doors=(DoorOpening(2.0, 0.9),)),
    )
    rooms = (
        Room("a", "bedroom", ((0, 0), (3, 0), (3, 4), (0, 4))),
        Room("b", "kitchen", ((3, 0), (6, 0), (6, 4), (3, 4))),
    )
    objs = (SceneObject("bed_0", "bed", (1.0, 1.5, 0.0), 0.0, (1.6, 2.0, 1.0), (0.5, 0.2, 0.2), "a"),)
    return SceneSpec(name="t", source="procedural", walls=walls, floor=Floor(SQ), rooms=rooms, objects=objs)


def test_round_trip(tmp_path):
    s = small_spec()
    p = save_scene_spec(s, tmp_path / "s.json")
    s2 = load_scene_spec(p)
    assert s2 == s
    assert s2.spec_hash == s.spec_hash
    assert abs(s.area_m2 - 24.0) < 1e-9


def test_hash_changes_with_geometry():
    s = small_spec()
    d = s.to_dict()
    d["objects"][0]["position"] = [1.1, 1.5, 0.0]
    assert spec_from_dict(d).spec_hash != s.spec_hash


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        (("objects", 0, "size"), [1, -2, 0], "objects[0].size: must be 3 positive numbers, got [1, -2, 0]"),
        (("objects", 0, "color"), [2, 0, 0], "objects[0].color"),
        (("objects", 0, "room"), "nowhere", "objects[0].room: unknown room"),
        (("walls", 4, "doors", 0, "offset"), 3.9, "walls[4].doors[0]: opening"),
        (("walls", 1, "thickness"), 0, "walls[1].thickness: must be positive"),
        (("floor", "polygon"), [[0, 0], [1, 1]], "floor.polygon"),
        (("rooms", 1, "name"), "a", "rooms[1].name: duplicate"),
        (("source",), "blender", "source: must be one of"),
        (("version",), 99, "version: unsupported"),
        (("objects", 0, "position"), [0, "x", 0], "objects[0].position"),
    ],
)
def test_validation_names_field(path, value, message):
    d = small_spec().to_dict()
    node = d
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    with pytest.raises(SceneError) as e:
        spec_from_dict(d)
    assert message in str(e.value)


def test_missing_and_unknown_fields(tmp_path):
    d = small_spec().to_dict()
    del d["walls"][0]["start"]
    with pytest.raises(SceneError, match=r"walls\[0\]\.start: missing"):
        spec_from_dict(d)
    d = small_spec().to_dict()
    d["objects"][0]["colour"] = [1, 1, 1]
    with pytest.raises(SceneError, match=r"objects\[0\]\.colour: unknown field"):
        spec_from_dict(d)
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(SceneError, match="not valid JSON"):
        load_scene_spec(p)
    p.write_text(json.dumps({"version": 1}))
    with pytest.raises(SceneError, match=r"bad\.json: walls: missing"):
        load_scene_spec(p)


def test_overlapping_doors_rejected():
    with pytest.raises(SceneError, match="overlaps"):
        Wall((0, 0), (4, 0), doors=(DoorOpening(1.0, 0.9), DoorOpening(1.5, 0.9)))
