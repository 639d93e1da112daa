"""`robot-nav eval`: many closed-loop episodes x variants, crash-safe and resumable, with a summary and table.

    robot-nav eval --split val_unseen --variants frontier,vlfm --episodes 40 --workers 2 --out runs/val40

Files in `--out`:
- `eval_config.json`: the resolved config of the first run. A rerun must agree on everything that changes
  results (split, base seed, step limit, robot, simulator, agent-config overrides `--set`); it may add
  variants or episodes.
- `results.jsonl`: one JSON object per (episode, variant), appended, flushed and fsync'ed as each finishes.
  A rerun skips the pairs already there (also failed ones, unless `--retry-failed`) and drops a truncated
  last line (a run killed mid-write), so no episode is lost or duplicated.
- `summary.json`: per task (r2r / objectnav) and variant, the mean of SR, SPL, NE, TL, OSR, nDTW, SDTW, SR@1m,
  collisions with 95% percentile-bootstrap CIs (`robot_nav.tasks.metrics.aggregate`), paired differences of
  every variant against the first one on the episodes both finished (`compare_paired`), pooled per-step
  agent latency (median / p95), counts of failed episodes, and the resolved config.
- `results.md`: the same as Markdown tables.

Both JSON files are strict JSON: a value that is not a finite number (the NE of an episode whose goal is
unreachable, the mean of a metric no episode defines) is null. Files written with NaN / Infinity tokens
still load: `read_results` turns those into null too.

Per-episode seeds are `episode_seed(split, episode_id, variant, base_seed)` (SHA-256), so results do not
depend on the worker count or the order episodes finish in. Episodes are chosen deterministically: per task,
the split's episodes interleaved across scenes (first episode of every scene, then the second, ...), and N
split between tasks in proportion to the split (r2r first). Workers are a local `ProcessPoolExecutor`
(spawn context, one torch thread each); `--workers 0` runs in this process (debugging); `--backend ray` runs
every pair as a Ray task (optional extra, imported lazily; this process stays the only writer). A failing
episode is recorded with its error type and message and the run goes on.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import multiprocessing
import os
import time
import traceback
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robot_nav.agent.agent import VARIANTS, variant_config
from robot_nav.agent.loop import LatencySummary
from robot_nav.errors import ConfigError, EpisodeError, RobotNavError
from robot_nav.harness.components import ComponentRegistry, shared_components, variant_requirements
from robot_nav.harness.config import ImaginationOptions, RunConfig, check_goal_signal, check_localization
from robot_nav.harness.overrides import (
    apply_overrides,
    check_overrides,
    checked_overrides,
    localized_config,
    overrides_record,
    parse_overrides,
)
from robot_nav.harness.progress import progress_bar as _progress
from robot_nav.harness.progress import tick as _tick
from robot_nav.harness.results import finite_or_none as _finite
from robot_nav.harness.run import RunHooks, execute_run
from robot_nav.optional import import_ray
from robot_nav.outputs import dumps_strict, finite_json
from robot_nav.robot.spec import RobotConfig
from robot_nav.sim.config import SimConfig
from robot_nav.tasks.episodes import Episode
from robot_nav.tasks.metrics import EpisodeMetrics, aggregate, compare_paired
from robot_nav.tasks.splits import DEFAULT_SPLIT, scene_source, split_episodes, split_scene_hash

RESULTS_FILE = "results.jsonl"
SUMMARY_FILE = "summary.json"
TABLE_FILE = "results.md"
CONFIG_FILE = "eval_config.json"
RECORD_VERSION = 1
BACKENDS: tuple[str, ...] = ("local", "ray")  # where episodes run; results do not depend on it

# (column title, EpisodeMetrics field) of the summary tables
TABLE_METRICS: tuple[tuple[str, str], ...] = (
    ("SR", "success"),
    ("SPL", "spl"),
    ("NE [m]", "ne"),
    ("TL [m]", "tl"),
    ("OSR", "osr"),
    ("nDTW", "ndtw"),
    ("SDTW", "sdtw"),
    ("SR@1m", "success_1m"),
    ("collisions", "collisions"),
)
# fields of the resolved config that must match between a run and its resumption
_RESUME_KEYS: tuple[str, ...] = (
    "split",
    "seed",
    "max_steps",
    "robot_urdf",
    "robot",
    "sim",
    "grounding",
    "guard",
    "goal_signal",
    "selection",
    "localization",
    "record_version",
    "imagination_options",
    "overrides",
)
# value of a resume key in an eval_config.json written before the key existed
_RESUME_DEFAULTS: dict[str, Any] = {
    "guard": False,
    "goal_signal": None,
    "selection": "scenes",
    "localization": "odometry",  # directories written before scan matching existed
    # the shipped term; a directory written before a field existed has the field's default (None; frames:
    # "model", the world model's, as before true-future frames existed; preset: `_legacy_preset`)
    "imagination_options": dataclasses.asdict(ImaginationOptions()),
    "overrides": {},  # before --set existed: the variants' own configs
}
# EvalConfig.selection: "sources" = interleave scenes mixing the scene sources (procedural / floorplan) in
# proportion; "scenes" = interleave scenes in file order (a small N draws procedural scenes only; the
# selection of directories written before "sources" existed, so pass it to resume or re-summarise them)
SELECTIONS: tuple[str, ...] = ("sources", "scenes")


@dataclass(frozen=True)
class EvalConfig:
    split: str = DEFAULT_SPLIT  # [-] committed episode split
    variants: tuple[str, ...] = ("frontier", "vlfm")  # agent variants; the first is the paired baseline
    episodes: int = 20  # [-] number of episodes (all variants run the same ones)
    out_dir: Path = Path("eval")  # results directory (created; resumed when it has results)
    workers: int = 1  # [-] worker processes; 0 = run in this process
    seed: int = 0  # [-] base seed of the per-episode seeds
    max_steps: int = 500  # [decisions] per episode
    task: str | None = None  # "r2r" | "objectnav" | None (both, in proportion to the split)
    robot_urdf: Path | None = None  # None = our robot
    robot: RobotConfig = field(default_factory=RobotConfig)  # overrides of the URDF's values
    sim: SimConfig = field(default_factory=lambda: SimConfig(render_segmentation=False))
    grounding: bool = True  # language reasoner for every variant's stop rule (when it loads)
    retry_failed: bool = False  # rerun pairs whose recorded status is "error"
    progress: bool = True  # progress bar on stderr
    summary_only: bool = False  # run nothing: summarise the pairs already in results.jsonl
    episode_list: tuple[Episode, ...] | None = None  # explicit episodes (tests); None = from the split
    backend: str = "local"  # "local" (process pool; workers 0 = in process) | "ray" (Ray tasks)
    ray_address: str | None = None  # Ray cluster to join ("auto", "ray://host:10001"); None = local instance
    guard: bool = False  # depth-based safety guard below the planner (robot_nav.robot.guard)
    goal_signal: str | None = None  # the reasoner's goal channel (--goal-signal); None = its default
    selection: str = "sources"  # [-] episode selection (SELECTIONS): "sources" mixes scene sources
    localization: str = "scan_match"  # [-] harness.config.LOCALIZATIONS: the pose the agent maps with
    # imagination term overrides (--gate-theta, --imagination-selection, --imagination-l1, --sample-steps)
    imagination_options: ImaginationOptions = field(default_factory=lambda: ImaginationOptions())
    # [episodes] stepped in lockstep in one process, their world-model rollouts batched
    # (robot_nav.harness.lockstep); 1 = one episode at a time. Results do not depend on it.
    batch: int = 1
    # agent-config overrides "SECTION.FIELD=VALUE" (--set; robot_nav.harness.overrides) applied to every
    # variant's AgentConfig; a resume key, and named in every record ("overrides")
    overrides: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        check_goal_signal(self.goal_signal)
        check_localization(self.localization)
        if not isinstance(self.imagination_options, ImaginationOptions):
            raise ConfigError(
                "EvalConfig.imagination_options must be an ImaginationOptions, got "
                f"{type(self.imagination_options).__name__}"
            )
        if self.selection not in SELECTIONS:
            raise ConfigError(f"--selection must be one of {', '.join(SELECTIONS)}, got {self.selection!r}")
        if self.backend not in BACKENDS:
            raise ConfigError(f"--backend must be one of {', '.join(BACKENDS)}, got {self.backend!r}")
        if not self.variants:
            raise ConfigError("--variants needs at least one variant")
        for v in self.variants:
            if v not in VARIANTS:
                variant_config(v)  # ConfigError naming the known variants
        if len(set(self.variants)) != len(self.variants):
            raise ConfigError(f"--variants has duplicates: {','.join(self.variants)}")
        object.__setattr__(self, "overrides", checked_overrides(self.overrides, "EvalConfig"))
        check_overrides(self.overrides, self.variants, self.localization)
        for name in ("episodes", "workers", "seed", "max_steps", "batch"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigError(f"EvalConfig.{name} must be an int, got {value!r}")
        if self.episodes < 1:
            raise ConfigError(f"--episodes must be >= 1, got {self.episodes}")
        if self.workers < 0:
            raise ConfigError(f"--workers must be >= 0, got {self.workers}")
        if self.seed < 0:
            raise ConfigError(f"--seed must be >= 0, got {self.seed}")
        if self.max_steps < 1:
            raise ConfigError(f"--max-steps must be >= 1, got {self.max_steps}")
        if self.batch < 1:
            raise ConfigError(f"--batch must be >= 1, got {self.batch}")
        if self.task not in (None, "r2r", "objectnav"):
            raise ConfigError(f"--task must be r2r or objectnav, got {self.task!r}")


@dataclass(frozen=True)
class EvalJob:
    """One (episode, variant) pair, everything a worker needs (picklable)."""

    episode: Episode
    variant: str
    seed: int  # [-] derived per-episode seed
    run: RunConfig
    scene_hash: str | None = None  # spec hash the episode was generated in (None: not checked)


@dataclass(frozen=True)
class EvalResult:
    out_dir: Path
    n_pairs: int  # [-] (episode, variant) pairs requested
    n_run: int  # [-] pairs run now
    n_skipped: int  # [-] pairs already in results.jsonl
    n_failed: int  # [-] pairs recorded with an error (all, including earlier runs)
    summary: dict[str, Any]
    wall_time_s: float  # [s]


# ================================================================================================ selection
def select_episodes(
    episodes: Sequence[Episode],
    n: int,
    task: str | None = None,
    source_of: Callable[[str], str | None] | None = None,
) -> tuple[Episode, ...]:
    """N episodes, deterministic: N split by task share (r2r first); per task interleaved across scenes, one
    episode per scene before a second one. With `source_of` (scene id -> scene source, e.g. "procedural" or
    "floorplan") the scene order also mixes the sources in proportion to their episode counts, so a small N
    is not drawn from the split's first source only."""
    by_task: dict[str, list[Episode]] = defaultdict(list)
    for e in episodes:
        if task is None or e.task == task:
            by_task[e.task].append(e)
    if not by_task:
        raise EpisodeError(f"no {task or ''} episodes to evaluate".replace("  ", " "))

    def interleave(eps: list[Episode]) -> list[Episode]:
        per_scene: dict[str, list[Episode]] = defaultdict(list)
        for e in eps:
            per_scene[e.scene_id].append(e)
        scenes = _mix_sources(list(per_scene), per_scene, source_of)
        out: list[Episode] = []
        rank = 0
        while len(out) < len(eps):
            for scene in scenes:
                if rank < len(per_scene[scene]):
                    out.append(per_scene[scene][rank])
            rank += 1
        return out

    order = [t for t in ("r2r", "objectnav") if t in by_task] + sorted(set(by_task) - {"r2r", "objectnav"})
    total = sum(len(v) for v in by_task.values())
    n = min(n, total)
    quota: dict[str, int] = {}
    left = n
    for i, t in enumerate(order):
        q = left if i == len(order) - 1 else min(len(by_task[t]), round(n * len(by_task[t]) / total))
        quota[t] = min(q, len(by_task[t]))
        left -= quota[t]
    for t in order:  # hand out what rounding/caps left over
        extra = min(left, len(by_task[t]) - quota[t])
        quota[t] += extra
        left -= extra
    chosen: list[Episode] = []
    for t in order:
        chosen.extend(interleave(by_task[t])[: quota[t]])
    return tuple(chosen)


