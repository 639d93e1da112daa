"""Faults of the ROS 2 link: a topic that never appears, the robot's process dies mid-run, the images stop,
odometry jumps, the agent stalls. Each time the robot ends up commanded to zero velocity and the error names
what happened."""

from __future__ import annotations

import time

import pytest

from robot_nav.drivers import ros2_msgs as m
from robot_nav.drivers.dds import DdsNode, reliable_qos
from robot_nav.drivers.ros2_robot import (
    OdometryJumpError,
    Ros2Config,
    Ros2ConnectError,
    Ros2LinkError,
    Ros2Robot,
)
from robot_nav.drivers.serve_sim import ServeConfig
from robot_nav.errors import RobotNavError
from robot_nav.robot.types import Action


class CmdMonitor:
    """Listens on /cmd_vel like the robot's base: the last Twist received."""

    def __init__(self, domain: int) -> None:
        self.node = DdsNode(domain)
        self.reader = self.node.reader("/cmd_vel", m.Twist, reliable_qos(100))
        self.last: m.Twist | None = None

    def poll(self, seconds: float = 0.3) -> m.Twist | None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            for s in self.reader.take(N=256):
                if isinstance(s, m.Twist):
                    self.last = s
            time.sleep(0.01)
        return self.last

    def close(self) -> None:
        self.node.close()


def _moving(robot: Ros2Robot, spec, steps: int = 5) -> None:
    for _ in range(steps):
        robot.apply(Action(spec.v_max * 0.1, 0.0, 0.0))


def _assert_stopped(monitor: CmdMonitor, within: float = 3.0) -> None:
    """The base's last command is zero velocity (waits up to `within` [s] for a deceleration to end)."""
    end = time.monotonic() + within
    while True:
        last = monitor.poll(0.3)
        stopped = last is not None and last.linear.x == 0.0 and last.angular.z == 0.0
        if stopped or time.monotonic() > end:
            break
    assert stopped, last


def test_missing_topics_at_connect_are_named(spec, domain):
    robot = Ros2Robot(spec, Ros2Config(domain_id=domain, connect_timeout=1.0))
    with pytest.raises(
        Ros2ConnectError, match=r"no message on /odom .*no message on /camera/color/image_raw"
    ):
        robot.connect()
    assert not robot.is_connected
    with pytest.raises(RobotNavError):
        robot.observe()


def test_robot_process_dies_mid_run(spec, domain, serve_sim):
    proc = serve_sim(domain)
    monitor = CmdMonitor(domain)
    try:
        robot = Ros2Robot(spec, Ros2Config(domain_id=domain, sim_reset=True, connect_timeout=30.0))
        with robot:
            robot.reset()
            _moving(robot, spec)
            proc.kill()  # the robot's process dies while the robot drives
            proc.wait()
            with pytest.raises(
                Ros2LinkError, match=r"/odom.*(no odometry|nothing received) for .*stopped the robot"
            ):
                for _ in range(40):
                    robot.apply(Action(spec.v_max * 0.1, 0.0, 0.0))
                    robot.observe()
            _assert_stopped(monitor)
            with pytest.raises(Ros2LinkError):  # the fault stays: no silent recovery
                robot.observe()
    finally:
        monitor.close()


@pytest.fixture
def fault_server(sim_server, domain, request):
    return sim_server(ServeConfig(domain_id=domain, **request.param))


@pytest.mark.parametrize("fault_server", [{"stop_images_at": 1.0}], indirect=True)
def test_images_stop(spec, domain, fault_server):
    monitor = CmdMonitor(domain)
    try:
        with Ros2Robot(spec, Ros2Config(domain_id=domain, sim_reset=True, connect_timeout=30.0)) as robot:
            robot.reset()  # sim time ~0.2 s after the reset's settling
            with pytest.raises(Ros2LinkError, match=r"/camera/(color|depth)/image_raw: no image for"):
                for _ in range(60):
                    robot.apply(Action(spec.v_max * 0.1, 0.0, 0.0))
            _assert_stopped(monitor)
    finally:
        monitor.close()


@pytest.mark.parametrize("fault_server", [{"jump_odometry_at": 0.8}], indirect=True)
def test_odometry_jump(spec, domain, fault_server):
    monitor = CmdMonitor(domain)
    try:
        with Ros2Robot(spec, Ros2Config(domain_id=domain, sim_reset=True, connect_timeout=30.0)) as robot:
            robot.reset()
            with pytest.raises(OdometryJumpError, match=r"/odom: odometry jumped 1\.0\d\d m"):
                for _ in range(40):
                    robot.apply(Action(spec.v_max * 0.1, 0.0, 0.0))
                    robot.observe()
            _assert_stopped(monitor)
    finally:
        monitor.close()


@pytest.mark.parametrize("fault_server", [{}], indirect=True)
def test_watchdog_stops_a_stalled_agent(spec, domain, fault_server):
    monitor = CmdMonitor(domain)
    cfg = Ros2Config(domain_id=domain, sim_reset=True, connect_timeout=30.0, stall_timeout=0.3)
    try:
        with Ros2Robot(spec, cfg) as robot:
            robot.reset()
            _moving(robot, spec, 8)
            assert monitor.poll(0.05) is not None and robot.watchdog_stops == 0
            time.sleep(1.5)  # the agent stalls
            assert robot.watchdog_stops == 1
            _assert_stopped(monitor)
            obs = robot.observe()
            assert abs(obs.odom_v) < 0.02  # the base stands
            robot.apply(Action(spec.v_max * 0.1, 0.0, 0.0))  # the agent comes back: driving resumes
            assert monitor.poll(0.05).linear.x > 0.0
    finally:
        monitor.close()
