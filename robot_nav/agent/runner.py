"""`robot-nav run`: one closed-loop episode of the agent in the PyBullet sim, with metrics and a recording.

    robot-nav run                                           # a shipped episode, best available variant
    robot-nav run --episode val_unseen_proc_00200_r2r_000 --variant frontier --rrd run.rrd --json run.json
    robot-nav run --scene test_room --instruction "go to the bed" --max-steps 200 --rrd run.rrd

The agent sees only `Observation` (RGB-D + noisy odometry). Ground truth (`SimRobot.ground_truth_pose()` /
`ground_truth()`) is read only for the metrics and the recording. Typed API: `RunConfig` ->
`run_episode_cli(config) -> RunResult`; `execute_run(config, episode)` is the same with the episode given
(the eval harness, `robot_nav.agent.evaluate`, calls it once per (episode, variant)).

Variants come from a registry (`VARIANT_PREFERENCE` over `robot_nav.agent.VARIANTS`): "best available" is
the most preferred registered variant whose components (language reasoner, imagination term) load here,
never an if-chain. The language reasoner, when it loads, is given to *every* variant for goal grounding
(the shared stop rule); only `vlfm`+ also score with V_prior (see docs/agent.md).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from robot_nav.agent.agent import VARIANTS, Agent, AgentConfig, StepInfo, StepMode, variant_config
from robot_nav.agent.cli import DEFAULT_SPLIT
from robot_nav.agent.loop import run_episode
from robot_nav.agent.planner import PlannerLimits
from robot_nav.agent.stop import StopReason
from robot_nav.errors import ConfigError, EpisodeError, RobotNavError, SceneError
from robot_nav.mapping.scan_match import ScanMatchConfig
from robot_nav.robot.interface import Robot
from robot_nav.robot.limiter import LimiterLimits, violation_mask
from robot_nav.robot.spec import RobotConfig
from robot_nav.robot.types import Action, GroundTruth, Observation, Pose2D, VelocityProfile
from robot_nav.sim.config import SimConfig
from robot_nav.tasks.episodes import Episode

if TYPE_CHECKING:
    from robot_nav.tasks.metrics import EpisodeMetrics

# Preference order of "best available" (most preferred first). Names not registered in agent.VARIANTS are
# skipped; registered variants missing here come last, in name order.
VARIANT_PREFERENCE: tuple[str, ...] = ("vistav2", "vista", "vlfm", "frontier")


# ================================================================================================ config
@dataclass(frozen=True)
class RunConfig:
    robot_urdf: Path | None = None  # robot URDF; None = our robot (robots/rn_diffbot)
    robot: RobotConfig = field(default_factory=RobotConfig)  # overrides of the URDF's values (units inside)
    scene: str | None = None  # scene name/path; None = the episode's scene
    episode_id: str | None = None  # episode of `split`; None (and no instruction) = a default shipped episode
    instruction: str | None = None  # free-text instruction (no goal: no metrics); exclusive with episode_id
    split: str = DEFAULT_SPLIT  # [-] split the episode is looked up in
    variant: str | None = None  # agent variant; None = best available here
    seed: int = 0  # [-] seed of the odometry noise (the only randomness of a run)
    max_steps: int = 500  # [decisions] step limit (the stop rule's limit is min(this, its own))
    sim: SimConfig = field(default_factory=lambda: SimConfig(render_segmentation=False))
    rrd_path: Path | None = None  # Rerun recording to write
    json_path: Path | None = None  # result JSON to write
    record_every: int = 1  # [decisions] log maps/candidates every n-th decision (control series always)
    grounding: bool = (
        True  # give the language reasoner (if it loads) to variants not scoring with it (stop rule)
    )
    realtime: bool = False  # wall-clock loop: planner in its own thread (robot_nav.agent.realtime)
    guard: bool = False  # depth-based safety guard below the planner (robot_nav.robot.guard)
    # the reasoner's goal channel (language.prior.PriorConfig.goal_signal); None = its default
    goal_signal: str | None = None
    localization: str = "scan_match"  # [-] LOCALIZATIONS: pose the agent maps with
    # overrides of the imagination term (vista / vistav2) for sweeps and tuning; other variants ignore them
    imagination_options: ImaginationOptions = field(default_factory=lambda: ImaginationOptions())

    def __post_init__(self) -> None:
        check_goal_signal(self.goal_signal)
        check_localization(self.localization)
        if not isinstance(self.imagination_options, ImaginationOptions):
            raise ConfigError(
                "RunConfig.imagination_options must be an ImaginationOptions, got "
                f"{type(self.imagination_options).__name__}"
            )
        if self.episode_id is not None and self.instruction is not None:
            raise ConfigError("give at most one of --episode ID and --instruction TEXT")
        if self.instruction is not None and (
            not isinstance(self.instruction, str) or not self.instruction.strip()
        ):
            raise ConfigError(f"--instruction must be non-empty text, got {self.instruction!r}")
        for name in ("seed", "max_steps", "record_every"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigError(f"RunConfig.{name} must be an int, got {value!r}")
        if self.max_steps < 1:
            raise ConfigError(f"--max-steps must be >= 1, got {self.max_steps}")
        if self.record_every < 1:
            raise ConfigError(f"RunConfig.record_every must be >= 1, got {self.record_every}")
        if self.seed < 0:
            raise ConfigError(f"--seed must be >= 0, got {self.seed}")
        if not isinstance(self.robot, RobotConfig):
            raise ConfigError(f"RunConfig.robot must be a RobotConfig, got {type(self.robot).__name__}")
        if not isinstance(self.sim, SimConfig):
            raise ConfigError(f"RunConfig.sim must be a SimConfig, got {type(self.sim).__name__}")
        if self.variant is not None and self.variant not in VARIANTS:
            variant_config(self.variant)  # ConfigError naming the known variants


# ================================================================================================ results
@dataclass(frozen=True)
class LatencySummary:
    """Agent compute per decision [s] (mapping + reasoner + planning incl. scoring), over one or more runs."""

    n: int  # [decisions]
    median_s: float  # [s]
    p95_s: float  # [s]
    max_s: float  # [s]
    mean_s: float  # [s]

    @classmethod
    def of(cls, times: np.ndarray | list[float]) -> LatencySummary:
        t = np.asarray(times, dtype=np.float64).reshape(-1)
        if t.size == 0:
            return cls(0, math.nan, math.nan, math.nan, math.nan)
        return cls(
            int(t.size), float(np.median(t)), float(np.percentile(t, 95)), float(t.max()), float(t.mean())
        )


@dataclass(frozen=True)
class ImaginationStats:
    """What the imagination term (vista / vistav2) did over one run: how often it ran, what the gate dropped,
    and how often it changed the decision against the same candidates ranked without it."""

    decisions: int  # [-] decisions the world model ran at (the final beam layer had candidates)
    candidates: int  # [-] candidates imagined, summed over those decisions
    gated: int  # [-] of them, dropped by the sigma_A gate (vistav2; 0 for vista)
    fallback_rate: float  # [-] gated / candidates (nan when nothing was imagined)
    changed_choice: int  # [-] decisions whose chosen candidate is not the best one without the term
    changed_target: int  # [-] of them, where the two lead to different targets (another frontier / goal)
    final_targets: float  # [-] mean distinct targets among the final-layer candidates the term was given
    imagined_targets: float  # [-] mean distinct targets among the imagined candidates
    target_gap: float  # median pre-score gap between the best and the second-best target (nan: one target)
    term_spread: float  # median of max - min of the term's scores over an imagined decision's candidates
    rollout_s: LatencySummary  # world-model rollout per imagined decision
    i2v_s: LatencySummary  # I2V + splatting + fusion (vistav2) / frame scoring (vista) per imagined decision


class ImaginationTally:
    """Accumulates `ImaginationStats` from the `StepInfo` of every decision (`observe`, then `stats`)."""

    def __init__(self, term_name: str = "imagination") -> None:
        self.term_name = term_name
        self.decisions = self.candidates = self.gated = self.changed_choice = self.changed_target = 0
        self.rollout_s: list[float] = []
        self.i2v_s: list[float] = []
        self.final_targets: list[int] = []
        self.imagined_targets: list[int] = []
        self.target_gap: list[float] = []
        self.term_spread: list[float] = []

    def observe(self, info: StepInfo) -> None:
        if self.term_name not in info.term_names:
            return
        i = info.term_names.index(self.term_name)
        d = info.term_debug[i] if i < len(info.term_debug) else None
        if d is None or getattr(d, "step", None) != info.step or not len(d.candidates):
            return  # the term did not run at this decision (spin, search, an earlier beam layer)
        self.decisions += 1
        self.candidates += len(d.keep)
        self.gated += int((~np.asarray(d.keep, dtype=bool)).sum())
        self.rollout_s.append(float(d.rollout_s))
        self.i2v_s.append(float(d.i2v_s))
        self.final_targets.append(int(getattr(d, "final_targets", 0)))
        self.imagined_targets.append(len({c.target for c in d.candidates}))
        gap = float(getattr(d, "target_gap", math.nan))
        if math.isfinite(gap):
            self.target_gap.append(gap)
        scores = np.asarray(d.scores, dtype=np.float64)
        self.term_spread.append(float(scores.max() - scores.min()) if scores.size else 0.0)
        plan = info.plan
        if plan is None or info.mode is not StepMode.PLAN or not plan.candidates:
            return
        without = np.asarray(plan.total_scores, dtype=np.float64) - info.term_scores[i]
        alt = int(np.argmax(without))
        if without[alt] > without[0]:  # candidates[0] is the chosen (best fused) one
            self.changed_choice += 1
            self.changed_target += plan.candidates[alt].target != plan.candidates[0].target

    def stats(self) -> ImaginationStats:
        return ImaginationStats(
            decisions=self.decisions,
            candidates=self.candidates,
            gated=self.gated,
            fallback_rate=self.gated / self.candidates if self.candidates else math.nan,
            changed_choice=self.changed_choice,
            changed_target=self.changed_target,
            final_targets=float(np.mean(self.final_targets)) if self.final_targets else math.nan,
            imagined_targets=float(np.mean(self.imagined_targets)) if self.imagined_targets else math.nan,
            target_gap=float(np.median(self.target_gap)) if self.target_gap else math.nan,
            term_spread=float(np.median(self.term_spread)) if self.term_spread else math.nan,
            rollout_s=LatencySummary.of(self.rollout_s),
            i2v_s=LatencySummary.of(self.i2v_s),
        )


@dataclass(frozen=True)
class RunResult:
    episode_id: str | None  # None for a free-text instruction
    scene: str
    task: str | None  # "r2r" | "objectnav" | None (free text)
    instruction: str
    variant: str
    grounding: str  # "language" (reasoner loaded, used by the stop rule) | "none"
    seed: int  # [-]
    metrics: EpisodeMetrics | None  # None without an episode (no goal)
    stopped: bool  # the agent called STOP
    stop_reason: str
    steps: int  # [decisions] incl. STOP
    collisions: int  # [-] collision events (simulator)
    odometry_error_m: float  # [m] final |odometry - ground truth|
    latency: LatencySummary  # agent compute per decision
    latency_parts: dict[str, LatencySummary]  # mapping / reasoner / planning / scoring medians etc.
    step_times: tuple[float, ...]  # [s] agent compute of every decision (for eval's pooled latency)
    sim_time_s: float  # [s]
    wall_time_s: float  # [s] whole run incl. scene loading
    notes: tuple[str, ...]  # why variants were skipped, what was unavailable
    config: RunConfig
    weights: dict[str, str] = field(default_factory=dict)  # component -> SHA-256 (12 hex) of its weights file
    realtime: Any = None  # RealtimeStats of a --realtime run (deadline misses, planning latency), else None
    guard: Any = None  # GuardStats with --guard (interventions, stops), else None
    commands: int = 0  # [-] velocity profiles sent to the motors (one per executed action)
    limit_violations: int = 0  # [-] profile samples outside the robot's limits (expected 0 under any fault)
    fault_stats: dict[str, Any] | None = None  # what the injected faults did (FaultStats); None: no faults
    goal_signal: str | None = None  # the reasoner's goal channel used (None: no reasoner)
    odometry_heading_error_rad: float = 0.0  # [rad] final |odometry yaw - ground-truth yaw|
    localization: str = "odometry"  # [-] LOCALIZATIONS entry the agent ran with
    pose_error_m: float = 0.0  # [m] final |agent's pose estimate (what it mapped with) - ground truth|
    pose_heading_error_rad: float = 0.0  # [rad] final |estimate yaw - ground-truth yaw|
    scan_match_rate: float = 0.0  # [-] fraction of frames whose pose the scan matcher corrected
    imagination: ImaginationStats | None = None  # vista / vistav2: what the imagination term did; else None

    def to_json(self) -> dict[str, Any]:
        from robot_nav.viz.jsonable import to_jsonable

        out = to_jsonable(self)
        out["step_times"] = [round(float(t), 6) for t in self.step_times]
        return out


# ================================================================================================ variants
def _load_reasoner(goal_signal: str | None = None) -> Any:
    """The language room's reasoner with its shipped weights (CheckpointError / RobotNavError if missing);
    `goal_signal` overrides PriorConfig.goal_signal (None: the default)."""
    try:
        from robot_nav.language.prior import LanguageReasoner, PriorConfig
    except ImportError as exc:
        raise RobotNavError(f"language reasoner unavailable: {exc}") from exc
    config = PriorConfig() if goal_signal is None else PriorConfig(goal_signal=goal_signal)
    reasoner = LanguageReasoner.from_weights(config=config)
    try:  # fingerprint of the weights just loaded (results name the weights they came from)
        from robot_nav.language.vision import default_weights_path

        p = default_weights_path()
        _loaded_weights["language"] = _file_sha(str(p), p.stat().st_mtime_ns)
    except (ImportError, OSError):
        pass
    return reasoner


def _load_imagination(variant: str, options: ImaginationOptions | None = None) -> Any:
    """The world-model room's imagination ScoreTerm for `variant` (`robot_nav.imagination.agent_term`),
    with `options` (None / defaults: the shipped term config) applied."""
    try:
        from robot_nav.imagination import agent_term  # type: ignore[attr-defined]
    except ImportError as exc:
        raise RobotNavError(
            f"imagination term unavailable (robot_nav.imagination.agent_term: {exc})"
        ) from exc
    if options is None or options.is_default():
        term = agent_term.build_score_term(variant)
    else:
        base = agent_term.default_term_config(variant)
        term = agent_term.build_score_term(variant, options.apply(base, variant))
    cfg = getattr(term, "config", None)
    shas: dict[str, str] = {}
    for name, getter in (("world_model", "weights_path"), ("i2v_head", "head_path")):
        if name == "i2v_head" and variant != "vistav2":
            continue  # only the full method uses the I2V head
        try:
            p = Path(getattr(cfg, getter)())
            shas[name] = _file_sha(str(p), p.stat().st_mtime_ns)
        except (AttributeError, TypeError, OSError):
            pass
    _term_weights[variant] = shas
    return term


# component -> SHA-256 (12 hex) of the weights file loaded in this process
_loaded_weights: dict[str, str] = {}
# variant -> {"world_model": sha, "i2v_head": sha} of its imagination term's weights
_term_weights: dict[str, dict[str, str]] = {}


# Component loaders by name, called as loader(variant, goal_signal, imagination_options); each returns the
# component or raises RobotNavError saying why it is missing.
COMPONENT_LOADERS: dict[str, Callable[[str, str | None, ImaginationOptions | None], Any]] = {
    "reasoner": lambda variant, goal_signal, options: _load_reasoner(goal_signal),
    "imagination": lambda variant, goal_signal, options: _load_imagination(variant, options),
}

IMAGINATION_SELECTIONS = ("top", "per_target")  # = imagination.agent_term.SELECTIONS (tested)


@dataclass(frozen=True)
class ImaginationOptions:
    """Overrides of the imagination term's config for `run` / `eval` (sweeps, val_seen tuning). None = the
    shipped value. Variants without an imagination term ignore them; vista ignores the gate."""

    gate_theta: float | None = None  # [-] vistav2's sigma_A gate percentile (FusionConfig.theta), in [0, 1]
    selection: str | None = None  # [-] which candidates are imagined (ImaginationTermConfig.selection)
    l1: float | None = None  # [-] weight of the imagination term (FusionConfig.l1), >= 0
    sample_steps: int | None = None  # [steps] student sampler's denoising steps, >= 1; None = checkpoint's

    def __post_init__(self) -> None:
        theta = self.gate_theta
        if theta is not None:
            number = isinstance(theta, int | float) and not isinstance(theta, bool)
            if not number or not 0.0 <= theta <= 1.0:  # NaN fails the range
                raise ConfigError(f"--gate-theta must be a number in [0, 1] (a percentile), got {theta!r}")
        if self.selection is not None and self.selection not in IMAGINATION_SELECTIONS:
            raise ConfigError(
                f"--imagination-selection must be one of {', '.join(IMAGINATION_SELECTIONS)}, "
                f"got {self.selection!r}"
            )
        l1 = self.l1
        if l1 is not None:
            number = isinstance(l1, int | float) and not isinstance(l1, bool)
            if not number or not (math.isfinite(l1) and l1 >= 0.0):
                raise ConfigError(f"--imagination-l1 must be a finite number >= 0, got {l1!r}")
        steps = self.sample_steps
        if steps is not None and (not isinstance(steps, int) or isinstance(steps, bool) or steps < 1):
            raise ConfigError(f"--sample-steps must be an int >= 1, got {steps!r}")

    def is_default(self) -> bool:
        return self == ImaginationOptions()

    def for_variant(self, variant: str) -> ImaginationOptions:
        """Only the overrides `variant` uses (vista has no gate)."""
        return self if variant == "vistav2" else dataclasses.replace(self, gate_theta=None)

    def key(self) -> str:
        """A stable text form of the overrides set (component cache key)."""
        return ",".join(f"{k}={v!r}" for k, v in sorted(dataclasses.asdict(self).items()) if v is not None)

    def apply(self, config: Any, variant: str) -> Any:
        """`config` (an ImaginationTermConfig) with these overrides applied (the gate only for vistav2)."""
        fusion = config.fusion
        if self.gate_theta is not None and variant == "vistav2":
            fusion = dataclasses.replace(fusion, theta=float(self.gate_theta))
        if self.l1 is not None:
            fusion = dataclasses.replace(fusion, l1=float(self.l1))
        out = dataclasses.replace(config, fusion=fusion)
        if self.selection is not None:
            out = dataclasses.replace(out, selection=self.selection)
        if self.sample_steps is not None:
            out = dataclasses.replace(out, sample_steps=self.sample_steps)
        return out


# RunConfig.localization: "scan_match" = odometry corrected against the map (robot_nav.mapping.scan_match);
# "odometry" = raw wheel odometry (every result before 2026-12-17)
LOCALIZATIONS: tuple[str, ...] = ("scan_match", "odometry")


def check_localization(localization: str) -> None:
    """ConfigError unless `localization` is one of LOCALIZATIONS."""
    if localization not in LOCALIZATIONS:
        raise ConfigError(f"--localization must be one of {', '.join(LOCALIZATIONS)}, got {localization!r}")


def check_goal_signal(goal_signal: str | None) -> None:
    """ConfigError unless `goal_signal` is None or one of language.prior.GOAL_SIGNALS."""
    from robot_nav.language.prior import GOAL_SIGNALS

    if goal_signal is not None and goal_signal not in GOAL_SIGNALS:
        raise ConfigError(f"--goal-signal must be one of {', '.join(GOAL_SIGNALS)}, got {goal_signal!r}")


@lru_cache(maxsize=8)
def _file_sha(path: str, mtime_ns: int) -> str:
    del mtime_ns  # cache key only
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:12]


def weights_fingerprint(reasoner: Any, variant: str | None = None) -> dict[str, str]:
    """Component -> SHA-256 (12 hex) of the weights this run used: "language" (when it has a reasoner) and,
    for an imagination variant, "world_model" (+ "i2v_head" for vistav2)."""
    out = dict(_loaded_weights) if reasoner is not None else {}
    if variant is not None:
        out.update(_term_weights.get(variant, {}))
    return out


def variant_requirements(config: AgentConfig) -> tuple[str, ...]:
    """Components a variant cannot run without (keys of COMPONENT_LOADERS)."""
    req = []
    if config.prior is not None:
        req.append("reasoner")
    if config.use_imagination:
        req.append("imagination")
    return tuple(req)


# (component, variant or, for the reasoner, its goal signal) -> loaded object or the error
_component_cache: dict[tuple[str, str], Any] = {}


def load_component(
    name: str, variant: str, goal_signal: str | None = None, imagination: ImaginationOptions | None = None
) -> Any:
    """Load (once per process) component `name` for `variant` (the reasoner: shared by all variants, one per
    `goal_signal`; the imagination term: one per variant and `imagination` options); raises RobotNavError if
    unavailable."""
    if name == "reasoner":
        key = (name, goal_signal or "")
    elif imagination is not None and not imagination.for_variant(variant).is_default():
        imagination = imagination.for_variant(variant)
        key = (name, f"{variant}@{imagination.key()}")
    else:
        key = (name, variant)
    if key not in _component_cache:
        try:
            _component_cache[key] = COMPONENT_LOADERS[name](variant, goal_signal, imagination)
        except (RobotNavError, ImportError, OSError) as exc:
            _component_cache[key] = RobotNavError(f"{type(exc).__name__}: {exc}")
    value = _component_cache[key]
    if isinstance(value, RobotNavError):
        raise value
    return value


def preferred_variants() -> tuple[str, ...]:
    """Registered variants, most preferred first."""
    known = [v for v in VARIANT_PREFERENCE if v in VARIANTS]
    return tuple(known + sorted(v for v in VARIANTS if v not in known))


def best_available_variant() -> tuple[str, tuple[str, ...]]:
    """(the most preferred variant whose components load here, notes on the ones skipped)."""
    notes = []
    for name in preferred_variants():
        try:
            for comp in variant_requirements(VARIANTS[name]):
                load_component(comp, name)
        except RobotNavError as exc:
            notes.append(f"variant {name!r} skipped: {exc}")
            continue
        return name, tuple(notes)
    raise ConfigError("no agent variant can run here: " + "; ".join(notes))


def build_agent(
    variant: str,
    limits: PlannerLimits,
    grounding: bool = True,
    goal_signal: str | None = None,
    localization: str = "scan_match",
    imagination: ImaginationOptions | None = None,
) -> tuple[Agent, str, tuple[str, ...]]:
    """(Agent of `variant`, grounding mode, notes). Required components must load (else RobotNavError); the
    reasoner (with goal channel `goal_signal`, None = its default) is also given to variants that do not
    score with it, for the shared stop rule. `localization` (LOCALIZATIONS): "odometry" turns the variant's
    scan matching off; `imagination` overrides the imagination term's config."""
    check_localization(localization)
    config = variant_config(variant)
    if localization == "odometry":
        config = dataclasses.replace(config, localization=None)
    elif config.localization is None:
        config = dataclasses.replace(config, localization=ScanMatchConfig())
    notes: list[str] = []
    required = variant_requirements(config)
    for comp in required:
        try:
            load_component(comp, variant, goal_signal, imagination)
        except RobotNavError as exc:
            raise RobotNavError(f"variant {variant!r} cannot run here: {exc}") from None
    reasoner = None
    if grounding or "reasoner" in required:
        try:
            reasoner = load_component("reasoner", variant, goal_signal)
        except RobotNavError as exc:
            notes.append(f"no goal grounding (the stop rule only has its step/frontier limits): {exc}")
    else:
        notes.append(
            "goal grounding turned off (--no-grounding): the stop rule only has its step/frontier limits"
        )
    imagination = (
        load_component("imagination", variant, imagination=imagination) if config.use_imagination else None
    )
    agent = Agent(config, limits, reasoner=reasoner, imagination=imagination)
    return agent, ("language" if reasoner is not None else "none"), tuple(notes)


