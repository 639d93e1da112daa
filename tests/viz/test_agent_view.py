"""The per-decision text of why the chosen target won (`agent/imagination/targets`)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from robot_nav.viz.agent_view import targets_text


def _cand(x: float, y: float, goal: bool = False) -> SimpleNamespace:
    return SimpleNamespace(target=(x, y), is_goal=goal)


def test_targets_text_ranks_by_pre_plus_term_and_names_the_margin() -> None:
    cands = [_cand(1.0, 0.0), _cand(0.0, 2.0, goal=True), _cand(-1.0, -1.0)]
    pre, term = np.array([1.0, 0.8, 0.1]), np.array([-0.5, 0.2, 0.0])
    text = targets_text("step 7: head", "reused V_img (from, m)", cands, pre, term, ["a", "b", "none"], 1)
    lines = text.splitlines()
    assert lines[0] == "step 7: head" and "reused V_img (from, m)" in lines[1]
    rows = lines[2:5]
    # pre + term: target 1 (1.00) > target 0 (0.50) > target 2 (0.10)
    assert rows[0].startswith("0 | (0.00, 2.00) goal | 0.80 | b | +0.20 | 1.00 <- chosen")
    assert rows[1].startswith("1 | (1.00, 0.00) | 1.00 | a | -0.50 | 0.50")
    assert rows[2].startswith("2 | (-1.00, -1.00) | 0.10 | none")
    # the runner-up is the best other target: -0.20 pre-score, +0.70 imagination
    assert lines[5] == "chosen over the runner-up by -0.20 pre-score and +0.70 imagination"


def test_targets_text_without_a_chosen_target_or_a_runner_up() -> None:
    text = targets_text("h", "v", [_cand(0.0, 0.0)], [0.3], [0.0], ["x"], None)
    assert "chosen" not in text and len(text.splitlines()) == 3
    text = targets_text("h", "v", [_cand(0.0, 0.0)], [0.3], [0.0], ["x"], 0)
    assert text.splitlines()[-1].endswith("<- chosen")
