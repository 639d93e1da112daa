"""`run --driver ros2` end to end: the agent drives the served simulator through DDS; in lock step it
reproduces the in-process run of the same episode and seed (metrics from the /sim ground-truth topics)."""

from __future__ import annotations

import pytest

from robot_nav.drivers.ros2_robot import Ros2Config
from robot_nav.drivers.truth import ros2_driver
from robot_nav.harness.config import RunConfig
from robot_nav.harness.run import RunHooks, execute_run
from robot_nav.tasks.splits import DEFAULT_SPLIT, default_episode, split_scene_hash


@pytest.mark.slow
def test_lockstep_run_over_ros2_reproduces_the_in_process_run(domain, serve_sim):
    ep = default_episode(DEFAULT_SPLIT)
    cfg = RunConfig(episode_id=ep.episode_id, variant="frontier", seed=3, max_steps=8)
    scene_hash = split_scene_hash(DEFAULT_SPLIT, ep.scene_id)

    def run(driver=None):
        ends: list[tuple[float, float]] = []
        hooks = RunHooks(on_step=lambda ctx, info: ends.append(ctx.robot.gt_positions[-1]))
        return execute_run(cfg, ep, scene_hash, hooks=hooks, driver=driver), ends

    local, local_path = run()
    serve_sim(domain, "--scene", ep.scene_id, "--lockstep")
    remote, remote_path = run(ros2_driver(Ros2Config(domain_id=domain, connect_timeout=60.0, lockstep=True)))
    assert remote.metrics is not None and remote.steps == local.steps
    assert any("Ros2Robot" in n for n in remote.notes)
    assert remote_path == local_path  # the same path, bit for bit: lock step reproduces the in-process run
    assert remote.metrics.tl == local.metrics.tl and remote.metrics.success == local.metrics.success
    assert remote.collisions == local.collisions and remote.limit_violations == 0


@pytest.mark.slow
def test_real_robot_driver_has_no_metrics_and_needs_its_topics(domain):
    """`--driver ros2-robot` against nothing: a clear connect error naming the topics, before any step."""
    from robot_nav.drivers.ros2_robot import Ros2ConnectError

    cfg = RunConfig(instruction="go to the bed", scene="test_room", variant="frontier", max_steps=2)
    drv = ros2_driver(Ros2Config(domain_id=domain, connect_timeout=1.0), ground_truth=False)
    with pytest.raises(Ros2ConnectError, match="no message on /odom"):
        execute_run(cfg, None, driver=drv)