# ================================================================================================ episodes
@lru_cache(maxsize=4)
def _split_set(split: str) -> Any:
    from robot_nav.tasks.splits import load_split

    return load_split(split)


def load_split_episodes(split: str) -> tuple[Episode, ...]:
    """Episodes of a committed split whose scenes are available here (cached per process)."""
    return _split_set(split).episodes


def split_scene_hash(split: str, scene_id: str) -> str | None:
    """The spec hash the split's episodes on `scene_id` were generated in (None: not recorded)."""
    return _split_set(split).scene_hash(scene_id)


@lru_cache(maxsize=1)
def _scene_sources() -> dict[str, str]:
    from robot_nav.scenes.registry import list_scenes

    return {s.name: s.source for s in list_scenes(None)}


def default_episode(split: str, scene: str | None = None) -> Episode:
    """The first R2R-style episode of `split` on a procedural scene (works without ../shared); with `scene`,
    the first episode on that scene."""
    episodes = load_split_episodes(split)
    if scene is not None:
        for e in episodes:
            if e.scene_id == scene:
                return e
        raise EpisodeError(
            f"split {split!r} has no episode on scene {scene!r}; give --instruction TEXT for a free run"
        )
    sources = _scene_sources()
    for task in ("r2r", "objectnav"):
        for e in episodes:
            if e.task == task and sources.get(e.scene_id) == "procedural":
                return e
    raise EpisodeError(f"split {split!r} has no episode on a procedural scene")


