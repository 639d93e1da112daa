"""Latency of one vistav2 (or vista) decision, broken down: mapping, prior, rollouts, I2V, search.

    python benchmarks/latency/vista_step_latency.py --threads 2 --steps 30 --json vista_latency.json
    python benchmarks/latency/vista_step_latency.py --random-weights --threads 1  # no trained weights needed
    python benchmarks/latency/vista_step_latency.py --sim --variant vista                 # PyBullet test room
    python benchmarks/latency/vista_step_latency.py --compare-dtypes --steps 20  # fp32 vs bf16 frames, scores
    python benchmarks/latency/vista_step_latency.py --threads 2 --steps 15 --sample-steps 2  # fewer steps
    python benchmarks/latency/vista_step_latency.py --threads 1 --preset near --layer first --reading route

The term is the variant's shipped config (`--preset`, default the variant's: vistav2 `route`, the long-stride
world model imagining 3 m along each of the K = 8 best targets' routes every 4th decision; `near`: K = 8
final-layer candidates, H = 4 model steps of 2 planned actions each, the 2-step student); the selection /
layer / reading / scale / samples options override it (None = the preset's). bf16 where the CPU has bf16
hardware, else fp32 (`--bf16`)
or, with --random-weights, a random-weight tiny student of the same size (latency does not depend on the
weights' values). The language reasoner is the shipped one (real `prior` cost). The initial spin is off,
so every decision plans. Reported per decision: median and p95 of

    mapping   Mapper.update                         prior     Reasoner.prior + goal_confidence
    rollouts  the batched world-model rollout       i2v       cues + head + splat + LSE + fusion
    search    planning minus all score terms         total     the whole Agent.step

Rendering / physics are not included. Do not trust numbers from a loaded machine (see docs/value.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from robot_nav.agent import VARIANTS, Agent, PlannerLimits, StepInfo, run_episode
from robot_nav.agent.imagination_term import LAYERS, PRESETS, SELECTIONS
from robot_nav.mapping.synthetic import SegmentWorld, SegmentWorldRobot, forward_camera
from robot_nav.robot.types import CameraIntrinsics, Pose2D
from robot_nav.value.fusion import READINGS, TARGET_SCALES


def random_student(path: Path, size: str = "tiny", frame_stride: int = 2) -> Path:
    """A random-weight student checkpoint of the registry size (same shapes and cost as a trained one)."""
    from robot_nav.imagination.cdit import CDiT, cdit_config
    from robot_nav.imagination.checkpoint import save_checkpoint
    from robot_nav.imagination.data import ActionStats
    from robot_nav.imagination.train import wm_payload
    from robot_nav.imagination.vae import VAE, VAEConfig

    torch.manual_seed(0)
    cfg = cdit_config(size, frame_stride=frame_stride)
    cdit = CDiT(cfg)
    for p in cdit.parameters():
        torch.nn.init.normal_(p, std=0.02)
    payload = wm_payload("student", cfg, cfg, VAE(VAEConfig()), ActionStats.default(), 4)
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


def term_config(args: argparse.Namespace, weights: Path | None) -> Any:
    """The variant's shipped term config in `--preset` (default: the variant's), with the options given on
    the command line (None = the preset's) and `weights` (None = the preset's world model) applied."""
    from robot_nav.agent.imagination_term import default_term_config

    base = default_term_config(args.variant, args.preset)
    bf16 = {"auto": None, "on": True, "off": False}[args.bf16]
    term = {"bf16": bf16, "sample_steps": args.sample_steps}
    for name in ("samples", "selection", "layer"):
        if getattr(args, name) is not None:
            term[name] = getattr(args, name)
    if args.layer == "final":  # the final layer imagines no further than its own actions, every decision
        term.update(reach=0.0, imagine_every=1)
    if weights is not None:
        term["weights"] = str(weights)
    fusion = {}
    if args.reading is not None:
        fusion["reading"] = args.reading
    if args.scale is not None:
        fusion["target_scale"] = args.scale
    return dataclasses.replace(base, **term, fusion=dataclasses.replace(base.fusion, **fusion))


def run(args: argparse.Namespace, weights: Path | None) -> dict:
    from robot_nav.agent.imagination_term import build_score_term
    from robot_nav.language.prior import LanguageReasoner

    term = build_score_term(args.variant, term_config(args, weights))
    if args.sim:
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
        robot = SegmentWorldRobot(two_rooms(), intr, forward_camera(0.3), Pose2D(1.0, 1.0, 0.3), radius=0.2)
        limits = PlannerLimits(0.5, 2.0, 0.1, a_max=1.0, robot_radius=0.2)
    config = dataclasses.replace(VARIANTS[args.variant], initial_spin=False)
    agent = Agent(config, limits, reasoner=LanguageReasoner.from_weights(), imagination=term)
    agent.reset("walk to the bedroom and stop next to the bed")
    infos: list[StepInfo] = []
    rolls: list[float] = []
    i2v: list[float] = []
    targets: list[tuple[int, int, float, float]] = []  # final-layer targets, imagined targets, gap, spread

    cpu: list[float] = []  # [s] process CPU time between consecutive decisions (agent + the analytic world)
    last_cpu = [time.process_time()]

    def on_step(info: StepInfo, _profile: object) -> None:
        now = time.process_time()
        cpu.append(now - last_cpu[0])
        last_cpu[0] = now
        infos.append(info)
        d = term.last_debug
        if d is not None and d.step == info.step:
            rolls.append(d.rollout_s)
            i2v.append(d.i2v_s)
            spread = float(np.ptp(d.scores)) if len(d.scores) else 0.0
            targets.append((d.final_targets, len({c.target for c in d.candidates}), d.target_gap, spread))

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
        # CPU time per decision: on a loaded machine the wall times above are inflated, this is not (it
        # sums the threads: at --threads 1 it is what an idle core would take)
        "cpu_per_decision": stats(cpu[args.warmup :]),
        "imagined_decisions": len(rolls),
        # what the term can change (benchmarks/results/imagination/targets/README.md): distinct targets
        # among the final-layer candidates and among the imagined ones, pre-score gap best vs second target,
        # spread of the term's scores (max - min), means over imagined decisions
        "targets": {
            name: float(np.nanmean([t[i] for t in targets])) if targets else None
            for i, name in enumerate(("final_targets", "imagined_targets", "target_gap", "term_spread"))
        },
        "wm_dtype": str(term.wm.dtype).removeprefix("torch."),
    }


class _DtypeShadow:
    """Wraps the agent's imagination term: every call is repeated on a second term that differs only in
    the world model's dtype (same weights, same seed, same observations, so the same rollout noise), and
    the two terms' results of each imagined decision are compared."""

    def __init__(self, term: object, other: object) -> None:
        self.term, self.other = term, other
        self.rows: list[dict[str, float]] = []

    def __getattr__(self, name: str) -> object:
        return getattr(self.term, name)

    def reset(self, instruction: str) -> None:
        self.term.reset(instruction)  # type: ignore[attr-defined]
        self.other.reset(instruction)  # type: ignore[attr-defined]  # same seed: the same rollout noise

    def score(self, candidates: list, context: object) -> np.ndarray:
        out = self.term.score(candidates, context)  # type: ignore[attr-defined]
        self.other.score(candidates, context)  # type: ignore[attr-defined]
        a, b = self.term.last_debug, self.other.last_debug  # type: ignore[attr-defined]
        step = context.step  # type: ignore[attr-defined]
        if a is not None and b is not None and a.step == step and b.step == step:
            rgb_a, rgb_b = a.rgb.astype(np.float64) / 255, b.rgb.astype(np.float64) / 255
            dep_a, dep_b = a.depth.astype(np.float64), b.depth.astype(np.float64)
            row = {
                "rgb_mean_abs": float(np.abs(rgb_a - rgb_b).mean()),
                "rgb_p99_abs": float(np.percentile(np.abs(rgb_a - rgb_b), 99)),
                "depth_mean_abs_m": float(np.abs(dep_a - dep_b).mean()),
                "depth_mean_m": float(dep_a.mean()),
                "sigma_rel": float(np.abs(a.sigma - b.sigma).max() / max(np.abs(a.sigma).max(), 1e-9)),
                "scores_max_abs": float(np.abs(a.scores - b.scores).max()),
                "scores_spread": float(np.ptp(a.scores)),
                "same_best": float(np.argmax(a.scores) == np.argmax(b.scores)),
                "same_keep": float(np.array_equal(a.keep, b.keep)),
            }
            if a.v_img is not None and b.v_img is not None:
                row["v_img_mean_abs"] = float(np.abs(a.v_img.astype(np.float64) - b.v_img).mean())
            self.rows.append(row)
        return out

    def concentration(self, context: object) -> object:
        self.other.concentration(context)  # type: ignore[attr-defined]  # keeps its history in step
        return self.term.concentration(context)  # type: ignore[attr-defined]

    def summary(self) -> dict[str, float | int]:
        if not self.rows:
            return {"n": 0}
        keys = self.rows[0].keys()
        out: dict[str, float | int] = {"n": len(self.rows)}
        for k in keys:
            vals = np.array([r[k] for r in self.rows if k in r])
            out[f"{k}_mean"] = float(vals.mean())
            out[f"{k}_max"] = float(vals.max())
        return out


