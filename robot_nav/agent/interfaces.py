"""The agent's plug-in interfaces: the language `Reasoner` (LANGUAGE room), score terms fused with S_base
(the `vlfm` prior term here; the imagination term of `vista`/`vistav2` from the WORLD-MODEL room), and the
optional value-concentration cue of the stop rule.

Fusion is one sum, never an if-chain: S_fused(A) = S_base(A) + sum_terms term.score(A). Each term carries
its own weight (l1, l2, gamma) and may return 0 for candidates it gates out.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from robot_nav.agent.planner import Candidate, Planner
from robot_nav.agent.stop import GoalSignal, ValueConcentration
from robot_nav.mapping.mapper import MapState
from robot_nav.robot.types import Observation, Pose2D


@runtime_checkable
class Reasoner(Protocol):
    """Language side of the agent. Implementations must only use the Observation (no ground truth)."""

    def reset(self, instruction: str) -> None:
        """Start a new episode with this instruction (parse it, clear accumulated maps)."""

    def prior(self, instruction: str, obs: Observation, map_state: MapState) -> np.ndarray:
        """V_prior: (H, W) float grid aligned with `map_state` (same shape/origin), values in [0, 1]."""

    def goal_confidence(self, instruction: str, obs: Observation, map_state: MapState) -> GoalSignal:
        """How confidently the goal landmark is grounded now, how far it is, and where (odom)."""


@dataclass(frozen=True)
class RouteStep:
    """One thing to do on the route: a turn, landmarks to reach, or both (the turn first)."""

    text: str  # the clause it comes from
    turn: str | None  # one of TURN_ANGLES' keys, None = no turn
    phrases: tuple[str, ...]  # landmark phrases to reach, in order of mention
    stop: bool = False  # the clause asks the robot to stop there


@dataclass(frozen=True)
class RouteState:
    """The tracker's state at one decision (for the score term and for logging)."""

    index: int  # current step
    steps: tuple[RouteStep, ...]
    reference_heading: float  # [rad] odom heading the current step's turn is relative to
    wanted_heading: float | None  # [rad] odom heading the turn asks for while it is pending, else None
    step_travelled: float  # [m] driven since the current step began
    advanced_by: str  # why the current step began: "start", "landmark", "turned", "distance"

    @property
    def step(self) -> RouteStep | None:
        return self.steps[self.index] if self.steps else None


@dataclass(frozen=True, eq=False)
class ScoreContext:
    """Everything a score term may look at for one decision."""

    step: int  # decision index in the episode
    instruction: str
    observation: Observation
    map_state: MapState
    v_prior: np.ndarray | None  # (H, W) aligned with map_state, or None when the variant has no prior
    planner: Planner | None = (
        None  # the agent's planner (read-only: e.g. `extend` a candidate along its path)
    )
    route: RouteState | None = None  # instruction progress (agents with AgentConfig.route), else None


@runtime_checkable
class ScoreTerm(Protocol):
    """An additive score term: returns (K,) finite scores for K candidates (already weighted)."""

    name: str

    def reset(self, instruction: str) -> None: ...

    def score(self, candidates: Sequence[Candidate], context: ScoreContext) -> np.ndarray: ...


@runtime_checkable
class FrameSource(Protocol):
    """True future frames for the imagination term in place of the world model's (privileged: only a
    simulator can render what the robot *would* see; `--imagination-frames oracle`). The harness
    implements it with the simulator (`robot_nav.harness.frames.SimFrameSource`); the agent never
    imports the simulator."""

    name: str  # recorded with the frames ("oracle")

    def render(self, poses: np.ndarray, ego: Pose2D) -> tuple[np.ndarray, np.ndarray]:
        """poses (N, 3) base poses (x, y, yaw) in the agent's odom frame, `ego` the agent's pose estimate
        at this decision (the frame's anchor) -> (rgb (N, H, W, 3) uint8, depth (N, H, W) float32 [m], 0 =
        no return) at the robot camera's own resolution and intrinsics."""
        ...


@runtime_checkable
class LandmarkEvidenceSource(Protocol):
    """Optional extra of a `Reasoner`: per landmark phrase, how clearly and how near the latest frame shows
    it (`robot_nav.language.prior.LandmarkEvidence`; the instruction-progress tracker reads it)."""

    @property
    def landmark_evidence(self) -> tuple: ...


@runtime_checkable
class ValueConcentrationSource(Protocol):
    """Optional extra of an imagination term: the stop rule's value-concentration cue."""

    def concentration(self, context: ScoreContext) -> ValueConcentration | None: ...