def find_episode(split: str, episode_id: str) -> Episode:
    for e in load_split_episodes(split):
        if e.episode_id == episode_id:
            return e
    from robot_nav.tasks.splits import load_split

    if any(e.episode_id == episode_id for e in load_split(split, available_only=False).episodes):
        raise EpisodeError(
            f"episode {episode_id!r} of split {split!r} needs a scene that is not available here"
        )
    raise EpisodeError(f"no episode {episode_id!r} in split {split!r} (see `robot-nav episodes show`)")


def resolve_scene_and_spec(name: str) -> tuple[Any, Any]:
    """(BuiltScene, SceneSpec or None) of a scene name/path; SceneError naming it otherwise."""
    from robot_nav.scenes.registry import resolve_scene, resolve_spec

    if name == "test_room":
        return resolve_scene(name), None
    try:
        spec = resolve_spec(name)
    except SceneError:
        raise
    except (OSError, ValueError) as exc:
        raise SceneError(f"cannot load scene {name!r}: {exc}") from exc
    from robot_nav.scenes.build import build_scene

    return build_scene(spec), spec


@lru_cache(maxsize=8)
def metric_grid(scene: str) -> Any:
    """The navigable grid the episodes' geodesics were generated on (same radius and resolution)."""
    from robot_nav.scenes.navgrid import build_navgrid
    from robot_nav.scenes.registry import resolve_spec
    from robot_nav.tasks.generate import GenerationConfig

    gen = GenerationConfig()
    return build_navgrid(resolve_spec(scene), gen.robot_radius, gen.grid_resolution)


