"""Guard and limiter under every fault: drive full speed at a wall (guard off / on) and a random stream.

    python benchmarks/reliability/reliability_guard.py \\
        --json benchmarks/results/reliability/reliability_guard.json

For each fault at its registry default level (and nominal): 60 steps at v_max straight at the test room's
partition wall (2.5 m ahead of the start hint), once without and once with the safety guard -> collisions,
guard interventions/stops, smallest clearance the guard saw, limit violations of every profile sent
(`violation_mask`); plus a 100-step seeded random stream (over-limit, reversing, sideways, kappa != 1) with
the guard on -> limit violations. Numbers go to docs/reliability.md.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from robot_nav.robot.guard import GuardedRobot
from robot_nav.robot.limiter import LimiterLimits, violation_mask
from robot_nav.robot.spec import load_robot_spec
from robot_nav.robot.types import Action
from robot_nav.sim import SimConfig, SimRobot, build_test_room
from robot_nav.sim.cli import random_actions
from robot_nav.sim.faults import FAULTS, FaultSpec


def run(fault: FaultSpec | None, guard: bool, actions: list[Action], spec, room, seed: int = 0) -> dict:
    cfg = SimConfig(faults=(fault,) if fault else (), seed=seed)
    limits = LimiterLimits.from_spec(spec)
    sim = SimRobot(spec, room, cfg)
    robot = GuardedRobot(sim, spec) if guard else sim
    violations = samples = 0
    with robot:
        robot.reset(seed=seed)
        for a in actions:
            p = robot.apply(a)
            violations += int(violation_mask(p, limits).sum())
            samples += p.n
        out = {
            "collisions": sim.collisions,
            "violations": violations,
            "samples": samples,
            "final_x": round(sim.ground_truth_pose().x, 3),
        }
        if guard:
            out.update(
                interventions=robot.stats.interventions,
                stops=robot.stats.stops,
                min_clearance=round(robot.stats.min_clearance, 3),
            )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--steps", type=int, default=60)
    args = ap.parse_args()
    spec, room = load_robot_spec(), build_test_room()
    wall = [Action(spec.v_max * 0.1, 0.0, 0.0)] * args.steps
    stream = random_actions(100, spec, 0.1, seed=11)
    rows = []
    t0 = time.perf_counter()
    for fault in [None, *(FaultSpec(f.name, f.default) for f in FAULTS)]:
        row = {
            "fault": str(fault) if fault else "nominal",
            "wall_no_guard": run(fault, False, wall, spec, room),
            "wall_guard": run(fault, True, wall, spec, room),
            "random_guard": run(fault, True, stream, spec, room),
        }
        rows.append(row)
        w0, w1, r = row["wall_no_guard"], row["wall_guard"], row["random_guard"]
        print(
            f"{row['fault']:22s} no guard: {w0['collisions']} coll | guard: {w1['collisions']} coll, "
            f"{w1['interventions']} interv ({w1['stops']} stops), min clearance {w1['min_clearance']} m | "
            f"violations {w0['violations'] + w1['violations'] + r['violations']} "
            f"of {w0['samples'] + w1['samples'] + r['samples']} samples",
            flush=True,
        )
    print(f"total {time.perf_counter() - t0:.1f} s")
    if args.json:
        args.json.write_text(json.dumps({"steps": args.steps, "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
