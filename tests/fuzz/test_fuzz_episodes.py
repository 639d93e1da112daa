"""Fuzz episode files (VLN-CE schema): mutated records -> an EpisodeSet or an EpisodeError, nothing else."""

from __future__ import annotations

import gzip
import json

import pytest
from fuzz_count import tried
from hypothesis import given
from hypothesis import strategies as st
from jsonmut import mutated, path_words

from robot_nav.errors import EpisodeError
from robot_nav.tasks.episodes import episode_set_from_dict, load_episodes

EPISODE = {
    "episode_id": "ep_0",
    "scene_id": "test_room",
    "start_position": [1.5, 2.5, 0.0],
    "start_rotation": [0.0, 0.0, 0.0, 1.0],
    "goals": [{"position": [3.0, 2.5, 0.0], "radius": 0.5}],
    "instruction": {"instruction_text": "walk to the chair and stop"},
    "reference_path": [[1.5, 2.5, 0.0], [3.0, 2.5, 0.0]],
    "info": {"geodesic_distance": 1.5},
}
BASE = {"version": 1, "split": "val_seen", "episodes": [EPISODE, {**EPISODE, "episode_id": "ep_1"}]}


def test_base_is_valid():
    tried("episodes")
    assert len(episode_set_from_dict(json.loads(json.dumps(BASE))).episodes) == 2


@given(mutated(BASE))
def test_mutated_episode_file_gives_episode_error_naming_the_field(case):
    doc, ops = case
    tried("episodes")
    try:
        episode_set_from_dict(doc)
    except EpisodeError as exc:
        msg = str(exc)
        words = {w for _, path in ops for w in path_words(path)} | {"version", "<root>", "episode_id"}
        assert any(w in msg for w in words), f"{msg!r} names none of {sorted(words)} ({ops})"


@given(st.binary(max_size=300), st.integers(0, 100), st.booleans())
def test_corrupt_episode_files_are_episode_errors(tmp_path_factory, garbage, cut, gz):
    tried("episodes")
    raw = json.dumps(BASE).encode()
    raw = raw[: cut * len(raw) // 100] + garbage
    if gz:
        raw = gzip.compress(raw)
        raw = raw[: max(2, cut * len(raw) // 100)]  # truncated gzip stream
    path = tmp_path_factory.mktemp("ep") / "e.json.gz"
    path.write_bytes(raw)
    try:
        load_episodes(path)
    except EpisodeError as exc:
        assert str(path) in str(exc)


def test_huge_integer_literal_is_an_episode_error():
    tried("episodes")
    doc = json.loads(json.dumps(BASE))
    doc["episodes"][0]["goals"][0]["radius"] = 10**400
    with pytest.raises(EpisodeError, match="radius"):
        episode_set_from_dict(doc)
