"""VLN-CE episode schema: round trip through JSON / JSON.gz and errors that name the field."""

from __future__ import annotations

import gzip
import json
import math

import pytest

from robot_nav.errors import EpisodeError
from robot_nav.tasks.episodes import (
    Episode,
    EpisodeInfo,
    EpisodeSet,
    Goal,
    Instruction,
    load_episodes,
    quaternion_to_yaw,
    save_episodes,
    yaw_to_quaternion,
)


def make_episode(eid: str = "ep_0", task: str = "r2r") -> Episode:
    return Episode(
        episode_id=eid,
        scene_id="proc_00001",
        start_position=(1.0, 2.0, 0.0),
        start_rotation=yaw_to_quaternion(0.5),
        goals=(Goal((4.0, 6.0, 0.0), 3.0),) if task == "r2r" else (Goal((4.0, 6.0, 0.0), 1.0, "bed_0"),),
        instruction=Instruction(
            "Walk past the sofa and stop next to the bed." if task == "r2r" else "find the bed"
        ),
        reference_path=((1.0, 2.0, 0.0), (2.5, 4.0, 0.0), (4.0, 6.0, 0.0)),
        info=EpisodeInfo(5.0),
        task=task,
        object_category=None if task == "r2r" else "bed",
    )


def test_quaternion_about_z():
    for yaw in (-3.0, -1.0, 0.0, 0.5, 3.1):
        q = yaw_to_quaternion(yaw)
        assert q[0] == q[1] == 0.0
        assert math.isclose(sum(c * c for c in q), 1.0)
        assert quaternion_to_yaw(q) == pytest.approx(yaw)
    assert make_episode().start_yaw == pytest.approx(0.5)


@pytest.mark.parametrize("suffix", [".json", ".json.gz"])
def test_round_trip(tmp_path, suffix):
    eps = EpisodeSet("val_unseen", (make_episode("a"), make_episode("b", "objectnav")))
    path = save_episodes(eps, tmp_path / f"eps{suffix}")
    back = load_episodes(path)
    assert back == eps
    assert back.by_id("b").object_category == "bed"
    assert back.by_id("b").goals[0].object_id == "bed_0"
    assert back.scene_ids == ("proc_00001",)
    if suffix == ".json.gz":
        assert path.read_bytes()[:2] == b"\x1f\x8b"
        again = save_episodes(eps, tmp_path / f"again{suffix}")
        assert again.read_bytes() == path.read_bytes()  # reproducible bytes (mtime 0)


def _write(tmp_path, records, gz=False):
    data = json.dumps({"version": 1, "split": "test", "episodes": records}).encode()
    p = tmp_path / ("bad.json.gz" if gz else "bad.json")
    p.write_bytes(gzip.compress(data) if gz else data)
    return p


def _rec(**over):
    d = make_episode().to_dict()
    d.update(over)
    return d


@pytest.mark.parametrize(
    ("record", "field"),
    [
        (_rec(goals=[{"position": [1, 2], "radius": 3.0}]), r"episodes\[0\].goals\[0\].position"),
        (_rec(goals=[{"position": [1, 2, 0], "radius": -1}]), r"episodes\[0\].goals\[0\].radius"),
        (_rec(goals=[]), r"episodes\[0\].goals"),
        (_rec(start_position=[0, "x", 0]), r"start_position\[1\]"),
        (_rec(start_rotation=[0, 0, 0, 2]), "start_rotation: must be a unit quaternion"),
        (_rec(start_rotation=[1, 0, 0, 0]), "start_rotation: must be a rotation about z"),
        (_rec(instruction={"instruction_text": "  "}), "instruction_text"),
        (_rec(info={}), r"info.geodesic_distance: missing"),
        (_rec(task="pointnav"), "task: must be one of"),
        (_rec(task="objectnav"), "object_category: an objectnav episode needs a category"),
        (_rec(reference_path=[[0, 0, 0]]), "reference_path: an r2r episode needs at least 2 points"),
        (_rec(start_position=[0, float("nan"), 0]), r"start_position\[1\]"),
    ],
)
def test_bad_records_name_the_field(tmp_path, record, field):
    with pytest.raises(EpisodeError, match=field):
        load_episodes(_write(tmp_path, [record]))


def test_missing_key_and_file_errors(tmp_path):
    rec = make_episode().to_dict()
    del rec["scene_id"]
    with pytest.raises(EpisodeError, match=r"episodes\[0\].scene_id: missing"):
        load_episodes(_write(tmp_path, [rec], gz=True))
    with pytest.raises(EpisodeError, match="duplicate id"):
        load_episodes(_write(tmp_path, [make_episode().to_dict(), make_episode().to_dict()]))
    with pytest.raises(EpisodeError, match="cannot read"):
        load_episodes(tmp_path / "nope.json.gz")
    (tmp_path / "junk.json").write_text("{not json")
    with pytest.raises(EpisodeError, match="not valid JSON"):
        load_episodes(tmp_path / "junk.json")
    (tmp_path / "v2.json").write_text(json.dumps({"version": 2, "episodes": []}))
    with pytest.raises(EpisodeError, match="version"):
        load_episodes(tmp_path / "v2.json")


def test_integer_episode_ids_from_vlnce_files_are_accepted(tmp_path):
    rec = make_episode().to_dict()
    rec["episode_id"] = 17
    assert load_episodes(_write(tmp_path, [rec])).episodes[0].episode_id == "17"
