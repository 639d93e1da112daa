"""Where the project's data lives. Nothing here is module-global config: every path is a function of the
environment at call time, so tests and users can redirect it.

Shipped data (our robot, the scene specs and episode splits, the weights) is package data under
`robot_nav/_data/` of an installed package (`pip install .` copies the top-level `robots/`, `scenes/` and
`weights/` folders there through the links `robot_nav/_data/*`); a checkout reads the top-level folders
themselves. Neither needs an environment variable.

- `ROBOT_NAV_ROOT`: a checkout (or any folder laid out like one: robots/, scenes/, weights/) to read the
  shipped data from instead of the package's own copy; also moves the cache and shared defaults below.
- `ROBOT_NAV_SHARED`: the third-party material (TurtleBot3, R2V floor plans, R2R instructions); default:
  `<checkout>/../shared` in a checkout, `$XDG_DATA_HOME/robot_nav/shared` (`~/.local/share/...`) for an
  installed package. Everything that reads it keeps working when it is absent.
- `ROBOT_NAV_CACHE`: built meshes and other derived artefacts; default: `<checkout>/.cache` in a checkout,
  `$XDG_CACHE_HOME/robot_nav` (`~/.cache/robot_nav`) for an installed package.
"""

from __future__ import annotations

import os
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def _checkout() -> Path | None:
    """The checkout this package is imported from (or `ROBOT_NAV_ROOT`); None for an installed package."""
    env = os.environ.get("ROBOT_NAV_ROOT")
    if env:
        return Path(env).resolve()
    root = _PACKAGE.parent
    if (root / "pyproject.toml").is_file() and (root / "weights").is_dir():
        return root
    return None


def repo_root() -> Path:
    """The checkout (or `ROBOT_NAV_ROOT`); for an installed package, the current directory, so relative
    defaults such as the world-model data folder land where the user works."""
    return _checkout() or Path.cwd().resolve()


def _data_root() -> Path:
    return _checkout() or _PACKAGE / "_data"


def _xdg(var: str, fallback: str) -> Path:
    env = os.environ.get(var)
    return Path(env) if env else Path.home() / fallback


def shared_dir() -> Path:
    env = os.environ.get("ROBOT_NAV_SHARED")
    if env:
        return Path(env).resolve()
    root = _checkout()
    if root is not None:
        return (root.parent / "shared").resolve()
    return _xdg("XDG_DATA_HOME", ".local/share") / "robot_nav" / "shared"


def cache_dir() -> Path:
    env = os.environ.get("ROBOT_NAV_CACHE")
    if env:
        path = Path(env)
    else:
        root = _checkout()
        path = root / ".cache" if root is not None else _xdg("XDG_CACHE_HOME", ".cache") / "robot_nav"
    path.mkdir(parents=True, exist_ok=True)
    return path.resolve()


def robots_dir() -> Path:
    return _data_root() / "robots"


def scenes_dir() -> Path:
    return _data_root() / "scenes"


def weights_dir() -> Path:
    return _data_root() / "weights"


def default_wm_weights() -> Path:
    """The short-stride world model (one model step = 2 actions, ~0.05 m): the 2-step student, one
    progressive-distillation stage beyond `wm_student.pt` (the 4-step student it was distilled from;
    docs/world_model.md). `eval-wm`'s default, and the imagination term's when it imagines no further than
    the planner's final beam layer (`ImaginationTermConfig.reach` 0)."""
    return weights_dir() / "wm_student_2step.pt"


def route_wm_weights() -> Path:
    """The long-stride world model (one model step = 16 actions, ~0.4 m; docs/world_model.md "The
    long-stride model"): the imagination term's default when it imagines along each target's route
    (`ImaginationTermConfig.reach` > 0), as `vistav2` does by default."""
    return weights_dir() / "wm_long.pt"


def default_robot_urdf() -> Path:
    return robots_dir() / "rn_diffbot" / "rn_diffbot.urdf"
