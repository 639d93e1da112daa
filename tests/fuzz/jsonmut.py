"""Hypothesis strategies that mutate a valid JSON document: delete a field, change its type, NaN, huge."""

from __future__ import annotations

import copy
import math
from typing import Any

from hypothesis import strategies as st

Path_ = tuple[Any, ...]

BAD_VALUES = [
    None,
    True,
    False,
    "",
    "x",
    "1.0",
    [],
    {},
    [1, 2],
    {"a": 1},
    0,
    -1,
    -1e-9,
    float("nan"),
    float("inf"),
    -float("inf"),
    1e308,
    -1e308,
    1e-320,
    2**63,
    "\x00\u202e",
    [[[[[]]]]],
]


def node_paths(obj: Any, prefix: Path_ = ()) -> list[Path_]:
    out: list[Path_] = []
    if isinstance(obj, dict):
        for k, v in obj.items():
            out.append((*prefix, k))
            out.extend(node_paths(v, (*prefix, k)))
    elif isinstance(obj, list):
        for i, v in enumerate(obj[:3]):  # the first few items are enough
            out.append((*prefix, i))
            out.extend(node_paths(v, (*prefix, i)))
    return out


def _parent(doc: Any, path: Path_) -> Any:
    for key in path[:-1]:
        doc = doc[key]
    return doc


@st.composite
def mutated(draw: st.DrawFn, base: Any, max_mutations: int = 3) -> tuple[Any, list[tuple[str, Path_]]]:
    """A deep copy of `base` with 1..max_mutations mutations; returns (doc, [(op, path), ...])."""
    doc = copy.deepcopy(base)
    ops: list[tuple[str, Path_]] = []
    for _ in range(draw(st.integers(1, max_mutations))):
        paths = node_paths(doc)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = _parent(doc, path)
        op = draw(st.sampled_from(["delete", "replace", "replace", "float", "unknown_key", "text"]))
        key = path[-1]
        if op == "delete":
            if isinstance(parent, dict):
                del parent[key]
            else:
                parent.pop(key)
        elif op == "replace":
            parent[key] = copy.deepcopy(draw(st.sampled_from(BAD_VALUES)))
        elif op == "float":
            parent[key] = draw(st.floats(allow_nan=True, allow_infinity=True))
        elif op == "text":
            parent[key] = draw(st.text(max_size=20))
        else:
            target = parent[key] if isinstance(parent[key], dict) else parent
            if isinstance(target, dict):
                target[draw(st.text(min_size=1, max_size=8))] = 1
        ops.append((op, path))
    return doc, ops


def path_words(path: Path_) -> list[str]:
    """Words an error message naming this field would contain: the keys, e.g. ['walls', 'start']."""
    return [str(k) for k in path if isinstance(k, str)]


def finite(x: float) -> bool:
    return math.isfinite(x)
