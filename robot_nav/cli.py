"""`robot-nav` command line. Each room registers its own sub-commands; this module only dispatches.

    robot-nav --help
    robot-nav limits --json limits.json
    robot-nav drive --random 200 --rrd drive.rrd --json drive.json

Every sub-command builds a typed config dataclass from its flags and calls a `run_*(config)` function,
so tests can call the same function directly. Bad input exits 2 with a one-line reason.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from robot_nav.errors import RobotNavError

# Modules exposing `register(subparsers)`; each adds parsers whose `func(args) -> int` runs the command.
_COMMAND_MODULES: tuple[str, ...] = (
    "robot_nav.robot.cli",
    "robot_nav.sim.cli",
    "robot_nav.scenes.cli",
    "robot_nav.tasks.cli",
    "robot_nav.harness.cli",
    "robot_nav.drivers.cli",
    "robot_nav.language.cli",
    "robot_nav.imagination.cli",
    "robot_nav.value.cli",
)


_TRAIN_ATTR = "_robot_nav_train_targets"


def train_subparsers(sub: argparse._SubParsersAction) -> argparse._SubParsersAction:
    """The sub-parsers of the shared `robot-nav train TARGET` group; every room that trains a shipped
    model adds its TARGET here (the group is created by whichever room registers first)."""
    parser = sub.choices.get("train")
    if parser is None:
        parser = sub.add_parser("train", help="train a model shipped in weights/")
    targets = getattr(parser, _TRAIN_ATTR, None)
    if targets is None:
        targets = parser.add_subparsers(dest="target", metavar="TARGET", parser_class=type(parser))
        setattr(parser, _TRAIN_ATTR, targets)
    return targets


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one-line reason, exit 2 (argparse's convention)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="robot-nav", description="Rehearse language-guided robot navigation in simulation.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in _COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # room has no CLI (yet)
                continue
            raise
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except RobotNavError as exc:
        print(f"robot-nav {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"robot-nav {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
