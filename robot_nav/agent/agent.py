"""The closed-loop agent: ScanMatcher -> Mapper -> Reasoner -> Planner (beam) -> StopRule -> Action.

Every variant corrects its odometry pose against its own map first (`AgentConfig.localization`, correlative
scan matching: robot_nav.mapping.scan_match); everything downstream sees the corrected pose as
`Observation.odom`. `localization=None` uses raw wheel odometry (`--localization odometry`).

Variants are configurations of this one class (`VARIANTS`): `frontier` uses S_base only, `vlfm` adds the
language prior term (`PriorValueTerm`). `vista` / `vistav2` plug their imagination `ScoreTerm` into the
same fusion sum via `Agent(..., imagination=term)` with `AgentConfig.use_imagination=True`.

All variants share one sensor suite and one stop rule: when a reasoner is given it is used for goal
grounding (the stop rule) by every variant, including `frontier`; only `vlfm`+ also score with V_prior.

Episode start: the agent first turns in place once (`initial_spin`, until odometry reports a full turn)
to see around itself, as a real robot would. When the planner finds no reachable target, it turns in
place (searching) and the stop rule ends the episode after `StopConfig.no_frontier_patience` such
decisions. Targets given up for lack of progress are retried once (`retry_blocked`) before that: a
frontier given up while the robot was stuck elsewhere is often the way on.

    python -c "from robot_nav.agent import VARIANTS; print(sorted(VARIANTS))"
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from robot_nav.agent.interfaces import (
    LandmarkEvidenceSource,
    Reasoner,
    RouteState,
    ScoreContext,
    ScoreTerm,
    ValueConcentrationSource,
)
from robot_nav.agent.planner import Candidate, GoalTarget, Planner, PlannerConfig, PlannerLimits, PlanResult
from robot_nav.agent.route import RouteConfig, RouteTerm, RouteTracker, route_steps
from robot_nav.agent.scoring import PointGoalTerm, PriorTermConfig, PriorValueTerm
from robot_nav.agent.stop import GoalSignal, StopConfig, StopDecision, StopReason, StopRule
from robot_nav.errors import ConfigError
from robot_nav.mapping.mapper import Mapper, MapperConfig, MapState
from robot_nav.mapping.scan_match import MatchResult, ScanMatchConfig, ScanMatcher
from robot_nav.robot.types import Action, Observation


@dataclass(frozen=True)
class PointGoalConfig:
    """The `pointgoal` ceiling: the goal position is given (odom frame, `Agent.reset(point_goal=...)`)
    instead of grounded from language; the same mapper, planner and stop rule run on it."""

    w_goal: float = 1.0  # [1/m] cost of the straight-line distance from a candidate's target to the goal
    #                      (PointGoalTerm): frontiers towards the goal win while the goal is unexplored

    def __post_init__(self) -> None:
        if not (math.isfinite(self.w_goal) and self.w_goal >= 0):
            raise ConfigError(f"PointGoalConfig.w_goal must be finite and >= 0, got {self.w_goal!r}")


@dataclass(frozen=True)
class EscapeConfig:
    """Back away from an obstacle the robot is already inside the footprint of. A diff-drive base turning on
    the spot sweeps its full footprint radius (rn_diffbot: the wheels, 0.265 m), so a robot whose centre is
    nearer than that to a mapped obstacle ahead hits it whatever way it turns; reversing along its heading,
    over explored free cells that lie farther from obstacles, is the one motion that cannot."""

    margin: float = 0.02  # [m] escape while the map clearance at the pose is < footprint radius + this
    speed: float = 0.15  # [m/s] reverse speed
    front: float = 1.75  # [rad] only when the nearest obstacle cell is within this bearing of the heading

    def __post_init__(self) -> None:
        for name in ("margin", "speed", "front"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"EscapeConfig.{name} must be finite and >= 0, got {value!r}")


@dataclass(frozen=True)
class AgentConfig:
    variant: str = "frontier"  # name recorded in logs/results
    mapper: MapperConfig = field(default_factory=MapperConfig)
    # drift correction of the odometry pose against the map (scan matching); None = raw odometry
    localization: ScanMatchConfig | None = field(default_factory=ScanMatchConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    stop: StopConfig = field(default_factory=StopConfig)
    prior: PriorTermConfig | None = None  # V_prior score term (vlfm and later); None = not used
    use_imagination: bool = False  # True: an imagination ScoreTerm must be passed to Agent
    goal_target_confidence: float = 0.3  # [-] grounding confidence above which the goal becomes a target
    goal_target_radius: float = 0.6  # [m] goal region radius handed to the planner
    initial_spin: bool = True  # turn in place once (2 pi by odometry) at episode start
    spin_rate: float = 0.5  # [-] fraction of omega_max used when turning in place (spin, search)
    stuck_window: int = 25  # [decisions] on one target without stuck_progress -> give the target up
    stuck_progress: float = 0.25  # [m] path-length decrease towards the target expected over the window
    give_up_decisions: int = 150  # [decisions] a given-up target stays blocked this long
    stall_guard: bool = False  # True: the robot moved < stuck_progress in stuck_window plan decisions,
    #                            whatever its targets -> all of them are given up (catches switching between
    #                            targets); off by default: neutral on SR/SPL on val_seen (docs/agent.md)
    retry_blocked: bool = True  # when no target is left, given-up targets are unblocked (once each)
    escape: EscapeConfig | None = None  # reverse out of obstacles inside the footprint; None = off
    # the goal position given instead of language (the `pointgoal` ceiling); None = language-guided
    point_goal: PointGoalConfig | None = None
    # instruction progress: follow the instruction clause by clause, scoring the turn each clause asks for
    # (robot_nav.agent.route); None = off
    route: RouteConfig | None = None

    def __post_init__(self) -> None:
        if not self.variant or not isinstance(self.variant, str):
            raise ConfigError(f"AgentConfig.variant must be a non-empty string, got {self.variant!r}")
        if not (0.0 <= self.goal_target_confidence <= 1.0):
            raise ConfigError(
                f"AgentConfig.goal_target_confidence must be in [0, 1], got {self.goal_target_confidence!r}"
            )
        if not (math.isfinite(self.goal_target_radius) and self.goal_target_radius > 0):
            raise ConfigError(f"AgentConfig.goal_target_radius must be > 0, got {self.goal_target_radius!r}")
        if not (0.0 < self.spin_rate <= 1.0):
            raise ConfigError(f"AgentConfig.spin_rate must be in (0, 1], got {self.spin_rate!r}")
        for name in ("stuck_window", "give_up_decisions"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ConfigError(f"AgentConfig.{name} must be an int >= 1, got {value!r}")
        if not (math.isfinite(self.stuck_progress) and self.stuck_progress >= 0):
            raise ConfigError(
                f"AgentConfig.stuck_progress must be finite and >= 0, got {self.stuck_progress!r}"
            )
        if self.point_goal is not None and (self.prior is not None or self.use_imagination):
            raise ConfigError(
                f"AgentConfig {self.variant!r}: a point-goal agent uses no language prior or imagination"
            )


VARIANTS: dict[str, AgentConfig] = {
    "frontier": AgentConfig(variant="frontier"),
    "vlfm": AgentConfig(variant="vlfm", prior=PriorTermConfig()),
    # vlfm + instruction progress (the clause's turn scored, clause by clause): robot_nav.agent.route
    "vlfm_route": AgentConfig(variant="vlfm_route", prior=PriorTermConfig(), route=RouteConfig()),
    # imagination variants: the term comes from robot_nav.agent.imagination_term.build_score_term(name)
    "vista": AgentConfig(variant="vista", prior=PriorTermConfig(), use_imagination=True),
    "vistav2": AgentConfig(variant="vistav2", prior=PriorTermConfig(), use_imagination=True),
    # ceiling, not a method: the goal position is given (PointNav), no language; same mapper / planner / stop
    "pointgoal": AgentConfig(variant="pointgoal", point_goal=PointGoalConfig()),
}


def variant_config(name: str) -> AgentConfig:
    """The registered config of variant `name` (ConfigError naming the known ones otherwise)."""
    try:
        return VARIANTS[name]
    except KeyError:
        raise ConfigError(f"unknown agent variant {name!r}; known: {', '.join(sorted(VARIANTS))}") from None


class StepMode(enum.Enum):
    SPIN = "spin"  # initial look-around
    PLAN = "plan"  # executing the best candidate's first action
    SEARCH = "search"  # no candidate: turning in place
    ESCAPE = "escape"  # reversing out of an obstacle inside the footprint (AgentConfig.escape)
    STOP = "stop"


@dataclass(frozen=True)
class StepTimings:
    mapping_s: float  # [s] scan matching + map update
    reasoner_s: float  # [s] prior + goal grounding
    planning_s: float  # [s] search + rollouts + beam, including scoring
    scoring_s: float  # [s] inside score terms only
    total_s: float  # [s]


@dataclass(frozen=True, eq=False)
class StepInfo:
    """Everything about one decision, for logging (Rerun) and evaluation."""

    step: int
    mode: StepMode
    action: Action
    stop: StopDecision
    map_state: MapState
    goal: GoalSignal
    v_prior: np.ndarray | None  # (H, W) aligned with map_state
    plan: PlanResult | None  # None while spinning
    term_names: tuple[str, ...]  # score terms, in fusion order
    term_scores: np.ndarray  # (n_terms, K) per final candidate, same order as plan.candidates
    blocked: tuple[tuple[float, float], ...]  # [m] odom targets given up (no progress), still blocked
    timings: StepTimings
    term_debug: tuple[object, ...] = ()  # per term: its `last_debug` / `last_reuse` of this step (or None)
    localization: MatchResult | None = None  # the scan matcher's decision for this frame (None: off)
    route: RouteState | None = None  # instruction progress at this decision (AgentConfig.route), else None

    @property
    def chosen(self) -> Candidate | None:
        return self.plan.best if self.plan is not None and self.mode is StepMode.PLAN else None


class Agent:
    """One agent for all variants. `reset(instruction)`, then `act(observation) -> Action` each step."""

    def __init__(
        self,
        config: AgentConfig,
        robot_limits: PlannerLimits,
        reasoner: Reasoner | None = None,
        imagination: ScoreTerm | None = None,
    ) -> None:
        if config.prior is not None and reasoner is None:
            raise ConfigError(f"agent variant {config.variant!r} scores with V_prior and needs a reasoner")
        if config.use_imagination and imagination is None:
            raise ConfigError(f"agent variant {config.variant!r} needs an imagination score term")
        if imagination is not None and not config.use_imagination:
            raise ConfigError(f"agent variant {config.variant!r} does not use imagination, but one was given")
        self.config = config
        self.limits = robot_limits
        self.reasoner = reasoner
        mapper_cfg = config.mapper
        if robot_limits.robot_radius is not None:
            mapper_cfg = dataclasses.replace(mapper_cfg, robot_radius=robot_limits.robot_radius)
        self.mapper = Mapper(mapper_cfg)
        self.localizer = (
            ScanMatcher(config.localization, mapper_cfg) if config.localization is not None else None
        )
        self.planner = Planner(config.planner, robot_limits)
        self.stop_rule = StopRule(config.stop)
        terms: list[ScoreTerm] = []
        if config.prior is not None:
            terms.append(PriorValueTerm(config.prior))
        if imagination is not None:
            terms.append(imagination)
        self._point_term = PointGoalTerm(config.point_goal) if config.point_goal is not None else None
        if self._point_term is not None:
            terms.append(self._point_term)
        if config.route is not None and reasoner is None:
            raise ConfigError(f"agent variant {config.variant!r} follows instructions, needs a reasoner")
        self._route = RouteTracker(config.route) if config.route is not None else None
        if config.route is not None:
            terms.append(RouteTerm(config.route))
        self.terms: tuple[ScoreTerm, ...] = tuple(terms)
        self.instruction = ""
        self._last: StepInfo | None = None
        self.reset("")

    # ------------------------------------------------------------------------------------------ API
    def reset(self, instruction: str, point_goal: tuple[float, float] | None = None) -> None:
        """New episode. `point_goal` [m]: the goal position in the odom frame (the frame at this reset) for a
        point-goal agent (`AgentConfig.point_goal`); ignored by language-guided ones."""
        self.instruction = instruction
        if point_goal is not None:
            gx, gy = (float(v) for v in point_goal)
            if not (math.isfinite(gx) and math.isfinite(gy)):
                raise ConfigError(f"Agent.reset: point_goal must be finite, got {point_goal!r}")
            point_goal = (gx, gy)
        self.point_goal = point_goal if self.config.point_goal is not None else None
        if self._point_term is not None:
            self._point_term.goal = self.point_goal
        self.mapper.reset()
        if self.localizer is not None:
            self.localizer.reset()
        clauses = 1
        if self.reasoner is not None:
            self.reasoner.reset(instruction)
            parsed = getattr(self.reasoner, "parsed", None)  # LanguageReasoner: the parsed instruction
            clauses = max(1, len(getattr(parsed, "sub_instructions", ()) or ()))
            if self._route is not None:
                self._route.reset(route_steps(parsed) if parsed is not None else ())
        self.stop_rule.reset(clauses=clauses)
        self._travelled = 0.0  # [m] odometry path length this episode
        self._last_xy: tuple[float, float] | None = None
        for term in self.terms:
            term.reset(instruction)
        self._step = 0
        self._previous_target: tuple[float, float] | None = None
        self._target_history: list[float] = []  # remaining path length [m] per decision on the same target
        self._stall_history: list[tuple[tuple[float, float], tuple[float, float]]] = []  # (odom xy, target)
        self._blocked: list[tuple[tuple[float, float], int]] = []  # (target, blocked until decision)
        self._retried: list[tuple[float, float]] = []  # [m] odom targets already unblocked once
        step_yaw = (
            self.config.spin_rate * self.limits.omega_max * self.config.planner.kappa * self.limits.control_dt
        )
        # the spin ends once odometry has turned 2 pi, or after twice the nominal number of steps (the
        # limiter's ramps make real turns slower than commanded)
        self._spin_left = 2 * math.ceil(2 * math.pi / step_yaw) if self.config.initial_spin else 0
        self._spin_turned = 0.0  # [rad]
        self._spin_last_yaw: float | None = None
        self._last = None

    @property
    def travelled(self) -> float:
        """[m] odometry path length driven this episode (what the stop rule's progress gate reads)."""
        return self._travelled

    @property
    def last_info(self) -> StepInfo | None:
        return self._last

    def act(self, observation: Observation) -> Action:
        return self.step(observation).action

    def step(self, obs: Observation) -> StepInfo:
        t0 = time.perf_counter()
        cfg = self.config
        integrate = True
        if self.localizer is not None:  # from here on obs.odom is the drift-corrected pose
            obs = self.localizer.correct(obs, self.mapper.state)
            integrate = self.localizer.trusted  # a frame that fits the map nowhere is not mapped
        state = self.mapper.update(obs, integrate=integrate)
        t_map = time.perf_counter()
        xy = (float(obs.odom.x), float(obs.odom.y))
        if self._last_xy is not None:
            self._travelled += math.dist(xy, self._last_xy)
        self._last_xy = xy

        goal = GoalSignal.none()
        v_prior: np.ndarray | None = None
        if cfg.point_goal is not None:  # the given goal stands in for grounding (same stop rule, same target)
            if self.point_goal is None:
                raise ConfigError(f"agent variant {cfg.variant!r} needs a goal: Agent.reset(point_goal=...)")
            goal = GoalSignal(1.0, math.dist(xy, self.point_goal), self.point_goal)
        elif self.reasoner is not None:
            goal = self.reasoner.goal_confidence(self.instruction, obs, state)
            if cfg.prior is not None:
                v_prior = np.asarray(self.reasoner.prior(self.instruction, obs, state), dtype=np.float64)
                if v_prior.shape != state.shape or not np.all(np.isfinite(v_prior)):
                    raise ValueError(
                        f"Reasoner.prior must return a finite grid of the map's shape {state.shape}, "
                        f"got {v_prior.shape}"
                    )
        route: RouteState | None = None
        if self._route is not None:
            source = self.reasoner
            evidence = source.landmark_evidence if isinstance(source, LandmarkEvidenceSource) else ()
            route = self._route.update(obs.odom, evidence)
            if self._route.config.gate_goal and route.steps and route.index < len(route.steps) - 1:
                goal = GoalSignal.none()  # the goal clause is not reached yet: neither a target nor a stop
        t_reason = time.perf_counter()

        context = ScoreContext(
            self._step, self.instruction, obs, state, v_prior, planner=self.planner, route=route
        )
        scoring = _Scoring(self.terms, context)
        plan: PlanResult | None = None
        term_scores = np.zeros((len(self.terms), 0))
        if self._spin_left > 0 and self._spin_last_yaw is not None:
            turned = obs.odom.yaw - self._spin_last_yaw
            self._spin_turned += abs(math.atan2(math.sin(turned), math.cos(turned)))
            if self._spin_turned >= 2 * math.pi - 0.2:
                self._spin_left = 0
        self._spin_last_yaw = obs.odom.yaw
        escape = self._escape_action(state) if cfg.escape is not None and self._spin_left <= 0 else None
        if escape is not None:
            has_candidates = True  # a way out exists: not evidence of an exhausted map
            mode = StepMode.ESCAPE
        elif self._spin_left > 0:
            self._spin_left -= 1
            has_candidates = True  # still looking around: not evidence of an exhausted map
            mode = StepMode.SPIN
        else:
            goals: list[GoalTarget] = []
            if goal.xy is not None and goal.confidence >= cfg.goal_target_confidence:
                goals.append(GoalTarget(goal.xy, goal.confidence, cfg.goal_target_radius))
            plan = self._plan(state, obs, goals, scoring)
            if not plan.candidates and cfg.retry_blocked and self._blocked:
                plan = self._retry_blocked(state, obs, goals, scoring) or plan
            term_scores = scoring.breakdown(plan.candidates)
            has_candidates = bool(plan.candidates)
            mode = StepMode.PLAN if has_candidates else StepMode.SEARCH
        t_plan = time.perf_counter()

        value = None
        for term in self.terms:
            if isinstance(term, ValueConcentrationSource):
                value = term.concentration(context)
        decision = self.stop_rule.check(self._step, goal, has_candidates, value, travelled=self._travelled)
        kappa = cfg.planner.kappa
        if decision.stop:
            action, mode = Action.make_stop(kappa), StepMode.STOP
        elif escape is not None:
            action = escape
        elif mode is StepMode.PLAN:
            assert plan is not None and plan.best is not None
            action = plan.best.first_action
            self._track_progress(plan.best, xy)
            self._previous_target = plan.best.target
        else:  # spin or search: turn in place (slower than the limit, so that it can stop quickly)
            self._target_history = []
            self._stall_history = []
            rate = cfg.spin_rate * self.limits.omega_max
            action = Action(0.0, 0.0, rate * kappa * self.limits.control_dt, kappa)
        t_end = time.perf_counter()
        info = StepInfo(
            step=self._step,
            mode=mode,
            action=action,
            stop=decision,
            map_state=state,
            goal=goal,
            v_prior=v_prior,
            plan=plan,
            term_names=tuple(t.name for t in self.terms),
            term_scores=term_scores,
            blocked=tuple(xy for xy, _ in self._blocked),
            timings=StepTimings(
                mapping_s=t_map - t0,
                reasoner_s=t_reason - t_map,
                planning_s=t_plan - t_reason,
                scoring_s=scoring.elapsed,
                total_s=t_end - t0,
            ),
            term_debug=tuple(_step_debug(t, self._step) for t in self.terms),
            localization=self.localizer.last if self.localizer is not None else None,
            route=route,
        )
        self._step += 1
        self._last = info
        return info

    def _escape_action(self, state: MapState) -> Action | None:
        """A straight reverse step when the map clearance at the pose is below the footprint radius (+
        margin), the nearest obstacle cell is ahead, and the cells behind are explored, free and farther
        from obstacles; else None."""
        esc = self.config.escape
        assert esc is not None
        radius = self.planner.robot_radius
        pose = state.pose
        here = float(state.sample(state.clearance, np.array([pose.x, pose.y]), fill=1e6))
        if here >= radius + esc.margin:
            return None
        r = math.ceil((radius + esc.margin) / state.resolution) + 1
        iy, ix = (int(v) for v in state.world_to_cell(np.array([pose.x, pose.y])))
        h, w = state.shape
        ya, yb, xa, xb = max(iy - r, 0), min(iy + r + 1, h), max(ix - r, 0), min(ix + r + 1, w)
        cells = np.argwhere(state.obstacle[ya:yb, xa:xb])
        if len(cells) == 0:
            return None
        xy = state.cell_to_world(cells + np.array([ya, xa]))
        k = int(np.argmin(np.hypot(xy[:, 0] - pose.x, xy[:, 1] - pose.y)))
        bearing = math.atan2(xy[k, 1] - pose.y, xy[k, 0] - pose.x) - pose.yaw
        if abs(math.atan2(math.sin(bearing), math.cos(bearing))) > esc.front:
            return None  # the obstacle is beside or behind: forward candidates move away from it
        kappa = self.config.planner.kappa
        step = esc.speed * kappa * self.limits.control_dt
        back = np.array(
            [
                [pose.x - f * step * math.cos(pose.yaw), pose.y - f * step * math.sin(pose.yaw)]
                for f in (0.5, 1.0, 2.0)
            ]
        )
        free = state.sample(state.explored & ~state.obstacle, back, fill=0.0) > 0.5
        if not free.all() or float(state.sample(state.clearance, back[-1:], fill=0.0)[0]) <= here:
            return None
        return Action(-step, 0.0, 0.0, kappa)

    def _plan(
        self, state: MapState, obs: Observation, goals: Sequence[GoalTarget], scoring: _Scoring
    ) -> PlanResult:
        """One planner call with this agent's score terms, previous target, blocked targets and odometry."""
        return self.planner.plan(
            state,
            obs.odom,
            goals=list(goals),
            score_fn=scoring if self.terms else None,
            previous_target=self._previous_target,
            v0=obs.odom_v,
            blocked=[xy for xy, _ in self._blocked],
            w0=obs.odom_omega,
        )

    def _retry_blocked(
        self, state: MapState, obs: Observation, goals: Sequence[GoalTarget], scoring: _Scoring
    ) -> PlanResult | None:
        """No target is left: unblock the given-up targets not retried before and plan again."""
        radius = self.config.planner.blocked_radius
        fresh = [
            (xy, until)
            for xy, until in self._blocked
            if not any(math.dist(xy, r) <= radius for r in self._retried)
        ]
        if not fresh:
            return None
        self._retried.extend(xy for xy, _ in fresh)
        self._blocked = [b for b in self._blocked if b not in fresh]
        self._target_history = []
        self._stall_history = []
        return self._plan(state, obs, goals, scoring)

    def _track_progress(self, best: Candidate, xy: tuple[float, float]) -> None:
        """Give up a target the robot makes no progress towards (stuck, or a frontier it cannot clear), and,
        with `stall_guard`, every target of a window in which the robot did not move at all (it alternated
        between targets, each switch restarting the per-target count, while turning on the spot)."""
        cfg = self.config
        self._blocked = [(xy_, until) for xy_, until in self._blocked if until > self._step]
        remaining = float(np.hypot(*np.diff(best.path, axis=0).T).sum()) if len(best.path) > 1 else 0.0
        same = self._previous_target is not None and (
            math.dist(best.target, self._previous_target) <= cfg.planner.persist_radius
        )
        self._target_history = [*self._target_history, remaining] if same else [remaining]
        window = cfg.stuck_window
        if len(self._target_history) > window:
            if self._target_history[-window - 1] - remaining < cfg.stuck_progress:
                self._blocked.append((best.target, self._step + cfg.give_up_decisions))
                self._target_history = []
                self._stall_history = []
                return
            self._target_history = self._target_history[-window - 1 :]
        if not cfg.stall_guard:
            return
        self._stall_history = [*self._stall_history[-window:], (xy, best.target)]
        if len(self._stall_history) > window:
            first = self._stall_history[0][0]
            if max(math.dist(first, p) for p, _ in self._stall_history) < cfg.stuck_progress:
                radius = cfg.planner.persist_radius
                targets: list[tuple[float, float]] = []
                for _, t in self._stall_history:
                    if all(math.dist(t, u) > radius for u in targets):
                        targets.append(t)
                self._blocked.extend((t, self._step + cfg.give_up_decisions) for t in targets)
                self._stall_history = []
                self._target_history = []


def _step_debug(term: ScoreTerm, step: int) -> object:
    """A term's record of decision `step`: its `last_debug` (e.g. the imagination term's rollouts) or, at a
    decision where it reused an earlier one's result, its `last_reuse`; None if neither describes `step`."""
    for name in ("last_debug", "last_reuse"):
        debug = getattr(term, name, None)
        if debug is not None and getattr(debug, "step", None) == step:
            return debug
    return None


class _Scoring:
    """The fusion point: sum of all score terms, remembering the per-term rows of the last call."""

    def __init__(self, terms: Sequence[ScoreTerm], context: ScoreContext) -> None:
        self.terms = tuple(terms)
        self.context = context
        self.elapsed = 0.0
        self._last: tuple[dict[int, int], np.ndarray] = ({}, np.zeros((len(self.terms), 0)))

    def __call__(self, candidates: Sequence[Candidate]) -> np.ndarray:
        t = time.perf_counter()
        rows = []
        for term in self.terms:
            row = np.asarray(term.score(candidates, self.context), dtype=np.float64).reshape(-1)
            if row.shape != (len(candidates),) or not np.all(np.isfinite(row)):
                raise ValueError(
                    f"score term {term.name!r} returned {row.shape} / non-finite for {len(candidates)}"
                )
            rows.append(row)
        mat = np.stack(rows) if rows else np.zeros((0, len(candidates)))
        self._last = ({id(c): i for i, c in enumerate(candidates)}, mat)
        self.elapsed += time.perf_counter() - t
        return mat.sum(axis=0)

    def breakdown(self, candidates: Sequence[Candidate]) -> np.ndarray:
        index, mat = self._last
        if not self.terms or not candidates:
            return np.zeros((len(self.terms), len(candidates)))
        return mat[:, [index[id(c)] for c in candidates]]


__all__ = [
    "VARIANTS",
    "Agent",
    "AgentConfig",
    "EscapeConfig",
    "PointGoalConfig",
    "StepInfo",
    "StepMode",
    "StepTimings",
    "StopReason",
    "variant_config",
]
