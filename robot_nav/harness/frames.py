"""True future frames for the imagination term (`--imagination-frames oracle`): `SimFrameSource`, the
harness's `robot_nav.agent.interfaces.FrameSource`, renders what the robot's camera would see at each
imagined pose with the simulator (`SimRobot.render_at`). It is privileged information, so only the
simulator can provide it: `attach_frame_source` refuses any other driver, and the term refuses to score
without one. The agent never imports the simulator; the harness attaches the source for one run.

An imagined pose is given in the agent's odom frame, relative to the agent's pose estimate at the decision
(`ego`); it is mapped into the simulator's world through the robot's true pose at that moment, so the frame
is what the robot would see after driving the imagined motion from where it really is (the same mapping as
the decision benchmarks' targets).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robot_nav.errors import ConfigError
from robot_nav.robot.types import Pose2D

FRAMES_ORACLE = "oracle"


class SimFrameSource:
    """`FrameSource` over a connected `SimRobot` (ground truth: privileged)."""

    name = FRAMES_ORACLE

    def __init__(self, sim: Any) -> None:
        if not callable(getattr(sim, "render_at", None)) or not callable(
            getattr(sim, "ground_truth_pose", None)
        ):
            raise ConfigError(
                "--imagination-frames oracle renders the true future frames with the simulator; "
                f"{type(sim).__name__} cannot render from an arbitrary pose (only SimRobot can)"
            )
        self.sim = sim
        self.frames = 0  # [-] frames rendered since attached

    def render(self, poses: np.ndarray, ego: Pose2D) -> tuple[np.ndarray, np.ndarray]:
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        truth = self.sim.ground_truth_pose()
        rgb, depth = [], []
        for x, y, yaw in poses:
            world = truth.compose(Pose2D(float(x), float(y), float(yaw)).relative_to(ego))
            r, d = self.sim.render_at(world)
            rgb.append(r)
            depth.append(d)
        self.frames += len(poses)
        intr = self.sim.spec.intrinsics
        if not rgb:
            return np.zeros((0, intr.height, intr.width, 3), np.uint8), np.zeros(
                (0, intr.height, intr.width), np.float32
            )
        return np.stack(rgb), np.stack(depth)


def imagination_terms(agent: Any) -> list[Any]:
    """The agent's score terms that take a frame source (the imagination term)."""
    return [t for t in getattr(agent, "terms", ()) if callable(getattr(t, "set_frame_source", None))]


def attach_frame_source(agent: Any, driver: Any, frames: str) -> SimFrameSource | None:
    """Give the agent's imagination term the true-frame renderer of `driver` when `frames` is "oracle"
    (ConfigError unless `driver` is the simulator); detach any source for "model". Returns the source."""
    terms = imagination_terms(agent)
    if frames != FRAMES_ORACLE:
        for t in terms:
            t.set_frame_source(None)
        return None
    from robot_nav.sim.sim_robot import SimRobot

    if not isinstance(driver, SimRobot):
        raise ConfigError(
            "--imagination-frames oracle is privileged (true future frames rendered by the simulator); "
            f"the driver here is {type(driver).__name__}, not the simulator: use --imagination-frames model"
        )
    if not terms:
        raise ConfigError("--imagination-frames oracle needs an imagination variant (vista / vistav2)")
    source = SimFrameSource(driver)
    for t in terms:
        t.set_frame_source(source)
    return source


def detach_frame_source(agent: Any) -> None:
    for t in imagination_terms(agent):
        t.set_frame_source(None)


__all__ = [
    "FRAMES_ORACLE",
    "SimFrameSource",
    "attach_frame_source",
    "detach_frame_source",
    "imagination_terms",
]
