"""Fuzz instructions: empty, 10,000 words, non-English, control characters -> a defined ParsedInstruction
(parser) and a finite unit vector (text encoder, slow: the model load takes ~20 s here)."""

from __future__ import annotations

import numpy as np
import pytest
from fuzz_count import tried
from hypothesis import given
from hypothesis import strategies as st

from robot_nav.errors import ConfigError
from robot_nav.language.text import ParsedInstruction, parse_instruction, sanitize_text

FIXED = [
    "",
    " ",
    "\x00\x01\x02\x1b[31m\x7f",
    "\u202egoal the to walk\u202c",
    "walk " * 10_000,
    " ".join(["turn left at the sofa then go past the table"] * 1_000),  # 10,000 words
    "走到厨房，然后在冰箱旁边停下。",
    "Geh in die Küche und halte neben dem Kühlschrank an.",
    "اذهب إلى المطبخ وتوقف بجانب الثلاجة",
    "🚶‍♀️➡️🛋️ stop 🛑",
    "go to the\nkitchen\r\nand stop\tthere",
    "a" * 50_000,
    "\ud800 lone surrogate",
]


def _check(parsed: ParsedInstruction) -> None:
    assert isinstance(parsed, ParsedInstruction)
    assert isinstance(parsed.goal_phrase, str)
    assert all(ch.isprintable() for ch in parsed.text), "control characters survived sanitising"
    if parsed.landmarks:
        assert abs(sum(lm.weight for lm in parsed.landmarks) - 1.0) < 1e-9
        assert parsed.goal is parsed.landmarks[-1]
    else:
        assert parsed.goal is None


@pytest.mark.parametrize("text", FIXED, ids=range(len(FIXED)))
def test_fixed_hostile_instructions(text):
    tried("instruction")
    _check(parse_instruction(text))


def test_long_instruction_keeps_the_goal():
    tried("instruction")
    parsed = parse_instruction("walk forward " * 5_000 + "and stop next to the red armchair")
    assert parsed.goal is not None and "armchair" in parsed.goal.phrase


@given(st.text(max_size=400))
def test_any_text_parses(text):
    tried("instruction")
    _check(parse_instruction(text))


@given(
    st.lists(
        st.sampled_from(["go", "to", "the", "kitchen", ",", ".", "then", "and", "\x07", "台所", "left"]),
        max_size=300,
    )
)
def test_any_word_soup_parses(words):
    tried("instruction")
    _check(parse_instruction(" ".join(words)))


@pytest.mark.parametrize("bad", [None, 3, b"bytes", ["a list"]])
def test_non_strings_are_config_errors(bad):
    tried("instruction")
    with pytest.raises(ConfigError, match="must be a str"):
        sanitize_text(bad)


@pytest.mark.slow
def test_text_encoder_defined_outcome_on_hostile_text():
    from robot_nav.language.text import TextEncoderUnavailable, shared_text_encoder

    tried("instruction", len(FIXED))
    enc = shared_text_encoder()
    try:
        emb = enc.encode(FIXED)
    except TextEncoderUnavailable as exc:
        pytest.skip(f"text encoder not available: {exc}")
    assert emb.shape == (len(FIXED), enc.dim) and np.all(np.isfinite(emb))
    assert np.allclose(np.linalg.norm(emb, axis=1), 1.0, atol=1e-5)
