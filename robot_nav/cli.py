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
import os
import sys
import warnings
from collections.abc import Sequence

from robot_nav.errors import RobotNavError
from robot_nav.outputs import check_output

# Output flags checked before any command starts: attribute -> (default kind, required suffixes or None).
# A parser overrides the kind with set_defaults(output_kinds={"out": "dir"}).
_OUTPUT_FLAGS: dict[str, tuple[str, tuple[str, ...] | None]] = {
    "json": ("file", None),
    "rrd": ("file", None),
    "png": ("file", (".png",)),
    "bag": ("file", None),
    "out": ("any", None),
}


def check_outputs(args: argparse.Namespace) -> None:
    """Every output path among `args` (str or Path values of _OUTPUT_FLAGS; flags like `--json` that are
    booleans are skipped) checked with `robot_nav.outputs.check_output`; ConfigError on the first bad one."""
    kinds = getattr(args, "output_kinds", None) or {}
    for attr, (kind, suffixes) in _OUTPUT_FLAGS.items():
        value = getattr(args, attr, None)
        if isinstance(value, bool) or value is None or (isinstance(value, str) and value == ""):
            continue
        if isinstance(value, (str, os.PathLike)):
            check_output(value, "--" + attr.replace("_", "-"), kinds.get(attr, kind), suffixes)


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


def _one_line_warning(message, category, filename, lineno, line=None) -> str:
    """`warnings` as one line each: no source file, no source line."""
    text = " ".join(str(message).split())
    return f"robot-nav: warning: {text}\n"


def main(argv: Sequence[str] | None = None) -> int:
    previous = warnings.formatwarning
    warnings.formatwarning = _one_line_warning
    try:
        return _main(argv)
    finally:
        warnings.formatwarning = previous


def _main(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        check_outputs(args)
        return int(args.func(args) or 0)
    except RobotNavError as exc:
        print(f"robot-nav {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"robot-nav {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
