"""Where the CPU time of a whole episode goes, per variant: one episode per variant in a fresh process.

    python benchmarks/episode_profile/episode_profile.py --variants frontier,vlfm,vistav2 --episodes 1 \
        --max-steps 500 --out benchmarks/results/episode_profile/profile.json

Every variant runs in its own child process (spawn), so that the first part of the breakdown is what a
fresh eval worker pays before its first episode: interpreter start + imports (`process_start_s`: CPU time
of the process when the harness is imported) and loading the learned parts (`model_loading_s`: the
component registry's loads). The episode itself (`robot_nav.harness.run.execute_run`, eval settings: no
segmentation, scan matching on) then runs under a CPU-time sampling profiler (`CpuSampler`: every 4 ms the
thread's CPU clock is read and the CPU time since the last sample is charged to the innermost function of
the stack that names a part; `other` is the rest of the episode: harness, metrics, the stop rule):

    render         SimRobot._render (TinyRenderer)       physics       SimRobot._step_physics (+ contacts)
    scene_loading  SimRobot.connect + scene resolution (PyBullet world, meshes)
    sim_other      SimRobot.observe/apply minus those    scan_matching ScanMatcher.correct
    mapping        Mapper.update
    reasoner_vision  the patch encoder + alignment of the observation (LanguageScorer.align)
    reasoner_text  TextEncoder.encode (instruction phrases)  reasoner_map  the rest of LanguageReasoner.update
    model_loading  the sentence encoder's lazy load (inside the first episode)
    planner        Agent._plan minus the imagination term
    world_model    WorldModel.rollout + VAE encoding of the context frames
    i2v            ImaginationTerm._value_maps (alignment of imagined frames, cues, head, splat, fusion)
    imagination_other  the rest of ImaginationTerm.score (pre-rank, resizing, debug copies)
    recording      AgentRecorder (0 in an eval: it records nothing)

A sampler has almost no overhead (cProfile's per-call hook tripled the CPU time of a frontier episode
here and inflated the Python-heavy planner); `episode_cpu_s` is the process CPU time of the episode, the
public per-decision wall timings (`StepInfo.timings`, the imagination term's rollout_s / i2v_s) are
reported beside it (wall time: inflated when the machine is shared).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import platform
import sys
import threading
import time
from pathlib import Path

from robot_nav.machine import cpu_model

# (file suffix, function) -> part; a sample goes to the innermost frame of its stack that is listed here
PARTS: dict[tuple[str, str], str] = {
    ("sim/sim_robot.py", "connect"): "scene_loading",
    ("scenes/registry.py", "resolve_scene_and_spec"): "scene_loading",
    ("sim/sim_robot.py", "_render"): "render",
    ("sim/sim_robot.py", "_step_physics"): "physics",
    ("sim/sim_robot.py", "observe"): "sim_other",
    ("sim/sim_robot.py", "apply"): "sim_other",
    ("sim/sim_robot.py", "reset"): "sim_other",
    ("mapping/scan_match.py", "correct"): "scan_matching",
    ("mapping/mapper.py", "update"): "mapping",
    ("language/prior.py", "update"): "reasoner_map",
    ("language/vision.py", "align"): "vision",
    ("language/text.py", "encode"): "reasoner_text",
    ("language/text.py", "_load"): "model_loading",
    ("imagination/rollout.py", "rollout"): "world_model",
    ("agent/imagination_term.py", "context_latents"): "world_model",
    ("agent/imagination_term.py", "_value_maps"): "i2v",
    ("agent/imagination_term.py", "score"): "imagination_other",
    ("agent/agent.py", "_plan"): "planner",
    ("agent/agent.py", "_retry_blocked"): "planner",
    ("viz/agent_view.py", "log_decision"): "recording",
    ("viz/agent_view.py", "log_static"): "recording",
    ("harness/run.py", "execute_run"): "other",
}
PART_NAMES = (
    "model_loading",
    "scene_loading",
    "render",
    "physics",
    "sim_other",
    "scan_matching",
    "mapping",
    "reasoner_text",
    "reasoner_vision",
    "reasoner_map",
    "planner",
    "world_model",
    "i2v",
    "imagination_other",
    "recording",
    "other",
)


class CpuSampler:
    """Samples the stack of one thread every `interval` seconds and charges the CPU time that thread used
    since the previous sample (its POSIX thread CPU clock) to the part of the innermost listed frame."""

    def __init__(self, thread_id: int, interval: float = 0.004) -> None:
        self.thread_id = thread_id
        self.interval = interval
        self.clock = time.pthread_getcpuclockid(thread_id)
        self.parts: dict[str, float] = dict.fromkeys(PART_NAMES, 0.0)
        self.outside = 0.0  # CPU time outside execute_run
        self.samples = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _part(self, frame: object) -> str | None:
        chain = []  # listed parts, innermost first
        f = frame
        while f is not None:
            code = f.f_code  # type: ignore[attr-defined]
            fn = code.co_filename.replace(os.sep, "/")
            for (suffix, name), part in PARTS.items():
                if code.co_name == name and fn.endswith(suffix):
                    chain.append(part)
            f = f.f_back  # type: ignore[attr-defined]
        if not chain:
            return None
        if chain[0] == "vision":  # the patch encoder: the reasoner's (the observation) or the I2V's
            outer = [p for p in chain[1:] if p in ("i2v", "imagination_other", "reasoner_map")]
            return "reasoner_vision" if not outer or outer[0] == "reasoner_map" else outer[0]
        return chain[0]

    def _run(self) -> None:
        last = time.clock_gettime(self.clock)
        while not self._stop.wait(self.interval):
            frame = sys._current_frames().get(self.thread_id)
            now = time.clock_gettime(self.clock)
            used, last = now - last, now
            part = self._part(frame) if frame is not None else None
            self.samples += 1
            if part is None:
                self.outside += used
            else:
                self.parts[part] += used

    def __enter__(self) -> CpuSampler:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


def _child(variant: str, episode_ids: list[str], split: str, max_steps: int, queue: object) -> None:
    cpu_start = time.process_time()  # interpreter start + this module's imports so far
    import torch

    torch.set_num_threads(1)
    from robot_nav.harness.components import ComponentRegistry
    from robot_nav.harness.config import RunConfig
    from robot_nav.harness.evaluate import episode_seed
    from robot_nav.harness.run import RunHooks, execute_run
    from robot_nav.sim.config import SimConfig
    from robot_nav.tasks.splits import find_episode, split_scene_hash

    cpu_import = time.process_time()
    registry = ComponentRegistry()
    from robot_nav.agent.agent import variant_config
    from robot_nav.harness.components import variant_requirements

    for comp in variant_requirements(variant_config(variant)):
        registry.load(comp, variant)
    registry.load("reasoner", variant)  # every variant grounds its stop rule with it
    cpu_models = time.process_time()
    rows = []
    for eid in episode_ids:
        ep = find_episode(split, eid)
        seed = episode_seed(split, eid, variant, 0)
        cfg = RunConfig(
            episode_id=eid,
            split=split,
            variant=variant,
            seed=seed,
            max_steps=max_steps,
            sim=SimConfig(render_segmentation=False),
        )
        steps: list[dict[str, float]] = []

        def on_step(_ctx: object, info: object, steps: list = steps) -> None:
            t = info.timings  # type: ignore[attr-defined]
            row = {
                "mapping": t.mapping_s,
                "reasoner": t.reasoner_s,
                "planning": t.planning_s,
                "scoring": t.scoring_s,
                "total": t.total_s,
                "rollout": 0.0,
                "i2v": 0.0,
            }
            for d in info.term_debug:  # type: ignore[attr-defined]
                if d is not None and hasattr(d, "rollout_s"):
                    row["rollout"] += d.rollout_s
                    row["i2v"] += d.i2v_s
            steps.append(row)

        hooks = RunHooks(on_step=on_step)
        c0 = time.process_time()
        with CpuSampler(threading.get_ident()) as sampler:
            result = execute_run(
                cfg, ep, split_scene_hash(split, ep.scene_id), hooks=hooks, components=registry
            )
        cpu_episode = time.process_time() - c0
        parts = {k: round(v, 3) for k, v in sampler.parts.items()}
        total = sum(sampler.parts.values())
        n = len(steps)
        per_dec = {k: round(sum(s[k] for s in steps) / max(n, 1), 5) for k in steps[0]} if steps else {}
        rows.append(
            {
                "episode_id": eid,
                "decisions": result.steps,
                "stop_reason": result.stop_reason,
                "success": None if result.metrics is None else result.metrics.success,
                "episode_cpu_s": round(cpu_episode, 3),
                "sampled_cpu_s": round(total, 3),
                "samples": sampler.samples,
                "parts_cpu_s": parts,
                "parts_share": {k: round(v / total, 4) for k, v in sampler.parts.items()} if total else {},
                "cpu_s_per_decision": {
                    k: round(v / max(result.steps, 1), 5) for k, v in sampler.parts.items()
                },
                "per_decision_wall_timings_s": per_dec,
            }
        )
    queue.put(
        {  # type: ignore[attr-defined]
            "variant": variant,
            "process_start_s": round(cpu_import, 3),
            "process_start_before_imports_s": round(cpu_start, 3),
            "model_loading_s": round(cpu_models - cpu_import, 3),
            "episodes": rows,
        }
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--variants", default="frontier,vlfm,vistav2")
    ap.add_argument("--split", default="val_seen")
    ap.add_argument("--episodes", type=int, default=1, help="first N episodes of the eval selection")
    ap.add_argument("--max-steps", type=int, default=60)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/episode_profile/profile.json"))
    args = ap.parse_args(argv)
    from robot_nav.harness.evaluate import EvalConfig, selected_episodes

    eps = selected_episodes(EvalConfig(split=args.split, episodes=args.episodes, task="r2r"))
    ids = [e.episode_id for e in eps]
    ctx = multiprocessing.get_context("spawn")
    out: dict[str, object] = {
        "command": "python " + " ".join(sys.argv),
        "cpu": platform.processor() or platform.machine(),
        "cpu_model": cpu_model(),
        "split": args.split,
        "max_steps": args.max_steps,
        "episode_ids": ids,
        "note": "CPU seconds (thread CPU clock, one torch thread); the machine is shared: CPU time and "
        "shares are robust to load, wall time is not",
        "variants": {},
    }
    for v in args.variants.split(","):
        q = ctx.Queue()
        proc = ctx.Process(target=_child, args=(v, ids, args.split, args.max_steps, q))
        proc.start()
        res = q.get()
        proc.join()
        out["variants"][v] = res  # type: ignore[index]
        print(json.dumps(res, indent=1), flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    sys.exit(main())
