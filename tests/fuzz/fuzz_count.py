"""Counter of fuzz cases tried (hypothesis examples + fixed cases), printed by conftest at the end."""

from __future__ import annotations

from collections import Counter

CASES: Counter[str] = Counter()


def tried(kind: str, n: int = 1) -> None:
    CASES[kind] += n
