"""The goal-region label and the goal cue in the PyBullet test room: a view facing the goal object (the
sofa) is labelled as showing the goal region and gets the goal cue, one facing away does neither."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from robot_nav.robot.types import Pose2D

pytestmark = pytest.mark.slow

SOFA = (0.57, 3.9)  # [m] centre of the test room's sofa (x 0.2-0.95, y 3.0-4.8)
ROBOT = (2.0, 2.5)  # [m] in the main room, the sofa ~1.7 m away with nothing in between


class EuclidGrid:
    """5 cm grid over the 6 m x 5 m room (NavGrid's world_to_cell convention)."""

    resolution = 0.05
    origin = (0.0, 0.0)

    def world_to_cell(self, xy):
        return np.floor(np.asarray(xy) / self.resolution).astype(int)


@pytest.fixture(scope="module")
def views():
    from robot_nav.language.vision import LanguageScorer
    from robot_nav.robot.spec import load_robot_spec
    from robot_nav.scenes.test_room import build_test_room
    from robot_nav.sim import SimConfig, SimRobot
    from robot_nav.value.head import alignment_cues, dense_cues
    from robot_nav.value.projection import scale_intrinsics
    from robot_nav.value.train import region_targets

    yy, xx = np.mgrid[0:100, 0:120]
    field_m = np.hypot((xx + 0.5) * 0.05 - 1.2, (yy + 0.5) * 0.05 - SOFA[1])  # goal: in front of the sofa
    scorer = LanguageScorer.from_weights()
    sim = SimRobot(load_robot_spec(None), build_test_room(), SimConfig(seed=0))
    yaw = math.atan2(SOFA[1] - ROBOT[1], SOFA[0] - ROBOT[0])
    out = {}
    try:
        sim.connect()
        for name, heading in (("facing", yaw), ("away", yaw + math.pi)):
            obs = sim.reset(Pose2D(*ROBOT, heading), seed=0)
            rgb = cv2.resize(obs.rgb, (64, 64), interpolation=cv2.INTER_AREA)
            depth = cv2.resize(obs.depth.astype(np.float32), (64, 64), interpolation=cv2.INTER_NEAREST)
            k = scale_intrinsics(obs.intrinsics, 64, 64)
            align = alignment_cues(scorer, rgb[None], "walk to the sofa and stop there")
            cues, valid = dense_cues(align, depth[None], k, obs.T_base_camera)
            region = region_targets(
                depth.astype(np.float64),
                k,
                obs.T_base_camera,
                sim.ground_truth_pose(),
                EuclidGrid(),
                field_m,
                1.0,
            )
            out[name] = (cues[0], valid[0], region)
    finally:
        sim.close()
    return out


def test_goal_region_label_faces_the_sofa(views) -> None:
    assert views["facing"][2].mean() > 0.1 and views["away"][2].mean() == 0.0


def test_goal_cue_fires_only_facing_the_sofa(views) -> None:
    from robot_nav.value.head import CUE_NAMES

    g = CUE_NAMES.index("goal")
    assert views["facing"][0][g].max() > views["away"][0][g].max()
