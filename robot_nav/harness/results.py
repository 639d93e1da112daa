"""What a run produces: `RunResult` (one closed-loop run; `to_record()` is the eval harness's JSONL record)
and `ImaginationStats` (what the imagination term did over the run, accumulated by `ImaginationTally`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from robot_nav.agent.agent import StepInfo, StepMode
from robot_nav.agent.loop import LatencySummary

if TYPE_CHECKING:
    from robot_nav.harness.config import RunConfig
    from robot_nav.tasks.metrics import EpisodeMetrics


def finite_or_none(x: float) -> float | None:
    """`x` as a float for a JSON record, None when it is not a finite number (JSON has no NaN / inf)."""
    return float(x) if isinstance(x, (int, float)) and math.isfinite(x) else None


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
    reused: int = 0  # [-] decisions between imagined ones that took the last imagined values (imagine_every)
    reused_changed_choice: int = 0  # [-] of them, whose chosen candidate is not the best one without the term


class ImaginationTally:
    """Accumulates `ImaginationStats` from the `StepInfo` of every decision (`observe`, then `stats`)."""

    def __init__(self, term_name: str = "imagination") -> None:
        self.term_name = term_name
        self.decisions = self.candidates = self.gated = self.changed_choice = self.changed_target = 0
        self.reused = self.reused_changed_choice = 0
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
        if hasattr(d, "source_step"):  # ReuseDebug: a decision between imagined ones, values reused
            self.reused += 1
            self.reused_changed_choice += self._changed(info, i) is not None
            return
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
        changed = self._changed(info, i)
        if changed is not None:
            self.changed_choice += 1
            self.changed_target += changed

    @staticmethod
    def _changed(info: StepInfo, i: int) -> bool | None:
        """None if term `i` did not change the chosen candidate at this decision, else whether the one
        chosen without it leads to another target."""
        plan = info.plan
        if plan is None or info.mode is not StepMode.PLAN or not plan.candidates:
            return None
        without = np.asarray(plan.total_scores, dtype=np.float64) - info.term_scores[i]
        alt = int(np.argmax(without))
        if without[alt] > without[0]:  # candidates[0] is the chosen (best fused) one
            return bool(plan.candidates[alt].target != plan.candidates[0].target)
        return None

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
            reused=self.reused,
            reused_changed_choice=self.reused_changed_choice,
        )


# the fields of RunResult in an eval record (results.jsonl), in order
RECORD_FIELDS: tuple[str, ...] = (
    "metrics",
    "steps",
    "stopped",
    "stop_reason",
    "grounding",
    "goal_signal",
    "collisions",
    "commands",
    "limit_violations",
    "fault_stats",
    "guard",
    "odometry_error_m",
    "odometry_heading_error_rad",
    "localization",
    "pose_error_m",
    "pose_heading_error_rad",
    "scan_match_rate",
    "imagination",
    "imagination_frames",
    "latency",
    "step_times",
    "sim_time_s",
    "wall_time_s",
    "notes",
    "weights",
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
    stop_reason: str  # StopReason value; "step_limit" also when the run's --max-steps ended the episode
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
    # where the imagination term's frames came from: "model" (world model) | "oracle" (true frames rendered
    # by the simulator: privileged); None for variants without imagination
    imagination_frames: str | None = None

    def to_json(self) -> dict[str, Any]:
        from robot_nav.viz.jsonable import to_jsonable

        out = to_jsonable(self)
        out["step_times"] = [round(float(t), 6) for t in self.step_times]
        return out

    def to_record(self) -> dict[str, Any]:
        """The eval harness's per-episode fields (robot_nav.harness.evaluate adds the episode's identity):
        RECORD_FIELDS of `to_json()`, in that order."""
        out = self.to_json()
        rec = {key: out.get(key) for key in RECORD_FIELDS}
        rec["notes"] = list(self.notes)
        rec["weights"] = dict(self.weights)
        return rec


__all__ = ["RECORD_FIELDS", "ImaginationStats", "ImaginationTally", "LatencySummary", "RunResult"]
