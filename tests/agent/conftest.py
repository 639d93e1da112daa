"""Agent tests: the shared analytic world lives in `t_world.py` beside this file."""

from __future__ import annotations

import sys
from pathlib import Path

# the suite runs with --import-mode=importlib: make the helper module next to this file importable
sys.path.insert(0, str(Path(__file__).resolve().parent))
