"""The package's shape: no module uses another module's private names, nothing monkeypatches the package,
every package is a regular one, the shipped data links resolve, and the import contracts hold.

Tests themselves may reach into the private helpers of the module they test (white-box tests); the package
and the benchmarks may not: what another module needs is public.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCANNED = ("robot_nav", "benchmarks")


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _module_of(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def cross_module_private_uses(source: str, module: str) -> list[str]:
    """`from robot_nav.x import _y`, `x._y` on an imported robot_nav module and `x.name = ...` assignments
    to an imported robot_nav module (monkeypatching) in `source`, the text of module `module`."""
    tree = ast.parse(source)
    bound: dict[str, str] = {}  # local name -> robot_nav module it refers to
    found: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "robot_nav":
            for alias in node.names:
                if node.module != module and _private(alias.name):
                    found.append(f"line {node.lineno}: from {node.module} import {alias.name}")
                bound[alias.asname or alias.name] = f"{node.module}.{alias.name}"
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "robot_nav":
                    # `import robot_nav.a.b as m` binds m to robot_nav.a.b; without `as`, it binds robot_nav
                    local = alias.asname or "robot_nav"
                    bound[local] = alias.name if alias.asname else "robot_nav"
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in bound:
            target = bound[node.value.id]
            if _private(node.attr) and target != module:
                found.append(f"line {node.lineno}: {node.value.id}.{node.attr} ({target})")
            if isinstance(node.ctx, ast.Store):
                found.append(f"line {node.lineno}: assigns {node.value.id}.{node.attr} ({target})")
    return found


def _sources() -> list[Path]:
    files: list[Path] = []
    for top in SCANNED:
        files += [p for p in sorted((ROOT / top).rglob("*.py")) if "_data" not in p.parts]
    return files


def test_no_module_uses_another_modules_private_names_or_monkeypatches():
    offences = []
    for path in _sources():
        for hit in cross_module_private_uses(path.read_text(encoding="utf-8"), _module_of(path)):
            offences.append(f"{path.relative_to(ROOT)} {hit}")
    assert not offences, "make the name public in its module:\n" + "\n".join(offences)


# documented standard-library functions whose names start with an underscore
STDLIB_UNDERSCORE = frozenset({"sys._current_frames", "sys._getframe"})


def test_benchmarks_touch_no_private_attribute():
    """A benchmark reads what the package makes public: no `obj._x` on package objects (only `self._x`)."""
    offences = []
    for path in sorted((ROOT / "benchmarks").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Attribute) and _private(node.attr):
                if ast.unparse(node) in STDLIB_UNDERSCORE:
                    continue
                if not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")):
                    offences.append(f"{path.relative_to(ROOT)}:{node.lineno}: {ast.unparse(node)}")
    assert not offences, "\n".join(offences)


@pytest.mark.parametrize(
    "source, hits",
    [
        ("from robot_nav.scenes.procedural import _furnish\n", 1),
        ("from robot_nav.harness import evaluate\nevaluate._tick(1, 2)\n", 1),
        ("import robot_nav.harness.run as run\nrun.execute_run = None\n", 1),
        ("from robot_nav.scenes.procedural import furnish, Rect\nfrom os import _exit\n", 0),
        ("from robot_nav.x import __version__\n", 0),
    ],
)
def test_the_scan_finds_what_it_should(source, hits):
    assert len(cross_module_private_uses(source, "benchmarks.example")) == hits


def test_a_module_may_use_its_own_private_names():
    assert cross_module_private_uses("from robot_nav.a.b import _c\n", "robot_nav.a.b") == []


def test_every_package_is_a_regular_package():
    """A folder of .py files without __init__.py is a namespace package: the wheel build and the import
    contracts (grimp) both skip it."""
    missing = [
        str(d.relative_to(ROOT))
        for d in sorted((ROOT / "robot_nav").rglob("*"))
        if d.is_dir() and "_data" not in d.parts and d.name != "__pycache__" and any(d.glob("*.py"))
        if not (d / "__init__.py").is_file()
    ]
    assert not missing


@pytest.mark.parametrize("name", ["robots", "scenes", "weights"])
def test_shipped_data_links_resolve_to_the_checkout_folders(name):
    link = ROOT / "robot_nav" / "_data" / name
    assert link.is_symlink() and link.resolve() == (ROOT / name).resolve()


def test_import_contracts_hold():
    """The contracts of pyproject.toml (layer order, cli on top, no cycles), as `lint-imports` checks them."""
    pytest.importorskip("importlinter")
    config = str(ROOT / "pyproject.toml")
    code = (
        "import sys; from importlinter.cli import lint_imports; "
        f"sys.exit(lint_imports(config_filename={config!r}, no_cache=True, no_logo=True))"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
