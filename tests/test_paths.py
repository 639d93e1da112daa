"""robot_nav.paths: a checkout reads its top-level folders, an installed package its own data, and
ROBOT_NAV_ROOT / ROBOT_NAV_SHARED / ROBOT_NAV_CACHE override both."""

from __future__ import annotations

from pathlib import Path

import pytest

from robot_nav import paths

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def clean_env(monkeypatch):
    for var in ("ROBOT_NAV_ROOT", "ROBOT_NAV_SHARED", "ROBOT_NAV_CACHE", "XDG_CACHE_HOME", "XDG_DATA_HOME"):
        monkeypatch.delenv(var, raising=False)
    return monkeypatch


def test_a_checkout_reads_its_top_level_folders(clean_env):
    assert paths.repo_root() == ROOT
    assert paths.weights_dir() == ROOT / "weights"
    assert paths.default_robot_urdf() == ROOT / "robots" / "rn_diffbot" / "rn_diffbot.urdf"
    assert paths.shared_dir() == (ROOT.parent / "shared").resolve()


def test_an_installed_package_reads_its_own_data(clean_env, tmp_path):
    """A package directory with no pyproject.toml / weights beside it, as in site-packages."""
    package = tmp_path / "site-packages" / "robot_nav"
    (package / "_data" / "weights").mkdir(parents=True)
    clean_env.setattr(paths, "_PACKAGE", package)
    clean_env.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg-cache"))
    clean_env.setenv("XDG_DATA_HOME", str(tmp_path / "xdg-data"))
    clean_env.chdir(tmp_path)
    assert paths.weights_dir() == package / "_data" / "weights"
    assert paths.default_wm_weights().parent == package / "_data" / "weights"
    assert paths.scenes_dir() == package / "_data" / "scenes"
    assert paths.cache_dir() == (tmp_path / "xdg-cache" / "robot_nav").resolve()
    assert paths.shared_dir() == tmp_path / "xdg-data" / "robot_nav" / "shared"
    assert paths.repo_root() == tmp_path.resolve()


def test_environment_variables_override(clean_env, tmp_path):
    clean_env.setenv("ROBOT_NAV_ROOT", str(tmp_path / "clone"))
    assert paths.weights_dir() == (tmp_path / "clone").resolve() / "weights"
    assert paths.shared_dir() == (tmp_path / "shared").resolve()
    clean_env.setenv("ROBOT_NAV_SHARED", str(tmp_path / "elsewhere"))
    clean_env.setenv("ROBOT_NAV_CACHE", str(tmp_path / "cache"))
    assert paths.shared_dir() == (tmp_path / "elsewhere").resolve()
    assert paths.cache_dir() == (tmp_path / "cache").resolve()
    assert paths.cache_dir().is_dir()


def test_the_wheel_carries_every_shipped_file():
    """Every file under robots/ (but the generator script), scenes/ and weights/ matches a package-data
    pattern of pyproject.toml, so a new shipped file cannot be left out of `pip install .`."""
    import fnmatch
    import tomllib

    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    patterns = config["tool"]["setuptools"]["package-data"]["robot_nav"]

    def matches(rel: str) -> bool:
        # setuptools globs: `**/` is zero or more folders
        return any(fnmatch.fnmatch(rel, p) or fnmatch.fnmatch(rel, p.replace("**/", "")) for p in patterns)

    missing = [
        rel
        for top in ("robots", "scenes", "weights")
        for f in sorted((ROOT / top).rglob("*"))
        if f.is_file() and f.suffix != ".py"
        for rel in [f"_data/{f.relative_to(ROOT).as_posix()}"]
        if not matches(rel)
    ]
    assert not missing
