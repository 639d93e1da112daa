"""`robot-nav run`: one closed-loop episode end to end (JSON + readable .rrd), and bad input -> exit 2.

python -m pytest tests/harness/test_cli_run.py -q
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from robot_nav.cli import main
from robot_nav.errors import ConfigError
from robot_nav.harness.components import preferred_variants, shared_components
from robot_nav.harness.config import RunConfig
from robot_nav.harness.evaluate import episode_seed
from robot_nav.harness.run import execute_run, run_episode_cli
from robot_nav.tasks.splits import DEFAULT_SPLIT, default_episode, find_episode

RERUN = shutil.which("rerun") or next(
    (str(p) for p in [Path(sys.executable).parent / "rerun"] if p.is_file()), None
)


def test_run_free_instruction_writes_json_and_readable_rrd(tmp_path: Path) -> None:
    pytest.importorskip("rerun")
    cfg = RunConfig(
        scene="test_room",
        instruction="walk to the bed",
        variant="frontier",
        max_steps=4,
        grounding=False,  # no language model: fast
        rrd_path=tmp_path / "run.rrd",
        json_path=tmp_path / "run.json",
    )
    res = run_episode_cli(cfg)
    assert res.steps == 4 and len(res.step_times) == 4
    assert res.metrics is None and res.episode_id is None  # no goal, no metrics
    data = json.loads((tmp_path / "run.json").read_text())
    assert data["variant"] == "frontier" and data["scene"] == "test_room"
    assert data["config"]["max_steps"] == 4 and data["config"]["variant"] == "frontier"
    assert data["latency"]["n"] == 4 and data["latency"]["median_s"] > 0
    assert set(data["latency_parts"]) == {"mapping", "reasoner", "planning", "scoring"}
    assert data["localization"] == "scan_match" and 0.0 <= data["scan_match_rate"] <= 1.0
    assert data["pose_error_m"] >= 0.0 and data["pose_heading_error_rad"] >= 0.0
    if RERUN is None:
        pytest.skip("rerun CLI not available")
    out = subprocess.run(
        [RERUN, "rrd", "print", str(tmp_path / "run.rrd")], capture_output=True, text=True, timeout=120
    )
    text = out.stdout + out.stderr
    for entity in (
        "agent/map",
        "agent/latency/total",
        "control/v/limited",
        "control/v/commanded",
        "world/odom",
        "world/trajectory/estimate",
        "agent/localization/accepted",
    ):
        assert entity in text, entity


def test_run_that_ends_at_max_steps_reports_the_step_limit(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`--max-steps` ending the episode is the step limit (as the stop rule's own limit records it), not
    "none"; in the printed summary and in the JSON."""
    argv = ["run", "--scene", "test_room", "--instruction", "walk to the bed", "--variant", "frontier"]
    argv += ["--max-steps", "2", "--no-grounding", "--no-progress", "--json", str(tmp_path / "r.json")]
    assert main(argv) == 0
    head = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("run:"))
    assert "(2 steps, stop: step_limit," in head
    data = json.loads((tmp_path / "r.json").read_text())
    assert data["stop_reason"] == "step_limit" and data["stopped"] is False and data["steps"] == 2


def test_stop_reason_is_the_agents_own_unless_the_run_limit_ended_it() -> None:
    from robot_nav.agent.stop import StopReason
    from robot_nav.harness.run import _stop_reason

    assert _stop_reason(False, StopReason.NONE, 5, 5) == "step_limit"
    assert _stop_reason(True, StopReason.GOAL_GROUNDED, 5, 5) == "goal_grounded"  # STOP on the last step
    assert _stop_reason(True, StopReason.NO_FRONTIER, 3, 5) == "no_frontier"
    assert _stop_reason(False, StopReason.NONE, 3, 5) == "none"  # ended otherwise (a real-time tick limit)


def test_default_episode_is_a_shipped_procedural_one() -> None:
    ep = default_episode(DEFAULT_SPLIT)
    assert ep.task == "r2r" and ep.scene_id.startswith("proc_")
    assert find_episode(DEFAULT_SPLIT, ep.episode_id) == ep


def test_run_episode_has_metrics(tmp_path: Path) -> None:
    from robot_nav.scenes.registry import list_scenes, load_named_spec
    from robot_nav.tasks.generate import GenerationConfig, generate_scene_episodes

    # generated now (never stale), on the smallest procedural val_unseen scene
    scenes = sorted(
        (s for s in list_scenes("val_unseen") if s.source == "procedural"), key=lambda s: s.area_m2
    )
    cfg = GenerationConfig(episodes_per_scene=1, objectnav_per_scene=0)
    ep = generate_scene_episodes(load_named_spec(scenes[0].name), "val_unseen", cfg)[0]
    run = RunConfig(
        episode_id=ep.episode_id,
        variant="frontier",
        max_steps=3,
        grounding=False,
        json_path=tmp_path / "r.json",
    )
    res = execute_run(run, ep)
    assert res.episode_id == ep.episode_id and res.task == "r2r"
    m = res.metrics
    assert m is not None and m.steps == 3 and m.success == 0.0  # the step limit is not a STOP call
    assert res.stop_reason == "step_limit" and not res.stopped
    assert m.ne > 0 and m.geodesic_start > 0
    data = json.loads((tmp_path / "r.json").read_text())
    for key in ("success", "spl", "ne", "tl", "osr", "ndtw", "sdtw", "success_1m", "collisions", "steps"):
        assert key in data["metrics"], key


