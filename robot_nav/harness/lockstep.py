"""Lockstep evaluation: several episodes in one process, their world-model rollouts batched across episodes.

    records = list(run_lockstep(jobs, run_one, batch=8))      # the eval harness: `robot-nav eval --batch 8`

Up to `batch` episodes run at once, each in its own thread of this process (an episode's sim, mapping,
reasoner and planner are Python + NumPy + PyBullet; torch releases the GIL inside its kernels). Every
episode gets its own agent components (`episode_components`): a fresh language reasoner on the shared
scorer, and an imagination term (`ImaginationTerm.with_world_model`) whose world model is a
`BatchedWorldModel`. A `BatchedWorldModel.rollout` call parks its thread in the variant's `RolloutBatcher`;
when every live episode thread of that world model is parked there (or has finished), the last one to
arrive runs all parked requests as one `WorldModel.rollout_many` call (all episodes' candidates x samples
in one denoising pass) and wakes the others. So the episodes advance in lockstep from one imagination step
to the next, without a global decision barrier.

Results equal the episode-at-a-time path: each episode keeps its own noise generator (the term seeds its
own per episode), its own context and text, and `rollout_many` computes every per-episode part at the same
batch size as a lone rollout; what remains batch-size dependent is the denoiser's GEMMs, and those are
bit-identical here (tests/harness/test_lockstep.py compares the records field by field). The sentence
encoder's cache is shared: a phrase's embedding depends in its last bits (~1e-7) on the batch it was first
encoded in, so the eval resets every episode's language components in episode order before its thread
starts (`run_lockstep(prepare=...)`), which fills the cache as the episode-at-a-time path does.
"""

from __future__ import annotations

import dataclasses
import queue
import threading
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

from robot_nav.errors import ConfigError
from robot_nav.harness.components import ComponentRegistry, shared_components
from robot_nav.harness.config import ImaginationOptions

T = TypeVar("T")
R = TypeVar("R")


@dataclass
class BatchStats:
    """What a batcher did: rollout calls, batched calls and their sizes (for benchmarks and logs)."""

    calls: int = 0  # [-] rollout requests
    batches: int = 0  # [-] rollout_many calls
    sizes: list[int] = field(default_factory=list)  # [requests] per batched call

    @property
    def mean_batch(self) -> float:
        return self.calls / self.batches if self.batches else 0.0


class _Call:
    __slots__ = ("done", "error", "request", "result")

    def __init__(self, request: Any) -> None:
        self.request = request
        self.result: Any = None
        self.error: BaseException | None = None
        self.done = False


class RolloutBatcher:
    """Gathers the rollout requests of the live episode threads of one world model and runs them together.

    A thread `enter()`s before its episode and `leave()`s after it; `rollout(request)` blocks until the
    request was run. A batch runs as soon as the number of parked requests equals the number of live
    threads (the thread that completes it runs `world_model.rollout_many` and wakes the rest). A thread that
    never entered runs alone when nothing else is live."""

    def __init__(self, world_model: Any) -> None:
        self.world_model = world_model
        self._cv = threading.Condition()
        self._live = 0
        self._pending: list[_Call] = []
        self.stats = BatchStats()

    def enter(self) -> None:
        with self._cv:
            self._live += 1

    def leave(self) -> None:
        with self._cv:
            self._live -= 1
            self._run_if_all_parked()

    def rollout(self, request: Any) -> Any:
        call = _Call(request)
        with self._cv:
            self._pending.append(call)
            self._run_if_all_parked()
            while not call.done:
                self._cv.wait()
        if call.error is not None:
            raise call.error
        return call.result

    def _run_if_all_parked(self) -> None:  # holds the lock: every live thread is parked while it runs
        if not self._pending or len(self._pending) < self._live:
            return
        batch, self._pending = self._pending, []
        try:
            results = self.world_model.rollout_many([c.request for c in batch])
        except BaseException as exc:  # every parked episode sees the failure (and records it)
            for c in batch:
                c.error = exc
        else:
            for c, r in zip(batch, results, strict=True):
                c.result = r
        for c in batch:
            c.done = True
        self.stats.calls += len(batch)
        self.stats.batches += 1
        self.stats.sizes.append(len(batch))
        self._cv.notify_all()


class BatchedWorldModel:
    """The world model as one episode's imagination term sees it: `rollout` goes through a `RolloutBatcher`,
    everything else (`encode_frames`, `cdit`, ...) is the shared model's."""

    def __init__(self, batcher: RolloutBatcher) -> None:
        self.batcher = batcher
        self.model = batcher.world_model
        self.cdit = self.model.cdit

    def encode_frames(self, frames: Any) -> Any:
        return self.model.encode_frames(frames)

    def rollout(
        self,
        context_frames: Any,
        actions: Any,
        text: Any,
        samples: int = 2,
        steps: int | None = None,
        decode_every: int = 2,
        generator: Any = None,
    ) -> Any:
        from robot_nav.imagination.rollout import RolloutRequest

        return self.batcher.rollout(
            RolloutRequest(context_frames, actions, text, samples, steps, decode_every, generator)
        )

    def __getattr__(self, name: str) -> Any:
        return getattr(self.model, name)


