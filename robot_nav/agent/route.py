"""Instruction progress: which clause of the instruction the robot is executing, and the turn it asks for.

The instruction's clauses (`ParsedInstruction.sub_instructions`, with their `Directions` and landmarks)
become `RouteStep`s: a turn to take ("turn left", "go straight", "turn around"), landmarks to reach ("into
the hall", "past the sofa"), or both. A clause that turns *at* a landmark ("turn left at the sofa", "once
you enter the kitchen, take a right") is two steps: reach the landmark, then turn.

`RouteTracker` keeps the current step. It advances when

- a landmark of the current or of a later step (never the last step, which holds the goal, and never past
  a turn not yet taken: not while the current step's turn is pending, nor beyond a later step that turns)
  is seen clearly and near: the reasoner's `LandmarkEvidence` for the phrase has confidence >=
  `reach_confidence`, and its pixels lie within `reach_object` [m] (objects) or `reach_room` [m] while
  covering >= `room_coverage` of the frame (rooms and other regions: being in one means seeing it all
  around);
- a turn-only step has been driven for `turn_distance` [m];
- a step whose landmark is never seen has been driven for `clause_distance` [m] (it was missed or not
  recognised; the instruction goes on).

Turns are relative to the reference heading of the step: the start heading for the first step, after that
the direction the robot drove over its last `heading_window` metres when the step began.

`RouteTerm` is the score term: while the current step's turn is pending (its first `turn_distance` metres)
each candidate scores `w_turn * cos(h - h_wanted)`, h = direction from the robot to its grid path's point
`look_ahead` metres along, h_wanted = reference heading + the turn (left +90 deg, right -90 deg, straight
0, around 180 deg). It needs no ground truth: the landmark evidence comes from the robot's own camera.

With `gate_goal` the agent ignores the grounded goal (as a target and for stopping) until the tracker is on
the last step.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from robot_nav.agent.interfaces import RouteState, RouteStep, ScoreContext
from robot_nav.agent.planner import Candidate
from robot_nav.errors import ConfigError
from robot_nav.language.prior import LandmarkEvidence
from robot_nav.language.text import ParsedInstruction, is_room_phrase, parse_directions
from robot_nav.robot.types import Pose2D

# [rad] heading change of each turn word, counter-clockwise positive
TURN_ANGLES: dict[str, float] = {
    "left": math.pi / 2,
    "right": -math.pi / 2,
    "straight": 0.0,
    "around": math.pi,
}
# a turn *at* a landmark: "turn left at the sofa", "once you enter the kitchen, take a right", "when you
# reach the stairs turn right", "after the table go left"
_AT_LANDMARK = re.compile(r"\b(at|once|when|after|upon|as soon as)\b", re.IGNORECASE)


@dataclass(frozen=True)
class RouteConfig:
    w_turn: float = 2.0  # [-] score of a path heading exactly the wanted way (-w_turn: the opposite way)
    look_ahead: float = 1.5  # [m] a candidate's heading is the direction to its grid path's point this far
    turn_distance: float = 1.5  # [m] a step's turn is followed over this much driving from the step's start
    reach_confidence: float = 0.6  # [-] landmark evidence confidence for the landmark to count as reached
    reach_object: float = 1.5  # [m] an object landmark is reached when seen clearly within this range
    reach_room: float = 2.5  # [m] a room landmark is reached when seen clearly within this range ...
    room_coverage: float = 0.25  # [-] ... covering at least this fraction of the frame's patches
    clause_distance: float = 6.0  # [m] a step whose landmark is never reached is given up after this
    heading_window: float = 1.0  # [m] the reference heading is the direction of the last metres driven
    trail_step: float = 0.05  # [m] the driven trail keeps a point every this much motion
    # True: the grounded goal is neither a planner target nor a stop before the last step (the goal's
    # clause) is reached, so a look-alike of the goal seen early on the route is passed by
    gate_goal: bool = False

    def __post_init__(self) -> None:
        for name in (
            "w_turn",
            "look_ahead",
            "turn_distance",
            "reach_object",
            "reach_room",
            "clause_distance",
            "heading_window",
            "trail_step",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"RouteConfig.{name} must be finite and >= 0, got {value!r}")
        for name in ("reach_confidence", "room_coverage"):
            value = getattr(self, name)
            if not (0.0 <= value <= 1.0):
                raise ConfigError(f"RouteConfig.{name} must be in [0, 1], got {value!r}")
        if self.trail_step <= 0 or self.look_ahead <= 0:
            raise ConfigError(
                f"RouteConfig.trail_step and look_ahead must be > 0, got {self.trail_step}, {self.look_ahead}"
            )


def route_steps(parsed: ParsedInstruction) -> tuple[RouteStep, ...]:
    """The instruction's clauses as `RouteStep`s, in order; clauses with no turn, landmark or stop are
    dropped ("Next"), a turn at a landmark becomes reach-then-turn."""
    steps: list[RouteStep] = []
    for i, clause in enumerate(parsed.sub_instructions):
        dirs = parsed.directions[i] if i < len(parsed.directions) else parse_directions(clause)
        phrases = tuple(dict.fromkeys(lm.phrase for lm in parsed.landmarks if lm.sub_index == i))
        turn = dirs.turns[0] if dirs.turns else None
        if turn is not None and phrases and _turn_at_landmark(clause, turn, phrases[0]):
            steps.append(RouteStep(clause, None, phrases, False))
            steps.append(RouteStep(clause, turn, (), dirs.stop))
        elif turn is not None or phrases or dirs.stop:
            steps.append(RouteStep(clause, turn, phrases, dirs.stop))
    return tuple(steps)


def _turn_at_landmark(clause: str, turn: str, phrase: str) -> bool:
    """True when the clause places its turn at its landmark ("turn left at the sofa", "once you enter the
    kitchen, take a right"): a word like "at" / "once" / "when" comes before the landmark's mention."""
    low = clause.lower()
    at = low.rfind(phrase.split()[-1])
    return at >= 0 and _AT_LANDMARK.search(low[:at]) is not None


class RouteTracker:
    """Which `RouteStep` the robot is on (see the module docstring). `reset(steps)`, then `update` once per
    decision with the odometry pose and the latest frame's landmark evidence."""

    def __init__(self, config: RouteConfig | None = None) -> None:
        self.config = config or RouteConfig()
        self.reset(())

    def reset(self, steps: Sequence[RouteStep]) -> None:
        self.steps = tuple(steps)
        self.index = 0
        self._trail: list[tuple[float, float]] = []
        self._trail_len: list[float] = []  # [m] arc length of each trail point
        self._travelled = 0.0
        self._step_start = 0.0  # [m] travelled when the current step began
        self._reference: float | None = None
        self._advanced_by = "start"

    def _heading(self, pose: Pose2D) -> float:
        """Direction of the last `heading_window` metres driven (the pose's yaw if it drove less)."""
        if len(self._trail) < 2 or self._trail_len[-1] < self.config.heading_window:
            return float(pose.yaw)
        target = self._trail_len[-1] - self.config.heading_window
        k = int(np.searchsorted(np.asarray(self._trail_len), target, side="right")) - 1
        (x0, y0), (x1, y1) = self._trail[max(k, 0)], self._trail[-1]
        return math.atan2(y1 - y0, x1 - x0)

    def _reached(self, step: RouteStep, evidence: dict[str, LandmarkEvidence]) -> bool:
        cfg = self.config
        for phrase in step.phrases:
            ev = evidence.get(phrase)
            if ev is None or ev.confidence < cfg.reach_confidence:
                continue
            if is_room_phrase(phrase):
                if ev.distance <= cfg.reach_room and ev.coverage >= cfg.room_coverage:
                    return True
            elif ev.distance <= cfg.reach_object:
                return True
        return False

    def update(self, pose: Pose2D, evidence: Sequence[LandmarkEvidence] = ()) -> RouteState:
        cfg = self.config
        xy = (float(pose.x), float(pose.y))
        if self._reference is None:
            self._reference = float(pose.yaw)  # the first step's turns are relative to the start heading
        if not self._trail:
            self._trail, self._trail_len = [xy], [0.0]
        else:
            d = math.dist(xy, self._trail[-1])
            if d >= cfg.trail_step:
                self._travelled = self._trail_len[-1] + d
                self._trail.append(xy)
                self._trail_len.append(self._travelled)
        last = len(self.steps) - 1
        if self.index < last:
            by_phrase = {ev.phrase: ev for ev in evidence}
            driven = self._travelled - self._step_start
            step = self.steps[self.index]
            # landmarks may skip steps, but never a turn not taken yet: not while the current step's turn is
            # pending, and not past a later step that turns (advancing *to* it is fine)
            reached = []
            if step.turn is None or driven >= cfg.turn_distance:
                stop_at = next((k for k in range(self.index + 1, last) if self.steps[k].turn), last)
                reached = [j for j in range(self.index, stop_at) if self._reached(self.steps[j], by_phrase)]
            new, why = self.index, ""
            if reached:
                new, why = max(reached) + 1, "landmark"
            elif not step.phrases and driven >= cfg.turn_distance:
                new, why = self.index + 1, "turned"
            elif step.phrases and driven >= cfg.clause_distance:
                new, why = self.index + 1, "distance"
            if new != self.index:
                self.index, self._advanced_by = new, why
                self._step_start = self._travelled
                self._reference = self._heading(pose)
        return self.state()

    def state(self) -> RouteState:
        step = self.steps[self.index] if self.steps else None
        driven = self._travelled - self._step_start
        reference = self._reference if self._reference is not None else 0.0
        wanted = None
        if step is not None and step.turn is not None and driven < self.config.turn_distance:
            wanted = _wrap(reference + TURN_ANGLES[step.turn])
        return RouteState(self.index, self.steps, reference, wanted, driven, self._advanced_by)


class RouteTerm:
    """Score term of the pending turn: `w_turn * cos(candidate heading - wanted heading)` (module doc)."""

    name = "route"

    def __init__(self, config: RouteConfig | None = None) -> None:
        self.config = config or RouteConfig()

    def reset(self, instruction: str) -> None:  # the agent's RouteTracker holds the state
        return None

    def score(self, candidates: Sequence[Candidate], context: ScoreContext) -> np.ndarray:
        out = np.zeros(len(candidates))
        route = context.route
        if route is None or route.wanted_heading is None or not candidates:
            return out
        pose = context.observation.odom
        for i, c in enumerate(candidates):
            h = path_heading(c, pose, self.config.look_ahead)
            if h is not None:
                out[i] = self.config.w_turn * math.cos(h - route.wanted_heading)
        return out


def path_heading(candidate: Candidate, pose: Pose2D, look_ahead: float) -> float | None:
    """[rad] odom direction from `pose` to the point `look_ahead` metres along the candidate's grid path (its
    end if shorter; its last pose if the path is empty); None when that point is at the robot."""
    path = np.asarray(candidate.path, dtype=np.float64).reshape(-1, 2)
    if len(path) >= 2:
        seg = np.hypot(*np.diff(path, axis=0).T)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        k = int(np.searchsorted(cum, look_ahead))
        if k >= len(path):
            point = path[-1]
        else:
            f = (look_ahead - cum[k - 1]) / max(seg[k - 1], 1e-9) if k > 0 else 0.0
            point = path[k - 1] + f * (path[k] - path[k - 1]) if k > 0 else path[0]
    elif len(candidate.poses):
        point = np.asarray(candidate.poses[-1][:2], dtype=np.float64)
    else:
        return None
    dx, dy = float(point[0]) - pose.x, float(point[1]) - pose.y
    if math.hypot(dx, dy) < 1e-3:
        return None
    return math.atan2(dy, dx)


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


__all__ = [
    "TURN_ANGLES",
    "RouteConfig",
    "RouteState",
    "RouteStep",
    "RouteTerm",
    "RouteTracker",
    "path_heading",
    "route_steps",
]
