"""Instruction generation from a path through a hand-made apartment, and the corpus statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_nav.errors import EpisodeError
from robot_nav.scenes.navgrid import build_navgrid
from robot_nav.tasks.instructions import (
    color_name,
    describe_path,
    generate_instruction,
    instruction_stats,
    load_r2r_instructions,
    objectnav_instruction,
    tokenize,
    vocabulary_overlap,
)

# bedroom (1.5, 1.0) -> door at x=4 -> hallway -> door at x=8, y=1.6 -> kitchen, ending by the table
START, GOAL = (1.5, 1.0), (8.9, 4.5)


@pytest.fixture(scope="module")
def path(apartment):
    p = build_navgrid(apartment, 0.18).shortest_path(START, GOAL)
    assert len(p) >= 2
    return p


def test_description_of_the_path(apartment, path):
    d = describe_path(path, apartment, start_yaw=math.pi / 2)  # facing +y (left of the path)
    assert d.initial_turn is not None and d.initial_turn.direction == "right"
    assert [(c.from_room.name, c.to_room.name) for c in d.room_changes] == [
        ("bedroom_0", "corridor_0"),
        ("corridor_0", "kitchen_0"),
    ]
    assert d.start_room.name == "bedroom_0" and d.goal_room.name == "kitchen_0"
    # Into the kitchen the path bends left (north) overall.
    assert d.turns and all(t.direction == "left" for t in d.turns)
    assert d.stop_landmark is not None and d.stop_landmark.id == "table_0"
    plant = [lp for lp in d.landmarks if lp.obj.id == "plant_0"]
    assert plant and plant[0].side == "right"  # plant at y=0.3, path along y~1.1 heading +x
    assert d.length == pytest.approx(float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()))


def test_straight_path_has_no_turns(apartment):
    d = describe_path([[5.0, 0.9], [9.5, 0.9]], apartment, start_yaw=0.0)
    assert d.initial_turn is None and d.turns == ()
    around = describe_path([[5.0, 0.9], [9.5, 0.9]], apartment, start_yaw=math.pi)
    assert around.initial_turn.kind == "around"


def test_deterministic_mentions_stop_landmark_and_varies(apartment, path):
    texts = [generate_instruction(path, apartment, math.pi / 2, seed).text for seed in range(40)]
    assert texts[3] == generate_instruction(path, apartment, math.pi / 2, 3).text
    assert len(set(texts)) >= 30  # phrasing varies across seeds
    for seed, t in enumerate(texts):
        g = generate_instruction(path, apartment, math.pi / 2, seed)
        assert g.stop_phrase is not None and g.stop_phrase in t.lower()
        assert "table" in g.stop_phrase
        words = tokenize(t)
        assert 6 <= len(words) <= 60, t
        assert t[0].isupper() and t.endswith(".")
    assert any("kitchen" in t.lower() for t in texts)
    assert any("right" in t.lower() for t in texts)  # the initial right turn
    mean = np.mean([len(tokenize(t)) for t in texts])
    assert 15 <= mean <= 35


def test_bad_path_raises(apartment):
    with pytest.raises(EpisodeError, match="path"):
        describe_path([[0.0, 0.0]], apartment)
    with pytest.raises(EpisodeError, match="zero length"):
        describe_path([[1.0, 1.0], [1.0, 1.0]], apartment)


def test_helpers():
    assert tokenize("Walk past the couch, then turn LEFT. Don't stop!") == [
        "walk", "past", "the", "couch", "then", "turn", "left", "don't", "stop",
    ]  # fmt: skip
    assert color_name((0.9, 0.1, 0.1)) == "red"
    assert color_name((0.95, 0.95, 0.95)) == "white"
    assert color_name((0.05, 0.05, 0.05)) == "black"
    assert color_name((0.2, 0.3, 0.8)) == "blue"
    assert objectnav_instruction("washing_machine") == "find the washing machine"


def test_color_names_list_every_word_color_name_says() -> None:
    from robot_nav.language.vocab import COLOR_WORDS
    from robot_nav.tasks.instructions import COLOR_NAMES

    rng = np.random.default_rng(0)
    said = {color_name(rgb) for rgb in rng.random((20000, 3))}
    assert said == set(COLOR_NAMES)  # every listed word occurs, nothing else does
    # the language room's colour labels index COLOR_WORDS: the same words and order, without "dark"
    assert COLOR_WORDS == tuple(w for w in COLOR_NAMES if w != "dark")
    assert COLOR_WORDS[:4] == ("black", "white", "gray", "red")  # the order colour-trained weights used


def test_stats_and_overlap_hand_computed():
    gen = ["Turn left and stop.", "Turn right. Stop by the zorb."]
    st = instruction_stats(gen)
    # words: [turn, left, and, stop] + [turn, right, stop, by, the, zorb] = 4 + 6 tokens, 8 types
    assert st.mean_words == pytest.approx((4 + 6) / 2)
    assert st.mean_sentences == pytest.approx(1.5)
    assert st.vocab_size == 8
    assert st.distinct_1 == pytest.approx(8 / 10)
    # bigrams: 3 + 5 = 8, all distinct
    assert st.distinct_2 == pytest.approx(1.0)
    ov = vocabulary_overlap(gen, ["turn left and stop by the door", "turn right"])
    assert ov.oov_types == ("zorb",)
    assert ov.type_overlap == pytest.approx(7 / 8)
    assert ov.token_coverage == pytest.approx(9 / 10)


def test_close_to_r2r_when_shared_is_present(apartment):
    r2r = load_r2r_instructions()
    if r2r is None:
        pytest.skip("../shared/instructions/R2R_val_unseen.json not present")
    assert len(r2r) == 2349
    assert instruction_stats(r2r).mean_words == pytest.approx(26.1, abs=0.1)
    grid = build_navgrid(apartment, 0.18)
    rng = np.random.default_rng(0)
    cells = np.argwhere(grid.free)
    texts = []
    while len(texts) < 60:
        a, b = (grid.cell_to_world(cells[rng.integers(len(cells))][::-1]) for _ in range(2))
        if grid.geodesic_distance(a, b) > 4.0:
            texts.append(
                generate_instruction(grid.shortest_path(a, b), apartment, rng.uniform(-3, 3), rng).text
            )
    ov = vocabulary_overlap(texts, r2r)
    assert ov.token_coverage > 0.97
    assert abs(instruction_stats(texts).mean_words - 26.1) < 6