def episode_metrics(episode: Episode, positions: np.ndarray, stopped: bool, collisions: int, steps: int):
    """habitat-lab / VLN-CE metrics of ground-truth positions (N, 2) [m] on `episode`."""
    from robot_nav.tasks.metrics import Trajectory, evaluate_episode, goal_distance_fn

    dist = goal_distance_fn(metric_grid(episode.scene_id), episode.goals_xy())
    traj = Trajectory(positions=positions, stop_called=stopped, collisions=collisions, steps=steps)
    return evaluate_episode(episode, traj, dist)


def episode_seed(split: str, episode_id: str, variant: str, base_seed: int) -> int:
    """Per-episode seed from (split, episode, variant, base seed): independent of worker count and order."""
    digest = hashlib.sha256(f"{split}\x1f{episode_id}\x1f{variant}\x1f{int(base_seed)}".encode()).digest()
    return int.from_bytes(digest[:4], "little") & 0x7FFFFFFF


# ================================================================================================ robot proxy
class _WatchedRobot(Robot):
    """Delegates to a SimRobot and remembers, per observation, the ground truth the metrics/recording need.

    The agent only ever receives what `observe()` returns (an Observation)."""

    def __init__(self, sim: Any, record: bool) -> None:
        self.sim = sim
        self.record = record
        self.last_obs: Observation | None = None
        self.last_gt: GroundTruth | None = None
        self.last_pose3d: np.ndarray | None = None
        self.last_odom_map: Pose2D | None = None
        self.gt_positions: list[tuple[float, float]] = []
        self.commands = 0  # [-] profiles the limiter sent to the motors
        self.limit_violations = 0  # [-] samples of those outside the robot's limits (expected 0)
        self._limits = LimiterLimits.from_spec(sim.spec)  # the spec's limits, checked independently

    def connect(self) -> None:
        self.sim.connect()

    def reset(self, pose: Pose2D | None = None, seed: int | None = None) -> Observation:
        self.gt_positions = []
        return self.sim.reset(pose, seed=seed)

    def observe(self) -> Observation:
        obs = self.sim.observe()
        self.last_obs = obs
        pose = self.sim.ground_truth_pose()
        self.gt_positions.append((pose.x, pose.y))
        if self.record:
            self.last_gt = self.sim.ground_truth()
            self.last_pose3d = self.sim.base_pose_3d()
            self.last_odom_map = self.sim.odometry_in_map()
        return obs

    def apply(self, action: Action) -> VelocityProfile:
        """The simulator's apply, with an independent check of what left the limiter against the spec."""
        profile = self.sim.apply(action)
        self.commands += 1
        self.limit_violations += int(np.count_nonzero(violation_mask(profile, self._limits)))
        return profile

    def close(self) -> None:
        self.sim.close()

    @property
    def is_connected(self) -> bool:
        return self.sim.is_connected

    @property
    def collisions(self) -> int:
        return int(self.sim.collisions)


