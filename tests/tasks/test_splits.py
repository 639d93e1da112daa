"""Committed episode splits: loadable, disjoint scene sets, reachable goals, not stale w.r.t. the scenes."""

from __future__ import annotations

import pytest

from robot_nav.errors import ConfigError, EpisodeError
from robot_nav.scenes.registry import list_scenes, load_named_spec
from robot_nav.scenes.spec import SPLITS
from robot_nav.tasks.episodes import EpisodeSet
from robot_nav.tasks.generate import GenerationConfig, check_episode, generate_split
from robot_nav.tasks.splits import episode_file, filter_available, load_split, stale_scenes


def _committed(split: str) -> EpisodeSet:
    if not episode_file(split).is_file():
        pytest.skip(f"{episode_file(split)} not generated")
    return load_split(split, available_only=False)


def test_filter_available_and_errors(tmp_path, apartment):
    cfg = GenerationConfig(episodes_per_scene=2, objectnav_per_scene=0)
    eps, _ = generate_split("test", [apartment], cfg)
    assert filter_available(eps, {apartment.name}) == eps
    assert filter_available(eps, set()).episodes == ()
    with pytest.raises(ConfigError, match="split"):
        episode_file("validation")
    with pytest.raises(EpisodeError, match="no episode file"):
        load_split("test", path=tmp_path / "none.json.gz")
    from robot_nav.tasks.episodes import save_episodes

    f = save_episodes(eps, tmp_path / "t.json.gz")
    with pytest.raises(EpisodeError, match="holds split 'test'"):
        load_split("val_unseen", path=f)


@pytest.mark.parametrize("split", SPLITS)
def test_committed_split_is_consistent(split):
    eps = _committed(split)
    assert eps.split == split and eps.episodes
    registry = {s.name: s for s in list_scenes(split)}  # val_seen lists the train scenes
    assert set(eps.scene_ids) <= set(registry), "episodes in scenes outside the split"
    assert set(eps.scene_ids) <= {name for name, _ in eps.scene_hashes}
    if split in ("val_unseen", "test"):
        assert len(eps.episodes) >= 300  # hundreds: CIs of a few points
        procedural = [e for e in eps.episodes if registry[e.scene_id].source == "procedural"]
        assert len(procedural) >= 200  # hundreds even without ../shared
    # a sample of procedural scenes: the scene is unchanged since generation and every goal is reachable
    sample = sorted({e.scene_id for e in eps.episodes if registry[e.scene_id].source == "procedural"})[:2]
    assert stale_scenes(eps, sample) == [], "scene specs changed: regenerate the episodes (docs/tasks.md)"
    for name in sample:
        spec = load_named_spec(name)
        for e in (e for e in eps.episodes if e.scene_id == name):
            assert check_episode(e, spec) == pytest.approx(e.info.geodesic_distance, abs=0.1)


def test_unseen_scenes_never_in_training_episodes():
    train = _committed("train")
    seen = _committed("val_seen")
    train_scenes = set(train.scene_ids) | set(seen.scene_ids)
    for split in ("val_unseen", "test"):
        assert train_scenes.isdisjoint(_committed(split).scene_ids)
    assert set(_committed("val_unseen").scene_ids).isdisjoint(_committed("test").scene_ids)
    # val_seen: the train scenes, new episodes
    assert set(seen.scene_ids) <= {s.name for s in list_scenes("train")}
    # new paths (as R2R val_seen: a start or goal may coincide with a training path's, the pair does not)
    train_paths = {(e.scene_id, e.start_position, e.goals[0].position) for e in train.episodes}
    assert all((e.scene_id, e.start_position, e.goals[0].position) not in train_paths for e in seen.episodes)


def test_load_split_without_shared_keeps_procedural(monkeypatch, tmp_path):
    eps = _committed("val_unseen")
    monkeypatch.setenv("ROBOT_NAV_SHARED", str(tmp_path / "no_shared"))
    avail = load_split("val_unseen")
    procedural = {s.name for s in list_scenes("val_unseen") if s.source == "procedural"}
    assert set(avail.scene_ids) <= procedural
    assert len(avail.episodes) == sum(e.scene_id in procedural for e in eps.episodes)
