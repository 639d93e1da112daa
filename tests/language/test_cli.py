from __future__ import annotations

from robot_nav.cli import build_parser, main


def test_parse_command(capsys):
    assert main(["language", "parse", "walk", "past", "the", "sofa", "and", "stop", "by", "the", "bed"]) == 0
    out = capsys.readouterr().out
    assert "goal: 'bed'" in out and "landmark: 'sofa'" in out


def test_train_language_flags_build_a_config():
    args = build_parser().parse_args(
        ["train", "language", "--time-limit", "5", "--threads", "1", "--max-scenes", "2"]
    )
    assert args.target == "language" and args.time_limit == 5.0 and args.threads == 1 and args.max_scenes == 2
    assert args.color_weight == 0.0  # the default: no colour term (the shipped weights)
    args = build_parser().parse_args(["train", "language", "--color-weight", "0.5"])
    assert args.color_weight == 0.5


def test_bad_colour_weight_exits_2(capsys):
    assert main(["train", "language", "--color-weight", "nan"]) == 2
    assert "color_weight" in capsys.readouterr().err


def test_bad_train_config_exits_2(capsys):
    assert main(["train", "language", "--threads", "0"]) == 2
    assert "threads" in capsys.readouterr().err
