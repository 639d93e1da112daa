"""Fixtures of the ROS 2 driver tests: Cyclone DDS on loopback only, a random domain per test, and the
simulator served on ROS 2 topics (in this process, or as `robot-nav serve-sim` in another one)."""

from __future__ import annotations

import os
import random
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("cyclonedds", reason="the ROS 2 driver needs the optional extra robot_nav[ros2]")

from robot_nav.drivers.dds import MAX_DOMAIN_ID, loopback_uri

# Cyclone DDS reads its configuration at the first participant of the process: loopback interface only,
# multicast off, unicast peer 127.0.0.1 -- nothing leaves the machine
os.environ["CYCLONEDDS_URI"] = loopback_uri()
REPO = Path(__file__).resolve().parents[2]
_used: set[int] = set()


@pytest.fixture(scope="session")
def spec():
    from robot_nav.robot.spec import load_robot_spec

    return load_robot_spec()


@pytest.fixture(scope="session")
def room():
    from robot_nav.sim import build_test_room

    return build_test_room()


@pytest.fixture
def domain() -> int:
    """A fresh random ROS 2 domain id (parallel test runs do not hear each other)."""
    rng = random.Random()
    while True:
        d = rng.randint(1, MAX_DOMAIN_ID)
        if d not in _used:
            _used.add(d)
            return d


def start_serve_sim(domain_id: int, *extra: str, timeout: float = 120.0) -> subprocess.Popen:
    """`robot-nav serve-sim` in another process; returns once it printed its ready line."""
    env = dict(os.environ, PYTHONPATH=str(REPO), CYCLONEDDS_URI=loopback_uri())
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "robot_nav.cli",
            "serve-sim",
            "--scene",
            "test_room",
            "--domain",
            str(domain_id),
            *extra,
        ],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines: list[str] = []
    deadline = time.monotonic() + timeout
    assert proc.stdout is not None
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if "ready" in line:
            threading.Thread(target=proc.stdout.read, daemon=True).start()  # keep the pipe drained
            return proc
    proc.kill()
    raise RuntimeError("serve-sim did not start:\n" + "".join(lines))


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


class ServedSim:
    """A SimServer on a thread of this process (fast to start; for the fault tests)."""

    def __init__(self, spec, room, config) -> None:
        from robot_nav.drivers.serve_sim import SimServer
        from robot_nav.sim import SimConfig, SimRobot

        self.sim = SimRobot(spec, room, SimConfig(render_segmentation=False))
        self.sim.connect()
        self.sim.reset()
        self.server = SimServer(self.sim, config)
        ready = threading.Event()
        self.thread = threading.Thread(target=self.server.serve, kwargs={"on_ready": ready.set}, daemon=True)
        self.thread.start()
        assert ready.wait(30)

    def close(self) -> None:
        self.server.stop_event.set()
        self.thread.join(timeout=10)
        self.server.close()
        self.sim.close()


@pytest.fixture
def serve_sim():
    """Factory: `serve_sim(domain, *flags)` starts `robot-nav serve-sim` in another process (stopped after
    the test)."""
    procs: list[subprocess.Popen] = []

    def start(domain_id: int, *extra: str) -> subprocess.Popen:
        procs.append(start_serve_sim(domain_id, *extra))
        return procs[-1]

    yield start
    for proc in procs:
        stop(proc)


@pytest.fixture(scope="module")
def served_domain():
    """The domain of a `robot-nav serve-sim` process shared by a test module."""
    d = random.Random().randint(1, MAX_DOMAIN_ID)
    _used.add(d)
    proc = start_serve_sim(d)
    yield d
    stop(proc)


@pytest.fixture
def sim_server(spec, room):
    """Factory: `sim_server(ServeConfig)` serves the test room from a thread of this process."""
    served: list[ServedSim] = []

    def start(config) -> ServedSim:
        served.append(ServedSim(spec, room, config))
        return served[-1]

    yield start
    for s in served:
        s.close()
