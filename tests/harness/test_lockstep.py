"""Lockstep evaluation (`robot_nav.harness.lockstep`, `robot-nav eval --batch N`): the batcher gathers the
rollouts of all live episode threads; an eval with --batch gives the same records, field by field, as the
episode-at-a-time path.

    python -m pytest tests/harness/test_lockstep.py -q            # fast ones
    python -m pytest tests/harness/test_lockstep.py -q -m slow    # vistav2 records: batch 3 vs one at a time
"""

from __future__ import annotations

import json
import threading
from pathlib import Path

import pytest

from robot_nav.errors import ConfigError
from robot_nav.harness.evaluate import RESULTS_FILE, EvalConfig, batches_of, run_eval
from robot_nav.harness.lockstep import RolloutBatcher, run_lockstep


class _CountingModel:
    """A world model stand-in: rollout_many returns each request doubled and remembers the batch sizes."""

    def __init__(self) -> None:
        self.sizes: list[int] = []

    def rollout_many(self, requests: list[int]) -> list[int]:
        self.sizes.append(len(requests))
        return [2 * r for r in requests]


def test_batcher_runs_one_batch_when_every_live_thread_is_parked() -> None:
    model = _CountingModel()
    b = RolloutBatcher(model)
    n = 4
    for _ in range(n):
        b.enter()
    out: dict[int, list[int]] = {}

    def episode(i: int) -> None:
        try:
            out[i] = [b.rollout(10 * i + step) for step in range(3)]  # three imagination steps
        finally:
            b.leave()

    threads = [threading.Thread(target=episode, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=30)
    assert out == {i: [20 * i, 20 * i + 2, 20 * i + 4] for i in range(n)}
    assert model.sizes == [4, 4, 4]  # lockstep: every step of every episode in one call
    assert b.stats.calls == 12 and b.stats.batches == 3


def test_a_finished_episode_does_not_hold_back_the_others() -> None:
    model = _CountingModel()
    b = RolloutBatcher(model)
    b.enter()
    b.enter()
    res: list[int] = []

    def long_episode() -> None:
        try:
            res.extend(b.rollout(s) for s in range(3))
        finally:
            b.leave()

    t = threading.Thread(target=long_episode)
    t.start()
    b.rollout(100)  # the short episode: one imagination step, then it ends
    b.leave()
    t.join(timeout=30)
    assert res == [0, 2, 4] and sum(model.sizes) == 4 and model.sizes[0] == 2


def test_a_failing_batch_raises_in_every_parked_episode() -> None:
    class Broken:
        def rollout_many(self, requests):
            raise RuntimeError("boom")

    b = RolloutBatcher(Broken())
    b.enter()
    with pytest.raises(RuntimeError, match="boom"):
        b.rollout(1)


def test_run_lockstep_keeps_at_most_batch_items_running_and_yields_all() -> None:
    lock = threading.Lock()
    live, peak = [0], [0]

    def run_one(item: int, registry: object) -> int:
        with lock:
            live[0] += 1
            peak[0] = max(peak[0], live[0])
        threading.Event().wait(0.01)
        with lock:
            live[0] -= 1
        return item * item

    got = dict(run_lockstep(list(range(7)), run_one, batch=3))
    assert got == {i: i * i for i in range(7)}
    assert 1 <= peak[0] <= 3
    with pytest.raises(ConfigError, match="batch"):
        list(run_lockstep([1], run_one, batch=0))


def test_batches_of_and_batch_validation(tmp_path: Path) -> None:
    assert [len(b) for b in batches_of(list(range(7)), 3)] == [3, 3, 1]
    with pytest.raises(ConfigError, match="--batch"):
        EvalConfig(out_dir=tmp_path, batch=0)


def _records(out: Path) -> list[dict]:
    recs = [json.loads(x) for x in (out / RESULTS_FILE).read_text().splitlines()]
    return sorted(recs, key=lambda r: (r["episode_id"], r["variant"]))


# per-run timing fields (wall clock), not results
TIMING = {"step_times", "latency", "latency_parts", "wall_time_s", "realtime"}


def _text(value: object) -> str:
    """A record field as JSON text, without the imagination term's timings (rollout_s, i2v_s)."""
    if isinstance(value, dict) and "rollout_s" in value:
        value = {k: v for k, v in value.items() if k not in ("rollout_s", "i2v_s")}
    return json.dumps(value, sort_keys=True)


@pytest.mark.slow
def test_lockstep_eval_records_equal_the_episode_at_a_time_records(tmp_path: Path) -> None:
    import torch

    from tests.harness.test_eval import fresh_episodes

    torch.set_num_threads(1)  # what an eval worker uses
    eps = fresh_episodes(3, 0)
    kw = dict(
        split="val_unseen",
        variants=("vistav2", "vlfm"),
        episodes=len(eps),
        workers=0,
        max_steps=26,
        progress=False,
        episode_list=eps,
    )
    run_eval(EvalConfig(out_dir=tmp_path / "one", **kw))
    run_eval(EvalConfig(out_dir=tmp_path / "lock", batch=3, **kw))
    one, lock = _records(tmp_path / "one"), _records(tmp_path / "lock")
    assert len(one) == len(lock) == 6
    assert all(r["status"] == "ok" for r in one + lock), [r.get("error") for r in one + lock]
    imagined = 0
    for a, b in zip(one, lock, strict=True):
        assert set(a) == set(b)
        for key in sorted(set(a) - TIMING):
            # JSON text: NaN fields (e.g. an unused target gap) compare equal to themselves
            assert _text(a[key]) == _text(b[key]), (a["episode_id"], a["variant"], key)
        imagined += (a.get("imagination") or {}).get("decisions", 0) or 0
    assert imagined > 0  # the world model ran (the comparison covers rollouts, not only the spin)


@pytest.mark.slow
def test_pool_batches_and_in_process_batches_give_the_episode_at_a_time_records(tmp_path: Path) -> None:
    from tests.harness.test_eval import fresh_episodes

    eps = fresh_episodes(2, 1)
    kw = dict(
        split="val_unseen",
        variants=("frontier",),
        episodes=len(eps),
        max_steps=6,
        progress=False,
        grounding=False,
        episode_list=eps,
    )
    run_eval(EvalConfig(out_dir=tmp_path / "one", workers=1, **kw))
    run_eval(EvalConfig(out_dir=tmp_path / "pool", workers=1, batch=2, **kw))  # batches of 2 and 1
    one, pool = _records(tmp_path / "one"), _records(tmp_path / "pool")
    assert [r["episode_id"] for r in one] == [r["episode_id"] for r in pool] and len(one) == 3
    for a, b in zip(one, pool, strict=True):
        assert {k: _text(v) for k, v in a.items() if k not in TIMING} == {
            k: _text(v) for k, v in b.items() if k not in TIMING
        }
