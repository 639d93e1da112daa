"""Cyclone DDS plumbing shared by the ROS 2 driver and the served simulator: QoS as ROS 2 uses it, the
loopback configuration, and `DdsNode` (one participant with its writers, readers and a wait set).

Cyclone DDS reads its configuration once per process, from the `CYCLONEDDS_URI` environment variable, when
the first participant is created. `loopback_uri()` is the configuration the tests use: the loopback
interface only, multicast off, unicast discovery of 127.0.0.1, so nothing leaves the machine.

    export CYCLONEDDS_URI="$(python -c 'from robot_nav.drivers.dds import *; print(loopback_uri())')"
"""

from __future__ import annotations

import os
import random
from typing import Any

from robot_nav.errors import ConfigError
from robot_nav.optional import require_cyclonedds

require_cyclonedds()

from cyclonedds.core import (  # noqa: E402
    InstanceState,
    Policy,
    Qos,
    ReadCondition,
    SampleState,
    ViewState,
    WaitSet,
)
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402

from robot_nav.drivers.ros2_msgs import ros2_topic  # noqa: E402

MAX_DOMAIN_ID = 232  # [-] the largest ROS 2 domain id (UDP port arithmetic of the RTPS spec)


def loopback_uri(max_participants: int = 32) -> str:
    """A Cyclone DDS configuration for the loopback interface only: multicast off, unicast peer 127.0.0.1,
    participant indices picked automatically (up to `max_participants` processes per domain)."""
    return (
        '<CycloneDDS><Domain Id="any"><General><Interfaces><NetworkInterface address="127.0.0.1"/>'
        "</Interfaces><AllowMulticast>false</AllowMulticast></General><Discovery><Peers>"
        '<Peer address="127.0.0.1"/></Peers><ParticipantIndex>auto</ParticipantIndex>'
        f"<MaxAutoParticipantIndex>{int(max_participants)}</MaxAutoParticipantIndex></Discovery>"
        "</Domain></CycloneDDS>"
    )


def use_loopback() -> None:
    """Set `CYCLONEDDS_URI` to `loopback_uri()` for this process (and its children) unless it is set.
    Effective only before the process's first participant."""
    os.environ.setdefault("CYCLONEDDS_URI", loopback_uri())


def random_domain_id(rng: random.Random | None = None) -> int:
    """A domain id in [1, MAX_DOMAIN_ID] (tests: one per test, so parallel runs do not hear each other)."""
    return (rng or random.Random()).randint(1, MAX_DOMAIN_ID)


def check_domain_id(domain_id: int) -> None:
    if isinstance(domain_id, bool) or not isinstance(domain_id, int) or not 0 <= domain_id <= MAX_DOMAIN_ID:
        raise ConfigError(f"ROS 2 domain id must be an int in [0, {MAX_DOMAIN_ID}], got {domain_id!r}")


def sensor_qos(depth: int = 1) -> Qos:
    """ROS 2's sensor-data QoS: best effort, keep last `depth`, volatile (matches reliable writers too)."""
    return Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(depth), Policy.Durability.Volatile)


def reliable_qos(depth: int = 10) -> Qos:
    """ROS 2's default QoS: reliable, keep last `depth`, volatile (`/cmd_vel` of TurtleBot3, Create 3)."""
    return Qos(
        Policy.Reliability.Reliable(duration(milliseconds=100)),
        Policy.History.KeepLast(depth),
        Policy.Durability.Volatile,
    )


def latched_qos() -> Qos:
    """ROS 2's `/tf_static` QoS: reliable, keep last 1, transient local (late joiners get the last one)."""
    return Qos(
        Policy.Reliability.Reliable(duration(milliseconds=100)),
        Policy.History.KeepLast(1),
        Policy.Durability.TransientLocal,
    )


class DdsNode:
    """One DDS participant with writers and readers on ROS 2 topics (names like `/cmd_vel`), and a wait set
    that wakes when any reader has data. Not thread-safe by itself: the owner serialises access."""

    def __init__(self, domain_id: int) -> None:
        check_domain_id(domain_id)
        self.domain_id = domain_id
        self.participant = DomainParticipant(domain_id)
        self.waitset = WaitSet(self.participant)
        self._topics: dict[str, Topic] = {}
        self._conditions: list[Any] = []
        self._closed = False

    def _topic(self, name: str, msg_type: type) -> Topic:
        dds_name = ros2_topic(name)
        topic = self._topics.get(dds_name)
        if topic is None:
            topic = Topic(self.participant, dds_name, msg_type)
            self._topics[dds_name] = topic
        return topic

    def writer(self, name: str, msg_type: type, qos: Qos) -> DataWriter:
        return DataWriter(self.participant, self._topic(name, msg_type), qos)

    def reader(self, name: str, msg_type: type, qos: Qos) -> DataReader:
        reader = DataReader(self.participant, self._topic(name, msg_type), qos)
        cond = ReadCondition(reader, SampleState.Any | ViewState.Any | InstanceState.Any)
        self.waitset.attach(cond)
        self._conditions.append(cond)
        return reader

    def wait(self, timeout: float) -> None:
        """Block until a reader has data or `timeout` [s] passed."""
        self.waitset.wait(max(0, int(timeout * 1e9)))

    def close(self) -> None:
        """Delete the participant (and with it every writer and reader: peers see them leave)."""
        if self._closed:
            return
        self._closed = True
        for cond in self._conditions:
            try:
                self.waitset.detach(cond)
            except Exception:
                pass
        self._conditions = []
        self.participant.__del__()  # cyclonedds keeps entities alive in a registry: delete explicitly


__all__ = [
    "MAX_DOMAIN_ID",
    "DdsNode",
    "check_domain_id",
    "latched_qos",
    "loopback_uri",
    "random_domain_id",
    "reliable_qos",
    "sensor_qos",
    "use_loopback",
]
