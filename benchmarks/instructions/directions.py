"""How the instruction parser reads the routes of the human R2R instructions (`../shared/instructions`).

    python benchmarks/instructions/directions.py \
        --json benchmarks/results/instructions/directions_r2r_val_unseen.json

Per sub-instruction (`robot_nav.language.text.parse_instruction`): turns (left / right / straight / around),
sides that place a landmark ("on your left"), route relations (through / past / into / out of / up / down /
...) and stop requests; shares and counts over all 2,349 instructions of the shared R2R val_unseen file
(`r2r_direction_coverage`). Needs the shared data (`ROBOT_NAV_SHARED`, default `../shared`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--file", type=Path, default=None, help="an R2R-format JSON (default: shared val_unseen)")
    ap.add_argument("--json", type=Path, default=None, help="write the coverage here")
    args = ap.parse_args(argv)
    from robot_nav.language.text import r2r_direction_coverage

    out = r2r_direction_coverage(args.file)
    out["command"] = " ".join(["python", "benchmarks/instructions/directions.py", *(argv or sys.argv[1:])])
    text = json.dumps(out, indent=1)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
