"""WheelOdometry (exact without noise, quantised encoders, seeded noise) and load_scene / the test room."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from robot_nav.errors import SceneError
from robot_nav.scenes.types import BuiltScene, SceneBody
from robot_nav.sim import SimConfig, WheelOdometry, build_test_room, load_scene

R, TRACK = 0.05, 0.3  # [m]


def _integrate(odom: WheelOdometry, rate_l: float, rate_r: float, seconds: float, hz: int = 240) -> None:
    odom.reset(0.0, 0.0, seed=0)
    for k in range(1, int(seconds * hz) + 1):
        odom.update(rate_l * k / hz, rate_r * k / hz, 1.0 / hz)


def test_straight_and_turn_in_place_are_exact_without_noise():
    odom = WheelOdometry(R, TRACK, SimConfig.noiseless())
    _integrate(odom, 10.0, 10.0, 1.0)  # 10 rad/s * 0.05 m = 0.5 m/s for 1 s
    assert odom.pose.x == pytest.approx(0.5, abs=1e-9) and odom.pose.y == pytest.approx(0.0, abs=1e-12)
    assert odom.velocity[0] == pytest.approx(0.5, abs=1e-9)
    _integrate(odom, -3.0, 3.0, 1.0)  # omega = r (wr - wl) / track = 1 rad/s
    assert odom.pose.yaw == pytest.approx(1.0, abs=1e-9) and math.hypot(odom.pose.x, odom.pose.y) < 1e-12


def test_arc_matches_closed_form():
    odom = WheelOdometry(R, TRACK, SimConfig.noiseless())
    _integrate(odom, 8.0, 12.0, 1.0)  # v = 0.5 m/s, omega = 0.05*4/0.3 rad/s
    v, w = 0.5, R * 4.0 / TRACK
    assert odom.pose.x == pytest.approx(v / w * math.sin(w), abs=1e-6)  # midpoint rule
    assert odom.pose.y == pytest.approx(v / w * (1 - math.cos(w)), abs=1e-6)


def test_encoder_quantisation_bounds_the_error():
    odom = WheelOdometry(R, TRACK, SimConfig.noiseless(encoder_ticks_per_rev=64))
    _integrate(odom, 10.0, 10.0, 1.0)
    tick = 2 * math.pi / 64 * R
    assert abs(odom.pose.x - 0.5) <= tick + 1e-12
    odom.reset(0.0, 0.0)
    odom.update(0.5 * 2 * math.pi / 64, 0.5 * 2 * math.pi / 64, 0.01)  # half a tick: not counted yet
    assert odom.pose.x == 0.0


def test_noise_grows_with_distance_and_not_at_standstill():
    cfg = SimConfig(odom_slip_std=0.05, odom_scale_std=0.02, odom_yaw_drift_std=0.05, odom_yaw_walk_std=0.01)
    odom = WheelOdometry(R, TRACK, cfg)
    odom.reset(0.0, 0.0, seed=4)
    for _ in range(100):
        odom.update(0.0, 0.0, 0.01)
    assert odom.pose == odom.pose.__class__(0.0, 0.0, 0.0)

    def err(seconds: float, seed: int) -> float:
        odom.reset(0.0, 0.0, seed=seed)
        hz = 100
        for k in range(1, int(seconds * hz) + 1):
            odom.update(10.0 * k / hz, 10.0 * k / hz, 1.0 / hz)
        return math.hypot(odom.pose.x - 0.5 * seconds, odom.pose.y)

    short = np.mean([err(1.0, s) for s in range(20)])
    long = np.mean([err(8.0, s) for s in range(20)])
    assert long > 3 * short > 0


def test_test_room_loads_with_categories():
    room = build_test_room()
    assert len(room.bodies) >= 9
    cats = {b.category for b in room.bodies}
    assert {"wall", "floor", "table", "chair", "sofa", "bed", "cabinet"} <= cats
    assert all(b.mesh_path.suffix == ".obj" and b.mesh_path.is_file() for b in room.bodies)
    cid = p.connect(p.DIRECT)
    try:
        loaded = load_scene(cid, room)
        assert len(loaded.body_ids) == len(room.bodies)
        for i, bid in enumerate(loaded.body_ids):
            assert loaded.instance_of_body(bid) == i
            assert loaded.instance_categories[i] == room.bodies[i].category
        floor_ids = {
            bid for bid, b in zip(loaded.body_ids, room.bodies, strict=True) if b.category == "floor"
        }
        assert floor_ids | {loaded.ground_body_id} == set(loaded.non_collision_body_ids)
        mask = np.array([[loaded.body_ids[3], -1], [loaded.ground_body_id, 999]])
        inst = loaded.instances_from_mask(mask)
        assert inst.tolist() == [[3, -1], [-1, -1]]  # ground plane invisible (the room has a floor body)
        # the partition wall (a concave mesh with a doorway) can be passed through the doorway
        hit = p.rayTest([3.5, 1.25, 0.5], [4.6, 1.25, 0.5], physicsClientId=cid)[0]
        assert hit[0] == -1
        hit = p.rayTest([3.5, 2.5, 0.5], [4.6, 2.5, 0.5], physicsClientId=cid)[0]
        assert hit[0] == loaded.body_ids[[b.name for b in room.bodies].index("wall_partition")]
    finally:
        p.disconnect(cid)


def test_load_scene_rejects_bad_bodies(tmp_path):
    mesh = build_test_room().bodies[1].mesh_path
    cid = p.connect(p.DIRECT)
    try:
        missing = SceneBody("ghost", "chair", tmp_path / "nope.obj", (1, 0, 0, 1))
        with pytest.raises(SceneError, match="ghost"):
            load_scene(cid, BuiltScene("s", (missing,), (0, 0, 1, 1)))
        dup = SceneBody("a", "wall", mesh, (1, 1, 1, 1))
        with pytest.raises(SceneError, match="duplicate"):
            load_scene(cid, BuiltScene("s", (dup, dup), (0, 0, 1, 1)))
        bad_rgba = SceneBody("b", "wall", mesh, (2.0, 0, 0, 1))
        with pytest.raises(SceneError, match="rgba"):
            load_scene(cid, BuiltScene("s", (bad_rgba,), (0, 0, 1, 1)))
        broken = tmp_path / "broken.obj"
        broken.write_text("this is not an obj\n")
        with pytest.raises(SceneError, match="broken"):
            load_scene(cid, BuiltScene("s", (SceneBody("c", "wall", broken, (1, 1, 1, 1)),), (0, 0, 1, 1)))
    finally:
        p.disconnect(cid)