# ================================================================================================ JSONL store
def _key(record: dict[str, Any]) -> tuple[str, str]:
    return str(record["episode_id"]), str(record["variant"])


def read_results(path: Path, repair: bool = False) -> list[dict[str, Any]]:
    """Records of a results.jsonl. A truncated last line (no newline, or not JSON) is dropped; with
    `repair` the file is cut back to its last complete line so appends stay line-aligned. A malformed line
    elsewhere is an error naming its line number."""
    path = Path(path)
    if not path.is_file():
        return []
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1  # bytes up to and including the last newline
    if repair and end < len(data):
        with open(path, "r+b") as fh:
            fh.truncate(end)
            fh.flush()
            os.fsync(fh.fileno())
    lines = data[:end].decode("utf-8", errors="replace").split("\n")[:-1]
    out = []
    for n, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            rec = finite_json(json.loads(line))  # NaN / Infinity of older files: null, as written now
            _key(rec)
        except (json.JSONDecodeError, KeyError, TypeError) as exc:
            if n == len(lines):  # a torn final write that happened to end in a newline byte
                if repair:
                    with open(path, "r+b") as fh:
                        fh.truncate(end - len(line.encode()) - 1)
                continue
            raise EpisodeError(f"{path} line {n}: not a result record ({exc})") from None
        out.append(rec)
    return out