# ================================================================================================ recording
def _colormap(values01: np.ndarray, cmap: int) -> np.ndarray:
    """(...,) values in [0, 1] -> (..., 3) uint8 RGB through an OpenCV colormap."""
    import cv2

    v = np.clip(np.nan_to_num(np.asarray(values01, dtype=np.float64)), 0.0, 1.0)
    u8 = (v * 255).round().astype(np.uint8).reshape(-1, 1)
    bgr = cv2.applyColorMap(u8, cmap).reshape(*v.shape, 3)
    return np.ascontiguousarray(bgr[..., ::-1])


def _yaw_quat(yaw: float) -> list[float]:  # xyzw
    return [0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)]


def agent_blueprint() -> Any:
    """Viewer layout of a run: 3D world | map, V_prior, camera | control, latency, scores, events."""
    from robot_nav.viz import import_rerun

    rrb = import_rerun().blueprint
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="world", origin="world"),
            rrb.Vertical(
                rrb.Spatial2DView(name="map (odom) + candidates", origin="agent/map"),
                rrb.Spatial2DView(name="V_prior + candidates", origin="agent/v_prior"),
                rrb.Spatial2DView(name="rgb", origin="world/robot/camera", contents=["$origin/rgb"]),
                rrb.Spatial2DView(name="depth", origin="world/robot/camera", contents=["$origin/depth"]),
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(name="v [m/s] commanded vs limited", origin="control/v"),
                rrb.TimeSeriesView(name="omega [rad/s] commanded vs limited", origin="control/omega"),
                rrb.TimeSeriesView(name="agent latency [s]", origin="agent/latency"),
                rrb.TimeSeriesView(name="real-time: misses, latency [s] (--realtime)", origin="realtime"),
                rrb.TimeSeriesView(name="scores / goal", origin="agent/score"),
                rrb.TimeSeriesView(name="scan matching: score, accepted", origin="agent/localization"),
                rrb.TextLogView(name="events", origin="events"),
            ),
            rrb.Vertical(  # imagination variants (vista / vistav2); empty otherwise
                rrb.Spatial2DView(
                    name="imagined frames (rows: candidates, cols: tau)", origin="agent/imagination/frames"
                ),
                rrb.Spatial2DView(name="chosen: imagined | real", origin="agent/imagination/chosen"),
                rrb.Spatial2DView(name="V_img (ego, x up) + gate", origin="agent/imagination/v_img"),
                rrb.Spatial2DView(name="fused l1 V_img + l2 V_prior (ego)", origin="agent/imagination/fused"),
                rrb.TextDocumentView(name="gate", origin="agent/imagination/gate"),
            ),
            column_shares=[2, 1, 1, 1],
        ),
        collapse_panels=True,
    )


