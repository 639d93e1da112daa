"""`robot-nav train language` (retrain the shipped patch encoder) and `robot-nav language parse`.

    robot-nav train language --out weights/language/reasoner.safetensors --time-limit 1500 --threads 2
    robot-nav language parse "walk past the sofa, then turn left into the kitchen and stop by the fridge"
    robot-nav language parse --r2r      # goal-landmark coverage on the shared R2R val_unseen instructions

`train` is a command group other rooms also add targets to: `robot_nav.cli.train_subparsers(sub)`
returns its sub-parsers, creating the group if no room has yet.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from robot_nav.cli import train_subparsers
from robot_nav.errors import ConfigError


def register(sub: argparse._SubParsersAction) -> None:
    # defaults are TrainConfig's, filled in by _run_train: importing robot_nav.language.train (torch) here
    # would cost every robot-nav command seconds of start-up before it can check its input
    t = train_subparsers(sub).add_parser(
        "language", help="render training scenes and train the language patch encoder (contrastive)"
    )
    t.add_argument(
        "--out", type=Path, default=None, help="weights file (.safetensors; a .json goes next to it)"
    )
    t.add_argument("--views-per-scene", type=int, default=None, help="training renders per scene")
    t.add_argument(
        "--eval-views-per-scene",
        type=int,
        default=None,
        help="held-out renders per scene (0 = none)",
    )
    t.add_argument("--max-scenes", type=int, default=None, help="training scenes (0 = all)")
    t.add_argument("--eval-max-scenes", type=int, default=None, help="held-out scenes (0 = all)")
    t.add_argument("--time-limit", type=float, default=None, help="optimisation budget [s]")
    t.add_argument("--batch-size", type=int, default=None)
    t.add_argument("--lr", type=float, default=None)
    t.add_argument("--threads", type=int, default=None, help="torch threads")
    t.add_argument(
        "--color-weight",
        type=float,
        default=None,
        help="weight of the colour x category term ('the blue rug' vs 'the green rug'; 0 = off)",
    )
    t.add_argument("--max-steps", type=int, default=None, help="optimisation step budget")
    t.add_argument(
        "--render-workers",
        type=int,
        default=None,
        help="processes rendering scenes (same result)",
    )
    t.add_argument("--seed", type=int, default=None)
    t.set_defaults(func=_run_train)

    lang = sub.add_parser("language", help="language tools (instruction parsing)")
    lsub = lang.add_subparsers(dest="language_command", metavar="ACTION", parser_class=type(lang))
    p = lsub.add_parser("parse", help="split an instruction and find its landmarks and goal")
    p.add_argument("text", nargs="*", help="instruction text")
    p.add_argument("--r2r", action="store_true", help="report goal-landmark coverage on the shared R2R file")
    p.set_defaults(func=_run_parse)


def train_config_from_args(args: argparse.Namespace):  # -> robot_nav.language.train.TrainConfig
    """The TrainConfig of `robot-nav train language` flags (flags not given keep TrainConfig's defaults)."""
    from robot_nav.language.train import TrainConfig

    names = (
        "out", "views_per_scene", "eval_views_per_scene", "max_scenes", "eval_max_scenes", "time_limit",
        "max_steps", "batch_size", "lr", "threads", "color_weight", "render_workers", "seed",
    )  # fmt: skip
    return TrainConfig(**{n: getattr(args, n) for n in names if getattr(args, n, None) is not None})


def _run_train(args: argparse.Namespace) -> int:
    from robot_nav.language.train import run_train_language

    run_train_language(train_config_from_args(args))
    return 0


def _run_parse(args: argparse.Namespace) -> int:
    from robot_nav.language.text import parse_instruction, r2r_goal_coverage

    if args.r2r:
        try:
            hits, total, _ = r2r_goal_coverage()
        except FileNotFoundError as exc:
            raise ConfigError(f"R2R instructions not found: {exc}") from exc
        print(f"R2R val_unseen goal-landmark coverage: {hits}/{total} = {hits / max(total, 1):.4f}")
        return 0
    parsed = parse_instruction(" ".join(args.text))
    for i, s in enumerate(parsed.sub_instructions):
        print(f"[{i}] {s}")
    for lm in parsed.landmarks:
        print(f"landmark: {lm.phrase!r} (sub-instruction {lm.sub_index}, weight {lm.weight:.3f})")
    print(f"goal: {parsed.goal_phrase!r}{'' if parsed.has_goal else ' (no landmark found; whole clause)'}")
    return 0
