"""`robot-nav serve-sim`: serve the PyBullet robot on ROS 2 topics (robot_nav.drivers.serve_sim).

    robot-nav serve-sim --scene test_room --domain 30
    robot-nav serve-sim --scene val_unseen_proc_00200 --robot ../shared/robots/.../turtlebot3_waffle_pi.urdf

Cyclone DDS takes its network configuration from `CYCLONEDDS_URI`; `--loopback` sets the loopback-only
configuration (robot_nav.drivers.dds.loopback_uri) when the variable is unset.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
from typing import Any


def _nonneg(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v) or v < 0:
        raise argparse.ArgumentTypeError(f"must be finite and >= 0, got {text!r}")
    return v


def _serve(args: argparse.Namespace) -> int:
    if args.loopback and "CYCLONEDDS_URI" not in os.environ:
        from robot_nav.drivers.dds import loopback_uri

        os.environ["CYCLONEDDS_URI"] = loopback_uri()
    from robot_nav.drivers.serve_sim import ServeConfig, SimServer
    from robot_nav.robot.cli import robot_config_from_args
    from robot_nav.robot.spec import load_robot_spec
    from robot_nav.scenes.registry import resolve_scene_and_spec
    from robot_nav.sim import SimConfig, SimRobot
    from robot_nav.sim.faults import parse_faults

    cfg = ServeConfig(
        domain_id=args.domain,
        odom_hz=args.odom_hz,
        camera_hz=args.camera_hz,
        realtime_factor=args.realtime_factor,
        duration=args.duration,
        stop_images_at=args.stop_images_at,
        jump_odometry_at=args.jump_odometry_at,
        lockstep=args.lockstep,
    )
    faults = parse_faults(args.fault or [])
    sim_cfg = (
        SimConfig.noiseless(render_segmentation=False, faults=faults)
        if args.noiseless
        else SimConfig(render_segmentation=False, faults=faults)
    )
    spec = load_robot_spec(args.robot, robot_config_from_args(args))
    scene, _ = resolve_scene_and_spec(args.scene)
    sim = SimRobot(spec, scene, sim_cfg)
    server = SimServer(sim, cfg)
    signal.signal(signal.SIGTERM, lambda *_: server.stop_event.set())

    def ready() -> None:
        print(
            f"serve-sim: {spec.name} in {args.scene} on ROS 2 domain {cfg.domain_id} "
            f"(odom {cfg.odom_hz:g} Hz, camera {cfg.camera_hz:g} Hz, {cfg.cmd_topic}"
            f"{', lock step' if cfg.lockstep else ''}); ready",
            flush=True,
        )

    try:
        sim.connect()
        sim.reset()
        stats = server.serve(on_ready=ready)
    except KeyboardInterrupt:
        stats = server.stats
    finally:
        server.close()
        sim.close()
    print(
        f"serve-sim: {stats.ticks} ticks ({stats.overruns} late), {stats.twists} twists received, "
        f"{stats.frames} frames, {stats.resets} resets",
        file=sys.stderr,
    )
    return 0


def register(subparsers: Any) -> None:
    from robot_nav.robot.cli import add_robot_args

    p = subparsers.add_parser(
        "serve-sim",
        help="serve the simulated robot on ROS 2 topics (Cyclone DDS) for `run --driver ros2`",
        description=__doc__.split("\n\n")[0],
    )
    add_robot_args(p)
    p.add_argument("--scene", default="test_room", help="scene name or path (default: test_room)")
    p.add_argument("--domain", type=int, default=0, help="ROS 2 domain id (ROS_DOMAIN_ID; default 0)")
    p.add_argument("--odom-hz", type=float, default=50.0, help="odometry / physics chunk rate [Hz]")
    p.add_argument("--camera-hz", type=float, default=20.0, help="RGB-D rate [Hz]")
    p.add_argument("--realtime-factor", type=float, default=1.0, help="sim seconds per wall second")
    p.add_argument("--duration", type=_nonneg, default=None, help="stop after this many wall seconds")
    p.add_argument("--noiseless", action="store_true", help="turn the odometry noise model off")
    p.add_argument("--fault", action="append", default=[], metavar="NAME[=LEVEL]", help="simulator fault")
    p.add_argument(
        "--stop-images-at",
        type=_nonneg,
        default=None,
        metavar="T",
        help="link fault: no images from sim time T",
    )
    p.add_argument(
        "--jump-odometry-at",
        type=_nonneg,
        default=None,
        metavar="T",
        help="link fault: odometry jumps 1 m at T",
    )
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="the sim advances only by the profiles announced on /sim/step (waits for the agent, as in "
        "process; run --ros2-lockstep)",
    )
    p.add_argument(
        "--loopback",
        action="store_true",
        help="loopback-only Cyclone DDS (multicast off, peer 127.0.0.1) unless CYCLONEDDS_URI is set",
    )
    p.set_defaults(func=_serve)
