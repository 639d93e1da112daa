"""`robot-nav run`: one closed-loop episode of the agent in the PyBullet sim, with metrics and a recording.

    robot-nav run                                           # a shipped episode, best available variant
    robot-nav run --episode val_unseen_proc_00200_r2r_000 --variant frontier --rrd run.rrd --json run.json
    robot-nav run --scene test_room --instruction "go to the bed" --max-steps 200 --rrd run.rrd

The agent sees only `Observation` (RGB-D + noisy odometry). Ground truth (`SimRobot.ground_truth_pose()` /
`ground_truth()`) is read only for the metrics and the recording. Typed API: `RunConfig` ->
`run_episode_cli(config) -> RunResult`; `execute_run(config, episode, hooks=...)` is the same with the
episode given (the eval harness, `robot_nav.harness.evaluate`, calls it once per (episode, variant)).

`execute_run(..., driver=factory)` drives another robot than the in-process simulator (e.g. the ROS 2 driver
against `robot-nav serve-sim`, robot_nav.drivers.truth.ros2_driver): the factory returns the robot and the
ground-truth source the metrics read (a `robot_nav.robot.interface.GroundTruthSource`, anything else is a
ConfigError; None: no ground truth, no metrics).

`RunConfig.overrides` (`--set SECTION.FIELD=VALUE`, robot_nav.harness.overrides) change fields of the
variant's `AgentConfig` before the agent is built.

`RunHooks` are the public extension points of a run: adjust the variant's `AgentConfig` before the agent
is built (after the overrides), see the agent, robot and simulator before the first decision (`on_start`,
e.g. to wrap the agent's stop rule for a diagnostic), and after every decision (`on_step`).
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

from robot_nav.agent.agent import Agent, AgentConfig, StepInfo
from robot_nav.agent.loop import LatencySummary, run_episode
from robot_nav.agent.planner import PlannerLimits
from robot_nav.agent.stop import StopReason
from robot_nav.errors import ConfigError, EpisodeError
from robot_nav.harness.components import ComponentRegistry, shared_components
from robot_nav.harness.config import RunConfig
from robot_nav.harness.frames import FRAMES_ORACLE, attach_frame_source, detach_frame_source
from robot_nav.harness.overrides import overrides_hook
from robot_nav.harness.progress import RunProgress
from robot_nav.harness.results import ImaginationTally, RunResult
from robot_nav.harness.watched import WatchedRobot
from robot_nav.robot.interface import GroundTruthSource, GroundTruthStream, Robot
from robot_nav.robot.spec import load_robot_spec
from robot_nav.robot.types import Pose2D, VelocityProfile
from robot_nav.scenes.registry import resolve_scene_and_spec
from robot_nav.sim.sim_robot import SimRobot
from robot_nav.tasks.episodes import Episode
from robot_nav.tasks.metrics import episode_metrics
from robot_nav.tasks.splits import default_episode, find_episode, split_scene_hash
from robot_nav.viz.agent_view import AgentRecorder

# (robot spec, resolved RunConfig, BuiltScene) -> (the robot the agent drives, the ground-truth source beside
# it or None)
RobotFactory = Callable[[Any, RunConfig, Any], tuple[Robot, GroundTruthSource | None]]


@dataclass(frozen=True)
class RunContext:
    """What a hook may look at during a run (ground truth lives in `sim`; the agent only sees `robot`)."""

    config: RunConfig  # the resolved config (variant, scene, seed filled in)
    episode: Episode | None
    sim: SimRobot | GroundTruthSource | None  # the in-process simulator, a driver's ground truth, or None
    robot: WatchedRobot
    agent: Agent


@dataclass(frozen=True)
class RunHooks:
    """Extension points of `execute_run` (all optional)."""

    # the variant's AgentConfig (RunConfig.overrides applied) -> the config the agent is built with
    agent_config: Callable[[AgentConfig], AgentConfig] | None = None
    # after reset, before the first decision
    on_start: Callable[[RunContext], None] | None = None
    # after every decision's action was executed
    on_step: Callable[[RunContext, StepInfo], None] | None = None


def run_episode_cli(
    config: RunConfig, driver: RobotFactory | None = None, progress: bool = False
) -> RunResult:
    """Resolve the episode / scene / variant of `config`, run it closed loop, write the JSON if asked.
    `driver`: the robot to drive (None: the in-process simulator); `progress`: a decision bar on stderr
    (decisions, distance to the goal, ETA to the step limit)."""
    episode: Episode | None = None
    if config.instruction is None:
        if config.episode_id is not None:
            episode = find_episode(config.split, config.episode_id)
            if config.scene is not None and config.scene != episode.scene_id:
                raise ConfigError(
                    f"episode {episode.episode_id!r} is on scene {episode.scene_id!r}, "
                    f"not --scene {config.scene!r}"
                )
        else:
            episode = default_episode(config.split, config.scene)
    elif config.scene is None:
        config = dataclasses.replace(config, scene="test_room")
    scene_hash = split_scene_hash(config.split, episode.scene_id) if episode is not None else None
    bar = RunProgress(config.max_steps, enabled=progress)
    try:
        with torch_threads(config.torch_threads):
            return execute_run(
                config,
                episode,
                scene_hash,
                hooks=RunHooks(on_start=bar.on_start, on_step=bar.on_step),
                driver=driver,
            )
    finally:
        bar.close()


@contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """torch's intra-op thread count set to `n` inside the block (0: left as it is), restored after it.
    torch is not imported for it (a run without a learned part never loads it): `OMP_NUM_THREADS` is `n`
    inside the block, which a first import of torch there starts with, as in an eval worker."""
    if not n:
        yield
        return
    torch = sys.modules.get("torch")
    prev_env = os.environ.get("OMP_NUM_THREADS")
    prev = torch.get_num_threads() if torch is not None else None
    os.environ["OMP_NUM_THREADS"] = str(n)
    if torch is not None:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        if prev_env is None:
            os.environ.pop("OMP_NUM_THREADS", None)
        else:
            os.environ["OMP_NUM_THREADS"] = prev_env
        if torch is not None:
            torch.set_num_threads(prev)


def _point_goal(
    agent: Any, episode: Episode | None, sim: GroundTruthSource | None, start: Pose2D | None
) -> tuple[float, float] | None:
    """The episode's goal in the odom frame the agent starts in, for a point-goal variant (else None): the
    goal nearest the start (object goals: the nearest instance's approach point, straight line), relative to
    the pose at reset (the simulator's odom origin; a driver without one: the episode's start pose)."""
    if agent.config.point_goal is None:
        return None
    if episode is None:
        raise ConfigError(f"variant {agent.config.variant!r} needs an episode (its goal position is given)")
    if sim is not None:
        origin = sim.odom_origin
    else:
        origin = start if start is not None else Pose2D(0.0, 0.0, 0.0)
    goals = np.asarray(episode.goals_xy(), dtype=np.float64).reshape(-1, 2)
    k = int(np.argmin(np.hypot(goals[:, 0] - origin.x, goals[:, 1] - origin.y)))
    rel = Pose2D(float(goals[k, 0]), float(goals[k, 1]), 0.0).relative_to(origin)
    return (rel.x, rel.y)


def _stop_reason(stopped: bool, reason: StopReason, steps: int, max_steps: int) -> str:
    """The recorded stop reason: the agent's own when it stopped, `step_limit` when the run's step limit
    ended the episode first (the same reason the stop rule gives at its own limit), else `none`."""
    if not stopped and steps >= max_steps:
        return StopReason.STEP_LIMIT.value
    return reason.value


def _guard_snapshot(driver: Any) -> Any:
    """A copy of a GuardedRobot's counters (GuardStats is mutable)."""
    stats = driver.stats
    return dataclasses.replace(stats, by_reason=dict(stats.by_reason))


def execute_run(
    config: RunConfig,
    episode: Episode | None,
    scene_hash: str | None = None,
    hooks: RunHooks | None = None,
    components: ComponentRegistry | None = None,
    driver: RobotFactory | None = None,
) -> RunResult:
    """Run `episode` (or `config.instruction` in `config.scene`) closed loop with `config.variant`.

    `scene_hash`: the spec hash the episode was generated in; a scene that changed since is an EpisodeError
    (its start, goals and geodesics no longer hold) raised before anything runs. `hooks`: extension points
    for benchmarks and diagnostics (RunHooks). `components`: where the learned parts come from (None: this
    process's shared registry). `driver`: the robot to drive instead of an in-process SimRobot."""
    t_wall = time.perf_counter()
    notes: list[str] = []
    hooks = hooks if hooks is not None else RunHooks()
    components = components if components is not None else shared_components()
    variant = config.variant
    if variant is None:
        variant, skipped = components.best_available_variant()
        notes.extend(skipped)
    scene_name = episode.scene_id if episode is not None else (config.scene or "test_room")
    instruction = episode.instruction.instruction_text if episode is not None else str(config.instruction)
    resolved = dataclasses.replace(
        config,
        variant=variant,
        scene=scene_name,
        episode_id=episode.episode_id if episode is not None else None,
        sim=dataclasses.replace(config.sim, seed=config.seed),
    )
    spec = load_robot_spec(config.robot_urdf, config.robot)
    scene, scene_spec = resolve_scene_and_spec(scene_name)
    if scene_hash is not None and scene_spec is not None and scene_spec.spec_hash != scene_hash:
        raise EpisodeError(
            f"scene {scene_name!r} changed since episode {config.episode_id or ''} was generated (spec hash "
            f"{scene_spec.spec_hash} != {scene_hash}); regenerate the split: robot-nav episodes generate"
        )
    limits = PlannerLimits.from_spec(spec, resolved.sim.control_dt)
    agent, grounding, agent_notes = components.build_agent(
        variant,
        limits,
        config.grounding,
        config.goal_signal,
        config.localization,
        config.imagination_options,
        agent_config=overrides_hook(config.overrides, hooks.agent_config),
    )
    notes.extend(agent_notes)
    frames = config.imagination_options.frames if agent.config.use_imagination else None
    if frames == FRAMES_ORACLE and config.realtime:
        raise ConfigError(
            "--imagination-frames oracle renders in the planner's thread while the simulator steps: "
            "not with --realtime"
        )
    if episode is not None:
        start: Pose2D | None = Pose2D(episode.start_position[0], episode.start_position[1], episode.start_yaw)
    else:
        start = None  # the scene's start hint

    sim: SimRobot | GroundTruthSource | None
    if driver is None:
        sim = SimRobot(spec, scene, resolved.sim)
        base: Robot = sim
    else:
        base, sim = driver(spec, resolved, scene)
        if sim is not None and not isinstance(sim, GroundTruthSource):
            base.close()
            raise ConfigError(
                f"the driver's ground-truth source {type(sim).__name__} is not a GroundTruthSource "
                "(robot_nav.robot.interface): it needs ground_truth_pose, collisions, sim_time, odom_origin, "
                "odometry_in_map, pose_estimate_error, odometry_error, odometry_heading_error and close"
            )
        notes.append(f"driver: {type(base).__name__}" + ("" if sim is not None else ", no ground truth"))
        if config.rrd_path is not None and not isinstance(sim, SimRobot):
            base.close()
            raise ConfigError("--rrd records the in-process simulator's ground truth: not with this driver")
    recorder = None
    if config.rrd_path is not None:
        recorder = AgentRecorder(
            config.rrd_path,
            config=resolved,
            name=f"run {variant} {episode.episode_id if episode else scene_name}",
            instruction=instruction,
            every=config.record_every,
        )
    robot = WatchedRobot(sim, record=recorder is not None, robot=base)
    try:
        attach_frame_source(agent, base, frames or "model")  # oracle: the simulator it drives renders them
        robot.connect()
        if isinstance(sim, GroundTruthStream):  # fed by messages (the served simulator's topics)
            sim.wait_ready()
        robot.reset(start, seed=config.seed)
        if recorder is not None:
            recorder.log_static(scene, spec, sim.odom_origin, episode)
        agent.reset(instruction, point_goal=_point_goal(agent, episode, sim, start))
        context = RunContext(config=resolved, episode=episode, sim=sim, robot=robot, agent=agent)
        if hooks.on_start is not None:
            hooks.on_start(context)
        parts: dict[str, list[float]] = {"mapping": [], "reasoner": [], "planning": [], "scoring": []}
        tally = ImaginationTally() if agent.config.use_imagination else None

        def on_step(info: StepInfo, profile: VelocityProfile | None) -> None:
            if tally is not None:
                tally.observe(info)
            t = info.timings
            for key, value in zip(parts, (t.mapping_s, t.reasoner_s, t.planning_s, t.scoring_s), strict=True):
                parts[key].append(value)
            if recorder is not None:
                recorder.log_decision(robot, info, profile)
            if hooks.on_step is not None:
                hooks.on_step(context, info)

        driver: Robot = robot
        if config.guard:  # the guard sits below the planner, above the robot's own limiter
            from robot_nav.robot.guard import GuardedRobot

            driver = GuardedRobot(
                robot, spec, control_dt=resolved.sim.control_dt, recorder=recorder.rec if recorder else None
            )
        if config.realtime:
            from robot_nav.agent.realtime import run_recorded

            trace = run_recorded(driver, agent, resolved.sim.control_dt, config.max_steps, recorder, on_step)
        else:
            trace = run_episode(driver, agent, config.max_steps, on_step=on_step)
        if not trace.stopped and sim is not None:  # the last action was executed: record where it ended
            pose = sim.ground_truth_pose()
            robot.gt_positions.append((pose.x, pose.y))
        positions = np.asarray(robot.gt_positions, dtype=np.float64).reshape(-1, 2)
        collisions = int(sim.collisions) if sim is not None else 0
        odom_err = float(sim.odometry_error()) if sim is not None else float("nan")
        odom_yaw_err = float(sim.odometry_heading_error()) if sim is not None else float("nan")
        correction = agent.localizer.correction if agent.localizer is not None else None
        if sim is None:
            pose_err, pose_yaw_err = float("nan"), float("nan")
        elif correction is not None:  # the agent's estimate now: its correction applied to odometry
            odom_pose = sim.odometry_in_map().relative_to(sim.odom_origin)
            pose_err, pose_yaw_err = sim.pose_estimate_error(correction.compose(odom_pose))
        else:
            pose_err, pose_yaw_err = odom_err, odom_yaw_err
        localizer = agent.localizer
        match_rate = 0.0
        if localizer is not None and localizer.frames:
            match_rate = localizer.accepted / localizer.frames
        sim_time = float(sim.sim_time) if sim is not None else float("nan")
        metrics = None
        if episode is not None and sim is not None:
            # success needs the agent's own STOP (habitat-lab `is_stop_called`): the stop rule's step-limit
            # stop ends the episode like a timeout and does not count as one
            called = trace.stopped and trace.stop_reason is not StopReason.STEP_LIMIT
            metrics = episode_metrics(episode, positions, called, collisions, trace.n_steps)
        result = RunResult(
            episode_id=episode.episode_id if episode is not None else None,
            scene=scene_name,
            task=episode.task if episode is not None else None,
            instruction=instruction,
            variant=variant,
            grounding=grounding,
            seed=config.seed,
            metrics=metrics,
            stopped=trace.stopped,
            stop_reason=_stop_reason(
                trace.stopped, StopReason(trace.stop_reason), trace.n_steps, config.max_steps
            ),
            steps=trace.n_steps,
            collisions=collisions,
            odometry_error_m=odom_err,
            latency=LatencySummary.of(trace.step_time),
            latency_parts={k: LatencySummary.of(v) for k, v in parts.items()},
            step_times=tuple(float(t) for t in trace.step_time),
            sim_time_s=sim_time,
            wall_time_s=time.perf_counter() - t_wall,
            notes=tuple(notes),
            config=resolved,
            weights=components.weights_fingerprint(agent.reasoner, variant),
            realtime=getattr(trace, "stats", None),
            guard=_guard_snapshot(driver) if config.guard else None,
            commands=robot.commands,
            limit_violations=robot.limit_violations,
            fault_stats=dataclasses.asdict(sim.faults.stats)
            if resolved.sim.faults and isinstance(sim, SimRobot)
            else None,
            goal_signal=getattr(getattr(agent.reasoner, "config", None), "goal_signal", None),
            odometry_heading_error_rad=odom_yaw_err,
            localization=config.localization,
            pose_error_m=pose_err,
            pose_heading_error_rad=pose_yaw_err,
            scan_match_rate=match_rate,
            imagination=tally.stats() if tally is not None else None,
            imagination_frames=frames,
        )
        if recorder is not None:
            recorder.log_result(result)
    except BaseException as exc:
        if recorder is not None:  # the .rrd stays readable up to the last flushed step
            recorder.rec.log_event(f"run aborted: {type(exc).__name__}: {exc}", level="ERROR")
        raise
    finally:
        detach_frame_source(agent)  # the term outlives this run (shared components); the sim does not
        robot.close()
        if sim is not None and sim is not base:
            sim.close()
        if recorder is not None:
            recorder.close()
    if config.json_path is not None:
        from robot_nav.outputs import dumps_strict, write_text_atomic

        write_text_atomic(config.json_path, dumps_strict(result.to_json(), indent=2) + "\n")
    return result


__all__ = ["RobotFactory", "RunContext", "RunHooks", "execute_run", "run_episode_cli"]
