"""Do two `robot-nav eval` result files hold the same episodes, field by field?

    python benchmarks/harness_equivalence/compare_records.py A/results.jsonl B/results.jsonl [--json OUT]

Pairs records by (episode_id, variant) and compares every field except those that measure the machine
(wall / sim / step times, latency, the imagination term's rollout_s / i2v_s) or name the code
(code_sha). Exit 0 when every pair is identical, 1 otherwise; the report lists the fields that differ per
pair. `--common-metrics` compares `metrics` on
the keys both records have (B's code may add metric fields that A's records predate), `--common FIELD` does
the same for another dict field (e.g. `imagination`); `--ignore FIELD` skips more fields (e.g. what a
benchmark adds to eval records), `--variant V` compares V's records only. `--rel-tol R` also reports, per
pair, the fields whose numbers differ only within R (relative or absolute: last bits of another library's
summation order, another CPU's kernels) apart from those that differ beyond it; `identical` then means
"within R", `bit_identical` "exactly".
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from robot_nav.outputs import finite_json

# fields that depend on the machine or the code version, not on what the robot did
VOLATILE = frozenset({"wall_time_s", "sim_time_s", "latency", "step_times", "code_sha"})
# wall-clock timings inside a field: (field, key)
VOLATILE_NESTED = frozenset({("imagination", "rollout_s"), ("imagination", "i2v_s")})


def _strip(rec: dict) -> dict:
    out = dict(rec)
    for field, key in VOLATILE_NESTED:
        if isinstance(out.get(field), dict):
            out[field] = {k: v for k, v in out[field].items() if k != key}
    return out


def load(path: Path) -> dict[tuple[str, str], dict]:
    """(episode_id, variant) -> record; NaN / Infinity of files written before results.jsonl was strict JSON
    read as null, as written now (and NaN would never compare equal to itself)."""
    out = {}
    for line in path.read_text().splitlines():
        if line.strip():
            rec = _strip(finite_json(json.loads(line)))
            out[(rec["episode_id"], rec["variant"])] = rec
    return out


def _common_keys(ra: dict, rb: dict, field: str) -> tuple[dict, dict]:
    ma, mb = ra.get(field), rb.get(field)
    if not isinstance(ma, dict) or not isinstance(mb, dict):
        return ra, rb
    keys = set(ma) & set(mb)
    return (
        {**ra, field: {k: ma[k] for k in keys}},
        {**rb, field: {k: mb[k] for k in keys}},
    )


def close(x: object, y: object, tol: float) -> bool:
    """x == y, with floats (also inside lists and dicts) equal within `tol` (relative or absolute)."""
    if isinstance(x, bool) or isinstance(y, bool):
        return x == y
    if isinstance(x, (int, float)) and isinstance(y, (int, float)):
        return x == y or math.isclose(x, y, rel_tol=tol, abs_tol=tol)
    if isinstance(x, dict) and isinstance(y, dict):
        return set(x) == set(y) and all(close(x[k], y[k], tol) for k in x)
    if isinstance(x, list) and isinstance(y, list):
        return len(x) == len(y) and all(close(u, v, tol) for u, v in zip(x, y, strict=True))
    return x == y


def compare(
    a: dict, b: dict, ignore: frozenset[str] = frozenset(), rel_tol: float = 0.0, common: tuple[str, ...] = ()
) -> dict:
    """The report of A against B; `common`: dict fields compared on the keys both records have."""
    skip = VOLATILE | ignore
    pairs = []
    for key in sorted(set(a) | set(b)):
        if key not in a or key not in b:
            pairs.append(
                {"episode_id": key[0], "variant": key[1], "missing_in": "a" if key not in a else "b"}
            )
            continue
        ra, rb = a[key], b[key]
        for field in common:
            ra, rb = _common_keys(ra, rb, field)
        exact = sorted(f for f in set(ra) | set(rb) if f not in skip and ra.get(f) != rb.get(f))
        pair = {"episode_id": key[0], "variant": key[1], "steps": a[key].get("steps")}
        if rel_tol > 0:
            pair["differ"] = [f for f in exact if not close(ra.get(f), rb.get(f), rel_tol)]
            pair["within_tol"] = [f for f in exact if f not in pair["differ"]]
        else:
            pair["differ"] = exact
        pairs.append(pair)
    same = all(not p.get("differ") and "missing_in" not in p for p in pairs)
    ignored = sorted(skip) + sorted(f"{f}.{k}" for f, k in VOLATILE_NESTED)
    report = {"pairs": len(pairs), "identical": same, "ignored_fields": ignored, "per_pair": pairs}
    if rel_tol > 0:
        report["rel_tol"] = rel_tol
        report["bit_identical"] = same and not any(p.get("within_tol") for p in pairs)
        report["pairs_within_tol_only"] = sum(1 for p in pairs if p.get("within_tol") and not p["differ"])
    if common:
        report["compared_on_shared_keys"] = list(common)
    return report


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument("--json", type=Path, default=None, help="write the report here")
    ap.add_argument("--common-metrics", action="store_true", help="compare metrics on shared keys only")
    ap.add_argument("--ignore", action="append", default=[], metavar="FIELD", help="also skip this field")
    ap.add_argument("--variant", default=None, help="only the records of this variant")
    ap.add_argument(
        "--common", action="append", default=[], metavar="FIELD", help="compare dict FIELD on shared keys"
    )
    ap.add_argument(
        "--rel-tol", type=float, default=0.0, help="numbers within this are reported apart (default 0: exact)"
    )
    args = ap.parse_args(argv)
    if not (args.rel_tol >= 0 and math.isfinite(args.rel_tol)):
        ap.error(f"--rel-tol must be a finite number >= 0, got {args.rel_tol}")
    a, b = load(args.a), load(args.b)
    if args.variant is not None:
        a = {k: r for k, r in a.items() if k[1] == args.variant}
        b = {k: r for k, r in b.items() if k[1] == args.variant}
    common = (("metrics",) if args.common_metrics else ()) + tuple(args.common)
    report = compare(a, b, frozenset(args.ignore), args.rel_tol, common)
    text = json.dumps(report, indent=2)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    print(text)
    return 0 if report["identical"] else 1


if __name__ == "__main__":
    sys.exit(main())
