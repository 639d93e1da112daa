"""Fuzz suite settings: hypothesis profile (fast, derandomised in CI) and the case-count summary line.

python -m pytest tests/fuzz -q            # prints "fuzz cases tried: N (...)"
HYPOTHESIS_PROFILE=thorough python -m pytest tests/fuzz -q    # 10x the examples
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from hypothesis import HealthCheck, settings

# the suite runs with --import-mode=importlib: make the helper modules next to this file importable
sys.path.insert(0, str(Path(__file__).resolve().parent))
from fuzz_count import CASES

settings.register_profile(
    "fuzz",
    max_examples=60,
    deadline=None,  # first calls import heavy modules
    derandomize=True,  # CI-stable: the same cases every run
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
settings.register_profile(
    "thorough",
    max_examples=600,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "fuzz"))


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    if CASES:
        parts = ", ".join(f"{k}: {v}" for k, v in sorted(CASES.items()))
        terminalreporter.write_line(f"fuzz cases tried: {sum(CASES.values())} ({parts})")
