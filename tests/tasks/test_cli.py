"""`robot-nav episodes generate|stats|show` through the run_* functions and the dispatcher."""

from __future__ import annotations

import json

import pytest

from robot_nav.cli import main
from robot_nav.errors import ConfigError, EpisodeError
from robot_nav.tasks.cli import (
    GenerateCommandConfig,
    ShowCommandConfig,
    StatsCommandConfig,
    episode_set_stats,
    run_generate,
    run_show,
    run_stats,
)
from robot_nav.tasks.episodes import load_episodes
from robot_nav.tasks.generate import GenerationConfig, generate_split

STATS_KEYS = {"episodes", "scenes", "mean_instruction_words", "mean_geodesic_m", "object_goal_episodes"}


@pytest.fixture(scope="module")
def small_set(apartment):
    eps, _ = generate_split(
        "val_unseen", [apartment], GenerationConfig(episodes_per_scene=3, objectnav_per_scene=1)
    )
    return eps


def test_stats_keys_and_values(small_set):
    st = episode_set_stats(small_set, None)
    assert STATS_KEYS <= set(st)
    assert st["episodes"] == 4 and st["scenes"] == 1 and st["object_goal_episodes"] == 1
    assert 5.0 <= st["mean_geodesic_m"] <= 20.0
    assert st["vocab_type_overlap"] is None  # no reference corpus given
    with_ref = episode_set_stats(small_set, ["turn left and stop by the table", "walk into the kitchen"])
    assert 0.0 < with_ref["vocab_type_overlap"] <= 1.0
    assert with_ref["r2r_mean_instruction_words"] == pytest.approx((7 + 4) / 2)


def test_stats_and_show_from_file(tmp_path, small_set):
    from robot_nav.tasks.episodes import save_episodes

    f = save_episodes(small_set, tmp_path / "v.json.gz")
    st = run_stats(StatsCommandConfig(split="val_unseen", file=f))
    assert st["episodes"] == 4
    eid = small_set.episodes[1].episode_id
    assert run_show(ShowCommandConfig(episode_id=eid, file=f)) == small_set.episodes[1]
    with pytest.raises(EpisodeError, match="not found"):
        run_show(ShowCommandConfig(episode_id="nope", file=f))
    with pytest.raises(EpisodeError, match="no episode file"):
        run_stats(StatsCommandConfig(split="val_unseen", file=tmp_path / "missing.json.gz"))


@pytest.mark.slow  # the dispatcher imports every room's CLI (torch among them)
def test_cli_dispatch(tmp_path, small_set, capsys):
    from robot_nav.tasks.episodes import save_episodes

    f = save_episodes(small_set, tmp_path / "v.json")
    capsys.readouterr()
    assert main(["episodes", "stats", "--split", "val_unseen", "--file", str(f), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert STATS_KEYS <= set(data) and data["episodes"] == 4
    eid = small_set.episodes[1].episode_id
    assert main(["episodes", "show", eid, "--file", str(f)]) == 0
    assert json.loads(capsys.readouterr().out)["episode_id"] == eid
    assert main(["episodes", "stats", "--split", "val_unseen", "--file", str(tmp_path / "x.json.gz")]) == 2
    assert "no episode file" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["episodes", "stats", "--split", "validation"])
    assert exc.value.code == 2


def test_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="--out"):
        GenerateCommandConfig(split="test", out=tmp_path / "x.txt")
    with pytest.raises(ConfigError, match="--split"):
        StatsCommandConfig(split="nope")


def test_generate_from_registry(tmp_path):
    """One procedural scene of the registry's val_unseen split (needs no ../shared)."""
    out = tmp_path / "g.json.gz"
    res = run_generate(
        GenerateCommandConfig(
            split="val_unseen", out=out, per_scene=2, objectnav_per_scene=1, source="procedural", max_scenes=1
        )
    )
    assert res.episodes == 3 and res.scenes == 1
    eps = load_episodes(out)
    assert eps.split == "val_unseen" and len(eps.episodes) == 3
    assert eps.scene_hashes and eps.scene_hashes[0][0] == eps.episodes[0].scene_id
