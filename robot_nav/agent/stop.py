"""The one stop rule shared by every variant (DESIGN.md: fair comparisons need one stop rule).

`StopRule.check(...)` stops, in priority order, when
1. the goal is grounded: the reasoner's `GoalSignal.confidence >= confidence_threshold`, its
   `distance <= stop_distance`, seen from at least `min_views` distinct viewpoints (when the reasoner
   reports views), for `confirm_steps` consecutive decisions whose grounded xy stay within
   `consistency_radius` of each other (a goal that jumps around the map is not grounded), and only
   once the robot has travelled `travel_per_clause` metres (odometry path) per instruction clause before
   the goal's clause: a crude progress proxy through the sub-instructions, since a robot cannot have
   followed "enter the corridor, pass the picture, ..." without moving (the goal landmark's category
   is often also right next to the start: "the green painting" vs a painting beside the start pose);
2. the value concentrates near the agent (imagination variants; off unless `value_mass_threshold` is set):
   `ValueConcentration.mass_near >= value_mass_threshold` together with a grounding confidence of at
   least `value_confidence_floor`;
3. no reachable frontier or goal target has existed for `no_frontier_patience` consecutive decisions;
4. the step limit `max_steps` is reached.

`first_stop(config, inputs, clauses)` replays the rule over a recorded sequence of its inputs (offline
tuning from decision traces: `benchmarks/stop_rule/tune_stop.py`).

    python -c "from robot_nav.agent.stop import StopConfig; print(StopConfig())"
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

from robot_nav.errors import ConfigError
from robot_nav.language.goal_signal import GoalSignal


class StopReason(enum.Enum):
    NONE = "none"
    GOAL_GROUNDED = "goal_grounded"
    VALUE_CONCENTRATED = "value_concentrated"
    NO_FRONTIER = "no_frontier"
    STEP_LIMIT = "step_limit"


@dataclass(frozen=True)
class ValueConcentration:
    """How much of the (imagined) value mass lies near the agent; provided by imagination variants."""

    mass_near: float  # [-] fraction in [0, 1] of the value map within a radius of the robot


@dataclass(frozen=True)
class StopConfig:
    max_steps: int = 500  # [decisions] step limit
    confidence_threshold: float = 0.6  # [-] goal grounding confidence needed to stop
    stop_distance: float = 1.0  # [m] the grounded goal must be at most this far
    confirm_steps: int = 2  # [decisions] consecutive grounded decisions before stopping
    min_views: int = 2  # [-] distinct viewpoints the grounded goal needs (if the reasoner reports views)
    consistency_radius: float = 0.5  # [m] grounded xy of consecutive confirming decisions stay this close
    travel_per_clause: float = 0.75  # [m] path length needed per clause before the goal's; 0 = no gate
    no_frontier_patience: int = 8  # [decisions] without any candidate before stopping
    value_mass_threshold: float | None = None  # [-] value-concentration cue; None disables it
    value_confidence_floor: float = 0.3  # [-] grounding confidence needed with the value cue

    def __post_init__(self) -> None:
        for name in ("max_steps", "confirm_steps", "no_frontier_patience", "min_views"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ConfigError(f"StopConfig.{name} must be an int >= 1, got {value!r}")
        for name in ("confidence_threshold", "value_confidence_floor"):
            value = getattr(self, name)
            if not (0.0 <= value <= 1.0):
                raise ConfigError(f"StopConfig.{name} must be in [0, 1], got {value!r}")
        if not (math.isfinite(self.stop_distance) and self.stop_distance > 0):
            raise ConfigError(f"StopConfig.stop_distance must be finite and > 0, got {self.stop_distance!r}")
        if not (math.isfinite(self.consistency_radius) and self.consistency_radius > 0):
            raise ConfigError(
                f"StopConfig.consistency_radius must be finite and > 0, got {self.consistency_radius!r}"
            )
        if not (math.isfinite(self.travel_per_clause) and self.travel_per_clause >= 0):
            raise ConfigError(
                f"StopConfig.travel_per_clause must be finite and >= 0, got {self.travel_per_clause!r}"
            )
        if self.value_mass_threshold is not None and not (0.0 < self.value_mass_threshold <= 1.0):
            raise ConfigError(
                "StopConfig.value_mass_threshold must be None or in (0, 1], "
                f"got {self.value_mass_threshold!r}"
            )


@dataclass(frozen=True)
class StopDecision:
    stop: bool
    reason: StopReason


class StopRule:
    """Stateful (counts consecutive grounded / candidate-less decisions); `reset()` per episode."""

    def __init__(self, config: StopConfig | None = None) -> None:
        self.config = config or StopConfig()
        self.reset()

    def reset(self, clauses: int = 1) -> None:
        """New episode; `clauses` = number of sub-instructions of its instruction (1 = a bare goal)."""
        if not (isinstance(clauses, int) and clauses >= 1):
            raise ValueError(f"StopRule.reset: clauses must be an int >= 1, got {clauses!r}")
        self._required_travel = self.config.travel_per_clause * (clauses - 1)  # [m]
        self._grounded = 0
        self._grounded_xy: tuple[float, float] | None = None
        self._no_candidates = 0

    @property
    def steps_without_candidates(self) -> int:
        return self._no_candidates

    def check(
        self,
        step: int,
        goal: GoalSignal,
        has_candidates: bool,
        value: ValueConcentration | None = None,
        travelled: float | None = None,
    ) -> StopDecision:
        """Decide at decision `step` (0-based count of decisions already taken).

        `travelled` [m]: odometry path length so far; None = not tracked (no progress gate)."""
        cfg = self.config
        grounded = (
            goal.confidence >= cfg.confidence_threshold
            and goal.distance <= cfg.stop_distance
            and (goal.views is None or goal.views >= cfg.min_views)
            and (travelled is None or travelled >= self._required_travel)
        )
        if not grounded:
            self._grounded, self._grounded_xy = 0, None
        else:
            consistent = (
                self._grounded_xy is None
                or goal.xy is None
                or math.dist(goal.xy, self._grounded_xy) <= cfg.consistency_radius
            )
            self._grounded = self._grounded + 1 if consistent else 1
            if self._grounded_xy is None or not consistent:
                self._grounded_xy = goal.xy  # the first decision of a streak anchors it
        self._no_candidates = 0 if has_candidates else self._no_candidates + 1
        if self._grounded >= cfg.confirm_steps:
            return StopDecision(True, StopReason.GOAL_GROUNDED)
        if (
            cfg.value_mass_threshold is not None
            and value is not None
            and value.mass_near >= cfg.value_mass_threshold
            and goal.confidence >= cfg.value_confidence_floor
        ):
            return StopDecision(True, StopReason.VALUE_CONCENTRATED)
        if self._no_candidates >= cfg.no_frontier_patience:
            return StopDecision(True, StopReason.NO_FRONTIER)
        if step + 1 >= cfg.max_steps:
            return StopDecision(True, StopReason.STEP_LIMIT)
        return StopDecision(False, StopReason.NONE)


@dataclass(frozen=True)
class StopInputs:
    """What `StopRule.check` saw at one decision (recorded for an offline replay)."""

    goal: GoalSignal
    has_candidates: bool
    value: ValueConcentration | None = None
    travelled: float | None = None  # [m] odometry path length so far


def first_stop(config: StopConfig, inputs: Sequence[StopInputs], clauses: int = 1) -> tuple[int, StopReason]:
    """(decision index, reason) of the first stop `config` makes on `inputs`; (len - 1, NONE) if none.

    Exact for a recorded run whenever nothing but the stop rule depends on the config: the run is the same
    up to that first stop."""
    rule = StopRule(config)
    rule.reset(clauses=clauses)
    for step, x in enumerate(inputs):
        decision = rule.check(step, x.goal, x.has_candidates, x.value, x.travelled)
        if decision.stop:
            return step, decision.reason
    return len(inputs) - 1, StopReason.NONE
