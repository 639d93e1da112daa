"""Do two `robot-nav eval` result files hold the same episodes, field by field?

    python benchmarks/harness_equivalence/compare_records.py A/results.jsonl B/results.jsonl [--json OUT]

Pairs records by (episode_id, variant) and compares every field except those that measure the machine
(wall / sim / step times, latency, the imagination term's rollout_s / i2v_s) or name the code
(code_sha). Exit 0 when every pair is identical, 1 otherwise; the report lists the fields that differ per
pair. `--common-metrics` compares `metrics` on
the keys both records have (B's code may add metric fields that A's records predate); `--ignore FIELD`
skips more fields (e.g. what a benchmark adds to eval records), `--variant V` compares V's records only.
"""

from __future__ import annotations

import argparse
import json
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


def _common_metrics(ra: dict, rb: dict) -> tuple[dict, dict]:
    ma, mb = ra.get("metrics"), rb.get("metrics")
    if not isinstance(ma, dict) or not isinstance(mb, dict):
        return ra, rb
    keys = set(ma) & set(mb)
    return (
        {**ra, "metrics": {k: ma[k] for k in keys}},
        {**rb, "metrics": {k: mb[k] for k in keys}},
    )


def compare(a: dict, b: dict, common_metrics: bool = False, ignore: frozenset[str] = frozenset()) -> dict:
    skip = VOLATILE | ignore
    pairs = []
    for key in sorted(set(a) | set(b)):
        if key not in a or key not in b:
            pairs.append(
                {"episode_id": key[0], "variant": key[1], "missing_in": "a" if key not in a else "b"}
            )
            continue
        ra, rb = _common_metrics(a[key], b[key]) if common_metrics else (a[key], b[key])
        fields = sorted(f for f in set(ra) | set(rb) if f not in skip and ra.get(f) != rb.get(f))
        pairs.append(
            {"episode_id": key[0], "variant": key[1], "steps": a[key].get("steps"), "differ": fields}
        )
    same = all(not p.get("differ") and "missing_in" not in p for p in pairs)
    ignored = sorted(skip) + sorted(f"{f}.{k}" for f, k in VOLATILE_NESTED)
    return {"pairs": len(pairs), "identical": same, "ignored_fields": ignored, "per_pair": pairs}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument("--json", type=Path, default=None, help="write the report here")
    ap.add_argument("--common-metrics", action="store_true", help="compare metrics on shared keys only")
    ap.add_argument("--ignore", action="append", default=[], metavar="FIELD", help="also skip this field")
    ap.add_argument("--variant", default=None, help="only the records of this variant")
    args = ap.parse_args(argv)
    a, b = load(args.a), load(args.b)
    if args.variant is not None:
        a = {k: r for k, r in a.items() if k[1] == args.variant}
        b = {k: r for k, r in b.items() if k[1] == args.variant}
    report = compare(a, b, args.common_metrics, frozenset(args.ignore))
    text = json.dumps(report, indent=2)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    print(text)
    return 0 if report["identical"] else 1


if __name__ == "__main__":
    sys.exit(main())
