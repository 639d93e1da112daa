"""Fuzz scene-spec JSON: mutated valid specs -> a SceneSpec or a SceneError naming the field, nothing else."""

from __future__ import annotations

import json

import pytest
from fuzz_count import tried
from hypothesis import given
from hypothesis import strategies as st
from jsonmut import mutated, path_words

from robot_nav.errors import SceneError
from robot_nav.paths import repo_root
from robot_nav.scenes.spec import load_scene_spec, spec_from_dict

SPEC_FILE = repo_root() / "scenes" / "specs" / "proc_00000.json"
if not SPEC_FILE.is_file():
    pytest.skip(f"no scene spec {SPEC_FILE}", allow_module_level=True)
BASE = json.loads(SPEC_FILE.read_text())
# keep the document small (fast): a few walls, rooms and objects are enough to reach every field kind;
# four walls no longer close a procedural outline, so the cut-down document is a builtin scene
# (closed outlines are fuzzed in test_fuzz_bad_input.py)
BASE = {
    **BASE,
    "source": "builtin",
    "walls": BASE["walls"][:4],
    "rooms": BASE.get("rooms", [])[:2],
    "objects": BASE.get("objects", [])[:3],
}


def test_base_spec_is_valid():
    spec_from_dict(BASE)
    tried("scene")


@given(mutated(BASE))
def test_mutated_scene_spec_gives_scene_error_naming_the_field(case):
    doc, ops = case
    tried("scene")
    try:
        spec_from_dict(doc)
    except SceneError as exc:
        msg = str(exc)
        words = {w for _, path in ops for w in path_words(path)} | {"version", "<root>"}
        assert any(w in msg for w in words), f"{msg!r} names none of {sorted(words)} ({ops})"


@given(st.text(max_size=200), st.integers(0, 4000))
def test_corrupt_scene_files_are_scene_errors(tmp_path_factory, garbage, cut):
    """Truncated files with UTF-8 garbage appended (non-UTF-8 bytes: see the test below)."""
    tried("scene")
    text = SPEC_FILE.read_bytes()
    path = tmp_path_factory.mktemp("scene") / "s.json"
    path.write_bytes(text[: cut * len(text) // 4000] + garbage.encode("utf-8", "surrogatepass"))
    try:
        load_scene_spec(path)
    except SceneError as exc:
        assert str(path) in str(exc)


@pytest.mark.parametrize("value", ["NaN", "Infinity", "-Infinity", "-1e999", "1e999"])
def test_non_finite_numbers_in_json_text(tmp_path, value):
    tried("scene")
    text = SPEC_FILE.read_text()
    doc = json.loads(text)
    doc["walls"][0]["thickness"] = "@@"
    path = tmp_path / "s.json"
    path.write_text(json.dumps(doc).replace('"@@"', value))
    with pytest.raises(SceneError, match=r"walls\[0\]\.thickness"):
        load_scene_spec(path)


def test_non_utf8_scene_file_is_a_scene_error(tmp_path):
    tried("scene")
    path = tmp_path / "s.json"
    path.write_bytes(SPEC_FILE.read_bytes()[:100] + b"\x80\xff")
    with pytest.raises(SceneError):
        load_scene_spec(path)


def test_huge_integer_literal_is_a_scene_error():
    """A 400-digit integer literal (valid JSON) must be refused like any other bad number."""
    tried("scene")
    doc = json.loads(json.dumps(BASE))
    doc["walls"][0]["thickness"] = 10**400
    with pytest.raises(SceneError, match="thickness"):
        spec_from_dict(doc)
