"""build_scene: bodies, palette texture, caching keyed by spec hash."""

from __future__ import annotations

from dataclasses import replace

import pytest

from robot_nav.scenes.build import build_scene, scene_cache_dir
from robot_nav.scenes.procedural import generate_apartment


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("ROBOT_NAV_CACHE", str(tmp_path))
    return tmp_path


def test_build_bodies_and_cache(cache):
    spec = generate_apartment(1)
    scene = build_scene(spec)
    names = [b.name for b in scene.bodies]
    assert names[:3] == ["walls", "floor", "ceiling"]
    assert len(scene.bodies) == len(spec.objects) + 3
    assert len(set(names)) == len(names)
    for b in scene.bodies:
        assert b.mesh_path.is_file() and b.texture_path.is_file()
    cats = {b.category for b in scene.bodies}
    assert {"wall", "floor", "bed", "toilet"} <= cats
    rug = [b for b in scene.bodies if b.category == "rug"]
    assert all(not b.collide for b in rug)
    mtime = scene.bodies[0].mesh_path.stat().st_mtime_ns
    again = build_scene(spec)
    assert again == scene and again.bodies[0].mesh_path.stat().st_mtime_ns == mtime  # cached, not rebuilt
    moved = replace(spec, objects=spec.objects[:-1])
    assert scene_cache_dir(moved) != scene_cache_dir(spec)
    assert len(build_scene(moved).bodies) == len(scene.bodies) - 1


def test_a_build_racing_a_finished_one_keeps_the_finished_cache(cache, monkeypatch):
    """Two eval workers build the same scene: the one that finishes second must not delete the first's
    directory (the first may be loading its meshes right now: 'mesh file ... does not exist')."""
    import robot_nav.scenes.build as build

    spec = generate_apartment(1)
    first = build_scene(spec)
    inode = first.bodies[0].mesh_path.stat().st_ino
    real = build._load_index
    calls = []

    def not_there_yet(index, spec_):  # the second builder looked before the first had finished
        calls.append(index)
        if len(calls) == 1:
            raise OSError("not written yet")
        return real(index, spec_)

    monkeypatch.setattr(build, "_load_index", not_there_yet)
    second = build_scene(spec)
    assert second == first
    assert first.bodies[0].mesh_path.stat().st_ino == inode  # the finished directory was kept
    assert not [
        p
        for p in scene_cache_dir(spec).parent.iterdir()
        if p.name.startswith(scene_cache_dir(spec).name + ".")
    ]
    assert build_scene(spec, force=True) == first  # force still rebuilds (same content)


def test_obj_is_loadable_by_trimesh(cache):
    import trimesh

    scene = build_scene(generate_apartment(2))
    m = trimesh.load(scene.bodies[0].mesh_path, force="mesh")
    assert len(m.faces) > 0
    x0, _y0, x1, _y1 = scene.bounds
    assert m.bounds[0][0] >= x0 - 0.2 and m.bounds[1][0] <= x1 + 0.2


def test_loads_into_pybullet_with_categories(cache):
    p = pytest.importorskip("pybullet")
    loader = pytest.importorskip("robot_nav.sim.scene_loader")
    spec = generate_apartment(3)
    scene = build_scene(spec)
    cid = p.connect(p.DIRECT)
    try:
        loaded = loader.load_scene(cid, scene)
        assert len(loaded.body_ids) == len(scene.bodies)
        cats = set(loaded.instance_categories.values())
        assert {"wall", "floor", "sofa", "bed"} <= cats
        # a ray down through the start pose hits the floor body; one along +z from below the ceiling hits it
        x, y, _ = spec.start_hint
        hit = p.rayTest([x, y, 1.0], [x, y, -0.5], physicsClientId=cid)[0]
        assert hit[0] == loaded.ground_body_id or loaded.instance_categories.get(
            loaded.instance_of_body(hit[0])
        ) in (
            "floor",
            "rug",
        )
        wall = p.rayTest([x, y, 1.0], [x + 100.0, y, 1.0], physicsClientId=cid)[0]
        assert loaded.instance_categories.get(loaded.instance_of_body(wall[0])) is not None
    finally:
        p.disconnect(cid)
