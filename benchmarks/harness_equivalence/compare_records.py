"""Do two `robot-nav eval` result files hold the same episodes, field by field?

    python benchmarks/harness_equivalence/compare_records.py A/results.jsonl B/results.jsonl [--json OUT]

Pairs records by (episode_id, variant) and compares every field except those that measure the machine
(wall / sim / step times, latency, the imagination term's rollout_s / i2v_s) or name the code
(code_sha). Exit 0 when every pair is identical, 1 otherwise; the report lists the fields that differ per
pair.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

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
    out = {}
    for line in path.read_text().splitlines():
        if line.strip():
            rec = _strip(json.loads(line))
            out[(rec["episode_id"], rec["variant"])] = rec
    return out


def compare(a: dict, b: dict) -> dict:
    pairs = []
    for key in sorted(set(a) | set(b)):
        if key not in a or key not in b:
            pairs.append(
                {"episode_id": key[0], "variant": key[1], "missing_in": "a" if key not in a else "b"}
            )
            continue
        fields = sorted(
            f for f in set(a[key]) | set(b[key]) if f not in VOLATILE and a[key].get(f) != b[key].get(f)
        )
        pairs.append(
            {"episode_id": key[0], "variant": key[1], "steps": a[key].get("steps"), "differ": fields}
        )
    same = all(not p.get("differ") and "missing_in" not in p for p in pairs)
    ignored = sorted(VOLATILE) + sorted(f"{a}.{b}" for a, b in VOLATILE_NESTED)
    return {"pairs": len(pairs), "identical": same, "ignored_fields": ignored, "per_pair": pairs}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument("--json", type=Path, default=None, help="write the report here")
    args = ap.parse_args(argv)
    report = compare(load(args.a), load(args.b))
    text = json.dumps(report, indent=2)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    print(text)
    return 0 if report["identical"] else 1


if __name__ == "__main__":
    sys.exit(main())
