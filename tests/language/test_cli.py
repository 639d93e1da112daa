from __future__ import annotations

from robot_nav.cli import build_parser, main
from robot_nav.language.cli import train_config_from_args


def test_parse_command(capsys):
    assert main(["language", "parse", "walk", "past", "the", "sofa", "and", "stop", "by", "the", "bed"]) == 0
    out = capsys.readouterr().out
    assert "goal: 'bed'" in out and "landmark: 'sofa'" in out


def test_train_language_flags_build_a_config():
    args = build_parser().parse_args(
        ["train", "language", "--time-limit", "5", "--threads", "1", "--max-scenes", "2"]
    )
    cfg = train_config_from_args(args)
    assert args.target == "language" and cfg.time_limit == 5.0 and cfg.threads == 1 and cfg.max_scenes == 2
    assert cfg.color_weight == 0.0  # the default: no colour term (the shipped weights)
    args = build_parser().parse_args(["train", "language", "--color-weight", "0.5"])
    assert train_config_from_args(args).color_weight == 0.5


def test_bad_colour_weight_exits_2(capsys):
    assert main(["train", "language", "--color-weight", "nan"]) == 2
    assert "color_weight" in capsys.readouterr().err


def test_bad_train_config_exits_2(capsys):
    assert main(["train", "language", "--threads", "0"]) == 2
    assert "threads" in capsys.readouterr().err
