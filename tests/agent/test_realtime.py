"""Real-time rehearsal loop (`robot_nav.agent.realtime`): a planner that overruns the control period ->
deadline misses counted, the base holds for at most `hold_periods` then decelerates along the limiter, and no
command leaves the robot's limits.

    python -m pytest tests/agent/test_realtime.py -q
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from robot_nav.agent.realtime import RealtimeConfig, TickMode, run_realtime
from robot_nav.agent.stop import StopReason
from robot_nav.errors import ConfigError
from robot_nav.robot.limiter import Limiter, LimiterLimits, violation_mask
from robot_nav.robot.spec import load_robot_spec
from robot_nav.robot.types import Action, VelocityProfile

PERIOD = 0.05  # [s] control period of the fake-robot tests


@pytest.fixture(scope="module")
def spec():
    return load_robot_spec()


@dataclass(frozen=True)
class _Obs:
    stamp: float  # [s]


class LimiterRobot:
    """A robot that is only its Ruckig limiter: apply = limit one period, time advances by the profile."""

    def __init__(self, spec, period: float) -> None:
        self.limiter = Limiter(spec, control_dt=period)
        self.t = 0.0
        self.applied: list[Action] = []

    def observe(self) -> _Obs:
        return _Obs(self.t)

    def apply(self, action: Action) -> VelocityProfile:
        self.applied.append(action)
        p = self.limiter.step(action)
        self.t += p.duration
        return p


@dataclass(frozen=True)
class _Timings:
    total_s: float


@dataclass(frozen=True)
class _Stop:
    reason: StopReason


@dataclass(frozen=True)
class _Info:
    action: Action
    timings: _Timings
    stop: _Stop


class SleepyPlanner:
    """Full speed ahead; decision k sleeps `delays[k]` seconds (the last entry repeats); STOP at `stop_at`."""

    def __init__(self, spec, period: float, delays: list[float], stop_at: int | None = None) -> None:
        self.v = spec.v_max
        self.period = period
        self.delays = delays
        self.stop_at = stop_at
        self.k = 0

    def step(self, obs) -> _Info:
        d = self.delays[min(self.k, len(self.delays) - 1)]
        t0 = time.perf_counter()
        time.sleep(d)
        self.k += 1
        if self.stop_at is not None and self.k >= self.stop_at:
            a = Action.make_stop()
        else:
            a = Action(self.v * 2 * self.period, 0.0, 0.0, 2.0)  # kappa 2: two ticks per decision
        return _Info(a, _Timings(time.perf_counter() - t0), _Stop(StopReason.GOAL_GROUNDED))


def _speeds(trace) -> np.ndarray:
    return np.array([t.profile.v[-1] for t in trace.ticks])


def test_fast_planner_has_no_misses_and_runs_two_ticks_per_decision(spec) -> None:
    robot = LimiterRobot(spec, PERIOD)
    trace = run_realtime(robot, SleepyPlanner(spec, PERIOD, [0.0]), RealtimeConfig(PERIOD), max_steps=6)
    s = trace.stats
    assert s.decisions == 6 and trace.n_steps == 6
    assert s.deadline_misses == 0, [t.mode for t in trace.ticks]
    assert s.initial_wait_ticks == 1  # the first decision is ready one tick after the first observation
    assert s.ticks == 1 + 2 * 6  # wait + kappa 2 each
    assert all(a.kappa == 1.0 for a in robot.applied)  # every tick is one control period
    # paced to wall-clock time: 13 ticks of 50 ms
    assert s.wall_time_s >= 0.9 * s.ticks * PERIOD


def test_overrunning_planner_misses_are_counted_held_once_then_decelerate(spec) -> None:
    robot = LimiterRobot(spec, PERIOD)
    limits = LimiterLimits.from_spec(spec)
    # 5 fast decisions accelerate the base, then every decision takes 12 periods
    delays = [0.0] * 5 + [12 * PERIOD]
    cfg = RealtimeConfig(PERIOD, hold_periods=1)
    trace = run_realtime(robot, SleepyPlanner(spec, PERIOD, delays), cfg, max_steps=8)
    s = trace.stats
    modes = [t.mode for t in trace.ticks]
    assert s.deadline_misses >= 20, modes
    assert s.deadline_misses == s.hold_ticks + s.decel_ticks
    assert s.planning_latency.max_s >= 12 * PERIOD
    assert s.hold_ticks <= s.decisions  # at most one hold per expired command
    for t in trace.ticks:  # nothing outside the limits, whatever the planner did
        assert not violation_mask(t.profile, limits).any()
    runs = []  # (first, end) tick index of every run of missed ticks
    i = 0
    while i < len(modes):
        if modes[i] in (TickMode.HOLD, TickMode.DECEL):
            j = i
            while j < len(modes) and modes[j] in (TickMode.HOLD, TickMode.DECEL):
                j += 1
            runs.append((i, j))
            i = j
        else:
            i += 1
    assert len(runs) >= 2
    checked = 0
    for i, j in runs:
        # one hold tick (the last command, same target), then only braking ticks
        assert modes[i] == TickMode.HOLD and all(m == TickMode.DECEL for m in modes[i + 1 : j])
        assert trace.ticks[i].profile.commanded_v == pytest.approx(trace.ticks[i - 1].profile.commanded_v)
        if j - i < 2:
            continue
        hold = trace.ticks[i].profile
        v0, a0 = float(hold.v[-1]), float(hold.accel[-1])
        v = np.concatenate([trace.ticks[k].profile.v for k in range(i + 1, j)])
        # jerk-limited braking: the speed may only rise by the unavoidable a0^2 / (2 j_max) while the
        # acceleration ramps down, then it falls; once the acceleration had time to reverse it is below v0
        assert v.max() <= v0 + max(a0, 0.0) ** 2 / (2 * spec.j_max) + 1e-6
        assert all(t.profile.commanded_v == 0.0 for t in trace.ticks[i + 1 : j])
        if (j - i - 1) * PERIOD >= 2 * max(a0, 0.0) / spec.j_max + 0.1:
            assert v[-1] < v0 - 0.02
            checked += 1
    assert checked >= 1


def test_hold_zero_brakes_at_once_and_stop_ends_at_standstill(spec) -> None:
    robot = LimiterRobot(spec, PERIOD)
    delays = [0.0] * 4 + [3 * PERIOD]
    cfg = RealtimeConfig(PERIOD, hold_periods=0)
    trace = run_realtime(robot, SleepyPlanner(spec, PERIOD, delays, stop_at=7), cfg, max_steps=50)
    s = trace.stats
    assert s.hold_ticks == 0 and s.decel_ticks == s.deadline_misses > 0
    assert trace.stopped and trace.stop_reason is StopReason.GOAL_GROUNDED and s.decisions == 7
    assert trace.ticks[-1].mode == TickMode.STOP
    assert abs(trace.ticks[-1].profile.v[-1]) < cfg.standstill_speed


def test_planner_exception_is_raised_in_the_control_loop(spec) -> None:
    class Broken:
        def step(self, obs):
            raise RuntimeError("planner blew up")

    with pytest.raises(RuntimeError, match="blew up"):
        run_realtime(LimiterRobot(spec, PERIOD), Broken(), RealtimeConfig(PERIOD, max_ticks=20), max_steps=3)


def test_config_validation_names_the_bad_value() -> None:
    with pytest.raises(ConfigError, match="control_period"):
        RealtimeConfig(control_period=0.0)
    with pytest.raises(ConfigError, match="hold_periods"):
        RealtimeConfig(hold_periods=-1)
    with pytest.raises(ConfigError, match="control_period"):
        RealtimeConfig(control_period=float("nan"))


def test_sim_robot_realtime_with_sleepy_planner(spec) -> None:
    """The PyBullet sim ticks one control period per tick; misses under an overrunning planner."""
    from robot_nav.sim import SimConfig, SimRobot, build_test_room

    cfg = SimConfig(render_segmentation=False, control_dt=0.1)
    limits = LimiterLimits.from_spec(spec)
    with SimRobot(spec, build_test_room(), cfg) as robot:
        robot.reset()
        t0 = robot.sim_time
        planner = SleepyPlanner(spec, 0.1, [0.0, 0.0, 0.0, 0.35])
        trace = run_realtime(robot, planner, RealtimeConfig(0.1), max_steps=5)
        assert robot.sim_time - t0 == pytest.approx(0.1 * trace.stats.ticks, abs=0.011)
    assert trace.stats.deadline_misses > 0
    assert trace.stats.wall_time_s >= 0.9 * 0.1 * trace.stats.ticks
    for t in trace.ticks:
        assert not violation_mask(t.profile, limits).any()


def test_run_cli_realtime_writes_stats_and_recording(tmp_path: Path) -> None:
    """`robot-nav run --realtime`: the real agent (frontier) on wall-clock time; stats in the JSON, misses
    and latency in the .rrd."""
    from robot_nav.cli import main

    out, rrd = tmp_path / "rt.json", tmp_path / "rt.rrd"
    argv = [
        "run", "--realtime", "--scene", "test_room", "--instruction", "walk to the bed", "--variant",
        "frontier", "--no-grounding", "--max-steps", "4", "--json", str(out), "--rrd", str(rrd), "--guard",
    ]  # fmt: skip
    assert main(argv) == 0
    d = json.loads(out.read_text())
    rt = d["realtime"]
    assert rt["decisions"] == d["steps"] == 4
    assert rt["ticks"] >= 4 and rt["planning_latency"]["n"] == 4
    assert rt["deadline_misses"] == rt["hold_ticks"] + rt["decel_ticks"]
    assert d["config"]["realtime"] is True
    assert d["guard"]["steps"] >= rt["ticks"]
    assert rrd.stat().st_size > 0
    text = _rrd_text(rrd)
    if text is not None:
        for entity in (
            "realtime/deadline_misses",
            "realtime/planning_latency_s",
            "realtime/mode",
            "control/v",
        ):
            assert entity in text, entity


RERUN = shutil.which("rerun") or next(
    (str(p) for p in [Path(sys.executable).parent / "rerun"] if p.is_file()), None
)


def _rrd_text(path: Path) -> str | None:
    if RERUN is None:
        return None
    out = subprocess.run(
        [RERUN, "rrd", "print", "-vvv", str(path)], capture_output=True, text=True, timeout=120
    )
    return out.stdout + out.stderr


def test_deadline_misses_are_visible_in_the_recording(tmp_path: Path, spec) -> None:
    """An overrunning planner via `run_recorded`: WARN events per miss and the miss counter in the .rrd."""
    pytest.importorskip("rerun")
    from types import SimpleNamespace

    from robot_nav.agent.realtime import run_recorded
    from robot_nav.viz import RunRecorder

    rrd = tmp_path / "miss.rrd"
    rec = RunRecorder(rrd)
    decisions = []
    try:
        trace = run_recorded(
            LimiterRobot(spec, PERIOD),
            SleepyPlanner(spec, PERIOD, [0.0, 0.0, 4 * PERIOD]),
            PERIOD,
            4,
            SimpleNamespace(rec=rec),
            on_step=lambda info, profile: decisions.append(profile),
        )
    finally:
        rec.close()
    assert trace.stats.deadline_misses > 0 and decisions == [None] * 4
    text = _rrd_text(rrd)
    if text is None:
        pytest.skip("rerun CLI not available")
    assert "realtime/deadline_misses" in text and "realtime/planning_latency_s" in text
    assert "deadline miss" in text and "holding the last command" in text
