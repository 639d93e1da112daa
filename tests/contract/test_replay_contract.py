"""A recorded simulator run, replayed through `ReplayRobot`, passes the driver contract."""

from __future__ import annotations

import numpy as np
import pytest

from robot_nav.errors import ConfigError
from robot_nav.robot.contract import RobotContract
from robot_nav.robot.limiter import Limiter
from robot_nav.robot.replay import ReplayEndError, ReplayRobot, record_run
from robot_nav.robot.types import Action
from robot_nav.sim import SimConfig, SimRobot
from robot_nav.sim.cli import random_actions
from robot_nav.sim.faults import parse_faults


@pytest.fixture(scope="module")
def run_log(tmp_path_factory, spec, room):
    """55 steps of the seeded random stream, recorded with dropped frames (frame_ok=False in the log)."""
    log_dir = tmp_path_factory.mktemp("replay") / "run"
    actions = random_actions(55, spec, 0.1, seed=5)
    with SimRobot(spec, room, SimConfig(faults=parse_faults("frame_drop=0.2"))) as robot:
        record_run(robot, actions, log_dir, spec, 0.1, seed=5)
    return log_dir, actions


class TestReplayContract(RobotContract):
    @pytest.fixture(autouse=True)
    def _setup(self, spec, run_log):
        self._spec, self._log = spec, run_log[0]

    def make_robot(self):
        return ReplayRobot(self._log, self._spec)

    def robot_spec(self):
        return self._spec


def test_replay_returns_the_logged_run(run_log, spec):
    log_dir, actions = run_log
    replay = ReplayRobot(log_dir)  # spec from the log header (our default robot)
    assert len(replay) == len(actions) + 1
    obs0 = replay.reset()
    assert obs0.stamp == 0.1 or obs0.stamp > 0  # sim time after settling
    drops = 0
    limiter = Limiter(spec)
    for k, action in enumerate(actions):
        assert replay.logged_action(k) == action
        profile = replay.apply(action)  # the same commands re-limited: the same profile as logged
        logged = replay.logged_profile(k)
        assert np.allclose(profile.v, logged.v, atol=1e-9) and np.allclose(
            profile.omega, logged.omega, atol=1e-9
        )
        assert np.allclose(limiter.step(action).wheel_left, logged.wheel_left, atol=1e-9)
        drops += not replay.observe().frame_ok
    assert drops > 0  # frame_ok survives the round trip
    with pytest.raises(ReplayEndError):
        replay.apply(Action(0.0, 0.0, 0.0))


def test_replay_relimits_new_commands(run_log, spec):
    replay = ReplayRobot(run_log[0], spec)
    replay.reset()
    p = replay.apply(Action(10.0, 0.0, 0.0))
    assert p.commanded_v > spec.v_max and np.abs(p.v).max() <= spec.v_max


def test_bad_logs_are_config_errors(tmp_path, run_log):
    with pytest.raises(ConfigError, match=r"no run\.jsonl"):
        ReplayRobot(tmp_path)
    (tmp_path / "run.jsonl").write_text('{"type": "obs"}\n')
    with pytest.raises(ConfigError, match="header"):
        ReplayRobot(tmp_path)
    # a killed recorder's torn last line replays up to the line before
    good = (run_log[0] / "run.jsonl").read_text()
    torn = tmp_path / "torn"
    import shutil

    shutil.copytree(run_log[0], torn)
    (torn / "run.jsonl").write_text(good + '{"type": "obs", "i": 7')
    assert len(ReplayRobot(torn)) == len(ReplayRobot(run_log[0]))


def test_drive_log_replays(tmp_path):
    """`robot-nav drive --log DIR` writes a log ReplayRobot plays back (with the guard and a fault on)."""
    from robot_nav.sim.cli import DriveConfig, run_drive

    log = tmp_path / "log"
    cfg = DriveConfig(
        random_steps=8,
        seed=2,
        guard=True,
        log_dir=log,
        sim=SimConfig(faults=parse_faults("depth_holes=0.2")),
    )
    result = run_drive(cfg)
    replay = ReplayRobot(log)
    assert len(replay) == result.steps + 1
    obs = replay.reset()
    assert float(np.mean(obs.depth == 0)) > 0.15  # the faulty sensor's frames were logged
    for k in range(result.steps):
        replay.apply(replay.logged_action(k))
