"""How long does `robot-nav run` take to refuse an output path it cannot write?

    python benchmarks/bad_output_path/time_to_refusal.py --repeats 5 \
        --json benchmarks/results/bad_output_path/time_to_refusal.json

Runs `python -m robot_nav.cli run --max-steps 500 --json <path>` for paths that cannot be written (below a
file, a directory, a virtual file system) and records the wall time until the process exits, its exit
code and its stderr line count. `--pythonpath` picks the checkout (default: this one), so another
checkout can be timed side by side on the same machine.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from robot_nav.machine import cpu_model

REPO = Path(__file__).resolve().parents[2]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--pythonpath", default=str(REPO), help="checkout whose robot_nav is timed")
    parser.add_argument(
        "--timeout", type=float, default=120.0, help="[s] per call (a run that starts = miss)"
    )
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="rn_bad_out_"))
    blocker = tmp / "a_file"
    blocker.write_text("x")
    cases = {"below_a_file": str(blocker / "run.json"), "a_directory": str(tmp), "sysfs": "/sys/run.json"}
    env = {**os.environ, "PYTHONPATH": args.pythonpath}
    out: dict = {
        "pythonpath": args.pythonpath,
        "cpu": cpu_model(),
        "load_avg_1m": os.getloadavg()[0],
        "cases": {},
    }
    for name, path in cases.items():
        walls, codes, lines = [], [], []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            try:
                proc = subprocess.run(
                    [sys.executable, "-m", "robot_nav.cli", "run", "--max-steps", "500", "--json", path],
                    capture_output=True, text=True, env=env, cwd=tmp, timeout=args.timeout,
                )  # fmt: skip
                codes.append(proc.returncode)
                lines.append(len([x for x in proc.stderr.splitlines() if x.strip()]))
            except subprocess.TimeoutExpired:
                codes.append(None)
                lines.append(None)
            walls.append(time.perf_counter() - t0)
        out["cases"][name] = {
            "path": path,
            "wall_s_median": round(statistics.median(walls), 3),
            "wall_s_max": round(max(walls), 3),
            "exit_codes": codes,
            "stderr_lines": lines,
        }
        print(
            f"{name}: median {statistics.median(walls):.2f} s, max {max(walls):.2f} s, exit {codes}, "
            f"stderr lines {lines}",
            flush=True,
        )
    out["load_avg_1m_end"] = os.getloadavg()[0]
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
