"""Does a run through ROS 2 over DDS reproduce the in-process run? One episode, three ways, same seed:

1. in process (`robot-nav run`),
2. `run --driver ros2 --ros2-lockstep` against `serve-sim --lockstep` (the served sim waits for the agent),
3. `run --driver ros2` against `serve-sim` in wall-clock time (the robot keeps moving while the agent
   thinks, as hardware does; the watchdog stops it when a decision takes longer than stall_timeout).

    PYTHONPATH=$PWD python benchmarks/ros2_rehearsal/compare.py \
        --split test --episode test_fp_00_4a_f632376749df61ecfe2878b5d9eb_obj_000 --variant frontier

Writes benchmarks/results/ros2_rehearsal/<episode>_<variant>_seed<seed>.json (one record per mode: success,
SPL, steps, stop reason, path length, final position, the final-position gap to the in-process run, wall
time).
Cyclone DDS runs on loopback only (multicast off, unicast peer 127.0.0.1).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import random
import subprocess
import sys
import threading
import time
from pathlib import Path

from robot_nav.machine import cpu_model

REPO = Path(__file__).resolve().parents[2]
OUT = REPO / "benchmarks" / "results" / "ros2_rehearsal"


def _serve(domain: int, scene: str, lockstep: bool) -> subprocess.Popen:
    from robot_nav.drivers.dds import loopback_uri

    env = dict(os.environ, PYTHONPATH=str(REPO), CYCLONEDDS_URI=loopback_uri())
    cmd = [sys.executable, "-m", "robot_nav.cli", "serve-sim", "--scene", scene, "--domain", str(domain)]
    proc = subprocess.Popen(
        cmd + (["--lockstep"] if lockstep else []),
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    assert proc.stdout is not None
    for line in proc.stdout:
        if "ready" in line:
            threading.Thread(target=proc.stdout.read, daemon=True).start()
            return proc
    raise RuntimeError(f"serve-sim exited ({proc.wait()})")


def _record(mode: str, res, wall: float) -> dict:
    m = res.metrics
    return {
        "mode": mode,
        "success": None if m is None else m.success,
        "spl": None if m is None else m.spl,
        "ne": None if m is None else m.ne,
        "tl": None if m is None else m.tl,
        "steps": res.steps,
        "stop_reason": res.stop_reason,
        "collisions": res.collisions,
        "sim_time_s": res.sim_time_s,
        "wall_s": wall,
        "median_step_s": res.latency.median_s,
        "notes": list(res.notes),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--split", default="test")
    ap.add_argument("--episode", default="test_fp_00_4a_f632376749df61ecfe2878b5d9eb_obj_000")
    ap.add_argument("--variant", default="frontier")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-steps", type=int, default=120)
    ap.add_argument("--modes", default="inproc,lockstep,realtime")
    args = ap.parse_args()
    os.environ.setdefault("CYCLONEDDS_URI", "")
    from robot_nav.drivers.dds import loopback_uri

    os.environ["CYCLONEDDS_URI"] = loopback_uri()
    from robot_nav.drivers.ros2_robot import Ros2Config
    from robot_nav.drivers.truth import ros2_driver
    from robot_nav.harness.config import RunConfig
    from robot_nav.harness.run import RunHooks, execute_run
    from robot_nav.tasks.splits import find_episode, split_scene_hash

    ep = find_episode(args.split, args.episode)
    cfg = RunConfig(
        episode_id=ep.episode_id,
        split=args.split,
        variant=args.variant,
        seed=args.seed,
        max_steps=args.max_steps,
    )
    scene_hash = split_scene_hash(args.split, ep.scene_id)
    records = []
    for mode in args.modes.split(","):
        ends: list[tuple[float, float]] = []
        hooks = RunHooks(on_step=lambda ctx, info, ends=ends: ends.append(ctx.robot.gt_positions[-1]))
        t0 = time.perf_counter()
        if mode == "inproc":
            res = execute_run(cfg, ep, scene_hash, hooks=hooks)
        else:
            domain = random.Random().randint(1, 232)
            proc = _serve(domain, ep.scene_id, lockstep=mode == "lockstep")
            try:
                drv = ros2_driver(
                    Ros2Config(domain_id=domain, connect_timeout=60.0, lockstep=mode == "lockstep")
                )
                res = execute_run(cfg, ep, scene_hash, hooks=hooks, driver=drv)
            finally:
                proc.terminate()
                proc.wait(timeout=30)
        rec = _record(mode, res, time.perf_counter() - t0)
        rec["final_position"] = list(ends[-1]) if ends else None
        records.append(rec)
        print(json.dumps(rec), flush=True)
    base = next((r for r in records if r["mode"] == "inproc"), None)
    for r in records:
        if base is not None and base["final_position"] and r["final_position"]:
            a, b = base["final_position"], r["final_position"]
            r["final_gap_to_inproc_m"] = math.hypot(a[0] - b[0], a[1] - b[1])
    OUT.mkdir(parents=True, exist_ok=True)
    out = OUT / f"{args.episode}_{args.variant}_seed{args.seed}.json"
    out.write_text(
        json.dumps(
            {
                "config": dataclasses.asdict(cfg) | {"robot": None, "sim": None, "imagination_options": None},
                "cpu": cpu_model(),
                "load_avg": os.getloadavg(),
                "records": records,
            },
            indent=2,
            default=str,
        )
        + "\n"
    )
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
