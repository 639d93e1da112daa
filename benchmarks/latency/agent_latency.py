"""Per-step latency of the agent's mapping and planning at 128x128 depth.

    python benchmarks/latency/agent_latency.py                      # analytic two-room world, 300 steps
    python benchmarks/latency/agent_latency.py --sim --steps 200    # PyBullet test room (robot_nav.sim)
    python benchmarks/latency/agent_latency.py --json out.json

Runs the `frontier` and `vlfm` variants closed loop (vlfm with a synthetic V_prior grid — a stand-in for
the language reasoner so that only the agent's own cost is measured) and reports median / p90 / max of
the mapping, planning (Dijkstra + rollouts + beam + scoring) and total agent time per decision. Rendering
and physics are not included.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys

import numpy as np

from robot_nav.agent import VARIANTS, Agent, GoalSignal, PlannerLimits, StepInfo, run_episode
from robot_nav.mapping import MapState
from robot_nav.mapping.synthetic import SegmentWorld, SegmentWorldRobot, forward_camera
from robot_nav.robot.types import CameraIntrinsics, Observation, Pose2D


class GradientReasoner:
    """V_prior = a smooth gradient over the odom x axis; never grounds a goal (benchmark only)."""

    def reset(self, instruction: str) -> None:
        return None

    def prior(self, instruction: str, obs: Observation, map_state: MapState) -> np.ndarray:
        h, w = map_state.shape
        xs = map_state.origin[0] + (np.arange(w) + 0.5) * map_state.resolution
        return np.repeat((0.5 + 0.5 * np.tanh(xs / 3.0))[None, :], h, axis=0)

    def goal_confidence(self, instruction: str, obs: Observation, map_state: MapState) -> GoalSignal:
        return GoalSignal.none()


def two_rooms() -> SegmentWorld:
    return (
        SegmentWorld.from_polylines(
            [[(0, 0), (8, 0), (8, 5), (0, 5), (0, 0)], [(4, 0), (4, 2)], [(4, 3), (4, 5)]]
        )
        .with_box(2, 3.5, 0.8, 0.8, 0.7)
        .with_box(6, 1, 1.0, 0.6, 0.5)
    )


def summarize(infos: list[StepInfo]) -> dict[str, dict[str, float]]:
    out = {}
    for key in ("mapping_s", "planning_s", "scoring_s", "total_s"):
        ms = np.array([getattr(i.timings, key) for i in infos]) * 1e3
        out[key.replace("_s", "_ms")] = {
            "median": float(np.median(ms)),
            "p90": float(np.percentile(ms, 90)),
            "max": float(ms.max()),
        }
    plans = [i for i in infos if i.plan is not None]
    out["plan_steps"] = {"count": float(len(plans))}
    out["map_cells"] = {"median": float(np.median([math.prod(i.map_state.shape) for i in infos]))}
    out["candidates_scored"] = {
        "median": float(np.median([p.plan.n_scored for p in plans])) if plans else 0.0
    }
    return out


def run(variant: str, steps: int, use_sim: bool) -> dict:
    reasoner = GradientReasoner()
    infos: list[StepInfo] = []
    if use_sim:
        from robot_nav.robot.spec import load_robot_spec
        from robot_nav.scenes.test_room import build_test_room
        from robot_nav.sim.config import SimConfig
        from robot_nav.sim.sim_robot import SimRobot

        spec = load_robot_spec()
        cfg = SimConfig(render_segmentation=False, seed=0)
        robot = SimRobot(spec, build_test_room(), cfg)
        robot.connect()
        robot.reset(Pose2D(1.5, 2.5, 0.0), seed=0)
        limits = PlannerLimits.from_spec(spec, cfg.control_dt)
    else:
        intr = CameraIntrinsics.from_hfov(128, 128, 79.0)
        robot = SegmentWorldRobot(
            two_rooms(),
            intr,
            forward_camera(0.9),
            Pose2D(1.0, 1.0, 0.3),
            radius=0.22,
            odom_scale_std=0.02,
            odom_yaw_drift=0.01,
            seed=1,
        )
        limits = PlannerLimits(0.6, 3.16, 0.1, a_max=0.8, robot_radius=0.22)
    agent = Agent(VARIANTS[variant], limits, reasoner=reasoner)
    agent.reset("benchmark")
    trace = run_episode(robot, agent, steps, on_step=lambda info, _: infos.append(info))
    if use_sim:
        robot.close()
    result = summarize(infos)
    result["steps"] = {"count": float(trace.n_steps), "explored_m2": float(trace.explored_area[-1])}
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--sim", action="store_true", help="PyBullet test room instead of the analytic world")
    parser.add_argument("--json", type=str, default=None)
    args = parser.parse_args(argv)
    report = {
        "command": " ".join(["python", "benchmarks/latency/agent_latency.py", *sys.argv[1:]]),
        "machine": platform.processor() or platform.machine(),
        "world": "sim test_room" if args.sim else "analytic two rooms 8x5 m",
        "depth": "128x128",
        "variants": {v: run(v, args.steps, args.sim) for v in ("frontier", "vlfm")},
    }
    for v, r in report["variants"].items():
        print(
            f"{v:9s} steps={r['steps']['count']:.0f} explored={r['steps']['explored_m2']:.1f} m^2  "
            + "  ".join(
                f"{k}: med {r[k]['median']:.1f} p90 {r[k]['p90']:.1f} max {r[k]['max']:.1f}"
                for k in ("mapping_ms", "planning_ms", "total_ms")
            )
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
