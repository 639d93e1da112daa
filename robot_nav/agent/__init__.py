"""Agent room: frontier planner with beam search, score-term fusion, the shared stop rule, variants.

Public surface:
- `Agent`, `AgentConfig`, `VARIANTS`, `variant_config`, `StepInfo`, `StepMode`, `StepTimings` (agent.py)
- `Planner`, `PlannerConfig`, `PlannerLimits`, `Candidate`, `GoalTarget`, `PlanResult` (planner.py)
- `StopRule`, `StopConfig`, `StopDecision`, `StopReason`, `GoalSignal`, `ValueConcentration`, `StopInputs`,
  `first_stop` (stop.py)
- `Reasoner`, `ScoreTerm`, `ScoreContext`, `ValueConcentrationSource`, `FrameSource` (interfaces.py)
- `PriorValueTerm`, `PriorTermConfig`, `PointGoalTerm` (scoring.py); `PointGoalConfig` (agent.py);
  `run_episode`, `EpisodeTrace` (loop.py)
"""

from robot_nav.agent.agent import (
    VARIANTS,
    Agent,
    AgentConfig,
    PointGoalConfig,
    StepInfo,
    StepMode,
    StepTimings,
    variant_config,
)
from robot_nav.agent.interfaces import (
    FrameSource,
    Reasoner,
    ScoreContext,
    ScoreTerm,
    ValueConcentrationSource,
)
from robot_nav.agent.loop import EpisodeTrace, run_episode
from robot_nav.agent.planner import Candidate, GoalTarget, Planner, PlannerConfig, PlannerLimits, PlanResult
from robot_nav.agent.scoring import PointGoalTerm, PriorTermConfig, PriorValueTerm
from robot_nav.agent.stop import (
    GoalSignal,
    StopConfig,
    StopDecision,
    StopInputs,
    StopReason,
    StopRule,
    ValueConcentration,
    first_stop,
)

__all__ = [
    "VARIANTS",
    "Agent",
    "AgentConfig",
    "Candidate",
    "EpisodeTrace",
    "FrameSource",
    "GoalSignal",
    "GoalTarget",
    "PlanResult",
    "Planner",
    "PlannerConfig",
    "PlannerLimits",
    "PointGoalConfig",
    "PointGoalTerm",
    "PriorTermConfig",
    "PriorValueTerm",
    "Reasoner",
    "ScoreContext",
    "ScoreTerm",
    "StepInfo",
    "StepMode",
    "StepTimings",
    "StopConfig",
    "StopDecision",
    "StopInputs",
    "StopReason",
    "StopRule",
    "ValueConcentration",
    "ValueConcentrationSource",
    "first_stop",
    "run_episode",
    "variant_config",
]
