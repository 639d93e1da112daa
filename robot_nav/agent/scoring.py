"""Score terms shipped with the agent: the `vlfm` language-prior term and the `pointgoal` distance term.

    PriorValueTerm:  l2 * sum_tau gamma^tau V_prior(x_tau, y_tau)  +  l_target * V_prior(target)
    PointGoalTerm:   -w_goal * |target - goal|      (straight line; the goal position is given)

x_tau are the candidate's poses after each of its n*H actions. The second (VLFM-style frontier value)
term reads V_prior at the candidate's path end, because a short horizon alone barely separates
candidates heading to different frontiers; set `l_target = 0` for the pure formula of DESIGN.md.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from robot_nav.agent.interfaces import ScoreContext
from robot_nav.agent.planner import Candidate
from robot_nav.errors import ConfigError


@dataclass(frozen=True)
class PriorTermConfig:
    l2: float = 1.0  # [-] weight of the discounted V_prior sum along the poses x_tau
    gamma: float = 0.9  # [-] discount per step tau
    l_target: float = 4.0  # [-] weight of V_prior at the candidate's target (path end)
    target_radius: float = 0.5  # [m] V_prior at the target = max over cells within this radius

    def __post_init__(self) -> None:
        for name in ("l2", "l_target", "target_radius"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"PriorTermConfig.{name} must be finite and >= 0, got {value!r}")
        if not (0.0 < self.gamma <= 1.0):
            raise ConfigError(f"PriorTermConfig.gamma must be in (0, 1], got {self.gamma!r}")


class PriorValueTerm:
    name = "prior"

    def __init__(self, config: PriorTermConfig | None = None) -> None:
        self.config = config or PriorTermConfig()

    def reset(self, instruction: str) -> None:  # stateless
        return None

    def score(self, candidates: Sequence[Candidate], context: ScoreContext) -> np.ndarray:
        cfg = self.config
        out = np.zeros(len(candidates))
        v = context.v_prior
        if v is None or not candidates:
            return out
        state = context.map_state
        n = max(len(c.poses) for c in candidates)
        disc = cfg.gamma ** np.arange(1, n + 1)  # (T,) gamma^tau, tau = 1..T
        r = max(math.ceil(cfg.target_radius / state.resolution), 0)
        h, w = state.shape
        for i, c in enumerate(candidates):
            vals = state.sample(v, c.poses[:, :2], fill=0.0)  # (T,)
            out[i] = cfg.l2 * float(np.dot(disc[: len(vals)], vals))
            if cfg.l_target > 0:
                iy, ix = state.world_to_cell(np.array(c.target))
                win = v[max(iy - r, 0) : min(iy + r + 1, h), max(ix - r, 0) : min(ix + r + 1, w)]
                out[i] += cfg.l_target * (float(win.max()) if win.size else 0.0)
        return out


class PointGoalTerm:
    """`pointgoal`: -w_goal times the straight-line distance [m] from each candidate's target (path end) to
    the given goal, so that while the goal is unexplored the frontiers towards it win. `goal` is set by the
    agent at reset (odom frame); None scores 0."""

    name = "point_goal"

    def __init__(self, config: object) -> None:
        self.w_goal = float(getattr(config, "w_goal", 1.0))
        self.goal: tuple[float, float] | None = None

    def reset(self, instruction: str) -> None:  # the goal comes with Agent.reset, not the instruction
        return None

    def score(self, candidates: Sequence[Candidate], context: ScoreContext) -> np.ndarray:
        if self.goal is None or not candidates:
            return np.zeros(len(candidates))
        ends = np.array([c.target for c in candidates], dtype=np.float64).reshape(-1, 2)
        return -self.w_goal * np.hypot(ends[:, 0] - self.goal[0], ends[:, 1] - self.goal[1])
