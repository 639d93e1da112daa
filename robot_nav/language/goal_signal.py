"""`GoalSignal`: a reasoner's estimate that the instruction's goal is in view, the input of the agent's stop
rule (`robot_nav.agent.stop`, which re-exports it). It lives here, below the agent, because the language
room produces it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class GoalSignal:
    """The reasoner's estimate that the instruction's goal is in view (odom frame)."""

    confidence: float  # [-] in [0, 1]
    distance: float  # [m] from base_link to the grounded goal; inf when unknown
    xy: tuple[float, float] | None = None  # [m] odom position of the grounded goal, if localised
    views: int | None = None  # [-] distinct viewpoints that saw the grounded goal; None = not reported

    def __post_init__(self) -> None:
        if not (math.isfinite(self.confidence) and 0.0 <= self.confidence <= 1.0):
            raise ValueError(f"GoalSignal.confidence must be in [0, 1], got {self.confidence!r}")
        if math.isnan(self.distance) or self.distance < 0:
            raise ValueError(f"GoalSignal.distance must be >= 0 (inf allowed), got {self.distance!r}")
        if self.views is not None and not (isinstance(self.views, int) and self.views >= 0):
            raise ValueError(f"GoalSignal.views must be None or an int >= 0, got {self.views!r}")

    @classmethod
    def none(cls) -> GoalSignal:
        return cls(0.0, math.inf, None)
