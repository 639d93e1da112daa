"""Command-to-observed-motion latency over ROS 2 / DDS on loopback: how long after a `/cmd_vel` Twist leaves
does the agent's side see the robot move on `/odom`?

    PYTHONPATH=$PWD python benchmarks/ros2_latency/latency.py --trials 40 [--odom-hz 50]

Starts `robot-nav serve-sim` (wall-clock time) in another process, Cyclone DDS on loopback only (multicast
off, unicast peer 127.0.0.1). Each trial: the robot stands (zero Twist for `--settle` s), then a velocity
step (0.5 v_max) is published every 10 ms; the latency is the time from the first Twist's write to the local
receipt of the first `/odom` whose velocity exceeds 5 mm/s. It contains the DDS transport both ways, the
served simulator's tick (1 / odom_hz: a command waits for the next tick), the wheels' physical response in
the simulator, and the encoder odometry's velocity estimate. Writes
benchmarks/results/ros2_latency/latency_<odom_hz>hz.json (every trial, median, p95) and prints a summary.

For scale, the same file has the DDS transport alone: the round trip of a Twist to an echo process (another
process that publishes every Twist it receives straight back, same QoS), halved (`transport_one_way_*`).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from robot_nav.machine import cpu_model

REPO = Path(__file__).resolve().parents[2]
OUT = REPO / "benchmarks" / "results" / "ros2_latency"


def _echo(domain: int) -> None:
    """The echo process: every Twist on /latency/ping goes back on /latency/pong."""
    from robot_nav.drivers import ros2_msgs as m
    from robot_nav.drivers.dds import DdsNode, reliable_qos

    node = DdsNode(domain)
    ping = node.reader("/latency/ping", m.Twist, reliable_qos(10))
    pong = node.writer("/latency/pong", m.Twist, reliable_qos(10))
    print("ready", flush=True)
    end = time.monotonic() + 120
    while time.monotonic() < end:
        node.wait(0.05)
        for s in ping.take(N=64):
            if isinstance(s, m.Twist):
                pong.write(s)
                if s.angular.y < 0:  # the last ping
                    return


def transport(domain: int, trials: int) -> list[float]:
    """[s] one-way DDS latency (round trip to the echo process / 2) of `trials` Twists."""
    from robot_nav.drivers import ros2_msgs as m
    from robot_nav.drivers.dds import DdsNode, reliable_qos

    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen(
        [sys.executable, __file__, "--echo", str(domain)], env=env, stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None
    proc.stdout.readline()
    node = DdsNode(domain)
    ping = node.writer("/latency/ping", m.Twist, reliable_qos(10))
    pong = node.reader("/latency/pong", m.Twist, reliable_qos(10))
    out: list[float] = []
    try:
        deadline = time.monotonic() + 60
        while ping.get_publication_matched_status().current_count == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)
        for k in range(trials + 1):
            last = k == trials
            t0 = time.monotonic()
            ping.write(m.Twist(m.Vector3(float(k), 0, 0), m.Vector3(0, -1.0 if last else 0.0, 0)))
            got = False
            while not got and time.monotonic() - t0 < 1.0:
                node.wait(0.01)
                got = any(isinstance(s, m.Twist) and s.linear.x == float(k) for s in pong.take(N=16))
            if got and not last:
                out.append(0.5 * (time.monotonic() - t0))
            time.sleep(0.02)
    finally:
        node.close()
        proc.wait(timeout=30)
    return out


def main() -> None:
    if len(sys.argv) == 3 and sys.argv[1] == "--echo":
        from robot_nav.drivers.dds import loopback_uri

        os.environ["CYCLONEDDS_URI"] = loopback_uri()
        _echo(int(sys.argv[2]))
        return
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=40)
    ap.add_argument("--odom-hz", type=float, default=50.0)
    ap.add_argument("--settle", type=float, default=1.0, help="[s] standing time before each step")
    ap.add_argument(
        "--threshold", type=float, default=0.005, help="[m/s] odometry speed that counts as motion"
    )
    args = ap.parse_args()
    from robot_nav.drivers.dds import loopback_uri

    os.environ["CYCLONEDDS_URI"] = loopback_uri()
    from robot_nav.drivers import ros2_msgs as m
    from robot_nav.drivers.dds import DdsNode, reliable_qos, sensor_qos
    from robot_nav.robot.spec import load_robot_spec

    spec = load_robot_spec()
    domain = random.Random().randint(1, 232)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    serve = ["serve-sim", "--scene", "test_room", "--domain", str(domain), "--odom-hz", str(args.odom_hz)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "robot_nav.cli", *serve, "--camera-hz", str(min(20.0, args.odom_hz))],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    assert proc.stdout is not None
    for line in proc.stdout:
        if "ready" in line:
            break
    threading.Thread(target=proc.stdout.read, daemon=True).start()
    node = DdsNode(domain)
    cmd = node.writer("/cmd_vel", m.Twist, reliable_qos(10))
    odom = node.reader("/odom", m.Odometry, sensor_qos(50))
    latencies: list[float] = []
    misses = 0
    try:
        deadline = time.monotonic() + 60
        while cmd.get_publication_matched_status().current_count == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        v_step = 0.5 * spec.v_max
        for trial in range(args.trials):
            sign = 1.0 if trial % 2 == 0 else -1.0  # forward, then back: stays in the room
            t_end = time.monotonic() + args.settle
            while time.monotonic() < t_end:  # stand still
                cmd.write(m.Twist())
                time.sleep(0.01)
            odom.take(N=1000)  # drop what arrived before the step
            t0 = time.monotonic()
            seen = None
            next_write = t0
            while time.monotonic() - t0 < 2.0 and seen is None:
                now = time.monotonic()
                if now >= next_write:
                    cmd.write(m.Twist(m.Vector3(sign * v_step, 0.0, 0.0)))
                    next_write += 0.01
                node.wait(0.002)
                for s in odom.take(N=64):
                    if isinstance(s, m.Odometry) and abs(s.twist.twist.linear.x) > args.threshold:
                        seen = time.monotonic()
                        break
            if seen is None:
                misses += 1
            else:
                latencies.append(seen - t0)
            t_end = time.monotonic() + 0.4  # drive a little, then the next trial stops it
            while time.monotonic() < t_end:
                cmd.write(m.Twist(m.Vector3(sign * v_step, 0.0, 0.0)))
                time.sleep(0.01)
        cmd.write(m.Twist())
    finally:
        node.close()
        proc.terminate()
        proc.wait(timeout=30)
    one_way = np.asarray(transport(random.Random().randint(1, 232), args.trials)) * 1000.0
    lat = np.asarray(latencies) * 1000.0
    summary = {
        "odom_hz": args.odom_hz,
        "trials": args.trials,
        "misses": misses,
        "median_ms": float(np.median(lat)) if lat.size else None,
        "p95_ms": float(np.percentile(lat, 95)) if lat.size else None,
        "min_ms": float(lat.min()) if lat.size else None,
        "max_ms": float(lat.max()) if lat.size else None,
        "cpu": cpu_model(),
        "cpu_count": os.cpu_count(),
        "load_avg": os.getloadavg(),
        "latencies_ms": [round(float(x), 3) for x in lat],
        "transport_one_way_median_ms": float(np.median(one_way)) if one_way.size else None,
        "transport_one_way_p95_ms": float(np.percentile(one_way, 95)) if one_way.size else None,
        "transport_one_way_ms": [round(float(x), 3) for x in one_way],
    }
    OUT.mkdir(parents=True, exist_ok=True)
    out = OUT / f"latency_{args.odom_hz:g}hz.json"
    out.write_text(json.dumps(summary, indent=2) + "\n")
    print(
        f"command-to-motion over DDS loopback (serve-sim at {args.odom_hz:g} Hz): median "
        f"{summary['median_ms']:.1f} ms, p95 {summary['p95_ms']:.1f} ms over {lat.size} trials "
        f"({misses} misses); DDS transport alone one way: median "
        f"{summary['transport_one_way_median_ms']:.2f} ms, p95 {summary['transport_one_way_p95_ms']:.2f} ms; "
        f"load avg {summary['load_avg'][0]:.1f}; wrote {out}"
    )


if __name__ == "__main__":
    main()