class AgentRecorder:
    """A `robot_nav.viz.RunRecorder` (composition) plus the agent's view of each decision.

    Entities added to RunRecorder's layout:
        world/odom                        static T_map_odom (ground-truth pose at reset): the agent's frame
        world/odom/frontiers              frontier targets (points, radius ~ gain)
        world/odom/plan/candidates        final beam candidates' x_tau (LineStrips3D, colour = total score)
        world/odom/plan/chosen            the executed candidate; world/odom/plan/path its grid path
        world/odom/goal                   grounded goal (when the reasoner has one)
        world/task/{goals,reference_path} the episode's goals (with radius circles) and reference path
        agent/map                         explored/free/navigable/obstacle/frontier composite (image, +y up)
        agent/map/{candidates,chosen,robot,frontiers}   the same overlays in map pixels
        agent/v_prior (+ overlays)        V_prior as an inferno image (vlfm and later)
        agent/action/{dx,dy,dtheta}       chosen action; agent/mode changes as events
        agent/latency/{mapping,reasoner,planning,scoring,total} [s]; agent/score/*; agent/goal/*
        world/estimate, world/trajectory/estimate   the pose the agent mapped each frame with (map frame)
        agent/localization/{score,predicted_score,accepted,points}   the scan matcher's decision per frame
    Control series (commanded vs limited v, omega; wheels) come from RunRecorder.log_profile.
    """

    def __init__(self, path: Path, *, config: object, name: str, instruction: str, every: int = 1) -> None:
        from robot_nav.viz import RunRecorder, import_rerun

        self.rr = import_rerun()
        self.rec = RunRecorder(path, recording_name=name, config=config)
        self.rec.stream.send_blueprint(agent_blueprint())
        self.every = max(1, int(every))
        self._mode: str | None = None
        # (decision step due, tau, imagined rgb) of the chosen candidate, compared with the real view then
        self._pending: list[tuple[int, int, np.ndarray]] = []
        self._imagination_config_logged = False
        self.rec.log(
            "task/instruction",
            self.rr.TextDocument(instruction, media_type=self.rr.MediaType.TEXT),
            static=True,
        )

    # ------------------------------------------------------------------ static
    def log_static(self, scene: Any, spec: Any, odom_origin: Pose2D, episode: Episode | None) -> None:
        rr, rec = self.rr, self.rec
        rec.log_scene(scene)
        rec.log_camera(spec.intrinsics, spec.T_base_camera)
        rec.log_config(spec, name="robot_spec")
        rec.log(
            "world/odom",
            rr.Transform3D(
                translation=[odom_origin.x, odom_origin.y, 0.0], quaternion=_yaw_quat(odom_origin.yaw)
            ),
            static=True,
        )
        if episode is not None:
            goals = episode.goals_xy()
            circles = []
            for gx, gy in goals:
                a = np.linspace(0, 2 * math.pi, 48)
                r = episode.success_radius
                circles.append(np.column_stack([gx + r * np.cos(a), gy + r * np.sin(a), np.full(48, 0.02)]))
            rec.log(
                "world/task/goals",
                rr.Points3D(
                    np.column_stack([goals, np.full(len(goals), 0.05)]), radii=0.08, colors=[(230, 40, 40)]
                ),
                static=True,
            )
            rec.log(
                "world/task/goal_radius",
                rr.LineStrips3D(circles, colors=[(230, 40, 40)], radii=0.01),
                static=True,
            )
            ref = episode.reference_path_array()
            rec.log(
                "world/task/reference_path",
                rr.LineStrips3D(
                    [np.column_stack([ref[:, :2], np.full(len(ref), 0.03)])],
                    colors=[(240, 200, 40)],
                    radii=0.015,
                ),
                static=True,
            )
        rec.log_event(f"reset at {odom_origin}; episode {episode.episode_id if episode else '(free text)'}")

    # ------------------------------------------------------------------ per decision
    def log_decision(self, robot: _WatchedRobot, info: StepInfo, profile: VelocityProfile | None) -> None:
        rec = self.rec
        obs = robot.last_obs
        assert obs is not None
        rec.log_step(
            info.step, obs, gt=robot.last_gt, base_pose_3d=robot.last_pose3d, odom_in_map=robot.last_odom_map
        )
        if profile is not None:
            rec.log_profile(profile, obs.stamp)
        origin = getattr(robot.sim, "odom_origin", None)
        if origin is not None:  # the pose the agent mapped this frame with (scan-matched or raw odometry)
            rec.log_estimate(origin.compose(info.map_state.pose))
        if info.localization is not None:
            m = info.localization
            rec.log_scalar("agent/localization/score", m.score)
            rec.log_scalar("agent/localization/predicted_score", m.predicted_score)
            rec.log_scalar("agent/localization/accepted", float(m.accepted))
            rec.log_scalar("agent/localization/points", m.n_points)
        t = info.timings
        for key, value in (
            ("mapping", t.mapping_s),
            ("reasoner", t.reasoner_s),
            ("planning", t.planning_s),
            ("scoring", t.scoring_s),
            ("total", t.total_s),
        ):
            rec.log_scalar(f"agent/latency/{key}", value)
        a = info.action
        rec.log_scalar("agent/action/dx", a.dx)
        rec.log_scalar("agent/action/dy", a.dy)
        rec.log_scalar("agent/action/dtheta", a.dtheta)
        rec.log_scalar("agent/goal/confidence", info.goal.confidence)
        if math.isfinite(info.goal.distance):
            rec.log_scalar("agent/goal/distance", info.goal.distance)
        mode = info.mode.value
        if mode != self._mode:
            extra = f" ({info.stop.reason.value})" if info.action.stop else ""
            rec.log_event(f"step {info.step}: mode {mode}{extra}")
            self._mode = mode
        plan = info.plan
        if plan is not None and plan.candidates:
            rec.log_scalar("agent/score/best_total", float(plan.total_scores[0]))
            rec.log_scalar("agent/score/best_base", float(plan.base_scores[0]))
            for k, name in enumerate(info.term_names):
                if info.term_scores.shape[1]:
                    rec.log_scalar(f"agent/score/{name}", float(info.term_scores[k, 0]))
        if info.step % self.every == 0 or info.action.stop:
            self._log_maps(info)
        self._log_imagination(info, obs)

    def _log_maps(self, info: StepInfo) -> None:
        rr, rec = self.rr, self.rec
        m = info.map_state
        h, w = m.shape
        img = np.full((h, w, 3), 70, dtype=np.uint8)  # unexplored
        img[m.explored] = (170, 170, 170)  # explored, inflated zone
        img[m.navigable] = (225, 235, 225)
        img[m.obstacle] = (20, 20, 20)
        for f in m.frontiers:
            img[f.cells[:, 0], f.cells[:, 1]] = (40, 120, 240)
        rec.log("agent/map", rr.Image(np.ascontiguousarray(img[::-1])).compress(jpeg_quality=90))

        def px(xy: np.ndarray) -> np.ndarray:  # odom (x, y) -> image (u, v) of the flipped map
            xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
            return np.column_stack(
                [(xy[:, 0] - m.origin[0]) / m.resolution, h - (xy[:, 1] - m.origin[1]) / m.resolution]
            )

        pose = np.array([[m.pose.x, m.pose.y]])
        overlays: dict[str, Any] = {"robot": rr.Points2D(px(pose), radii=3.0, colors=[(230, 40, 40)])}
        if m.frontiers:
            targets = np.array([f.target for f in m.frontiers])
            gains = np.array([f.gain for f in m.frontiers])
            overlays["frontiers"] = rr.Points2D(
                px(targets), radii=2.5, colors=[(250, 160, 20)], labels=[f"gain {g:.1f} m²" for g in gains]
            )
            rec.log(
                "world/odom/frontiers",
                rr.Points3D(
                    np.column_stack([targets, np.full(len(targets), 0.05)]),
                    radii=np.clip(0.03 + 0.01 * gains, 0.03, 0.2),
                    colors=[(250, 160, 20)],
                    labels=[f"frontier {f.id}: gain {f.gain:.1f} m²" for f in m.frontiers],
                ),
            )
        else:
            rec.log("world/odom/frontiers", rr.Clear(recursive=False))
        plan = info.plan
        if plan is not None and plan.candidates:
            total = np.asarray(plan.total_scores, dtype=np.float64)
            span = float(total.max() - total.min())
            norm = (total - total.min()) / span if span > 0 else np.ones_like(total)
            colors = _colormap(norm, _cv2_const("COLORMAP_VIRIDIS"))
            strips = [np.vstack([pose, c.poses[:, :2]]) for c in plan.candidates]
            labels = []
            for k in range(len(plan.candidates)):
                terms = ", ".join(
                    f"{n} {info.term_scores[i, k]:+.2f}"
                    for i, n in enumerate(info.term_names)
                    if info.term_scores.shape[1]
                )
                labels.append(
                    f"#{k} S={total[k]:.2f} (S_base {plan.base_scores[k]:.2f}{', ' + terms if terms else ''})"
                )
            rec.log(
                "world/odom/plan/candidates",
                rr.LineStrips3D(
                    [np.column_stack([s, np.full(len(s), 0.04)]) for s in strips],
                    colors=colors,
                    radii=0.012,
                    labels=labels,
                ),
            )
            best = plan.candidates[0]
            chosen3 = np.column_stack([strips[0], np.full(len(strips[0]), 0.06)])
            rec.log(
                "world/odom/plan/chosen",
                rr.LineStrips3D([chosen3], colors=[(230, 40, 40)], radii=0.025, labels=[labels[0]]),
            )
            if len(best.path) > 1:
                rec.log(
                    "world/odom/plan/path",
                    rr.LineStrips3D(
                        [np.column_stack([best.path, np.full(len(best.path), 0.02)])],
                        colors=[(240, 120, 200)],
                        radii=0.01,
                    ),
                )
            overlays["candidates"] = rr.LineStrips2D(
                [px(s) for s in strips], colors=colors, radii=0.8, labels=labels
            )
            overlays["chosen"] = rr.LineStrips2D([px(strips[0])], colors=[(230, 40, 40)], radii=1.5)
        else:
            for child in ("candidates", "chosen", "path"):  # flat clears (recursive ones are deprecated)
                rec.log(f"world/odom/plan/{child}", rr.Clear(recursive=False))
            for key in ("candidates", "chosen"):
                overlays[key] = rr.Clear(recursive=False)
        if info.goal.xy is not None:
            rec.log(
                "world/odom/goal",
                rr.Points3D(
                    [[info.goal.xy[0], info.goal.xy[1], 0.1]],
                    radii=0.1,
                    colors=[(200, 40, 200)],
                    labels=[f"goal conf {info.goal.confidence:.2f}"],
                ),
            )
        for key, arch in overlays.items():
            rec.log(f"agent/map/{key}", arch)
        if info.v_prior is not None and info.v_prior.shape == (h, w):
            vp = _colormap(info.v_prior[::-1], _cv2_const("COLORMAP_INFERNO"))
            rec.log("agent/v_prior", rr.Image(vp).compress(jpeg_quality=90))
            for key, arch in overlays.items():
                rec.log(f"agent/v_prior/{key}", arch)

    def _log_imagination(self, info: StepInfo, obs: Observation) -> None:
        """Imagination term debug (vista / vistav2): imagined frames per candidate, the chosen candidate's
        imagined frames next to what the robot saw tau*stride decisions later, V_img / V_prior / fused maps
        on the egocentric grid (x forward = up), the candidate fan on them, sigma_A and gate decisions."""
        import cv2

        rr, rec = self.rr, self.rec
        due = [p for p in self._pending if p[0] <= info.step]
        self._pending = [p for p in self._pending if p[0] > info.step]
        for step, tau, imagined in due:
            if step == info.step:  # the real view at the step the imagined frame predicted
                R = imagined.shape[0]
                real = cv2.resize(obs.rgb, (R, R), interpolation=cv2.INTER_AREA)
                pair = np.concatenate([imagined, np.full((R, 2, 3), 255, np.uint8), real], axis=1)
                rec.log(f"agent/imagination/chosen/tau{tau}", rr.Image(pair))
        debug = next((d for d in info.term_debug if d is not None and hasattr(d, "decoded_steps")), None)
        if debug is None:
            return
        d: Any = debug
        if not self._imagination_config_logged and getattr(d, "config", None) is not None:
            rec.log_config(d.config, name="imagination_config")
            if d.head:
                rec.log_event(f"I2V head: {d.head}")
            self._imagination_config_logged = True
        rec.log_scalar("agent/latency/rollout", float(d.rollout_s))
        rec.log_scalar("agent/latency/i2v", float(d.i2v_s))
        K = len(d.candidates)
        if K == 0:
            return
        chosen = info.chosen
        k_best = next((k for k, c in enumerate(d.candidates) if c is chosen), None)
        if k_best is not None:
            for j, tau in enumerate(d.decoded_steps):
                self._pending.append((info.step + d.pose_index[j] + 1, int(tau), d.rgb[k_best, j]))
        if not (info.step % self.every == 0 or info.action.stop):
            return
        rows = [np.concatenate(list(d.rgb[k]), axis=1) for k in range(K)]  # (R, H'*R, 3) per candidate
        rec.log("agent/imagination/frames", rr.Image(np.concatenate(rows, axis=0)))
        lines = [f"step {d.step} ({d.variant}): gate threshold sigma <= {d.threshold:.4g}"]
        for k in range(K):
            tag = "chosen" if k == k_best else ""
            gate_txt = "kept" if d.keep[k] else "GATED"
            lines.append(
                f"row {k}: sigma_A {d.sigma[k]:.4f} {gate_txt}, raw {d.raw[k]:.3f}, "
                f"term {d.scores[k]:+.3f} {tag}"
            )
        rec.log("agent/imagination/gate", rr.TextDocument("\n".join(lines)))
        rec.log_scalar("agent/imagination/gated_fraction", float(1.0 - d.keep.mean()))
        G, res, half = d.grid.cells, d.grid.resolution, 0.5 * d.grid.size

        def ego_img(v: np.ndarray) -> np.ndarray:  # [iy, ix] (x fwd, y left) -> image with x up, y left
            return np.ascontiguousarray(np.asarray(v, dtype=np.float64).T[::-1, ::-1])

        def ego_px(p: np.ndarray) -> np.ndarray:  # egocentric (x, y) -> (u, v) pixels of ego_img
            return np.column_stack([G - (p[:, 1] + half) / res, G - (p[:, 0] + half) / res])

        from robot_nav.value.projection import relative_poses

        strips = [
            ego_px(np.vstack([[0.0, 0.0], relative_poses(c.poses, d.ego)[:, :2]])) for c in d.candidates
        ]
        colors = [(40, 200, 60) if d.keep[k] else (220, 40, 40) for k in range(K)]
        labels = [f"row {k}: {'kept' if d.keep[k] else 'gated'} {d.scores[k]:+.2f}" for k in range(K)]
        maps = {"v_img": d.v_img_fused, "fused": d.fused_map, "v_prior": d.v_prior_ego}
        if d.v_img_fused is None and d.frame_scores is not None:  # vista: no map, only frame scores
            for k in range(K):
                rec.log_scalar(f"agent/imagination/frame_score/row{k}", float(d.frame_scores[k].mean()))
        for name, grid in maps.items():
            if grid is None:
                continue
            g = np.asarray(grid, dtype=np.float64)
            span = float(g.max() - g.min())
            norm = (g - g.min()) / span if span > 0 else np.zeros_like(g)
            img = _colormap(ego_img(norm), _cv2_const("COLORMAP_INFERNO"))
            rec.log(f"agent/imagination/{name}", rr.Image(img))
            rec.log(
                f"agent/imagination/{name}/candidates",
                rr.LineStrips2D(strips, colors=colors, radii=0.4, labels=labels),
            )

    # ------------------------------------------------------------------ end
    def log_result(self, result: RunResult) -> None:
        out = result.to_json()
        out.pop("step_times", None)
        self.rec.log_config(out, name="result")
        m = result.metrics
        text = f"done: {result.steps} steps, stop={result.stop_reason}, collisions {result.collisions}"
        if m is not None:
            text += f", success {m.success:.0f}, SPL {m.spl:.2f}, NE {m.ne:.2f} m"
        self.rec.log_event(text)

    def close(self) -> None:
        self.rec.close()


