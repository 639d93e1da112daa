"""Cost of one limiter step (microseconds), printed as JSON.

    python benchmarks/latency/limiter_cost.py [--robot URDF] [--steps 2000]

Measures `Limiter.step` on random feasible actions (kappa = 1, 10 samples per step), on a stream with
full-scale sign flips, and `action_to_twist` alone. One process, one core; wall-clock per call.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import time
import warnings

import numpy as np

from robot_nav.robot import Action, Limiter, action_to_twist, load_robot_spec


def _time_calls(fn, items) -> list[float]:
    out = []
    for item in items:
        t0 = time.perf_counter()
        fn(item)
        out.append((time.perf_counter() - t0) * 1e6)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default=None)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = load_robot_spec(args.robot)
    rng = np.random.default_rng(args.seed)
    dt = 0.1
    actions = []
    for _ in range(args.steps):
        r = spec.v_max * dt * math.sqrt(rng.uniform())
        a = rng.uniform(-math.pi, math.pi)
        actions.append(Action(r * math.cos(a), r * math.sin(a), rng.uniform(-1, 1) * spec.omega_max * dt))
    flips = [
        Action((-1) ** i * spec.v_max * dt, 0.0, (-1) ** (i // 2) * spec.omega_max * dt)
        for i in range(args.steps)
    ]
    limiter = Limiter(spec, control_dt=dt)
    for a in actions[:50]:  # warm-up
        limiter.step(a)
    result = {
        "robot": spec.name,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "steps": args.steps,
        "samples_per_step": round(dt / limiter.sample_dt),
    }
    for name, stream in (("random_feasible", actions), ("sign_flips", flips)):
        limiter.reset()
        t = _time_calls(limiter.step, stream)
        result[f"step_us_{name}"] = {"median": statistics.median(t), "p95": float(np.percentile(t, 95))}
    t = _time_calls(lambda a: action_to_twist(a, spec, dt), actions)
    result["action_to_twist_us"] = {"median": statistics.median(t), "p95": float(np.percentile(t, 95))}
    result["fallbacks"] = limiter.stats.fallbacks
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
