"""Latency of one vistav2 (or vista) decision, broken down: mapping, prior, rollouts, I2V, search.

    python benchmarks/vista_step_latency.py --threads 2 --steps 30 --json vista_latency.json
    python benchmarks/vista_step_latency.py --random-weights --threads 1       # no trained weights needed
    python benchmarks/vista_step_latency.py --sim --variant vista                 # PyBullet test room

K = 8 candidates (beam width), H = 4 model steps (8 planned actions, frame_stride 2 composed into 4), the
shipped student (`weights/wm_student.pt`, bf16) or, with --random-weights, a random-weight tiny student of
the same size (latency does not depend on the weights' values). The language reasoner is the shipped
one (real `prior` cost). The initial spin is off, so every decision plans. Reported per decision: median
and p95 of

    mapping   Mapper.update                         prior     Reasoner.prior + goal_confidence
    rollouts  the batched world-model rollout       i2v       cues + head + splat + LSE + fusion
    search    planning minus all score terms         total     the whole Agent.step

Rendering / physics are not included. Do not trust numbers from a loaded machine (see docs/value.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

from robot_nav.agent import VARIANTS, Agent, PlannerLimits, StepInfo, run_episode
from robot_nav.mapping.synthetic import SegmentWorld, SegmentWorldRobot, forward_camera
from robot_nav.robot.types import CameraIntrinsics, Pose2D


def random_student(path: Path, size: str = "tiny", frame_stride: int = 2) -> Path:
    """A random-weight student checkpoint of the registry size (same shapes and cost as a trained one)."""
    from robot_nav.imagination.cdit import CDiT, cdit_config
    from robot_nav.imagination.checkpoint import save_checkpoint
    from robot_nav.imagination.data import ActionStats
    from robot_nav.imagination.train import _wm_payload
    from robot_nav.imagination.vae import VAE, VAEConfig

    torch.manual_seed(0)
    cfg = cdit_config(size, frame_stride=frame_stride)
    cdit = CDiT(cfg)
    for p in cdit.parameters():
        torch.nn.init.normal_(p, std=0.02)
    payload = _wm_payload("student", cfg, cfg, VAE(VAEConfig()), ActionStats.default(), 4)
    payload.update(model=cdit.state_dict(), step=0)
    save_checkpoint(path, payload)
    return path


def two_rooms() -> SegmentWorld:
    return (
        SegmentWorld.from_polylines(
            [[(0, 0), (8, 0), (8, 5), (0, 5), (0, 0)], [(4, 0), (4, 2)], [(4, 3), (4, 5)]]
        )
        .with_box(2, 3.5, 0.8, 0.8, 0.7)
        .with_box(6, 1, 1.0, 0.6, 0.5)
    )


def stats(values: list[float]) -> dict[str, float]:
    ms = np.asarray(values, dtype=np.float64) * 1e3
    if ms.size == 0:
        return {"n": 0}
    return {"n": int(ms.size), "median_ms": float(np.median(ms)), "p95_ms": float(np.percentile(ms, 95))}


def run(args: argparse.Namespace, weights: Path) -> dict:
    from robot_nav.imagination.agent_term import ImaginationTermConfig, build_score_term
    from robot_nav.language.prior import LanguageReasoner

    term = build_score_term(
        args.variant,
        ImaginationTermConfig(variant=args.variant, weights=str(weights), samples=args.samples),
    )
    if args.sim:
        from robot_nav.robot.spec import load_robot_spec
        from robot_nav.sim.config import SimConfig
        from robot_nav.sim.sim_robot import SimRobot
        from robot_nav.sim.test_room import build_test_room

        spec = load_robot_spec()
        cfg = SimConfig(render_segmentation=False, seed=0)
        robot = SimRobot(spec, build_test_room(), cfg)
        robot.connect()
        robot.reset(Pose2D(1.5, 2.5, 0.0), seed=0)
        limits = PlannerLimits.from_spec(spec, cfg.control_dt)
    else:
        intr = CameraIntrinsics.from_hfov(128, 128, 79.0)
        robot = SegmentWorldRobot(two_rooms(), intr, forward_camera(0.3), Pose2D(1.0, 1.0, 0.3), radius=0.2)
        limits = PlannerLimits(0.5, 2.0, 0.1, a_max=1.0, robot_radius=0.2)
    config = dataclasses.replace(VARIANTS[args.variant], initial_spin=False)
    agent = Agent(config, limits, reasoner=LanguageReasoner.from_weights(), imagination=term)
    agent.reset("walk to the bedroom and stop next to the bed")
    infos: list[StepInfo] = []
    rolls: list[float] = []
    i2v: list[float] = []

    def on_step(info: StepInfo, _profile: object) -> None:
        infos.append(info)
        d = term.last_debug
        if d is not None and d.step == info.step:
            rolls.append(d.rollout_s)
            i2v.append(d.i2v_s)

    run_episode(robot, agent, args.steps + args.warmup, on_step=on_step)
    if args.sim:
        robot.close()
    keep = infos[args.warmup :]
    n_skip = len(infos) - len(keep)
    t = [i.timings for i in keep]
    other_terms = [x.scoring_s for x in t]
    return {
        "mapping": stats([x.mapping_s for x in t]),
        "prior": stats([x.reasoner_s for x in t]),
        "rollouts": stats(rolls[max(0, len(rolls) - len(keep)) :] if n_skip else rolls),
        "i2v": stats(i2v[max(0, len(i2v) - len(keep)) :] if n_skip else i2v),
        "search": stats([x.planning_s - s for x, s in zip(t, other_terms, strict=True)]),
        "scoring_all_terms": stats(other_terms),
        "total": stats([x.total_s for x in t]),
        "imagined_decisions": len(rolls),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--variant", choices=("vista", "vistav2"), default="vistav2")
    ap.add_argument("--weights", default="weights/wm_student.pt", help="world-model student checkpoint")
    ap.add_argument("--random-weights", action="store_true", help="time a random tiny student instead")
    ap.add_argument("--threads", type=int, default=2, help="torch threads")
    ap.add_argument("--samples", type=int, default=2, help="S rollouts per candidate")
    ap.add_argument("--steps", type=int, default=30, help="timed decisions")
    ap.add_argument("--warmup", type=int, default=3, help="decisions not timed")
    ap.add_argument("--sim", action="store_true", help="PyBullet test room instead of the analytic world")
    ap.add_argument("--json", default="", help="write the result here")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        weights = random_student(Path(tmp) / "wm.pt") if args.random_weights else Path(args.weights)
        result = {
            "variant": args.variant,
            "weights": "random tiny student" if args.random_weights else str(weights),
            "threads": args.threads,
            "samples": args.samples,
            "world": "sim test_room" if args.sim else "analytic two rooms 8x5 m",
            "machine": platform.processor() or platform.machine(),
            "parts": run(args, weights),
        }
    text = json.dumps(result, indent=1)
    print(text)
    if args.json:
        Path(args.json).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
