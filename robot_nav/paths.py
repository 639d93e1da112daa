"""Where the repository's data lives. Nothing here is module-global config: every path is a function
of the environment at call time, so tests and users can redirect it.

- `ROBOT_NAV_ROOT`: the repository root (holds robots/, scenes/, weights/); default: found from this file.
- `ROBOT_NAV_SHARED`: the third-party material (TurtleBot3, R2V floor plans, R2R instructions);
  default: `<root>/../shared`. Everything that reads it must keep working when it is absent.
- `ROBOT_NAV_CACHE`: built meshes and other derived artefacts; default: `<root>/.cache`.
"""

from __future__ import annotations

import os
from pathlib import Path


def repo_root() -> Path:
    env = os.environ.get("ROBOT_NAV_ROOT")
    if env:
        return Path(env).resolve()
    return Path(__file__).resolve().parent.parent


def shared_dir() -> Path:
    env = os.environ.get("ROBOT_NAV_SHARED")
    if env:
        return Path(env).resolve()
    return (repo_root().parent / "shared").resolve()


def cache_dir() -> Path:
    env = os.environ.get("ROBOT_NAV_CACHE")
    path = Path(env) if env else repo_root() / ".cache"
    path.mkdir(parents=True, exist_ok=True)
    return path.resolve()


def robots_dir() -> Path:
    return repo_root() / "robots"


def scenes_dir() -> Path:
    return repo_root() / "scenes"


def weights_dir() -> Path:
    return repo_root() / "weights"


def default_wm_weights() -> Path:
    """The world model the imagination variants load: the 2-step student, one progressive-distillation
    stage beyond `wm_student.pt` (the 4-step student it was distilled from; docs/world_model.md)."""
    return weights_dir() / "wm_student_2step.pt"


def default_robot_urdf() -> Path:
    return robots_dir() / "rn_diffbot" / "rn_diffbot.urdf"