def test_best_available_is_a_registry_lookup() -> None:
    name, notes = shared_components().best_available_variant()
    order = preferred_variants()
    assert name in order
    # every more-preferred variant was skipped with a reason
    assert len(notes) == order.index(name)


def test_episode_seed_depends_on_all_parts() -> None:
    s = episode_seed("val_unseen", "ep1", "frontier", 0)
    assert s == episode_seed("val_unseen", "ep1", "frontier", 0)
    others = {
        episode_seed("test", "ep1", "frontier", 0),
        episode_seed("val_unseen", "ep2", "frontier", 0),
        episode_seed("val_unseen", "ep1", "vlfm", 0),
        episode_seed("val_unseen", "ep1", "frontier", 1),
    }
    assert s not in others and len(others) == 4


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["run", "--variant", "no_such_variant", "--max-steps", "1"], "no_such_variant"),
        (["run", "--scene", "no_such_scene", "--instruction", "go", "--max-steps", "1"], "no_such_scene"),
        (["run", "--episode", "no_such_episode", "--max-steps", "1"], "no_such_episode"),
        (["eval", "--variants", "frontier,nope", "--episodes", "1", "--out", "x"], "nope"),
        (["run", "--sample-steps", "0", "--max-steps", "1"], "--sample-steps"),
        (["run", "--threads", "-1", "--max-steps", "1"], "--threads"),
        (
            ["eval", "--variants", "vistav2", "--sample-steps", "0", "--episodes", "1", "--out", "x"],
            "--sample-steps",
        ),
        (  # the point-goal ceiling needs an episode's goal position
            [
                "run",
                "--variant",
                "pointgoal",
                "--scene",
                "test_room",
                "--instruction",
                "go",
                "--max-steps",
                "1",
            ],
            "needs an episode",
        ),
    ],
)
def test_bad_input_exits_2_with_one_line(
    argv: list[str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    err = [line for line in err if not line.startswith(("Loading weights", "pybullet"))]
    assert len(err) == 1 and needle in err[0]


def test_config_validation() -> None:
    with pytest.raises(ConfigError, match="at most one"):
        RunConfig(episode_id="a", instruction="b")
    with pytest.raises(ConfigError, match="max-steps"):
        RunConfig(max_steps=0)
    with pytest.raises(ConfigError, match=r"--threads.*-2"):
        RunConfig(torch_threads=-2)
    with pytest.raises(ConfigError, match="torch_threads must be an int"):
        RunConfig(torch_threads=1.5)


def test_run_uses_the_eval_workers_thread_count_and_restores_torchs() -> None:
    """`robot-nav run` runs at --threads (default 1, as eval's workers) and leaves torch as it found it."""
    import torch

    from robot_nav.harness.run import torch_threads

    prev = torch.get_num_threads()
    seen = []
    with torch_threads(RunConfig().torch_threads):
        seen.append(torch.get_num_threads())
    with torch_threads(0):  # 0: torch's own setting
        seen.append(torch.get_num_threads())
    assert seen == [1, prev] and torch.get_num_threads() == prev
    with pytest.raises(RuntimeError), torch_threads(1):
        raise RuntimeError("a failed run")
    assert torch.get_num_threads() == prev


def test_goal_signal_choices_match_the_prior_and_bad_ones_are_refused() -> None:
    from robot_nav.harness.cli import GOAL_SIGNAL_CHOICES
    from robot_nav.harness.evaluate import EvalConfig
    from robot_nav.language.prior import GOAL_SIGNALS

    assert GOAL_SIGNAL_CHOICES == GOAL_SIGNALS
    with pytest.raises(ConfigError, match=r"goal-signal.*'loudest'"):
        RunConfig(goal_signal="loudest")
    with pytest.raises(ConfigError, match="goal-signal"):
        EvalConfig(goal_signal="loudest")


def test_goal_signal_reaches_the_reasoner_and_the_result(tmp_path: Path) -> None:
    run = RunConfig(
        instruction="walk to the kitchen",
        variant="frontier",
        max_steps=2,
        goal_signal="typed",
        json_path=tmp_path / "r.json",
    )
    res = run_episode_cli(run)
    if res.grounding != "language":
        pytest.skip("language reasoner weights not available here")
    assert res.goal_signal == "typed"
    assert json.loads((tmp_path / "r.json").read_text())["goal_signal"] == "typed"


def test_localization_choices_match_the_runner_and_bad_ones_are_refused() -> None:
    from robot_nav.harness.cli import LOCALIZATION_CHOICES
    from robot_nav.harness.config import LOCALIZATIONS
    from robot_nav.harness.evaluate import EvalConfig

    assert LOCALIZATION_CHOICES == LOCALIZATIONS
    with pytest.raises(ConfigError, match=r"localization.*'gps'"):
        RunConfig(localization="gps")
    with pytest.raises(ConfigError, match="localization"):
        EvalConfig(localization="gps")


def test_execute_run_calls_the_step_hook_after_every_decision() -> None:
    from robot_nav.harness.run import RunHooks, execute_run

    seen = []
    cfg = RunConfig(
        scene="test_room", instruction="walk to the bed", variant="frontier", max_steps=3, grounding=False
    )
    hooks = RunHooks(on_step=lambda ctx, info: seen.append((info.step, ctx.sim.collisions)))
    res = execute_run(cfg, None, hooks=hooks)
    assert [s for s, _ in seen] == [0, 1, 2] and res.steps == 3


class StreamedTruth:
    """A driver's ground-truth source fed by messages (as `drivers.truth.SimTruth`), here read off the
    in-process simulator; counts its `wait_ready` calls."""

    def __init__(self, sim) -> None:
        self.sim, self.waits = sim, 0

    def wait_ready(self, timeout: float = 10.0) -> None:
        self.waits += 1

    @property
    def collisions(self) -> int:
        return self.sim.collisions

    @property
    def sim_time(self) -> float:
        return self.sim.sim_time

    @property
    def odom_origin(self):
        return self.sim.odom_origin

    def ground_truth_pose(self):
        return self.sim.ground_truth_pose()

    def odometry_in_map(self):
        return self.sim.odometry_in_map()

    def pose_estimate_error(self, estimate):
        return self.sim.pose_estimate_error(estimate)

    def odometry_error(self) -> float:
        return self.sim.odometry_error()

    def odometry_heading_error(self) -> float:
        return self.sim.odometry_heading_error()

    def close(self) -> None:
        pass


def test_driver_ground_truth_is_a_protocol_a_stream_is_waited_on_and_anything_else_refused() -> None:
    from robot_nav.robot.interface import GroundTruthSource, GroundTruthStream
    from robot_nav.sim.sim_robot import SimRobot

    cfg = RunConfig(
        scene="test_room", instruction="walk to the bed", variant="frontier", max_steps=2, grounding=False
    )
    made: list[StreamedTruth] = []

    def streamed(spec, run_config, scene):
        sim = SimRobot(spec, scene, run_config.sim)
        made.append(StreamedTruth(sim))
        return sim, made[-1]

    res = execute_run(cfg, None, driver=streamed)
    truth = made[0]
    assert isinstance(truth, GroundTruthSource) and isinstance(truth, GroundTruthStream)
    assert not isinstance(truth.sim, GroundTruthStream)  # the in-process simulator is not waited on
    assert isinstance(truth.sim, GroundTruthSource) and truth.waits == 1 and res.steps == 2

    class NoTruth:  # no ground-truth methods: refused before anything runs, naming the type
        pass

    def bad(spec, run_config, scene):
        return SimRobot(spec, scene, run_config.sim), NoTruth()

    with pytest.raises(ConfigError, match="NoTruth is not a GroundTruthSource"):
        execute_run(cfg, None, driver=bad)


def test_oracle_frames_are_named_in_the_result_and_refused_where_they_cannot_be_rendered() -> None:
    """--imagination-frames: None in the result of a variant without imagination (the option is ignored);
    refused with --realtime (the planner's thread would render while the simulator steps)."""
    from robot_nav.harness.config import ImaginationOptions
    from robot_nav.harness.run import execute_run

    oracle = ImaginationOptions(frames="oracle")
    cfg = RunConfig(scene="test_room", instruction="walk to the bed", variant="frontier", max_steps=2,
                    grounding=False, imagination_options=oracle)  # fmt: skip
    res = execute_run(cfg, None)
    assert res.imagination_frames is None and res.to_record()["imagination_frames"] is None
    import dataclasses

    from robot_nav.harness.components import ComponentRegistry

    class FakeTerm:  # an imagination term that takes a frame source
        name = "imagination"

        def __init__(self) -> None:
            self.source = "unset"

        def reset(self, instruction: str) -> None:
            pass

        def score(self, candidates, context):
            return [0.0] * len(candidates)

        def set_frame_source(self, source) -> None:
            self.source = source

    term = FakeTerm()
    reg = ComponentRegistry({"reasoner": lambda *a: None, "imagination": lambda *a: term})
    from robot_nav.harness.run import RunHooks

    no_prior = RunHooks(agent_config=lambda c: dataclasses.replace(c, prior=None))
    with pytest.raises(ConfigError, match="realtime"):
        execute_run(dataclasses.replace(cfg, variant="vistav2", realtime=True), None, hooks=no_prior,
                    components=reg)  # fmt: skip
    seen = []
    hooks = dataclasses.replace(no_prior, on_start=lambda ctx: seen.append(type(term.source).__name__))
    res = execute_run(dataclasses.replace(cfg, variant="vistav2"), None, hooks=hooks, components=reg)
    assert seen == ["SimFrameSource"] and term.source is None  # attached for the run, detached after it
    assert res.imagination_frames == "oracle" and res.to_record()["imagination_frames"] == "oracle"