class LockstepComponents:
    """Per-episode component registries over one shared registry, with one `RolloutBatcher` per world model.

    `for_episode()` returns a registry (for `execute_run(components=...)`) whose reasoner is a fresh
    `LanguageReasoner` on the shared scorer and whose imagination term is the shared term's
    `with_world_model(BatchedWorldModel(...))`; `release(registry)` (after the episode, also when it
    failed) takes its thread out of the batcher it entered."""

    def __init__(self, base: ComponentRegistry | None = None) -> None:
        self.base = base if base is not None else shared_components()
        self.batchers: dict[int, RolloutBatcher] = {}
        self._lock = threading.Lock()
        self._entered: dict[int, list[RolloutBatcher]] = {}

    def _batcher(self, world_model: Any) -> RolloutBatcher:
        with self._lock:
            b = self.batchers.get(id(world_model))
            if b is None:
                b = self.batchers[id(world_model)] = RolloutBatcher(world_model)
            return b

    def for_episode(self) -> ComponentRegistry:
        base = self.base
        entered: list[RolloutBatcher] = []

        def reasoner(
            reg: ComponentRegistry, variant: str, goal_signal: str | None, options: ImaginationOptions | None
        ) -> Any:
            shared = base.load("reasoner", variant, goal_signal)
            from robot_nav.language.prior import LanguageReasoner

            if not isinstance(shared, LanguageReasoner):
                raise ConfigError(
                    f"lockstep evaluation needs a LanguageReasoner per episode, got {type(shared).__name__}"
                )
            return LanguageReasoner(shared.scorer, shared.config)  # fresh per-episode state, shared model

        def imagination(
            reg: ComponentRegistry, variant: str, goal_signal: str | None, options: ImaginationOptions | None
        ) -> Any:
            shared = base.load("imagination", variant, goal_signal, options)
            if not hasattr(shared, "with_world_model"):
                raise ConfigError(
                    f"lockstep evaluation needs an imagination term with with_world_model(), got "
                    f"{type(shared).__name__}"
                )
            batcher = self._batcher(shared.wm)
            batcher.enter()
            entered.append(batcher)
            return shared.with_world_model(BatchedWorldModel(batcher))

        reg = ComponentRegistry({"reasoner": reasoner, "imagination": imagination})
        reg.reasoner_weights = base.reasoner_weights  # results name the weights the shared loads read
        reg.term_weights = base.term_weights
        with self._lock:
            self._entered[id(reg)] = entered
        return reg

    def release(self, registry: ComponentRegistry) -> None:
        with self._lock:
            entered = self._entered.pop(id(registry), [])
        for b in entered:
            b.leave()

    def stats(self) -> dict[str, Any]:
        """Per batcher: rollout calls, batched calls, mean batch size (requests per call)."""
        return {
            f"world_model_{i}": dataclasses.asdict(b.stats) | {"mean_batch": round(b.stats.mean_batch, 3)}
            for i, b in enumerate(self.batchers.values())
        }


def run_lockstep(
    items: Sequence[T],
    run_one: Callable[[T, ComponentRegistry], R],
    batch: int,
    components: LockstepComponents | None = None,
    prepare: Callable[[T, ComponentRegistry], None] | None = None,
) -> Iterator[tuple[T, R]]:
    """Run `run_one(item, registry)` for every item, at most `batch` at once in threads of this process
    (a finished episode's slot goes to the next item), and yield (item, result) as each finishes.
    `prepare(item, registry)` runs in this thread, in item order, just before the item's thread starts
    (the eval resets the episode's language components there, so that shared caches fill in episode order,
    as they do one episode at a time). `run_one` must not raise for a failing item (the eval's `run_job`
    records the error instead); if it does, the exception is re-raised here after the running items
    finish."""
    if batch < 1:
        raise ConfigError(f"lockstep batch must be >= 1, got {batch}")
    if not items:
        return
    comps = components if components is not None else LockstepComponents()
    done: queue.Queue[tuple[int, Any, BaseException | None]] = queue.Queue()

    def worker(i: int, reg: ComponentRegistry) -> None:
        try:
            res = run_one(items[i], reg)
        except BaseException as exc:
            done.put((i, None, exc))
        else:
            done.put((i, res, None))
        finally:
            comps.release(reg)

    next_i, running = 0, 0
    error: BaseException | None = None
    while next_i < len(items) or running:
        while next_i < len(items) and running < batch and error is None:
            reg = comps.for_episode()
            try:
                if prepare is not None:
                    prepare(items[next_i], reg)
            except BaseException:
                comps.release(reg)
                raise
            name = f"lockstep-{next_i}"
            threading.Thread(target=worker, args=(next_i, reg), daemon=True, name=name).start()
            next_i += 1
            running += 1
        if not running:
            break
        i, res, exc = done.get()
        running -= 1
        if exc is not None:
            error = error or exc
            continue
        yield items[i], res
    if error is not None:
        raise error


__all__ = [
    "BatchStats",
    "BatchedWorldModel",
    "LockstepComponents",
    "RolloutBatcher",
    "run_lockstep",
]