def _cv2_const(name: str) -> int:
    import cv2

    return int(getattr(cv2, name))


# ================================================================================================ running
def run_episode_cli(config: RunConfig) -> RunResult:
    """Resolve the episode / scene / variant of `config`, run it closed loop, write the JSON if asked."""
    episode: Episode | None = None
    if config.instruction is None:
        if config.episode_id is not None:
            episode = find_episode(config.split, config.episode_id)
            if config.scene is not None and config.scene != episode.scene_id:
                raise ConfigError(
                    f"episode {episode.episode_id!r} is on scene {episode.scene_id!r}, "
                    f"not --scene {config.scene!r}"
                )
        else:
            episode = default_episode(config.split, config.scene)
    elif config.scene is None:
        config = dataclasses.replace(config, scene="test_room")
    scene_hash = split_scene_hash(config.split, episode.scene_id) if episode is not None else None
    return execute_run(config, episode, scene_hash)


def _guard_snapshot(driver: Any) -> Any:
    """A copy of a GuardedRobot's counters (GuardStats is mutable)."""
    stats = driver.stats
    return dataclasses.replace(stats, by_reason=dict(stats.by_reason))


def execute_run(
    config: RunConfig,
    episode: Episode | None,
    scene_hash: str | None = None,
    step_hook: Callable[[Any, Agent, StepInfo], None] | None = None,
) -> RunResult:
    """Run `episode` (or `config.instruction` in `config.scene`) closed loop with `config.variant`.

    `scene_hash`: the spec hash the episode was generated in; a scene that changed since is an EpisodeError
    (its start, goals and geodesics no longer hold) raised before anything runs. `step_hook(sim, agent,
    info)` is called after every decision's action was executed (diagnostics: ground truth is in `sim`)."""
    from robot_nav.robot.spec import load_robot_spec
    from robot_nav.sim.sim_robot import SimRobot

    t_wall = time.perf_counter()
    notes: list[str] = []
    variant = config.variant
    if variant is None:
        variant, skipped = best_available_variant()
        notes.extend(skipped)
    scene_name = episode.scene_id if episode is not None else (config.scene or "test_room")
    instruction = episode.instruction.instruction_text if episode is not None else str(config.instruction)
    resolved = dataclasses.replace(
        config,
        variant=variant,
        scene=scene_name,
        episode_id=episode.episode_id if episode is not None else None,
        sim=dataclasses.replace(config.sim, seed=config.seed),
    )
    spec = load_robot_spec(config.robot_urdf, config.robot)
    scene, scene_spec = resolve_scene_and_spec(scene_name)
    if scene_hash is not None and scene_spec is not None and scene_spec.spec_hash != scene_hash:
        raise EpisodeError(
            f"scene {scene_name!r} changed since episode {config.episode_id or ''} was generated (spec hash "
            f"{scene_spec.spec_hash} != {scene_hash}); regenerate the split: robot-nav episodes generate"
        )
    limits = PlannerLimits.from_spec(spec, resolved.sim.control_dt)
    agent, grounding, agent_notes = build_agent(
        variant,
        limits,
        config.grounding,
        config.goal_signal,
        config.localization,
        config.imagination_options,
    )
    notes.extend(agent_notes)
    if episode is not None:
        start: Pose2D | None = Pose2D(episode.start_position[0], episode.start_position[1], episode.start_yaw)
    else:
        start = None  # the scene's start hint

    recorder = None
    if config.rrd_path is not None:
        recorder = AgentRecorder(
            config.rrd_path,
            config=resolved,
            name=f"run {variant} {episode.episode_id if episode else scene_name}",
            instruction=instruction,
            every=config.record_every,
        )
    sim = SimRobot(spec, scene, resolved.sim)
    robot = _WatchedRobot(sim, record=recorder is not None)
    try:
        robot.connect()
        robot.reset(start, seed=config.seed)
        if recorder is not None:
            recorder.log_static(scene, spec, sim.odom_origin, episode)
        agent.reset(instruction)
        parts: dict[str, list[float]] = {"mapping": [], "reasoner": [], "planning": [], "scoring": []}
        tally = ImaginationTally() if agent.config.use_imagination else None

        def on_step(info: StepInfo, profile: VelocityProfile | None) -> None:
            if tally is not None:
                tally.observe(info)
            t = info.timings
            for key, value in zip(parts, (t.mapping_s, t.reasoner_s, t.planning_s, t.scoring_s), strict=True):
                parts[key].append(value)
            if recorder is not None:
                recorder.log_decision(robot, info, profile)
            if step_hook is not None:
                step_hook(sim, agent, info)

        driver: Robot = robot
        if config.guard:  # the guard sits below the planner, above the robot's own limiter
            from robot_nav.robot.guard import GuardedRobot

            driver = GuardedRobot(
                robot, spec, control_dt=resolved.sim.control_dt, recorder=recorder.rec if recorder else None
            )
        if config.realtime:
            from robot_nav.agent.realtime import run_recorded

            trace = run_recorded(driver, agent, resolved.sim.control_dt, config.max_steps, recorder, on_step)
        else:
            trace = run_episode(driver, agent, config.max_steps, on_step=on_step)
        if not trace.stopped:  # the last action was executed: record where it ended
            pose = sim.ground_truth_pose()
            robot.gt_positions.append((pose.x, pose.y))
        positions = np.asarray(robot.gt_positions, dtype=np.float64).reshape(-1, 2)
        collisions = int(sim.collisions)
        odom_err = float(sim.odometry_error())
        odom_yaw_err = float(sim.odometry_heading_error())
        correction = agent.localizer.correction if agent.localizer is not None else None
        if correction is not None:  # the agent's estimate now: its correction applied to odometry
            odom_pose = sim.odometry_in_map().relative_to(sim.odom_origin)
            pose_err, pose_yaw_err = sim.pose_estimate_error(correction.compose(odom_pose))
        else:
            pose_err, pose_yaw_err = odom_err, odom_yaw_err
        localizer = agent.localizer
        match_rate = 0.0
        if localizer is not None and localizer.frames:
            match_rate = localizer.accepted / localizer.frames
        sim_time = float(sim.sim_time)
        metrics = None
        if episode is not None:
            # success needs the agent's own STOP (habitat-lab `is_stop_called`): the stop rule's step-limit
            # stop ends the episode like a timeout and does not count as one
            called = trace.stopped and trace.stop_reason is not StopReason.STEP_LIMIT
            metrics = episode_metrics(episode, positions, called, collisions, trace.n_steps)
        result = RunResult(
            episode_id=episode.episode_id if episode is not None else None,
            scene=scene_name,
            task=episode.task if episode is not None else None,
            instruction=instruction,
            variant=variant,
            grounding=grounding,
            seed=config.seed,
            metrics=metrics,
            stopped=trace.stopped,
            stop_reason=trace.stop_reason.value
            if hasattr(trace.stop_reason, "value")
            else str(trace.stop_reason),
            steps=trace.n_steps,
            collisions=collisions,
            odometry_error_m=odom_err,
            latency=LatencySummary.of(trace.step_time),
            latency_parts={k: LatencySummary.of(v) for k, v in parts.items()},
            step_times=tuple(float(t) for t in trace.step_time),
            sim_time_s=sim_time,
            wall_time_s=time.perf_counter() - t_wall,
            notes=tuple(notes),
            config=resolved,
            weights=weights_fingerprint(agent.reasoner, variant),
            realtime=getattr(trace, "stats", None),
            guard=_guard_snapshot(driver) if config.guard else None,
            commands=robot.commands,
            limit_violations=robot.limit_violations,
            fault_stats=dataclasses.asdict(sim.faults.stats) if resolved.sim.faults else None,
            goal_signal=getattr(getattr(agent.reasoner, "config", None), "goal_signal", None),
            odometry_heading_error_rad=odom_yaw_err,
            localization=config.localization,
            pose_error_m=pose_err,
            pose_heading_error_rad=pose_yaw_err,
            scan_match_rate=match_rate,
            imagination=tally.stats() if tally is not None else None,
        )
        if recorder is not None:
            recorder.log_result(result)
    except BaseException as exc:
        if recorder is not None:  # the .rrd stays readable up to the last flushed step
            recorder.rec.log_event(f"run aborted: {type(exc).__name__}: {exc}", level="ERROR")
        raise
    finally:
        robot.close()
        if recorder is not None:
            recorder.close()
    if config.json_path is not None:
        import json

        path = Path(config.json_path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(result.to_json(), indent=2) + "\n")
    return result


__all__ = [
    "COMPONENT_LOADERS",
    "DEFAULT_SPLIT",
    "IMAGINATION_SELECTIONS",
    "VARIANT_PREFERENCE",
    "ImaginationOptions",
    "ImaginationStats",
    "ImaginationTally",
    "LatencySummary",
    "RunConfig",
    "RunResult",
    "best_available_variant",
    "build_agent",
    "default_episode",
    "episode_metrics",
    "episode_seed",
    "execute_run",
    "find_episode",
    "load_split_episodes",
    "metric_grid",
    "preferred_variants",
    "run_episode_cli",
    "split_scene_hash",
    "variant_requirements",
]
