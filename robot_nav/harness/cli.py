"""`robot-nav run` (one closed-loop episode) and `robot-nav eval` (many, resumable, with CIs).

    robot-nav run --rrd run.rrd --json run.json
    robot-nav run --episode val_unseen_proc_00200_r2r_000 --variant frontier --max-steps 300 --json run.json
    robot-nav run --scene test_room --instruction "walk to the bed" --max-steps 200
    robot-nav eval --split val_unseen --variants frontier,vlfm --episodes 20 --workers 2 --out runs/val20

`run` builds a `RunConfig` and calls `robot_nav.harness.run.run_episode_cli`; `eval` builds an
`EvalConfig` and calls `robot_nav.harness.evaluate.run_eval`. Bad input exits 2 with a one-line reason.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from robot_nav.sim.config import SimConfig
from robot_nav.tasks.splits import DEFAULT_SPLIT


def _sim_config(args: argparse.Namespace) -> SimConfig:
    from robot_nav.sim.faults import parse_faults

    faults = parse_faults(getattr(args, "fault", None) or [])
    return (
        SimConfig.noiseless(render_segmentation=False, faults=faults)
        if args.noiseless
        else SimConfig(render_segmentation=False, faults=faults)
    )


def _add_fault_arg(p: argparse.ArgumentParser) -> None:
    from robot_nav.sim.faults import FAULT_NAMES

    p.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="NAME[=LEVEL]",
        help="inject a fault (repeatable; level scales: docs/reliability.md): " + ", ".join(FAULT_NAMES),
    )


# = robot_nav.language.prior.GOAL_SIGNALS (not imported here: it would load cv2 for every --help;
# tests/harness/test_cli_run.py checks they agree)
GOAL_SIGNAL_CHOICES: tuple[str, ...] = ("margin", "ratio", "typed")


# = robot_nav.harness.config.LOCALIZATIONS (tests/harness/test_cli_run.py checks they agree)
LOCALIZATION_CHOICES: tuple[str, ...] = ("scan_match", "odometry")

# = harness.config.IMAGINATION_SELECTIONS = agent.imagination_term.SELECTIONS (tests check they agree)
IMAGINATION_SELECTION_CHOICES: tuple[str, ...] = ("top", "per_target")
# = harness.config.IMAGINATION_{FRAMES,LAYERS,READINGS,SCALES} (tests check they agree)
IMAGINATION_FRAMES_CHOICES: tuple[str, ...] = ("model", "oracle")
IMAGINATION_LAYER_CHOICES: tuple[str, ...] = ("final", "first")
IMAGINATION_PRESET_CHOICES: tuple[str, ...] = ("near", "route")
IMAGINATION_READING_CHOICES: tuple[str, ...] = ("poses", "route")
IMAGINATION_SCALE_CHOICES: tuple[str, ...] = ("none", "gap")
IMAGINATION_ATTENTION_CHOICES: tuple[str, ...] = ("sdpa", "bmm")  # = harness.config.IMAGINATION_ATTENTIONS


def _add_localization_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--localization",
        choices=LOCALIZATION_CHOICES,
        default="scan_match",
        help="pose the agent maps with: scan_match (default) = wheel odometry corrected by matching depth "
        "against the map; odometry = raw wheel odometry, uncorrected",
    )


def _add_goal_signal_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--goal-signal",
        choices=GOAL_SIGNAL_CHOICES,
        default=None,
        help="the reasoner's goal channel (default: PriorConfig's, margin): margin = goal vs best rival "
        "phrase, typed = rooms vs room types only (docs/language.md)",
    )


def _add_imagination_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("imagination term overrides (vista / vistav2; other variants ignore them)")
    g.add_argument(
        "--imagination-preset",
        choices=IMAGINATION_PRESET_CHOICES,
        default=None,
        help="the shipped term config the other overrides apply to: 'route' (vistav2's default: the first "
        "beam layer, 3 m along each target's route with weights/wm_long.pt, every 4th decision) or 'near' "
        "(vista's default: the final beam layer's top 8 candidates with the short-stride 2-step student)",
    )
    g.add_argument(
        "--gate-theta",
        type=float,
        default=None,
        metavar="THETA",
        help="vistav2's sigma_A gate percentile in [0, 1] (default: the preset's, route 1 = never gate, "
        "near 0.6)",
    )
    g.add_argument(
        "--imagination-selection",
        choices=IMAGINATION_SELECTION_CHOICES,
        default=None,
        help="which final-layer candidates are imagined: top = the K best by S_base + prior (default), "
        "per_target = the best of every target first (docs/value.md)",
    )
    g.add_argument(
        "--imagination-l1",
        type=float,
        default=None,
        metavar="L1",
        help="weight of the imagination term in the fused score (default: the preset's, route 20, near 1)",
    )
    g.add_argument(
        "--sample-steps",
        type=int,
        default=None,
        metavar="N",
        help="denoising steps of the world model's student sampler (default: the checkpoint's; "
        "fewer = faster rollouts, docs/value.md)",
    )
    g.add_argument(
        "--imagination-frames",
        choices=IMAGINATION_FRAMES_CHOICES,
        default="model",
        help="where the imagined frames come from: model = the world model (default); oracle = the true "
        "frames the robot would see at each imagined camera pose, rendered by the simulator (privileged "
        "upper bound; simulator only; docs/imagination_decisions.md)",
    )
    g.add_argument(
        "--imagination-reading",
        choices=IMAGINATION_READING_CHOICES,
        default=None,
        help="where V_img is read: poses = at the candidate's poses x_tau + along its path (preset near); "
        "route = the observed cells along its route toward its target (preset route)",
    )
    g.add_argument(
        "--imagination-layer",
        choices=IMAGINATION_LAYER_CHOICES,
        default=None,
        help="beam layer the term acts on: final (preset near) = the final layer's top K; first (preset "
        "route) = one imagined candidate per target on the first layer, so it can change which target is "
        "pursued",
    )
    g.add_argument(
        "--imagination-scale",
        choices=IMAGINATION_SCALE_CHOICES,
        default=None,
        help="scale of the term: none = l1 * centred value (default); gap = spread scaled to l1 times the "
        "pre-score gap between the best and the second-best target",
    )
    g.add_argument(
        "--imagination-route-gamma",
        type=float,
        default=None,
        metavar="G",
        help="route reading: weight G ** s of a cell s metres along the route (default: preset route 0.8, "
        "else 1 = no discount)",
    )
    g.add_argument(
        "--imagination-reach",
        type=float,
        default=None,
        metavar="M",
        help="with --imagination-layer first: imagine M metres along each target's route (the model's "
        "steps spread over it; default: preset route 3, near 0 = as far as the final beam layer reaches, "
        "~0.7 m)",
    )
    g.add_argument(
        "--imagination-decode-every",
        type=int,
        default=None,
        metavar="N",
        help="decode (and read) every N-th imagined model step (default: the shipped 2; 1 = every step)",
    )
    g.add_argument(
        "--imagination-attention",
        choices=IMAGINATION_ATTENTION_CHOICES,
        default=None,
        help="the world model's attention kernel: bmm (the term's default; one matmul per row) or sdpa "
        "(the kernel it was trained with); results differ by ~2 %% of the sampling noise "
        "(benchmarks/results/world_model_cost/README.md)",
    )
    g.add_argument(
        "--imagination-every",
        type=int,
        default=None,
        metavar="N",
        help="with --imagination-layer first: run the world model every N-th decision and reuse each "
        "target's imagined value in between (default: preset route 4, near 1 = every decision)",
    )
    g.add_argument(
        "--world-model",
        default=None,
        metavar="PATH",
        help="world-model weights for the imagination term (default: $ROBOT_NAV_WM_WEIGHTS, else the "
        "long-stride weights/wm_long.pt, ~0.4 m per model step, when the term imagines along the route "
        "(--imagination-reach M > 0), the short-stride 2-step student otherwise)",
    )
    g.add_argument(
        "--i2v-head",
        default=None,
        metavar="PATH",
        help="I2V value-head weights for the imagination term (default: $ROBOT_NAV_I2V_WEIGHTS or "
        "weights/i2v_head.safetensors; `robot-nav train i2v --wm-weights W` fits one on W's frames)",
    )


def _imagination_options(args: argparse.Namespace) -> Any:
    from robot_nav.harness.config import ImaginationOptions

    return ImaginationOptions(
        preset=args.imagination_preset,
        gate_theta=args.gate_theta,
        selection=args.imagination_selection,
        l1=args.imagination_l1,
        sample_steps=args.sample_steps,
        frames=args.imagination_frames,
        reading=args.imagination_reading,
        layer=args.imagination_layer,
        target_scale=args.imagination_scale,
        route_gamma=args.imagination_route_gamma,
        reach=args.imagination_reach,
        decode_every=args.imagination_decode_every,
        attention=args.imagination_attention,
        weights=args.world_model,
        imagine_every=args.imagination_every,
        head_weights=args.i2v_head,
    )


def _add_set_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.FIELD=VALUE",
        help="override one field of the variant's agent config (repeatable), e.g. "
        "planner.clearance_margin=0.04, escape=on, stop.value_mass_threshold=None; VALUE is parsed to the "
        "field's type; recorded with the results (docs/run_eval.md)",
    )


DRIVER_CHOICES: tuple[str, ...] = ("sim", "ros2", "ros2-robot")


def _add_driver_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("driver (docs/ros2.md)")
    g.add_argument(
        "--driver",
        choices=DRIVER_CHOICES,
        default="sim",
        help="sim = the in-process simulator (default); ros2 = a ROS 2 robot over DDS served by "
        "`robot-nav serve-sim` (reset and metrics through its /sim topics); ros2-robot = a real ROS 2 "
        "robot (no reset, no metrics)",
    )
    g.add_argument("--ros2-domain", type=int, default=0, help="ROS 2 domain id of the robot (default 0)")
    g.add_argument(
        "--ros2-connect-timeout", type=float, default=20.0, help="[s] wait for every topic at connect"
    )
    g.add_argument(
        "--bag",
        type=Path,
        default=None,
        metavar="DIR",
        help="write the run as a ROS 2 bag (MCAP; a new directory): /cmd_vel, /odom, RGB-D, camera info, TF",
    )
    g.add_argument(
        "--ros2-lockstep",
        action="store_true",
        help="lock step with `serve-sim --lockstep`: the served sim waits for the agent (as in process)",
    )
    g.add_argument(
        "--loopback",
        action="store_true",
        help="loopback-only Cyclone DDS (multicast off, peer 127.0.0.1) unless CYCLONEDDS_URI is set",
    )


def _driver(args: argparse.Namespace) -> Any:
    """The robot factory of --driver and --bag (None: the in-process simulator)."""
    inner = _ros2_driver(args)
    if getattr(args, "bag", None) is not None:
        from robot_nav.drivers.bag import bag_driver

        return bag_driver(args.bag, inner)
    return inner


def _ros2_driver(args: argparse.Namespace) -> Any:
    if getattr(args, "driver", "sim") == "sim":
        return None
    if args.loopback:
        import os

        from robot_nav.drivers.dds import loopback_uri

        os.environ.setdefault("CYCLONEDDS_URI", loopback_uri())
    from robot_nav.drivers.ros2_robot import Ros2Config
    from robot_nav.drivers.truth import ros2_driver

    cfg = Ros2Config(
        domain_id=args.ros2_domain, connect_timeout=args.ros2_connect_timeout, lockstep=args.ros2_lockstep
    )
    return ros2_driver(cfg, ground_truth=args.driver == "ros2")


def _run_config(args: argparse.Namespace) -> Any:
    from robot_nav.harness.config import RunConfig
    from robot_nav.robot.cli import robot_config_from_args

    return RunConfig(
        robot_urdf=args.robot,
        robot=robot_config_from_args(args),
        scene=args.scene,
        episode_id=args.episode,
        instruction=args.instruction,
        split=args.split,
        variant=args.variant,
        seed=args.seed,
        max_steps=args.max_steps,
        sim=_sim_config(args),
        rrd_path=args.rrd,
        json_path=args.json,
        record_every=args.record_every,
        grounding=not args.no_grounding,
        realtime=args.realtime,
        guard=args.guard,
        goal_signal=args.goal_signal,
        localization=args.localization,
        imagination_options=_imagination_options(args),
        overrides=tuple(args.overrides),
        torch_threads=args.threads,
    )


def _run(args: argparse.Namespace) -> int:
    from robot_nav.harness.run import run_episode_cli

    cfg = _run_config(args)
    r = run_episode_cli(cfg, driver=_driver(args), progress=not args.no_progress)
    head = f"run: {r.variant} on {r.episode_id or r.scene} ({r.steps} steps, stop: {r.stop_reason}"
    head += f", {r.collisions} collisions, median step {1000 * r.latency.median_s:.0f} ms)"
    if r.metrics is not None:
        m = r.metrics
        head += f"; success {m.success:.0f}, SPL {m.spl:.2f}, NE {m.ne:.2f} m, TL {m.tl:.2f} m"
    print(head)
    if r.realtime is not None:
        s = r.realtime
        print(
            f"  real-time: {s.ticks} ticks of {1000 * s.control_period_s:.0f} ms, "
            f"{s.deadline_misses} deadline "
            f"misses ({s.hold_ticks} hold, {s.decel_ticks} decelerate), {s.tick_overruns} tick overruns, "
            f"planning latency median {1000 * s.planning_latency.median_s:.0f} ms"
        )
    if r.guard is not None:
        print(f"  guard: {r.guard.interventions} interventions, {r.guard.stops} stops")
    if cfg.sim.faults:
        faults = ", ".join(str(f) for f in cfg.sim.faults)
        print(f"  faults: {faults}; {r.limit_violations} limit violations in {r.commands} commands")
    if cfg.overrides:
        print(f"  overrides: {', '.join(cfg.overrides)}")
    for note in r.notes:
        print(f"  note: {note}")
    for path in (cfg.json_path, cfg.rrd_path, getattr(args, "bag", None)):
        if path is not None:
            print(f"  wrote {path}")
    return 0


def _variants(text: str) -> tuple[str, ...]:
    parts = tuple(p.strip() for p in text.split(",") if p.strip())
    if not parts:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list of variants, got {text!r}")
    return parts


def _eval_config(args: argparse.Namespace, sim: SimConfig) -> Any:
    from robot_nav.harness.evaluate import EvalConfig
    from robot_nav.robot.cli import robot_config_from_args

    return EvalConfig(
        split=args.split,
        variants=args.variants,
        episodes=args.episodes,
        out_dir=args.out,
        workers=args.workers,
        batch=args.batch,
        seed=args.seed,
        max_steps=args.max_steps,
        task=args.task,
        robot_urdf=args.robot,
        robot=robot_config_from_args(args),
        sim=sim,
        grounding=not args.no_grounding,
        retry_failed=args.retry_failed,
        progress=not args.no_progress,
        summary_only=args.summary_only,
        backend=args.backend,
        ray_address=args.ray_address,
        guard=args.guard,
        goal_signal=args.goal_signal,
        selection=args.selection,
        localization=args.localization,
        imagination_options=_imagination_options(args),
        overrides=tuple(args.overrides),
    )


def _eval(args: argparse.Namespace) -> int:
    from robot_nav.harness.evaluate import run_eval

    res = run_eval(_eval_config(args, _sim_config(args)))
    print(
        f"eval: {res.n_pairs} (episode, variant) pairs: {res.n_run} run now, {res.n_skipped} resumed, "
        f"{res.n_failed} failed; {res.wall_time_s:.0f} s; wrote {res.out_dir}/summary.json and results.md"
    )
    for task, block in res.summary["tasks"].items():
        for v, e in block["variants"].items():
            sr = e["metrics"].get("success", {}).get("mean")
            spl = e["metrics"].get("spl", {}).get("mean")
            osr = e["metrics"].get("osr", {}).get("mean")
            sr_s = f"{sr:.3f}" if sr is not None else "-"
            spl_s = f"{spl:.3f}" if spl is not None else "-"
            osr_s = f"{osr:.3f}" if osr is not None else "-"
            print(
                f"  {task:9s} {v:10s} n={e['n_ok']:4d} SR {sr_s} SPL {spl_s} oracle-stop SR {osr_s} "
                f"failed {e['n_failed']}"
            )
    return 0


def _robustness(args: argparse.Namespace) -> int:
    from robot_nav.harness.robustness import RobustnessConfig, run_robustness
    from robot_nav.sim.faults import FAULT_NAMES

    cfg = RobustnessConfig(
        eval=_eval_config(args, _sim_config(args)),
        faults=args.faults or FAULT_NAMES,
        levels=tuple(p.strip() for p in args.levels.split(",") if p.strip()),
    )
    res = run_robustness(cfg)
    print(
        f"robustness: {res.n_conditions} conditions, {res.n_run} episodes run now, {res.n_failed} failed; "
        f"{res.wall_time_s:.0f} s; wrote {res.out_dir}/robustness.json and robustness.md"
    )
    for name, row in res.summary["conditions"].items():
        for v, e in row["variants"].items():
            sr = e["metrics"].get("success", {}).get("mean")
            d = (e.get("paired_vs_nominal") or {}).get("diff", {}).get("success", {}).get("mean_diff")
            sr_s = f"{sr:.2f}" if sr is not None else "-"
            d_s = f"{d:+.2f}" if d is not None else ""
            print(f"  {name:24s} {v:10s} n={e['n_ok']:3d} SR {sr_s} {d_s} violations {e['limit_violations']}")
    return 0


_NO_GROUNDING = "do not give the language reasoner to variants that do not score with it (frontier)"


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {v}")
    return v


def _add_eval_args(e: argparse.ArgumentParser) -> None:
    from robot_nav.robot.cli import add_robot_args

    add_robot_args(e)
    e.add_argument("--split", default=DEFAULT_SPLIT, help=f"episode split (default: {DEFAULT_SPLIT})")
    e.add_argument("--variants", type=_variants, required=True, help="comma-separated, first = baseline")
    e.add_argument("--episodes", type=_positive_int, required=True, metavar="N", help="number of episodes")
    e.add_argument(
        "--task", choices=("r2r", "objectnav"), default=None, help="only this task (default: both)"
    )
    e.add_argument("--workers", type=int, default=1, help="worker processes (default 1; 0 = in process)")
    e.add_argument(
        "--batch",
        type=_positive_int,
        default=1,
        metavar="N",
        help="episodes stepped in lockstep per process, world-model rollouts batched across them "
        "(default 1; results do not depend on it; docs/throughput.md)",
    )
    e.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="local process pool (default) or Ray tasks (optional extra robot_nav[ray]; --workers = max "
        "tasks in flight, 0 = all)",
    )
    e.add_argument(
        "--ray-address", default=None, help="Ray cluster to join (e.g. auto); default: a local Ray instance"
    )
    e.add_argument("--seed", type=int, default=0, help="base seed of the per-episode seeds")
    e.add_argument("--max-steps", type=_positive_int, default=500, help="decision step limit (default 500)")
    e.add_argument("--noiseless", action="store_true", help="turn the odometry noise model off")
    e.add_argument("--no-grounding", action="store_true", help=_NO_GROUNDING)
    e.add_argument("--retry-failed", action="store_true", help="rerun pairs recorded with an error")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    e.add_argument(
        "--summary-only", action="store_true", help="run nothing; summarise the pairs already in --out"
    )
    e.add_argument("--out", type=Path, required=True, help="results directory (resumed if it exists)")
    e.add_argument("--guard", action="store_true", help="depth-based safety guard below the planner")
    _add_goal_signal_arg(e)
    _add_localization_arg(e)
    _add_imagination_args(e)
    _add_set_arg(e)
    e.add_argument(
        "--selection",
        choices=("sources", "scenes"),
        default="sources",
        help="episode selection: sources (default) = one per scene, scene sources (procedural, floorplan) "
        "mixed in proportion; scenes = one per scene in the split file's order",
    )


def register(subparsers: Any) -> None:
    from robot_nav.robot.cli import add_robot_args

    p = subparsers.add_parser(
        "run",
        help="run one closed-loop episode in the simulator",
        description="Run one episode of --split (default: a shipped one) or a free --instruction closed loop "
        "with --variant (default: the best one whose weights load), print a one-line result on stdout "
        "and a decision progress bar on stderr, and write the result JSON (--json) and a Rerun recording "
        "(--rrd) if asked.",
    )
    add_robot_args(p)
    p.add_argument("--scene", default=None, help="scene name or spec path (default: the episode's scene)")
    src = p.add_mutually_exclusive_group()
    src.add_argument(
        "--episode", default=None, metavar="ID", help="episode id of --split (default: a shipped one)"
    )
    src.add_argument("--instruction", default=None, metavar="TEXT", help="free-text instruction (no metrics)")
    p.add_argument("--split", default=DEFAULT_SPLIT, help=f"episode split (default: {DEFAULT_SPLIT})")
    p.add_argument("--variant", default=None, help="agent variant (default: best available here)")
    p.add_argument("--seed", type=int, default=0, help="seed of the odometry noise")
    p.add_argument("--max-steps", type=_positive_int, default=500, help="decision step limit (default 500)")
    p.add_argument("--noiseless", action="store_true", help="turn the odometry noise model off")
    p.add_argument("--rrd", type=Path, default=None, help="write a Rerun recording here")
    p.add_argument("--record-every", type=_positive_int, default=1, help="log maps every n-th decision")
    p.add_argument("--json", type=Path, default=None, help="write the result JSON here")
    p.add_argument("--no-grounding", action="store_true", help=_NO_GROUNDING)
    p.add_argument(
        "--realtime",
        action="store_true",
        help="wall-clock rehearsal: planner in its own thread, control ticks every period, deadline misses "
        "hold then decelerate (robot_nav.agent.realtime)",
    )
    p.add_argument("--guard", action="store_true", help="depth-based safety guard below the planner")
    p.add_argument("--no-progress", action="store_true", help="no decision progress bar on stderr")
    p.add_argument(
        "--threads",
        type=int,
        default=1,
        metavar="N",
        help="torch threads (default 1: as robot-nav eval's workers; the path then does not depend on the "
        "machine's core count; 0: torch's default, faster world-model rollouts whose bf16 sums run in "
        "another order, possibly another path)",
    )
    _add_driver_args(p)
    _add_goal_signal_arg(p)
    _add_localization_arg(p)
    _add_imagination_args(p)
    _add_set_arg(p)
    _add_fault_arg(p)
    p.set_defaults(func=_run)

    e = subparsers.add_parser(
        "eval",
        help="evaluate variants on a split (resumable JSONL, summary with CIs, Markdown table)",
        description="Run every (episode, variant) pair of --episodes episodes of --split in --workers "
        "processes, append each result to --out/results.jsonl (a rerun resumes), and write summary.json and "
        "results.md: per task and variant SR, SPL, NE, nDTW, ... with bootstrap CIs, and every variant "
        "paired against the first. A progress bar runs on stderr.",
    )
    _add_eval_args(e)
    _add_fault_arg(e)
    e.set_defaults(func=_eval)
    e.set_defaults(output_kinds={"out": "dir"})

    r = subparsers.add_parser(
        "robustness",
        help="every fault at two levels vs the nominal run (one eval directory per condition)",
        description="Run the eval of --variants once nominal and once per fault and level (--faults, "
        "--levels), each condition in its own eval directory under --out, and write robustness.json and "
        "robustness.md: every metric against the nominal run, paired per episode, with the limit "
        "violations of each condition.",
    )
    _add_eval_args(r)
    r.add_argument(
        "--faults",
        type=_variants,
        default=None,
        metavar="A,B",
        help="faults to sweep (default: all of robot_nav.sim.faults.FAULTS)",
    )
    r.add_argument("--levels", default="mild,severe", help="table levels to run (default: mild,severe)")
    r.set_defaults(func=_robustness)
    r.set_defaults(output_kinds={"out": "dir"})


__all__ = ["DEFAULT_SPLIT", "register"]