def compare_dtypes(args: argparse.Namespace, weights: Path | None) -> dict:
    """fp32 vs bf16 world model on the same episode: how close the imagined frames and the term are."""
    from robot_nav.agent.imagination_term import build_score_term
    from robot_nav.language.prior import LanguageReasoner

    def make(bf16: bool) -> object:
        return build_score_term(args.variant, dataclasses.replace(term_config(args, weights), bf16=bf16))

    shadow = _DtypeShadow(make(False), make(True))
    intr = CameraIntrinsics.from_hfov(128, 128, 79.0)
    robot = SegmentWorldRobot(two_rooms(), intr, forward_camera(0.3), Pose2D(1.0, 1.0, 0.3), radius=0.2)
    limits = PlannerLimits(0.5, 2.0, 0.1, a_max=1.0, robot_radius=0.2)
    config = dataclasses.replace(VARIANTS[args.variant], initial_spin=False)
    agent = Agent(config, limits, reasoner=LanguageReasoner.from_weights(), imagination=shadow)  # type: ignore[arg-type]
    agent.reset("walk to the bedroom and stop next to the bed")
    run_episode(robot, agent, args.steps + args.warmup)
    return {"reference": "float32", "other": "bfloat16", **shadow.summary()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--variant", choices=("vista", "vistav2"), default="vistav2")
    ap.add_argument(
        "--preset",
        choices=PRESETS,
        default=None,
        help="the shipped term config the options below apply to (default: the variant's; vistav2: route)",
    )
    ap.add_argument(
        "--weights",
        default=None,
        help="world-model checkpoint (default: the preset's, ImaginationTermConfig.weights_path)",
    )
    ap.add_argument("--random-weights", action="store_true", help="time a random tiny student instead")
    ap.add_argument("--threads", type=int, default=2, help="torch threads")
    ap.add_argument("--samples", type=int, default=None, help="S rollouts per candidate (default: preset's)")
    ap.add_argument(
        "--sample-steps", type=int, default=None, help="student denoising steps (default: the checkpoint's)"
    )
    ap.add_argument(
        "--selection",
        choices=SELECTIONS,
        default=None,
        help="which candidates are imagined (default: preset's)",
    )
    ap.add_argument(
        "--layer",
        choices=LAYERS,
        default=None,
        help="beam layer of the term (default: preset's; final: reach 0)",
    )
    ap.add_argument(
        "--reading", choices=READINGS, default=None, help="where V_img is read (default: preset's)"
    )
    ap.add_argument(
        "--scale", choices=TARGET_SCALES, default=None, help="scale of the term (default: preset's)"
    )
    ap.add_argument("--steps", type=int, default=30, help="timed decisions")
    ap.add_argument("--warmup", type=int, default=3, help="decisions not timed")
    ap.add_argument("--sim", action="store_true", help="PyBullet test room instead of the analytic world")
    ap.add_argument(
        "--bf16",
        choices=("auto", "on", "off"),
        default="auto",
        help="world-model dtype: auto = bf16 only on CPUs with bf16 hardware (AMX / AVX512-BF16), else fp32",
    )
    ap.add_argument(
        "--compare-dtypes",
        action="store_true",
        help="instead of timing: run fp32 and bf16 world models side by side and compare frames and scores",
    )
    ap.add_argument("--json", default="", help="write the result here")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    from robot_nav.imagination.rollout import bf16_is_fast

    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        weights = random_student(Path(tmp) / "wm.pt") if args.random_weights else args.weights
        cfg = term_config(args, Path(weights) if weights else None)
        result = {
            "variant": args.variant,
            "preset": args.preset or "the variant's default",
            "weights": "random tiny student" if args.random_weights else str(cfg.weights_path()),
            "threads": args.threads,
            "samples": cfg.samples,
            "sample_steps": args.sample_steps or "checkpoint",
            "selection": cfg.selection,
            "layer": cfg.layer,
            "reach_m": cfg.reach,
            "imagine_every": cfg.imagine_every,
            "reading": cfg.fusion.reading,
            "scale": cfg.fusion.target_scale,
            "world": "sim test_room" if args.sim else "analytic two rooms 8x5 m",
            "machine": platform.processor() or platform.machine(),
            "cpu_bf16_hardware": bf16_is_fast(),
        }
        if args.compare_dtypes:
            result["dtype_numerics"] = compare_dtypes(args, weights)
        else:
            result["parts"] = run(args, weights)
        # other jobs on the machine slow every part down (2 threads on a loaded 2-core machine: 10x+)
        result["load_average_1_5_15"] = {"before": load_before, "after": os.getloadavg()}
    text = json.dumps(result, indent=1)
    print(text)
    if args.json:
        Path(args.json).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
