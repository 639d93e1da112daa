"""Registry: disjoint splits with both sources, committed specs, resolve_scene, CLI functions."""

from __future__ import annotations

import json

import pytest

from robot_nav.errors import ConfigError, SceneError
from robot_nav.scenes.cli import ListConfig, ShowConfig, run_list, run_show
from robot_nav.scenes.registry import list_scenes, load_named_spec, resolve_spec, scene_info
from robot_nav.scenes.spec import load_scene_spec


def test_splits_disjoint_and_mixed():
    names = {sp: {s.name for s in list_scenes(sp)} for sp in ("train", "val_unseen", "test")}
    assert not (names["train"] & names["val_unseen"]) and not (names["train"] & names["test"])
    assert not (names["val_unseen"] & names["test"])
    assert {s.name for s in list_scenes("val_seen")} == names["train"]
    for sp in ("train", "val_unseen", "test"):
        assert {s.source for s in list_scenes(sp)} == {"procedural", "floorplan"}
    assert sum(len(v) for v in names.values()) >= 300


def test_committed_specs_match_generator():
    from robot_nav.paths import scenes_dir
    from robot_nav.scenes.procedural import generate_apartment

    spec = load_scene_spec(scenes_dir() / "specs" / "proc_00001.json")
    assert spec == generate_apartment(1, split="train")
    assert load_named_spec("apt_demo").source == "procedural"


def test_procedural_named_spec_regenerates():
    s = load_named_spec("proc_00210")
    assert s.split == "val_unseen" and s.metadata.seed == 210


def test_unknown_scene():
    with pytest.raises(SceneError, match="unknown scene"):
        load_named_spec("no_such_scene")
    with pytest.raises(SceneError):
        list_scenes("nope")


def test_floorplans_unavailable_without_shared(monkeypatch, tmp_path):
    monkeypatch.setenv("ROBOT_NAV_SHARED", str(tmp_path))
    fp = [s for s in list_scenes() if s.source == "floorplan"]
    assert fp and not any(s.available for s in fp)
    with pytest.raises(SceneError, match="not available"):
        load_named_spec(fp[0].name)
    assert load_named_spec("apt_demo").rooms  # quick start still works


def test_scene_info_is_the_listed_entry_and_resolves_shared_once(monkeypatch, tmp_path):
    import robot_nav.scenes.registry as registry

    listed = list_scenes()
    for s in (listed[0], next(s for s in listed if s.source == "floorplan")):
        assert scene_info(s.name) == s
    calls = []
    real = registry.shared_dir
    monkeypatch.setattr(registry, "shared_dir", lambda: calls.append(1) or real())
    list_scenes()
    scene_info(listed[-1].name)
    assert len(calls) == 2  # once per call, not once per scene
    monkeypatch.setenv("ROBOT_NAV_SHARED", str(tmp_path))
    fp = next(s for s in listed if s.source == "floorplan")
    assert scene_info(fp.name).available is False


def test_cli_list_and_show(tmp_path, capsys):
    rows = run_list(ListConfig(split="test", json=True))
    out = json.loads(capsys.readouterr().out)
    assert out == rows and {"name", "source", "split", "area_m2", "rooms", "objects"} <= set(rows[0])
    png = tmp_path / "a.png"
    run_show(ShowConfig("apt_demo", png=png))
    import cv2

    img = cv2.imread(str(png))
    assert img is not None and img.shape[0] > 200
    rrd = tmp_path / "a.rrd"
    run_show(ShowConfig("apt_demo", rrd=rrd))
    assert rrd.stat().st_size > 10_000
    with pytest.raises(ConfigError):
        ShowConfig("apt_demo")
    assert resolve_spec("apt_demo").name == "apt_demo"
