"""Real-time rehearsal loop: sensing and control tick on wall-clock time, the planner runs in its own thread.

    robot-nav run --realtime --scene test_room --instruction "walk to the bed" --max-steps 50 --rrd rt.rrd

`run_realtime(robot, agent, config, max_steps)` replaces the lock-step `robot_nav.agent.loop.run_episode`:

- The **control loop** (the caller's thread) ticks every `control_period` seconds, paced by
  `time.monotonic`: each tick applies one control period of command (`robot.apply`, which limits it) and
  reads a new observation. In the simulator a tick advances sim time by exactly one control period, so sim
  time runs at wall-clock speed as long as the tick's own work fits in the period (else `tick_overruns`).
- The **planner thread** takes the newest observation it was handed and runs `agent.step(obs)`. An action
  `(dx, dy, dtheta, kappa)` covers `n = max(1, round(kappa))` ticks, executed as n per-period actions of the
  same velocity (`Action(dx / kappa, dy / kappa, dtheta / kappa, 1)`). When the current command has no
  tick left after this one, the observation just read is handed to the planner: its **deadline** is the
  next tick, one control period later (receding horizon: the newest decision replaces the command).
- **Deadline miss** (a tick at which the command has expired and no new decision is ready): the base never
  waits. It holds the last command for at most `hold_periods` periods (default 1), then decelerates along the
  limiter (a STOP profile per tick: jerk-limited braking within a_max / j_max) until the late decision
  arrives. Every command still goes through `robot.apply`, so nothing outside the robot's limits is sent.
  Ticks waiting for the very first decision are counted apart (`initial_wait_ticks`, the base is at rest).
- A STOP decision brakes the base (STOP profiles) until it is at standstill, then the episode ends; after
  `max_steps` decisions the last command is executed and the episode ends.

Counted and reported (`RealtimeStats`, in the run JSON under `realtime`): ticks, decisions, deadline misses,
hold / decelerate ticks, tick overruns, observations the planner never saw, planning latency (observation
to decision ready, wall clock) and compute time. `log_tick` / `log_decision_latency` put the same on a
Rerun recording (`realtime/*` scalars, an event per miss episode and per tick overrun).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from robot_nav.agent.loop import LatencySummary
from robot_nav.agent.stop import StopReason
from robot_nav.errors import ConfigError
from robot_nav.robot.interface import Robot
from robot_nav.robot.types import Action, Observation, VelocityProfile


class TickMode:
    """What a tick sent (string constants; recorded per tick)."""

    PLAN = "plan"  # a tick of the current decision's command
    HOLD = "hold"  # deadline missed: the last command held (at most hold_periods ticks)
    DECEL = "decelerate"  # deadline missed (after the hold): braking along the limiter
    WAIT = "wait"  # waiting for the first decision (base at rest)
    STOP = "stop"  # the agent called STOP: braking to standstill


MODE_CODE: dict[str, int] = {
    TickMode.PLAN: 0,
    TickMode.HOLD: 1,
    TickMode.DECEL: 2,
    TickMode.WAIT: 3,
    TickMode.STOP: 4,
}


@dataclass(frozen=True)
class RealtimeConfig:
    control_period: float = 0.1  # [s] wall-clock period of a control tick (= the sim's control_dt)
    hold_periods: int = 1  # [periods] hold the last command at most this long after a miss, then brake
    pace: bool = True  # sleep to the next tick (time.monotonic); False: tick as fast as the work allows
    max_ticks: int = 0  # [ticks] hard limit (0 = none besides max_steps and STOP)
    standstill_speed: float = 1e-3  # [m/s] and [rad/s]: |v|, |omega| below this = stopped after a STOP
    max_stop_ticks: int = 100  # [ticks] at most this many braking ticks after a STOP
    join_timeout: float = 30.0  # [s] wait at most this long for the planner thread to finish at the end

    def __post_init__(self) -> None:
        if not (isinstance(self.control_period, (int, float)) and math.isfinite(self.control_period)):
            raise ConfigError(
                f"RealtimeConfig.control_period must be a finite number, got {self.control_period!r}"
            )
        if self.control_period <= 0:
            raise ConfigError(f"RealtimeConfig.control_period must be > 0 s, got {self.control_period}")
        for name in ("hold_periods", "max_ticks", "max_stop_ticks"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ConfigError(f"RealtimeConfig.{name} must be an int >= 0, got {v!r}")
        if not (self.standstill_speed > 0 and math.isfinite(self.standstill_speed)):
            raise ConfigError(f"RealtimeConfig.standstill_speed must be > 0, got {self.standstill_speed!r}")
        if not (self.join_timeout > 0):
            raise ConfigError(f"RealtimeConfig.join_timeout must be > 0 s, got {self.join_timeout!r}")


class Planner(Protocol):
    """What the loop needs of an agent: `step(obs)` -> an object with `.action` (Action), `.timings.total_s`
    and `.stop.reason` (used when the action is STOP). `robot_nav.agent.Agent` is one."""

    def step(self, obs: Observation) -> Any: ...


@dataclass(frozen=True)
class TickRecord:
    """One control tick."""

    tick: int  # [-] 0-based
    mode: str  # TickMode value
    profile: VelocityProfile  # what robot.apply returned (the limited command actually sent)
    t_start: float  # [s] stamp of the observation before the tick (sim: sim time), profile starts here
    work_s: float  # [s] wall time of apply + observe of this tick
    deadline_misses: int  # [-] cumulative
    decisions: int  # [-] decisions applied so far
    new_decision: bool  # a decision was taken up at this tick


@dataclass(frozen=True)
class RealtimeStats:
    control_period_s: float  # [s]
    ticks: int  # [-] control ticks executed
    decisions: int  # [-] decisions applied
    deadline_misses: int  # [-] ticks at which the command had expired and no decision was ready
    hold_ticks: int  # [-] of the misses: last command held
    decel_ticks: int  # [-] of the misses: braking along the limiter
    initial_wait_ticks: int  # [-] ticks before the first decision (at rest; not misses)
    stop_ticks: int  # [-] braking ticks after the agent's STOP
    tick_overruns: int  # [-] ticks whose own work (apply + observe) took longer than the period
    unplanned_observations: int  # [-] observations never handed to the planner (it was busy / not needed)
    planning_latency: Any  # LatencySummary [s]: observation handed over -> decision ready (wall clock)
    planning_compute: Any  # LatencySummary [s]: agent.step compute time
    tick_work: Any  # LatencySummary [s]: apply + observe per tick
    max_decision_age_s: float  # [s] largest observation -> application delay of a decision
    wall_time_s: float  # [s] of the loop


@dataclass(frozen=True, eq=False)
class RealtimeTrace:
    """Same fields the lock-step EpisodeTrace has (n_steps = decisions), plus the ticks and stats."""

    n_steps: int  # decisions applied (incl. a STOP)
    stopped: bool
    stop_reason: Any  # StopReason
    step_time: np.ndarray  # (n_steps,) [s] agent compute per decision
    ticks: tuple[TickRecord, ...]
    stats: RealtimeStats


OnDecision = Callable[[Any, float], None]  # (StepInfo, planning latency [s])
OnTick = Callable[[TickRecord], None]


class _PlannerThread:
    """Runs `agent.step` on handed-over observations; one request at a time, newest result kept."""

    def __init__(self, agent: Planner) -> None:
        self.agent = agent
        self._cv = threading.Condition()
        self._request: tuple[Observation, float] | None = None
        self._result: tuple[Any, float, float, float] | None = None  # (info, t_handed, t_ready, compute)
        self._busy = False
        self._closed = False
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="robot-nav-planner", daemon=True)
        self._thread.start()

    @property
    def idle(self) -> bool:
        with self._cv:
            return not self._busy and self._request is None and self._result is None

    def submit(self, obs: Observation) -> None:
        with self._cv:
            self._request = (obs, time.monotonic())
            self._cv.notify_all()

    def take(self) -> tuple[Any, float, float, float] | None:
        with self._cv:
            res, self._result = self._result, None
            return res

    def wait_result(self, timeout: float) -> None:
        with self._cv:
            self._cv.wait_for(lambda: self._result is not None or self.error is not None, timeout=timeout)

    def _run(self) -> None:
        while True:
            with self._cv:
                self._cv.wait_for(lambda: self._request is not None or self._closed)
                if self._closed:
                    return
                assert self._request is not None
                obs, t_handed = self._request
                self._request = None
                self._busy = True
            try:
                t0 = time.monotonic()
                info = self.agent.step(obs)
                t1 = time.monotonic()
            except BaseException as exc:  # handed to the control loop, which raises it
                with self._cv:
                    self.error = exc
                    self._busy = False
                    self._cv.notify_all()
                return
            with self._cv:
                self._result = (info, t_handed, t1, t1 - t0)
                self._busy = False
                self._cv.notify_all()

    def close(self, timeout: float) -> None:
        with self._cv:
            self._closed = True
            self._cv.notify_all()
        self._thread.join(timeout)


def _per_tick(action: Action) -> tuple[Action, int]:
    """(the action for one control period at the same velocity, number of ticks it covers)."""
    k = float(action.kappa)
    n = max(1, round(k))
    return Action(action.dx / k, action.dy / k, action.dtheta / k, 1.0), n


def run_realtime(
    robot: Robot,
    agent: Planner,
    config: RealtimeConfig,
    max_steps: int,
    on_decision: OnDecision | None = None,
    on_tick: OnTick | None = None,
) -> RealtimeTrace:
    """Run one episode in real time (see the module doc). The robot must be connected and reset, the agent
    reset. Exceptions of the planner thread are re-raised here."""
    if max_steps < 1:
        raise ConfigError(f"max_steps must be >= 1, got {max_steps}")
    period = float(config.control_period)
    planner = _PlannerThread(agent)
    ticks: list[TickRecord] = []
    step_time: list[float] = []
    latencies: list[float] = []
    computes: list[float] = []
    works: list[float] = []
    ages: list[float] = []
    counts = dict(miss=0, hold=0, decel=0, wait=0, stop=0, overrun=0, unplanned=0)
    current: Action | None = None  # per-tick action of the newest decision
    left = 0  # ticks of `current` not yet executed
    held = 0  # hold ticks used since the command expired
    decisions = 0
    stopping, stopped, reason = False, False, StopReason.NONE
    last_decision_done = False  # max_steps decisions taken: no more requests
    t_loop = time.monotonic()
    try:
        obs = robot.observe()
        planner.submit(obs)
        t_next = time.monotonic() + period
        tick = 0
        while config.max_ticks == 0 or tick < config.max_ticks:
            if planner.error is not None:
                raise planner.error
            new_decision = False
            if not stopping and not last_decision_done:
                res = planner.take()
                if res is not None:
                    info, t_handed, t_ready, compute = res
                    decisions += 1
                    new_decision = True
                    latencies.append(t_ready - t_handed)
                    computes.append(compute)
                    ages.append(time.monotonic() - t_handed)
                    step_time.append(float(info.timings.total_s))
                    if on_decision is not None:
                        on_decision(info, t_ready - t_handed)
                    if info.action.stop:
                        stopping, stopped, reason = True, True, info.stop.reason
                    else:
                        current, left = _per_tick(info.action)
                        held = 0
                    if decisions >= max_steps:
                        last_decision_done = True
            if stopping:
                mode, cmd = TickMode.STOP, Action.make_stop(1.0)
                counts["stop"] += 1
            elif left > 0:
                assert current is not None
                mode, cmd = TickMode.PLAN, current
                left -= 1
            elif last_decision_done:
                break  # the last decision's command is done
            elif current is None:
                mode, cmd = TickMode.WAIT, Action.make_stop(1.0)
                counts["wait"] += 1
            elif held < config.hold_periods:
                mode, cmd = TickMode.HOLD, current
                held += 1
                counts["miss"] += 1
                counts["hold"] += 1
            else:
                mode, cmd = TickMode.DECEL, Action.make_stop(1.0)
                counts["miss"] += 1
                counts["decel"] += 1
            t_start = float(obs.stamp)
            w0 = time.monotonic()
            profile = robot.apply(cmd)
            obs = robot.observe()
            work = time.monotonic() - w0
            works.append(work)
            rec = TickRecord(tick, mode, profile, t_start, work, counts["miss"], decisions, new_decision)
            ticks.append(rec)
            if on_tick is not None:
                on_tick(rec)
            tick += 1
            if stopping:
                v_end = abs(float(profile.v[-1])) if profile.n else 0.0
                w_end = abs(float(profile.omega[-1])) if profile.n else 0.0
                if (v_end < config.standstill_speed and w_end < config.standstill_speed) or counts[
                    "stop"
                ] >= config.max_stop_ticks:
                    break
            elif not last_decision_done:
                if left == 0 and planner.idle:
                    planner.submit(obs)  # deadline: the next tick
                else:
                    counts["unplanned"] += 1
            # pace to wall-clock time
            now = time.monotonic()
            if work > period:
                counts["overrun"] += 1
            if config.pace:
                if now < t_next:
                    time.sleep(t_next - now)
                    t_next += period
                else:
                    t_next = now + period  # late: do not try to catch up with a burst of ticks
    finally:
        planner.close(config.join_timeout)
    stats = RealtimeStats(
        control_period_s=period,
        ticks=len(ticks),
        decisions=decisions,
        deadline_misses=counts["miss"],
        hold_ticks=counts["hold"],
        decel_ticks=counts["decel"],
        initial_wait_ticks=counts["wait"],
        stop_ticks=counts["stop"],
        tick_overruns=counts["overrun"],
        unplanned_observations=counts["unplanned"],
        planning_latency=LatencySummary.of(latencies),
        planning_compute=LatencySummary.of(computes),
        tick_work=LatencySummary.of(works),
        max_decision_age_s=float(max(ages)) if ages else math.nan,
        wall_time_s=time.monotonic() - t_loop,
    )
    return RealtimeTrace(
        n_steps=decisions,
        stopped=stopped,
        stop_reason=reason,
        step_time=np.asarray(step_time, dtype=np.float64),
        ticks=tuple(ticks),
        stats=stats,
    )


# ================================================================================================ recording
class RealtimeLogger:
    """Puts the real-time loop on a `robot_nav.viz.RunRecorder`: per tick the sent profile (control/*), the
    tick mode and cumulative deadline misses (realtime/*); an event when a miss starts (hold / decelerate)
    and per tick overrun; per decision the planning latency (realtime/planning_latency_s)."""

    def __init__(self, rec: Any, control_period: float) -> None:
        self.rec = rec
        self.period = float(control_period)
        self._last_mode: str | None = None

    def log_tick(self, t: TickRecord) -> None:
        rec = self.rec
        rec.set_time(t.decisions, t.t_start + t.profile.duration)
        rec.log_profile(t.profile, t.t_start)
        rec.log_scalar("realtime/mode", MODE_CODE.get(t.mode, -1))
        rec.log_scalar("realtime/deadline_misses", t.deadline_misses)
        rec.log_scalar("realtime/tick_work_s", t.work_s)
        if t.mode != self._last_mode and t.mode in (TickMode.HOLD, TickMode.DECEL):
            what = "holding the last command" if t.mode == TickMode.HOLD else "decelerating along the limiter"
            rec.log_event(
                f"tick {t.tick}: deadline miss (planning overran the {1000 * self.period:.0f} ms period): "
                f"{what}; misses so far {t.deadline_misses}",
                level="WARN",
            )
        if t.work_s > self.period:
            rec.log_event(f"tick {t.tick}: tick overrun ({1000 * t.work_s:.0f} ms of work)", level="WARN")
        self._last_mode = t.mode

    def log_decision_latency(self, latency_s: float) -> None:
        self.rec.log_scalar("realtime/planning_latency_s", latency_s)

    def log_stats(self, stats: RealtimeStats) -> None:
        s = stats
        self.rec.log_event(
            f"real-time: {s.ticks} ticks, {s.decisions} decisions, {s.deadline_misses} deadline misses "
            f"({s.hold_ticks} hold, {s.decel_ticks} decelerate), {s.tick_overruns} tick overruns, planning "
            f"latency median {1000 * s.planning_latency.median_s:.0f} ms / "
            f"max {1000 * s.planning_latency.max_s:.0f} ms",
            level="WARN" if s.deadline_misses else "INFO",
        )


__all__ = [
    "MODE_CODE",
    "Planner",
    "RealtimeConfig",
    "RealtimeLogger",
    "RealtimeStats",
    "RealtimeTrace",
    "TickMode",
    "TickRecord",
    "run_realtime",
    "run_recorded",
]


def run_recorded(
    robot: Robot,
    agent: Planner,
    control_period: float,
    max_steps: int,
    recorder: Any | None,
    on_step: Callable[[Any, VelocityProfile | None], None] | None = None,
    config: RealtimeConfig | None = None,
) -> RealtimeTrace:
    """`run_realtime` as `robot-nav run --realtime` uses it: `on_step(info, None)` per decision (the runner's
    metrics and `AgentRecorder.log_decision`), and with an `AgentRecorder` (`.rec` = RunRecorder) every tick,
    miss and planning latency logged through `RealtimeLogger`."""
    import dataclasses

    cfg = dataclasses.replace(config or RealtimeConfig(), control_period=float(control_period))
    log = RealtimeLogger(recorder.rec, cfg.control_period) if recorder is not None else None

    def on_decision(info: Any, latency: float) -> None:
        if on_step is not None:
            on_step(info, None)
        if log is not None:
            log.log_decision_latency(latency)

    trace = run_realtime(robot, agent, cfg, max_steps, on_decision, log.log_tick if log is not None else None)
    if log is not None:
        log.log_stats(trace.stats)
    return trace
