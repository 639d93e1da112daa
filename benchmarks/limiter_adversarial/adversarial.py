"""Adversarial limiter benchmark: can any command stream or any accepted limit set make the limiter raise or
break a limit?

    python benchmarks/limiter_adversarial/adversarial.py --commands 1000000 \
        --out benchmarks/results/limiter_adversarial/

For each robot (ours, TurtleBot3 Waffle Pi and Burger when `../shared` holds them) it pushes `--commands`
commands through `Limiter.step_raw` (plus a `stop_profile` every 1000 commands): a fraction with the robot's
own limits, the rest with random extreme limit overrides (every limit drawn log-uniformly over 1e-9..1e9
times its own value; sets the limiter refuses at construction are counted as refused and redrawn). The
commands mix feasible random actions, huge values (up to 1e300), NaN / inf in any field, full-scale sign
flips every step, subnormal numbers, and tiny / huge / non-positive kappa. Every sample is checked with
`violation_mask` against the limits the limiter was built with, and consecutive samples across steps are
checked for acceleration and jerk (finite differences). Counted: exceptions (must be 0), violating
samples (must be 0), Ruckig errors and braking fallbacks (allowed: they are the safe path).

Writes `<out>/<robot>.json` (progress every `--chunk` commands, so a killed run keeps what it had) and
`<out>/summary.json`.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
import traceback
import warnings
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from robot_nav import paths
from robot_nav.errors import ConfigError
from robot_nav.machine import cpu_model
from robot_nav.robot import Limiter, RobotSpec, load_robot_spec, violation_mask

try:
    from robot_nav.robot.limiter import MAX_PROFILE_DURATION, MIN_TIME_SCALE
except ImportError:  # a limiter without configuration bounds (to show what the benchmark finds there)
    MAX_PROFILE_DURATION, MIN_TIME_SCALE = 1000.0, 1e-4

_LIMIT_KEYS = ("v_max", "omega_max", "a_max", "alpha_max", "j_max", "jerk_omega_max", "wheel_speed_max")
_BAD = (math.nan, math.inf, -math.inf)


def _robots() -> list[tuple[str, Path | None]]:
    out: list[tuple[str, Path | None]] = [("rn_diffbot", None)]
    tb3 = paths.shared_dir() / "robots" / "turtlebot3_description" / "urdf"
    for model in ("waffle_pi", "burger"):
        urdf = tb3 / f"turtlebot3_{model}.urdf"
        if urdf.is_file():
            out.append((f"turtlebot3_{model}", urdf))
    return out


def _extreme_spec(spec: RobotSpec, rng: np.random.Generator) -> RobotSpec:
    """The robot with its limits scaled: half the time every limit by an independent log-uniform factor in
    [1e-9, 1e9] (some kept), else a set placed at the edge of what the limiter accepts (a full reversal
    taking just under MAX_PROFILE_DURATION, or W/A or A/J just above MIN_TIME_SCALE), all scaled together
    by a factor in [1e-6, 1e6]."""
    if rng.uniform() < 0.5:
        changes = {}
        for key in _LIMIT_KEYS:
            if rng.uniform() < 0.3:
                continue
            changes[key] = float(getattr(spec, key)) * 10.0 ** rng.uniform(-9, 9)
        return replace(spec, **changes)
    r, b = spec.wheel_radius, spec.track_width
    scale = 10.0 ** rng.uniform(-6, 6)
    edge = int(rng.integers(0, 3))
    w = scale  # [rad/s] wheel speed; A and J below are placed relative to it
    if edge == 0:  # slow: the worst-case reversal takes ~MAX_PROFILE_DURATION
        t_speed = MAX_PROFILE_DURATION * rng.uniform(0.05, 0.49)
        t_jerk = (MAX_PROFILE_DURATION * 0.999 - 2.0 * t_speed) / 4.0
    elif edge == 1:  # snappy acceleration
        t_speed, t_jerk = MIN_TIME_SCALE * 1.001, 10.0 ** rng.uniform(-4, 1)
    else:  # snappy jerk
        t_speed, t_jerk = 10.0 ** rng.uniform(-4, 1), MIN_TIME_SCALE * 1.001
    a = w / t_speed
    j = a / t_jerk
    return replace(
        spec,
        wheel_speed_max=w,
        v_max=w * r,
        omega_max=2.0 * w * r / b,
        a_max=a * r,
        alpha_max=2.0 * a * r / b,
        j_max=j * r,
        jerk_omega_max=2.0 * j * r / b,
    )


def _command(rng: np.random.Generator, spec: RobotSpec, i: int) -> tuple[float, float, float, float]:
    """One command of the adversarial mix (index i drives the sign-flip patterns)."""
    kind = int(rng.integers(0, 10))
    step = spec.v_max * 0.1
    if kind <= 2:  # feasible-ish random action
        return (
            float(rng.uniform(-1.5, 1.5) * step),
            float(rng.uniform(-1, 1) * step),
            float(rng.uniform(-1.5, 1.5) * spec.omega_max * 0.1),
            float(rng.choice([1.0, 1.0, 0.5, 2.0])),
        )
    if kind == 3:  # huge values of either sign
        dx, dy, dth = rng.choice([-1.0, 1.0], size=3) * 10.0 ** rng.uniform(0, 300, size=3)
        return float(dx), float(dy), float(dth), 1.0
    if kind == 4:  # NaN / inf anywhere
        vals = [float(rng.normal()), float(rng.normal()), float(rng.normal()), 1.0]
        vals[int(rng.integers(0, 4))] = _BAD[int(rng.integers(0, 3))]
        return vals[0], vals[1], vals[2], vals[3]
    if kind == 5:  # full-scale sign flip every command
        s = 1.0 if i % 2 else -1.0
        return s * 1e3 * step, -s * step, s * 1e3 * spec.omega_max, 1.0
    if kind == 6:  # tiny / huge / non-positive kappa
        k = float(rng.choice([1e-300, 1e-12, 1e-4, 0.02, 7.0, 1e12, 0.0, -1.0, -math.inf]))
        return float(rng.normal() * step), 0.0, float(rng.normal()), k
    if kind == 7:  # subnormal and signed zeros
        return 5e-324, -0.0, float(rng.choice([-5e-324, 0.0, 1e-310])), 1.0
    if kind == 8:  # max rotation one way, then the other
        return 0.0, 0.0, (1.0 if (i // 3) % 2 else -1.0) * 1e6, 1.0
    return 0.0, 0.0, 0.0, 1.0


def _fd_ok(prev_v: float, prev_a: float, p, limits) -> bool:
    v = np.concatenate([[prev_v], p.v])
    a = np.concatenate([[prev_a], p.accel])
    return bool(
        np.all(np.abs(np.diff(v)) <= limits.a_max * p.dt * (1 + 1e-6) + 1e-12)
        and np.all(np.abs(np.diff(a)) <= limits.j_max * p.dt * (1 + 1e-6) + 1e-9)
    )


def run_robot(
    name: str,
    urdf: Path | None,
    commands: int,
    seed: int,
    own_fraction: float,
    chunk: int,
    out: Path,
    streak: int,
) -> dict:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        base = load_robot_spec(urdf)
    rng = np.random.default_rng(seed)
    totals = {
        "commands": 0,
        "commands_own_limits": 0,
        "commands_extreme_limits": 0,
        "samples": 0,
        "exceptions": 0,
        "violations": 0,
        "fd_violations": 0,
        "limit_sets_accepted": 0,
        "limit_sets_refused": 0,
        "ruckig_errors": 0,
        "braking_fallbacks": 0,
        "fallbacks": 0,
        "invalid_inputs": 0,
    }
    first_exception: str | None = None
    first_violation: dict | None = None
    t0 = time.perf_counter()
    i = 0
    while i < commands:
        own = rng.uniform() < own_fraction
        spec = base
        if not own:
            for _ in range(100):
                spec = _extreme_spec(base, rng)
                try:
                    Limiter(spec)
                    break
                except ConfigError:
                    totals["limit_sets_refused"] += 1
            else:
                spec = base
                own = True
        limiter = Limiter(spec)
        totals["limit_sets_accepted"] += int(not own)
        prev_v = prev_a = 0.0
        n = min(streak, commands - i)
        for j in range(n):
            cmd = _command(rng, spec, i + j)
            try:
                p = limiter.step_raw(*cmd) if (i + j) % 1000 != 999 else limiter.stop_profile()
            except Exception:
                totals["exceptions"] += 1
                if first_exception is None:
                    first_exception = f"{cmd!r}: {traceback.format_exc(limit=-3)}"
                limiter = Limiter(spec)
                prev_v = prev_a = 0.0
                continue
            bad = int(np.count_nonzero(violation_mask(p, limiter.limits)))
            totals["violations"] += bad
            if bad and first_violation is None:
                first_violation = {"command": list(cmd), "limits": asdict(limiter.limits)}
            if not _fd_ok(prev_v, prev_a, p, limiter.limits):
                totals["fd_violations"] += 1
            prev_v, prev_a = float(p.v[-1]), float(p.accel[-1])
            totals["samples"] += p.n
        for key in ("ruckig_errors", "braking_fallbacks", "fallbacks", "invalid_inputs"):
            totals[key] += getattr(limiter.stats, key, 0)
        totals["commands"] += n
        totals["commands_own_limits" if own else "commands_extreme_limits"] += n
        i += n
        if i % chunk < n or i >= commands:
            _write(out / f"{name}.json", name, totals, first_exception, first_violation, t0, commands, seed)
    return _write(out / f"{name}.json", name, totals, first_exception, first_violation, t0, commands, seed)


def _write(
    path: Path, name: str, totals: dict, exc: str | None, viol: dict | None, t0: float, target: int, seed: int
) -> dict:
    wall = time.perf_counter() - t0
    record = {
        "robot": name,
        "target_commands": target,
        "seed": seed,
        **totals,
        "wall_s": round(wall, 1),
        "commands_per_s": round(totals["commands"] / wall, 1) if wall > 0 else None,
        "first_exception": exc,
        "first_violation": viol,
        "cpu": cpu_model(),
        "python": sys.version.split()[0],
        "code_sha": _START_SHA,
        "done": totals["commands"] >= target,
    }
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(record, indent=1))
    tmp.replace(path)
    return record


def _code_sha() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short=12", "HEAD"],
            capture_output=True,
            text=True,
            cwd=Path(__file__).parent,
            check=False,
        )
    except OSError:
        return None
    return out.stdout.strip() or None


_START_SHA = _code_sha()  # the commit the limiter was imported from (HEAD may move while a run goes on)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--commands", type=int, default=1_000_000, help="commands per robot")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--own-fraction", type=float, default=0.5, help="share of streams with own limits")
    parser.add_argument("--streak", type=int, default=200, help="commands per limit set")
    parser.add_argument("--chunk", type=int, default=20_000, help="progress written every CHUNK commands")
    parser.add_argument("--robots", default=None, help="comma-separated subset of robot names")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/limiter_adversarial"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    wanted = set(args.robots.split(",")) if args.robots else None
    summary = {}
    for k, (name, urdf) in enumerate(_robots()):
        if wanted is not None and name not in wanted:
            continue
        rec = run_robot(
            name, urdf, args.commands, args.seed + k, args.own_fraction, args.chunk, args.out, args.streak
        )
        summary[name] = {
            key: rec[key]
            for key in (
                "commands",
                "samples",
                "exceptions",
                "violations",
                "fd_violations",
                "limit_sets_accepted",
                "limit_sets_refused",
                "braking_fallbacks",
                "commands_per_s",
            )
        }
        print(
            f"{name}: {rec['commands']} commands, {rec['samples']} samples, {rec['exceptions']} exceptions, "
            f"{rec['violations']} violations, {rec['fd_violations']} fd violations, "
            f"{rec['braking_fallbacks']} braking fallbacks, {rec['commands_per_s']} commands/s",
            flush=True,
        )
    if wanted is None:
        (args.out / "summary.json").write_text(json.dumps(summary, indent=1))
    bad = any(r["exceptions"] or r["violations"] or r["fd_violations"] for r in summary.values())
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
