"""CPU time per decision, part by part, of two checkouts side by side (e.g. a base commit against this one).

    git worktree add --detach ../wt-base <base-commit>
    python benchmarks/decision_cost/decision_cost.py --old-tree ../wt-base --variant vlfm --episodes 3 \
        --max-steps 100 --rounds 2 --out benchmarks/results/decision_cost/vlfm.json

Runs `benchmarks/episode_profile/episode_profile.py` (this checkout's copy: the same sampler and part
names for both sides) once per side and round, in a fresh process whose `PYTHONPATH` is that side's
checkout, old and new alternating (old, new, new, old, ...) so that a change of load on a shared machine
favours neither. Per side: CPU ms per decision of every part (summed over rounds and episodes) and of the
whole episode, the decisions and stop reasons (which must match), and the number of
`robot_nav.paths.shared_dir()` calls of one episode (`shared_dir_calls`).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve()
PROFILE = HERE.parents[1] / "episode_profile" / "episode_profile.py"

# one episode with robot_nav.paths.shared_dir counted (run inside the side's checkout)
COUNT = """
import sys, robot_nav.paths as p
n = [0]
orig = p.shared_dir
def counted():
    n[0] += 1
    return orig()
p.shared_dir = counted
import robot_nav.scenes.registry as r
r.shared_dir = counted
from robot_nav.harness.config import RunConfig
from robot_nav.harness.evaluate import EvalConfig, episode_seed, selected_episodes
from robot_nav.harness.run import execute_run
from robot_nav.sim.config import SimConfig
from robot_nav.tasks.splits import find_episode, split_scene_hash
split, variant, steps = sys.argv[1], sys.argv[2], int(sys.argv[3])
e = selected_episodes(EvalConfig(split=split, episodes=1, task="r2r"))[0]
ep = find_episode(split, e.episode_id)
cfg = RunConfig(episode_id=e.episode_id, split=split, variant=variant, max_steps=steps,
                seed=episode_seed(split, e.episode_id, variant, 0), sim=SimConfig(render_segmentation=False))
res = execute_run(cfg, ep, split_scene_hash(split, ep.scene_id))
print(n[0], res.steps)
"""


def _env(tree: Path) -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=str(tree), OMP_NUM_THREADS="1")
    return env


def _profile(tree: Path, args: argparse.Namespace, out: Path) -> dict:
    cmd = [sys.executable, str(PROFILE), "--variants", args.variant, "--split", args.split]
    cmd += ["--episodes", str(args.episodes), "--max-steps", str(args.max_steps), "--out", str(out)]
    subprocess.run(cmd, cwd=tree, env=_env(tree), check=True, stdout=subprocess.DEVNULL)
    return json.loads(out.read_text())["variants"][args.variant]


def _shared_dir_calls(tree: Path, args: argparse.Namespace) -> dict:
    cmd = [sys.executable, "-c", COUNT, args.split, args.variant, str(args.max_steps)]
    res = subprocess.run(cmd, cwd=tree, env=_env(tree), check=True, capture_output=True, text=True)
    calls, steps = res.stdout.split()[-2:]
    return {"calls": int(calls), "decisions": int(steps)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--old-tree", type=Path, required=True, help="checkout of the old code")
    ap.add_argument("--new-tree", type=Path, default=HERE.parents[2], help="default: this checkout")
    ap.add_argument("--variant", default="vlfm")
    ap.add_argument("--split", default="val_seen")
    ap.add_argument("--episodes", type=int, default=3, help="first N episodes of the eval selection")
    ap.add_argument("--max-steps", type=int, default=100)
    ap.add_argument("--rounds", type=int, default=2, help="profile runs per side (alternating)")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(args.new_tree))
    from robot_nav.machine import cpu_model

    trees = {"old": args.old_tree.resolve(), "new": args.new_tree.resolve()}
    sides: dict[str, dict] = {s: {"parts_cpu_s": {}, "episode_cpu_s": 0.0, "decisions": 0} for s in trees}
    outcomes: dict[str, list] = {"old": [], "new": []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            for side in ("old", "new") if r % 2 == 0 else ("new", "old"):
                res = _profile(trees[side], args, Path(tmp) / f"{side}{r}.json")
                acc = sides[side]
                for ep in res["episodes"]:
                    for k, v in ep["parts_cpu_s"].items():
                        acc["parts_cpu_s"][k] = acc["parts_cpu_s"].get(k, 0.0) + v
                    acc["episode_cpu_s"] += ep["episode_cpu_s"]
                    acc["decisions"] += ep["decisions"]
                    if r == 0:
                        outcomes[side].append([ep["episode_id"], ep["decisions"], ep["stop_reason"]])
                print(side, r, round(acc["episode_cpu_s"], 2), flush=True)
    result: dict[str, object] = {
        "command": "python " + " ".join(sys.argv),
        "cpu_model": cpu_model(),
        "variant": args.variant,
        "split": args.split,
        "episodes": args.episodes,
        "max_steps": args.max_steps,
        "rounds": args.rounds,
        "trees": {k: str(v) for k, v in trees.items()},
        "note": "CPU ms per decision (thread CPU clock of the episode, one torch thread), summed over "
        "rounds and episodes; old and new alternate; the machine may be shared with other jobs",
    }
    for side, acc in sides.items():
        n = max(acc["decisions"], 1)
        result[side] = {
            "decisions": acc["decisions"],
            "cpu_ms_per_decision": round(1000 * acc["episode_cpu_s"] / n, 2),
            "parts_cpu_ms_per_decision": {k: round(1000 * v / n, 2) for k, v in acc["parts_cpu_s"].items()},
            "outcomes": outcomes[side],
            "shared_dir_calls": _shared_dir_calls(trees[side], args),
        }
    old, new = result["old"], result["new"]  # type: ignore[assignment]
    result["speedup"] = round(old["cpu_ms_per_decision"] / new["cpu_ms_per_decision"], 3)
    result["part_speedup"] = {
        k: round(v / new["parts_cpu_ms_per_decision"][k], 2)
        for k, v in old["parts_cpu_ms_per_decision"].items()
        if new["parts_cpu_ms_per_decision"].get(k, 0) > 0
    }
    result["outcomes_identical"] = old["outcomes"] == new["outcomes"]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: result[k] for k in ("speedup", "part_speedup", "outcomes_identical")}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