def latest_by_key(records: Iterable[dict[str, Any]]) -> dict[tuple[str, str], dict[str, Any]]:
    """The last record of every (episode_id, variant) pair (a retried pair supersedes its failure)."""
    out: dict[tuple[str, str], dict[str, Any]] = {}
    for r in records:
        out[_key(r)] = r
    return out


class ResultWriter:
    """Appends one JSON line per record: write, flush, fsync (a crash loses at most the line in flight)."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "a", encoding="utf-8")  # closed in close()

    def write(self, record: dict[str, Any]) -> None:
        self._fh.write(dumps_strict(record, separators=(",", ":")) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        self._fh.close()


# =============================================================================================== fingerprints
def episode_fingerprint(episode: Episode) -> str:
    """SHA-256 (12 hex) of an episode's record: a regenerated split with the same ids is detected."""
    text = json.dumps(episode.to_dict(), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


_CODE_SHA: list[str] = []


def code_fingerprint() -> str:
    """SHA-256 (12 hex) of the robot_nav package's Python sources as imported by this process."""
    if not _CODE_SHA:
        root = Path(__file__).resolve().parent.parent
        h = hashlib.sha256()
        for f in sorted(root.rglob("*.py")):
            h.update(str(f.relative_to(root)).encode())
            h.update(f.read_bytes())
        _CODE_SHA.append(h.hexdigest()[:12])
    return _CODE_SHA[0]


def episode_seed(split: str, episode_id: str, variant: str, base_seed: int) -> int:
    """Per-episode seed from (split, episode, variant, base seed): independent of worker count and order."""
    digest = hashlib.sha256(f"{split}\x1f{episode_id}\x1f{variant}\x1f{int(base_seed)}".encode()).digest()
    return int.from_bytes(digest[:4], "little") & 0x7FFFFFFF


# ================================================================================================ worker
def _worker_init() -> None:
    code_fingerprint()  # the sources this worker imported
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass


def run_job(
    job: EvalJob, hooks: RunHooks | None = None, components: ComponentRegistry | None = None
) -> dict[str, Any]:
    """Run one pair; never raises for a failing episode: the error (type + message) is the record.
    `hooks`: the run's extension points (benchmarks that probe decisions); `components`: where the learned
    parts come from (None: this process's shared registry; a lockstep batch passes one per episode)."""
    t0 = time.perf_counter()
    base = {
        "version": RECORD_VERSION,
        "split": job.run.split,
        "episode_id": job.episode.episode_id,
        "variant": job.variant,
        "task": job.episode.task,
        "scene_id": job.episode.scene_id,
        "seed": job.seed,
        "faults": [str(f) for f in job.run.sim.faults],
        "episode_sha": episode_fingerprint(job.episode),
        "code_sha": code_fingerprint(),
        "overrides": overrides_record(parse_overrides(job.run.overrides)),  # {} = the variant's own config
    }
    try:
        result = execute_run(job.run, job.episode, job.scene_hash, hooks=hooks, components=components)
    except Exception as exc:  # recorded, the eval goes on
        tb = traceback.extract_tb(exc.__traceback__)
        where = f"{Path(tb[-1].filename).name}:{tb[-1].lineno}" if tb else ""
        return {
            **base,
            "status": "error",
            "error": {"type": type(exc).__name__, "message": str(exc), "where": where},
            "wall_time_s": time.perf_counter() - t0,
        }
    return {**base, "status": "ok", "error": None, **result.to_record()}


# ================================================================================================ eval
def _resolved_config(config: EvalConfig, episodes: Sequence[Episode]) -> dict[str, Any]:
    from robot_nav.viz.jsonable import to_jsonable

    d = to_jsonable(dataclasses.replace(config, episode_list=None))
    d.pop("episode_list", None)
    d["record_version"] = RECORD_VERSION
    d["overrides"] = overrides_record(parse_overrides(config.overrides))  # parsed: "0.10" is "0.1"
    d["episode_ids"] = [e.episode_id for e in episodes]
    return d


def _legacy_preset(old: dict[str, Any], now: dict[str, Any]) -> str | None:
    """The imagination preset of a directory written before presets existed: "near" (the one term config
    there was) when it holds a variant that reads the preset (vistav2: `ImaginationOptions.for_variant`; an
    unknown name counts), so that it resumes only with --imagination-preset near; else the preset asked for
    now (it does not touch the other variants)."""
    variants = old.get("variants") or []
    reads = any(
        v not in VARIANTS or ImaginationOptions(preset="near").for_variant(v).preset for v in variants
    )
    return "near" if reads else now.get("preset")


def _check_resume(out: Path, resolved: dict[str, Any], write: bool = True) -> None:
    path = out / CONFIG_FILE
    if not path.is_file():
        path.write_text(json.dumps(resolved, indent=2) + "\n")
        return
    try:
        old = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: unreadable ({exc}); use a fresh --out") from None
    diff = []
    for k in _RESUME_KEYS:
        was, now = old.get(k, _RESUME_DEFAULTS.get(k)), resolved.get(k)
        if isinstance(was, dict) and isinstance(_RESUME_DEFAULTS.get(k), dict):
            if k == "imagination_options" and isinstance(now, dict) and "preset" not in (old.get(k) or {}):
                was = {**was, "preset": _legacy_preset(old, now)}
            was = {**_RESUME_DEFAULTS[k], **was}  # fields added since it was written
        if was != now:  # scalars are named with both values (e.g. --selection scenes resumes old results)
            scalar = isinstance(was, str | int | float | bool | None) and isinstance(now, str | int | float)
            if k == "imagination_options" and isinstance(was, dict) and isinstance(now, dict):
                fields = sorted(f for f in {*was, *now} if was.get(f) != now.get(f))
                diff.extend(f"{k}.{f}: recorded {was.get(f)!r}, now {now.get(f)!r}" for f in fields)
                continue
            named = scalar or k == "overrides"
            diff.append(f"{k}: recorded {was!r}, now {now!r}" if named else k)
    if diff:
        raise ConfigError(
            f"{out} holds results of a different eval config ({'; '.join(diff)}); use a fresh --out"
        )
    if not write:
        return
    merged = dict(resolved)
    merged["variants"] = list(dict.fromkeys([*old.get("variants", []), *resolved["variants"]]))
    merged["episode_ids"] = list(dict.fromkeys([*old.get("episode_ids", []), *resolved["episode_ids"]]))
    path.write_text(json.dumps(merged, indent=2) + "\n")


@dataclass(frozen=True)
class EvalPlan:
    """What one eval directory still needs: the selected episodes and the pending (episode, variant) jobs."""

    config: EvalConfig
    out_dir: Path
    episodes: tuple[Episode, ...]
    resolved: dict[str, Any]  # the resolved config (eval_config.json)
    fingerprints: dict[str, str]  # episode id -> episode_fingerprint of the selected version
    jobs: tuple[EvalJob, ...]  # pending pairs
    n_skipped: int  # [-] pairs already recorded

    @property
    def results_path(self) -> Path:
        return self.out_dir / RESULTS_FILE

    def selected_records(self) -> list[dict[str, Any]]:
        """The latest record of every planned (episode, variant) pair, recorded on the selected episode
        version, in (episode_id, variant) order."""
        records = latest_by_key(read_results(self.results_path))
        wanted = {(e.episode_id, v) for e in self.episodes for v in self.config.variants}
        return [
            records[k]
            for k in sorted(wanted)
            if k in records and records[k].get("episode_sha") == self.fingerprints[k[0]]
        ]


def selected_episodes(config: EvalConfig) -> tuple[Episode, ...]:
    """The episodes `config` evaluates: its episode list or split, `select_episodes` with its N, task and
    selection (deterministic; what `plan_eval` plans and what a summary over several directories pairs)."""
    pool_eps = config.episode_list if config.episode_list is not None else split_episodes(config.split)
    source_of = scene_source if config.selection == "sources" else None
    return select_episodes(pool_eps, config.episodes, config.task, source_of)


def plan_eval(config: EvalConfig) -> EvalPlan:
    """Select the episodes, check `out_dir` can be resumed under `config`, and list the pending pairs."""
    out = Path(config.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    episodes = selected_episodes(config)
    resolved = _resolved_config(config, episodes)
    if config.summary_only and not (out / CONFIG_FILE).is_file():
        raise ConfigError(f"{out} has no eval results to summarise")
    _check_resume(out, resolved, write=not config.summary_only)
    done = latest_by_key(read_results(out / RESULTS_FILE, repair=True))
    jobs: list[EvalJob] = []
    n_skipped = 0

    def hashes(scene_id: str) -> str | None:
        return None if config.episode_list is not None else split_scene_hash(config.split, scene_id)

    current = {e.episode_id: episode_fingerprint(e) for e in episodes}
    for ep in episodes:
        for v in config.variants:
            rec = done.get((ep.episode_id, v))
            if rec is not None and rec.get("episode_sha") != current[ep.episode_id]:
                rec = None  # recorded on another version of this episode (split regenerated): run again
            if config.summary_only or (
                rec is not None and not (config.retry_failed and rec.get("status") != "ok")
            ):
                n_skipped += rec is not None
                continue
            seed = episode_seed(config.split, ep.episode_id, v, config.seed)
            run = RunConfig(
                robot_urdf=config.robot_urdf,
                robot=config.robot,
                episode_id=ep.episode_id,
                split=config.split,
                variant=v,
                seed=seed,
                max_steps=config.max_steps,
                sim=config.sim,
                grounding=config.grounding,
                guard=config.guard,
                goal_signal=config.goal_signal,
                localization=config.localization,
                imagination_options=config.imagination_options,
                overrides=config.overrides,
            )
            jobs.append(EvalJob(ep, v, seed, run, hashes(ep.scene_id)))
    _check_variants_runnable(
        config.variants,
        jobs,
        config.goal_signal,
        config.imagination_options,
        agent_config=functools.partial(
            _agent_config, overrides=config.overrides, localization=config.localization
        ),
    )
    return EvalPlan(config, out, episodes, resolved, current, tuple(jobs), n_skipped)


def execute_jobs(
    jobs: Sequence[EvalJob],
    config: EvalConfig,
    where: Path,
    worker: Callable[[EvalJob], Any] = run_job,
) -> Iterable[tuple[EvalJob, Any]]:
    """Run `jobs` on `config`'s backend / workers and yield (job, worker(job)) as each finishes (any order;
    the default worker returns the record). `where` names the results in the error raised when a worker
    process dies. Another `worker` (a picklable module-level function, e.g. one that calls `run_job` with a
    step hook) runs on the local backend only, one episode at a time.

    With `config.batch` > 1 the unit of work is a batch of `batch` jobs stepped in lockstep in one process
    (`run_batch`): in this process (workers 0), on the process pool (one batch per task) or as one Ray task
    per batch; a batch's records are yielded when the batch finishes (in this process: as each finishes)."""
    if not jobs:
        return
    if config.batch > 1 and worker is not run_job:
        raise ConfigError("a custom eval worker runs one episode at a time (--batch 1)")
    if config.backend == "ray":
        if worker is not run_job:
            raise ConfigError("a custom eval worker runs on the local backend only")
        yield from _run_ray(jobs, config, where)
    elif config.batch > 1 and config.workers == 0:
        from robot_nav.harness.lockstep import run_lockstep

        yield from run_lockstep(list(jobs), _lockstep_job, config.batch, prepare=_prepare_lockstep_job)
    elif config.batch > 1:
        yield from _run_pool_batches(jobs, config, where)
    elif config.workers == 0:
        for job in jobs:
            yield job, worker(job)
    else:
        yield from _run_pool(list(jobs), worker, config.workers, where)


def _run_pool(
    units: list[Any], task: Callable[[Any], Any], workers: int, where: Path
) -> Iterable[tuple[Any, Any]]:
    """(unit, task(unit)) for every unit, run on a spawn process pool of at most `workers`, as each finishes;
    a dead worker process aborts with the message to rerun (results so far are in `where`)."""
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(
        max_workers=min(workers, len(units)), mp_context=ctx, initializer=_worker_init
    ) as pool:
        pending: dict[Future, Any] = {pool.submit(task, u): u for u in units}
        while pending:
            finished, _ = wait(set(pending), return_when=FIRST_COMPLETED)
            for fut in finished:
                unit = pending.pop(fut)
                try:
                    result = fut.result()
                except BrokenProcessPool as exc:
                    raise RobotNavError(
                        f"a worker process died ({exc}); results so far are in {where}, "
                        "rerun the same command to resume"
                    ) from None
                yield unit, result


def _lockstep_job(job: EvalJob, components: ComponentRegistry) -> dict[str, Any]:
    return run_job(job, components=components)


def _prepare_lockstep_job(job: EvalJob, components: ComponentRegistry) -> None:
    """Reset the episode's reasoner and imagination term with its instruction (in episode order, before its
    thread starts): shared caches (the sentence encoder's phrase embeddings, whose last bits depend on the
    batch a phrase was first encoded in) then fill in the order of the episode-at-a-time path."""
    cfg = _agent_config(job.variant, job.run.overrides, job.run.localization)
    text = job.episode.instruction.instruction_text
    try:
        if job.run.grounding or cfg.prior is not None:
            components.load("reasoner", job.variant, job.run.goal_signal).reset(text)
        if cfg.use_imagination:
            components.load("imagination", job.variant, imagination=job.run.imagination_options).reset(text)
    except RobotNavError:
        pass  # the run itself records why the component is missing


def run_batch(jobs: Sequence[EvalJob], batch: int | None = None) -> list[dict[str, Any]]:
    """Run `jobs` in lockstep in this process (at most `batch` at once; None: all) with their world-model
    rollouts batched (`robot_nav.harness.lockstep`); their records, in job order."""
    from robot_nav.harness.lockstep import run_lockstep

    jobs = list(jobs)
    recs: dict[int, dict[str, Any]] = {}
    for job, rec in run_lockstep(jobs, _lockstep_job, batch or len(jobs), prepare=_prepare_lockstep_job):
        recs[id(job)] = rec
    return [recs[id(j)] for j in jobs]


def _batch_task(jobs: Sequence[EvalJob]) -> list[dict[str, Any]]:
    """A pool / Ray task: one lockstep batch (one torch thread)."""
    _worker_init()
    return run_batch(jobs)


def batches_of(jobs: Sequence[EvalJob], batch: int) -> list[tuple[EvalJob, ...]]:
    """`jobs` cut into consecutive batches of `batch` (the last one may be smaller)."""
    return [tuple(jobs[i : i + batch]) for i in range(0, len(jobs), batch)]


def _run_pool_batches(
    jobs: Sequence[EvalJob], config: EvalConfig, where: Path
) -> Iterable[tuple[EvalJob, dict[str, Any]]]:
    for unit, recs in _run_pool(batches_of(jobs, config.batch), _batch_task, config.workers, where):
        yield from zip(unit, recs, strict=True)


def finish_eval(plan: EvalPlan, n_run: int, t0: float) -> EvalResult:
    """Summarise the selected pairs of `plan` from results.jsonl: summary.json and results.md."""
    config, out = plan.config, plan.out_dir
    selected = plan.selected_records()
    summary = summarize(selected, config.variants, plan.resolved)
    (out / SUMMARY_FILE).write_text(dumps_strict(summary, indent=2) + "\n")
    (out / TABLE_FILE).write_text(markdown_table(summary))
    n_failed = sum(1 for r in selected if r.get("status") != "ok")
    n_pairs = len(plan.episodes) * len(config.variants)
    return EvalResult(out, n_pairs, n_run, plan.n_skipped, n_failed, summary, time.perf_counter() - t0)


def run_eval(config: EvalConfig) -> EvalResult:
    """Run every pending (episode, variant) pair, then write summary.json and results.md."""
    t0 = time.perf_counter()
    plan = plan_eval(config)
    writer = ResultWriter(plan.results_path)
    bar = _progress(len(plan.jobs), config.progress)
    n_run = 0
    try:
        for _job, rec in execute_jobs(plan.jobs, config, plan.results_path):
            writer.write(rec)
            n_run += 1
            _tick(bar, rec)
    finally:
        bar.close()
        writer.close()
    return finish_eval(plan, n_run, t0)


def _ray_job(job: EvalJob) -> dict[str, Any]:
    """A Ray task: one (episode, variant) pair in a Ray worker process (one torch thread)."""
    _worker_init()
    return run_job(job)


def _run_ray(
    jobs: Sequence[EvalJob], config: EvalConfig, results_path: Path
) -> Iterable[tuple[EvalJob, dict[str, Any]]]:
    """Run `jobs` as Ray tasks (1 CPU each; one per job, or one per lockstep batch of `config.batch` jobs;
    at most `workers` in flight when workers >= 1) and yield each (job, record) as its task finishes; this
    process stays the only writer of results.jsonl.

    Uses the Ray instance already initialised in this process, else `ray.init(address=config.ray_address)`
    (None: start a local one, shut down at the end). Every node needs robot_nav installed (same code)."""
    ray = import_ray()
    started = False
    if not ray.is_initialized():
        try:
            ray.init(address=config.ray_address, include_dashboard=False, log_to_driver=False)
        except Exception as exc:  # ConnectionError, RuntimeError, ValueError, ...
            raise RobotNavError(f"cannot start/join Ray (address {config.ray_address!r}): {exc}") from None
        started = True
    try:
        batched = config.batch > 1
        task = ray.remote(num_cpus=1, max_retries=1)(_batch_task if batched else _ray_job)
        units: list[tuple[EvalJob, ...]] = batches_of(jobs, config.batch) if batched else [(j,) for j in jobs]
        limit = config.workers if config.workers >= 1 else len(units)
        queue = list(units)
        pending: dict[Any, tuple[EvalJob, ...]] = {}
        while queue or pending:
            while queue and len(pending) < limit:
                unit = queue.pop(0)
                pending[task.remote(unit if batched else unit[0])] = unit
            finished, _ = ray.wait(list(pending), num_returns=1)
            for ref in finished:
                unit = pending.pop(ref)
                try:
                    out = ray.get(ref)
                except Exception as exc:  # a worker died (run_job itself never raises for an episode)
                    job = unit[0]
                    raise RobotNavError(
                        f"a Ray task died on {job.episode.episode_id}/{job.variant} ({type(exc).__name__}: "
                        f"{exc}); results so far are in {results_path}, rerun the same command to resume"
                    ) from None
                yield from zip(unit, out if batched else [out], strict=True)
    finally:
        if started:
            ray.shutdown()


def _mix_sources(
    scenes: list[str], per_scene: dict[str, list[Episode]], source_of: Callable[[str], str | None] | None
) -> list[str]:
    """`scenes` (file order) reordered so that every prefix holds the scene sources in proportion to their
    episode counts (smooth apportionment: next is the source furthest below its share; ties: first seen).
    Without `source_of`, or with a single source, the file order is kept."""
    if source_of is None:
        return scenes
    queues: dict[str, list[str]] = defaultdict(list)
    for sc in scenes:
        queues[str(source_of(sc) or "")].append(sc)
    if len(queues) < 2:
        return scenes
    weight = {src: sum(len(per_scene[sc]) for sc in q) for src, q in queues.items()}
    total = sum(weight.values())
    taken = dict.fromkeys(queues, 0)
    out: list[str] = []
    while len(out) < len(scenes):
        k = len(out) + 1
        live = [src for src in queues if taken[src] < len(queues[src])]
        src = max(live, key=lambda s_: k * weight[s_] / total - taken[s_])
        out.append(queues[src][taken[src]])
        taken[src] += 1
    return out


def _agent_config(variant: str, overrides: Sequence[str] = (), localization: str = "scan_match") -> Any:
    """The AgentConfig a run of `variant` builds its agent from (the overrides applied)."""
    return apply_overrides(localized_config(variant, localization), parse_overrides(overrides))


def _check_variants_runnable(
    variants: Sequence[str],
    jobs: Sequence[EvalJob],
    goal_signal: str | None = None,
    imagination: ImaginationOptions | None = None,
    agent_config: Callable[[str], Any] = variant_config,
) -> None:
    """Fail before any episode when a variant's required components are missing here (clear message); the
    reasoner is loaded with the eval's goal signal (the one in-process runs then reuse). `agent_config`:
    variant -> the config its agent is built from (what it requires)."""
    needed = {j.variant for j in jobs}
    for v in variants:
        if v not in needed:
            continue
        for comp in variant_requirements(agent_config(v)):
            try:
                shared_components().load(comp, v, goal_signal, imagination)
            except RobotNavError as exc:
                raise ConfigError(f"variant {v!r} cannot run here: {exc}") from None


# ================================================================================================ summary
def _metrics_of(rec: dict[str, Any]) -> EpisodeMetrics:
    return EpisodeMetrics(**rec["metrics"])


def pose_error_medians(ok: Sequence[dict[str, Any]]) -> dict[str, float | None]:
    """Medians over eval records of the final odometry and estimate errors [m], [rad] (records of an
    agent without localization have no estimate: it mapped with raw odometry)."""

    def med(key: str, fallback: str) -> float | None:
        vals = [r.get(key, r.get(fallback)) for r in ok]
        vals = [float(x) for x in vals if x is not None]
        return _finite(float(np.median(vals))) if vals else None

    return {
        "odometry_m": med("odometry_error_m", "odometry_error_m"),
        "odometry_rad": med("odometry_heading_error_rad", "odometry_heading_error_rad"),
        "estimate_m": med("pose_error_m", "odometry_error_m"),
        "estimate_rad": med("pose_heading_error_rad", "odometry_heading_error_rad"),
    }


def summarize(
    records: Sequence[dict[str, Any]], variants: Sequence[str], config: dict[str, Any]
) -> dict[str, Any]:
    """Per task and variant: metric means with 95% bootstrap CIs, paired differences vs `variants[0]`,
    pooled per-step latency, failure counts; plus the resolved config."""
    tasks = sorted({r["task"] for r in records}, key=lambda t: (t != "r2r", t))
    out: dict[str, Any] = {
        "config": config,
        "variants": list(variants),
        "code_sha": sorted({str(r.get("code_sha")) for r in records}),  # > 1 entry: code changed mid-eval
        "weights": sorted({json.dumps(r.get("weights", {}), sort_keys=True) for r in records}),
        "tasks": {},
    }
    for task in tasks:
        recs = [r for r in records if r["task"] == task]
        per_variant: dict[str, Any] = {}
        ok_metrics: dict[str, list[EpisodeMetrics]] = {}
        for v in variants:
            vr = [r for r in recs if r["variant"] == v]
            ok = [r for r in vr if r.get("status") == "ok"]
            failed = [r for r in vr if r.get("status") != "ok"]
            ms = [_metrics_of(r) for r in ok]
            ok_metrics[v] = ms
            times = np.concatenate(
                [np.asarray(r.get("step_times") or [], float) for r in ok] or [np.zeros(0)]
            )
            lat = LatencySummary.of(times)
            entry: dict[str, Any] = {
                "n_episodes": len(vr),
                "n_ok": len(ok),
                "n_failed": len(failed),
                "errors": sorted({f"{r['error']['type']}: {r['error']['message']}"[:200] for r in failed}),
                "metrics": aggregate(ms).to_dict()["metrics"] if ms else {},
                "step_latency_s": {"n": lat.n, "median": _finite(lat.median_s), "p95": _finite(lat.p95_s)},
                "episode_wall_time_s": _finite(float(np.mean([r["wall_time_s"] for r in ok])))
                if ok
                else None,
                "stop_reasons": _counts(r.get("stop_reason") for r in ok),
                "grounding": sorted({str(r.get("grounding")) for r in ok}),
                "localization": sorted({str(r.get("localization", "odometry")) for r in ok}),
                # final pose error of raw odometry and of the pose the agent mapped with [m], [rad]
                "pose_error": pose_error_medians(ok),
            }
            per_variant[v] = entry
        paired: dict[str, Any] = {}
        base = variants[0]
        for v in variants[1:]:
            a_ids = {m.episode_id for m in ok_metrics[base]}
            b_ids = {m.episode_id for m in ok_metrics[v]}
            common = a_ids & b_ids
            if not common:
                continue
            a = [m for m in ok_metrics[base] if m.episode_id in common]
            b = [m for m in ok_metrics[v] if m.episode_id in common]
            names = [f for _, f in TABLE_METRICS]
            diffs = compare_paired(a, b, names=names)
            paired[v] = {
                "vs": base,
                "n": len(common),
                "diff": {
                    d.name: {"mean_diff": d.mean_diff, "ci_low": d.ci_low, "ci_high": d.ci_high, "n": d.n}
                    for d in diffs
                },
            }
        out["tasks"][task] = {"variants": per_variant, "paired_vs_first": paired}
    return out


def _counts(values: Iterable[Any]) -> dict[str, int]:
    c: dict[str, int] = defaultdict(int)
    for v in values:
        c[str(v)] += 1
    return dict(sorted(c.items()))


def _is_finite(x: Any) -> bool:
    """A finite number (not None, as a summary read back from JSON has for NaN / inf)."""
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def format_stat(stat: dict[str, Any] | None, digits: int = 2, mean: str = "mean", sign: bool = False) -> str:
    """`mean [ci_low, ci_high]` of an aggregate() statistic (`mean`: the key of the mean, e.g. "mean_diff"
    of a paired difference; `sign`: with a + sign); "–" when it has no finite mean (NaN or null), the mean
    alone when its CI is not finite."""
    if not stat or not stat.get("n") or not _is_finite(stat.get(mean)):
        return "–"
    f = f"{'+' if sign else ''}.{digits}f"
    text = format(stat[mean], f)
    lo, hi = stat.get("ci_low"), stat.get("ci_high")
    if not (_is_finite(lo) and _is_finite(hi)):
        return text
    return f"{text} [{format(lo, f)}, {format(hi, f)}]"


# oracle-stop row: table column -> the metric read for it (SR: had it stopped at its closest point = OSR)
ORACLE_STOP_METRICS: dict[str, str] = {"success": "osr", "spl": "oracle_spl", "ne": "oracle_ne"}


def _oracle_cells(entry: dict[str, Any]) -> list[str] | None:
    """The TABLE_METRICS cells of a variant's oracle-stop row (SR, SPL, NE had it stopped at the point of its
    path closest to the goal; "–" elsewhere), or None when its records predate `oracle_spl`."""
    metrics = entry.get("metrics") or {}
    stat = metrics.get("oracle_spl")
    if not stat or not stat.get("n"):
        return None
    return [
        format_stat(metrics.get(ORACLE_STOP_METRICS[f])) if f in ORACLE_STOP_METRICS else "–"
        for _, f in TABLE_METRICS
    ]


def markdown_table(summary: dict[str, Any]) -> str:
    """results.md: one table per task (mean [95% CI]) and one of paired differences vs the first variant."""
    cfg = summary.get("config", {})
    lines = [
        f"# Eval: split `{cfg.get('split')}`, {len(cfg.get('episode_ids', []))} episodes, "
        f"variants {', '.join(summary['variants'])}",
        "",
        f"Base seed {cfg.get('seed')}, max {cfg.get('max_steps')} steps; mean [95% bootstrap CI]; "
        'latency = agent compute per decision, pooled over steps; an "(oracle stop)" row is the variant had '
        "it stopped at the point of its path closest to the goal (SR = OSR).",
        "",
    ]
    for task, block in summary["tasks"].items():
        lines.append(f"## {task}")
        lines.append("")
        head = ["variant", "n", *[t for t, _ in TABLE_METRICS], "failed", "step ms (median / p95)"]
        lines.append("| " + " | ".join(head) + " |")
        lines.append("|" + "---|" * len(head))
        for v, e in block["variants"].items():
            lat = e["step_latency_s"]
            lat_s = (
                f"{1000 * lat['median']:.0f} / {1000 * lat['p95']:.0f}" if lat["median"] is not None else "–"
            )
            cells = [v, str(e["n_ok"])]
            for _, f in TABLE_METRICS:
                cells.append(format_stat(e["metrics"].get(f)))
            cells += [str(e["n_failed"]), lat_s]
            lines.append("| " + " | ".join(cells) + " |")
            oracle = _oracle_cells(e)
            if oracle is not None:
                lines.append(
                    "| " + " | ".join([f"{v} (oracle stop)", str(e["n_ok"]), *oracle, "", ""]) + " |"
                )
        if block["paired_vs_first"]:
            lines.append("")
            lines.append(f"Paired difference (variant − {summary['variants'][0]}) on episodes both finished:")
            lines.append("")
            head = ["variant", "n", *[t for t, _ in TABLE_METRICS]]
            lines.append("| " + " | ".join(head) + " |")
            lines.append("|" + "---|" * len(head))
            for v, p in block["paired_vs_first"].items():
                cells = [v, str(p["n"])]
                for _, f in TABLE_METRICS:
                    cells.append(format_stat(p["diff"].get(f), mean="mean_diff", sign=True))
                lines.append("| " + " | ".join(cells) + " |")
        pose_lines = []
        for v, e in block["variants"].items():
            pe = e.get("pose_error") or {}
            if pe.get("odometry_m") is None:
                continue
            loc = ", ".join(e.get("localization") or [])
            pose_lines.append(
                f"- {v} ({loc}): odometry {pe['odometry_m']:.2f} m / {pe['odometry_rad'] or 0.0:.2f} rad, "
                f"estimate {pe['estimate_m']:.2f} m / {pe['estimate_rad'] or 0.0:.2f} rad"
            )
        if pose_lines:
            lines += [
                "",
                "Final pose error, median over episodes (the estimate is what the agent mapped with):",
            ]
            lines += ["", *pose_lines]
        lines.append("")
    return "\n".join(lines) + "\n"


__all__ = [
    "BACKENDS",
    "EvalConfig",
    "EvalJob",
    "EvalPlan",
    "EvalResult",
    "ResultWriter",
    "batches_of",
    "code_fingerprint",
    "episode_fingerprint",
    "execute_jobs",
    "finish_eval",
    "format_stat",
    "import_ray",
    "latest_by_key",
    "markdown_table",
    "plan_eval",
    "read_results",
    "run_batch",
    "run_eval",
    "run_job",
    "select_episodes",
    "summarize",
]
