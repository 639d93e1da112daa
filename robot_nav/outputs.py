"""Output paths checked before the work starts, and written so that a late failure keeps what it had.

    from robot_nav.outputs import check_output
    check_output(Path("out/run.json"), "--json")          # ConfigError naming the path, or None
    check_output(Path("eval_dir"), "--out", kind="dir")

`check_output` refuses, with one line naming the flag and the path: a file output that is an existing
directory, a directory output that is an existing file, a path below an existing file, an existing output
or nearest existing ancestor that is not writable, an empty path, and a file output whose suffix is not
one of `suffixes`. Writability is probed for real (a temporary file is created and removed in the
directory that would hold the output; `os.access` trusts root on read-only and virtual file systems);
nothing else is created. The CLI (`robot_nav.cli.main`) runs it on every output flag of a command
(`--json`, `--rrd`, `--png`, `--bag`, `--out`) before the command's function is called; a command whose
`--out` is a directory says so with `parser.set_defaults(output_kinds={"out": "dir"})`.

`write_text_atomic` writes a file through a temporary sibling and `os.replace`, so a reader (or a crash)
never sees half a file; `dumps_strict` is `json.dumps` with non-finite floats written as null (strict
JSON parsers reject the NaN / Infinity tokens Python writes by default). `finite_json` is that conversion
alone: a reader applies it to what `json.loads` returned from a file written before (NaN / Infinity tokens,
which Python reads) to see null there, as in a file written now.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from robot_nav.errors import ConfigError

KINDS = ("file", "dir", "any")


def _nearest_existing(path: Path) -> Path:
    for candidate in (path, *path.parents):
        if candidate.exists():
            return candidate
    return Path(".")


def check_output(
    path: str | os.PathLike[str], flag: str, kind: str = "file", suffixes: Iterable[str] | None = None
) -> Path:
    """Check that `path` can be written as a `kind` ("file", "dir" or "any") output; returns it as a Path.

    Raises ConfigError (one line: flag, path, reason) when it cannot."""
    if kind not in KINDS:
        raise ValueError(f"check_output kind must be one of {KINDS}, got {kind!r}")
    text = os.fspath(path)
    if not text.strip():
        raise ConfigError(f"{flag}: empty output path")
    if "\x00" in text:
        raise ConfigError(f"{flag} {text!r}: output path contains a NUL byte")
    p = Path(text).expanduser()
    if kind == "file" and (text.endswith(os.sep) or p.is_dir()):
        raise ConfigError(f"{flag} {text}: is a directory, expected a file path")
    if kind == "dir" and p.exists() and not p.is_dir():
        raise ConfigError(f"{flag} {text}: exists and is not a directory")
    if kind == "file" and suffixes is not None:
        allowed = tuple(s.lower() for s in suffixes)
        if not any(p.name.lower().endswith(s) for s in allowed):
            raise ConfigError(f"{flag} {text}: file name must end with {' or '.join(allowed)}")
    try:
        existing = _nearest_existing(p.absolute())
    except OSError as exc:
        raise ConfigError(f"{flag} {text}: cannot be inspected ({exc.strerror or exc})") from None
    if existing != p.absolute() and not existing.is_dir():
        raise ConfigError(f"{flag} {text}: {existing} is not a directory")
    if existing == p.absolute() and p.is_file():
        try:  # append mode without writing: proves writability, changes nothing
            with open(p, "a"):
                pass
        except OSError as exc:
            raise ConfigError(f"{flag} {text}: not writable ({exc.strerror or exc})") from None
        probe_dir = p.parent
    else:
        probe_dir = existing
    try:  # a real probe (os.access says yes to root on read-only or virtual file systems)
        fd, probe = tempfile.mkstemp(prefix=".robot_nav_probe_", dir=probe_dir)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        what = "not writable" if probe_dir == p.absolute() else f"cannot create it in {probe_dir}"
        raise ConfigError(f"{flag} {text}: {what} ({exc.strerror or exc})") from None
    if len(p.name.encode(errors="surrogateescape")) > 255:
        raise ConfigError(f"{flag} {text}: file name longer than 255 bytes")
    return p


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write `text` to `path` (parents created) via a temporary sibling and an atomic rename."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(f".{p.name}.tmp{os.getpid()}")
    try:
        tmp.write_text(text)
        os.replace(tmp, p)
    finally:
        if tmp.exists():
            tmp.unlink()
    return p


def finite_json(obj: Any) -> Any:
    """`obj` (JSON-like: dicts, lists, tuples, numbers, numpy scalars) with every non-finite float (NaN,
    +-inf) replaced by None; tuples become lists, everything else is returned as is."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_json(v) for v in obj]
    if hasattr(obj, "item") and hasattr(obj, "dtype") and getattr(obj, "ndim", 1) == 0:  # numpy scalar
        return finite_json(obj.item())
    return obj


def dumps_strict(obj: Any, **kwargs: Any) -> str:
    """`json.dumps` that never writes the non-JSON tokens NaN / Infinity: non-finite floats become null."""
    return json.dumps(finite_json(obj), allow_nan=False, **kwargs)


__all__ = ["KINDS", "check_output", "dumps_strict", "finite_json", "write_text_atomic"]
