"""A run written as a ROS 2 bag (MCAP) reads back with rosbags' own ROS 2 definitions, every message type
intact, and replays through the replay driver."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rosbags")

from robot_nav.drivers.bag import BAG_TOPICS, BagRecorder, read_bag, replay_bag
from robot_nav.robot.contract import run_contract
from robot_nav.sim import SimConfig, SimRobot
from robot_nav.sim.cli import random_actions
from robot_nav.sim.faults import parse_faults


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, spec, room):
    """45 seeded random steps of the simulator (with dropped frames), recorded as a bag."""
    bag = tmp_path_factory.mktemp("bag") / "run.bag"
    actions = random_actions(45, spec, 0.1, seed=4)
    observations = []
    sim = SimRobot(spec, room, SimConfig(render_segmentation=False, faults=parse_faults("frame_drop=0.1")))
    with BagRecorder(sim, bag, spec) as robot:
        observations.append(robot.reset(seed=4))
        profiles = []
        for a in actions:
            profiles.append(robot.apply(a))
            observations.append(robot.observe())
    return bag, observations, profiles


def test_bag_reads_back_with_every_type_intact(recorded):
    bag, observations, profiles = recorded
    assert any(p.suffix == ".mcap" for p in bag.iterdir())
    msgs = read_bag(bag)
    assert set(msgs) == set(BAG_TOPICS)
    for topic, items in msgs.items():
        assert all(msg.__msgtype__ == BAG_TOPICS[topic] for _, msg in items), topic
    assert len(msgs["/odom"]) == len(observations) and len(msgs["/tf_static"]) == 1
    assert len(msgs["/cmd_vel"]) == sum(p.n for p in profiles)
    sent = np.concatenate([p.v for p in profiles])
    assert np.allclose([t.linear.x for _, t in msgs["/cmd_vel"]], sent)
    kept = [o for o in observations if o.frame_ok]
    assert 0 < len(msgs["/camera/color/image_raw"]) == len(kept) < len(observations)  # drops = no image
    img = msgs["/camera/color/image_raw"][-1][1]
    assert img.encoding == "rgb8" and np.array_equal(
        np.asarray(img.data, dtype=np.uint8).reshape(img.height, img.width, 3), kept[-1].rgb
    )
    odom = msgs["/odom"][-1][1]
    assert odom.pose.pose.position.x == pytest.approx(observations[-1].odom.x)
    info = msgs["/camera/color/camera_info"][0][1]
    assert info.k[0] == pytest.approx(observations[0].intrinsics.fx)


def test_bag_replays_through_the_replay_driver(recorded, spec):
    bag, observations, _ = recorded
    replay = replay_bag(bag, spec)
    kept = [o for o in observations if o.frame_ok]
    assert len(replay) == len(kept)
    first = replay.reset()
    assert np.array_equal(first.rgb, kept[0].rgb) and first.odom == pytest.approx(kept[0].odom)
    ok = kept[0].depth > 0
    assert np.allclose(first.depth[ok], kept[0].depth[ok]) and np.all(first.depth[~ok] == 0)
    rep = run_contract(lambda: replay_bag(bag, spec), spec, steps=3)
    assert "close" in rep.checks
