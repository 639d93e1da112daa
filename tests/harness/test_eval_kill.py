"""kill -9 in the middle of `robot-nav eval`, rerun: no episode lost, none duplicated, the summary identical
(timing fields aside) to an uninterrupted run.

Every eval runs in a fresh subprocess (same interpreter, same thread settings), on episodes generated on the
smallest procedural val_unseen scene, frontier without the language model, a few decisions per episode.
The eval is SIGKILLed (its whole process group: main process and pool workers) as soon as its first result
line is on disk; a torn half line is then appended as if the kill had hit mid-write.

    python -m pytest tests/harness/test_eval_kill.py -q              # in-process eval (--workers 0)
    python -m pytest tests/harness/test_eval_kill.py -q -m slow      # also with a 2-worker process pool
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from robot_nav.harness.evaluate import RESULTS_FILE, SUMMARY_FILE, read_results

_SCRIPT = r"""
import sys
from pathlib import Path

from robot_nav.harness.evaluate import EvalConfig, run_eval
from robot_nav.scenes.registry import list_scenes, load_named_spec
from robot_nav.tasks.generate import GenerationConfig, generate_scene_episodes

def main():
    out, workers, steps = Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
    procedural = [s for s in list_scenes("val_unseen") if s.source == "procedural"]
    scenes = sorted(procedural, key=lambda s: s.area_m2)
    gen = GenerationConfig(episodes_per_scene=3, objectnav_per_scene=1)
    eps = tuple(generate_scene_episodes(load_named_spec(scenes[0].name), "val_unseen", gen))
    cfg = EvalConfig(
        split="val_unseen", variants=("frontier",), episodes=len(eps), out_dir=out, workers=workers,
        max_steps=steps, progress=False, grounding=False, episode_list=eps,
    )
    res = run_eval(cfg)
    print(f"RESULT {res.n_pairs} {res.n_run} {res.n_skipped} {res.n_failed}")


if __name__ == "__main__":  # the spawn context of the pool re-imports this file
    main()
"""

N_PAIRS = 4  # 3 R2R-style + 1 object-goal episode, one variant
STEPS = 12  # [decisions] per episode: long enough to kill between episodes, short enough to be fast
TIMING = {"step_times", "latency", "wall_time_s", "notes"}


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.update(OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONHASHSEED="0")
    return env


def _run(out: Path, workers: int, script: Path) -> tuple[int, int, int, int]:
    p = subprocess.run(
        [sys.executable, str(script), str(out), str(workers), str(STEPS)],
        capture_output=True,
        text=True,
        timeout=300,
        env=_env(),
    )
    assert p.returncode == 0, p.stderr[-3000:]
    line = next(x for x in p.stdout.splitlines() if x.startswith("RESULT"))
    a, b, c, d = (int(v) for v in line.split()[1:])
    return a, b, c, d


def _complete_lines(path: Path) -> int:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return 0
    return data.count(b"\n")


def _strip_summary(x):
    """The summary without timing fields (latency, wall times) and the output directory."""
    if isinstance(x, dict):
        return {
            k: _strip_summary(v)
            for k, v in x.items()
            if k not in ("step_latency_s", "episode_wall_time_s", "out_dir", "workers")
        }
    if isinstance(x, list):
        return [_strip_summary(v) for v in x]
    return x


def _records(out: Path) -> list[dict]:
    return [json.loads(x) for x in (out / RESULTS_FILE).read_text().splitlines()]


@pytest.mark.parametrize("workers", [0, pytest.param(2, marks=pytest.mark.slow)])
def test_kill_9_mid_eval_then_rerun_loses_and_duplicates_nothing(tmp_path: Path, workers: int) -> None:
    script = tmp_path / "eval_script.py"
    script.write_text(_SCRIPT)
    ref, out = tmp_path / "reference", tmp_path / "killed"

    # the eval that gets killed: SIGKILL its process group once the first result line is on disk
    proc = subprocess.Popen(
        [sys.executable, str(script), str(out), str(workers), str(STEPS)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=_env(),
        start_new_session=True,
    )
    results = out / RESULTS_FILE
    deadline = time.monotonic() + 240
    try:
        while _complete_lines(results) < 1:
            assert proc.poll() is None, "the eval ended before writing a result line"
            assert time.monotonic() < deadline, "no result line within 240 s"
            time.sleep(0.01)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    n_before = _complete_lines(results)
    assert 1 <= n_before < N_PAIRS, f"the kill came too late ({n_before} of {N_PAIRS} done)"
    with open(results, "ab") as fh:  # as if the kill had hit in the middle of writing the next record
        fh.write(b'{"version":1,"split":"val_unseen","episode_id":"torn')
    assert len(read_results(results)) == n_before

    # rerun: only the missing pairs run; then the uninterrupted reference
    n_pairs, n_run, n_skipped, n_failed = _run(out, workers, script)
    assert (n_pairs, n_run, n_skipped, n_failed) == (N_PAIRS, N_PAIRS - n_before, n_before, 0)
    assert _run(ref, workers, script) == (N_PAIRS, N_PAIRS, 0, 0)

    killed, full = _records(out), _records(ref)  # every line parses (the torn one was cut off)
    keys = [(r["episode_id"], r["variant"]) for r in killed]
    assert len(keys) == len(set(keys)) == N_PAIRS  # none lost, none duplicated
    assert {k for k in keys} == {(r["episode_id"], r["variant"]) for r in full}
    strip = lambda r: {k: v for k, v in r.items() if k not in TIMING}  # noqa: E731
    by_key = {(r["episode_id"], r["variant"]): strip(r) for r in full}
    for r in killed:
        assert strip(r) == by_key[(r["episode_id"], r["variant"])], r["episode_id"]
    s_killed = json.loads((out / SUMMARY_FILE).read_text())
    s_full = json.loads((ref / SUMMARY_FILE).read_text())
    assert _strip_summary(s_killed) == _strip_summary(s_full)
