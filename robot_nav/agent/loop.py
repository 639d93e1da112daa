"""Run one closed-loop episode of an `Agent` on any `Robot` (simulator or real driver).

The caller connects and resets the robot and calls `agent.reset(instruction)`; `run_episode` then
alternates `robot.observe()` -> `agent.step(obs)` -> `robot.apply(action)` until the agent stops or
`max_steps` decisions were taken. Only the Robot interface is used (plus an optional integer
`collisions` attribute, which the simulator has, for the trace).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from robot_nav.agent.agent import Agent, StepInfo
from robot_nav.agent.stop import StopReason
from robot_nav.robot.interface import Robot
from robot_nav.robot.types import VelocityProfile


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


OnStep = Callable[[StepInfo, VelocityProfile | None], None]


@dataclass(frozen=True, eq=False)
class EpisodeTrace:
    n_steps: int  # decisions taken
    stopped: bool  # the agent issued STOP (False: max_steps ran out first)
    stop_reason: StopReason
    odom: np.ndarray  # (n_steps, 3) odom (x, y, yaw) at each decision
    actions: np.ndarray  # (n_steps, 4) (dx, dy, dtheta, kappa) chosen
    explored_area: np.ndarray  # (n_steps,) [m^2] after each decision's map update
    step_time: np.ndarray  # (n_steps,) [s] agent compute per decision
    collisions: int | None  # robot.collisions at the end, when the robot reports it


def run_episode(robot: Robot, agent: Agent, max_steps: int, on_step: OnStep | None = None) -> EpisodeTrace:
    if max_steps < 1:
        raise ValueError(f"max_steps must be >= 1, got {max_steps}")
    odom, actions, area, times = [], [], [], []
    stopped, reason = False, StopReason.NONE
    for _ in range(max_steps):
        obs = robot.observe()
        info = agent.step(obs)
        odom.append(obs.odom.as_array())
        actions.append(info.action.as_array())
        area.append(info.map_state.explored_area)
        times.append(info.timings.total_s)
        profile = None
        if info.action.stop:
            stopped, reason = True, info.stop.reason
        else:
            profile = robot.apply(info.action)
        if on_step is not None:
            on_step(info, profile)
        if stopped:
            break
    collisions = getattr(robot, "collisions", None)
    return EpisodeTrace(
        n_steps=len(odom),
        stopped=stopped,
        stop_reason=reason,
        odom=np.array(odom).reshape(-1, 3),
        actions=np.array(actions).reshape(-1, 4),
        explored_area=np.array(area),
        step_time=np.array(times),
        collisions=int(collisions) if isinstance(collisions, (int, np.integer)) else None,
    )
