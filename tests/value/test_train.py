"""Fitting the I2V head: the geodesic-progress target, the approach field and the fit itself."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_nav.errors import ConfigError, RobotNavError
from robot_nav.mapping.synthetic import forward_camera
from robot_nav.robot.types import CameraIntrinsics, Pose2D
from robot_nav.value.train import I2VFitConfig, ViewSample, approach_field, fit_head, pixel_targets

K = CameraIntrinsics.from_hfov(16, 16, 79.0)


class Grid:
    """Minimal NavGrid stand-in (same world_to_cell convention: (ix, iy))."""

    resolution = 0.1
    origin = (0.0, 0.0)

    def world_to_cell(self, xy):
        return np.floor((np.asarray(xy) - np.asarray(self.origin)) / self.resolution).astype(int)


def test_config_refuses_evaluation_splits() -> None:
    with pytest.raises(ConfigError, match="training split"):
        I2VFitConfig(split="val_unseen")
    with pytest.raises(ConfigError, match="views"):
        I2VFitConfig(views=0)


def test_approach_field_gives_obstacles_the_distance_beside_them() -> None:
    f = np.full((5, 5), np.inf)
    f[:, 0] = 1.0  # a free column; the rest is an obstacle
    out = approach_field(f, 0.1, 0.15)  # 2-cell disk
    assert out[2, 1] == 1.0 and out[2, 2] == 1.0 and math.isinf(out[2, 4])


def test_pixel_targets_follow_geodesic_progress() -> None:
    # goal far ahead (+x): the geodesic field decreases with x; the robot at x = 1 m looks along +x
    g = Grid()
    xs = (np.arange(100) + 0.5) * 0.1
    field_m = np.tile(10.0 - xs, (100, 1))  # [iy, ix]
    depth = np.full((16, 16), 2.0)  # a wall 2 m ahead
    ahead = pixel_targets(depth, K, forward_camera(0.3), Pose2D(1.0, 5.0, 0.0), g, field_m, 3.0, 9.0)
    assert np.allclose(ahead, 0.5 + 2.0 / 6.0, atol=0.03)  # 2 m of progress -> 0.83
    behind = pixel_targets(depth, K, forward_camera(0.3), Pose2D(4.0, 5.0, math.pi), g, field_m, 3.0, 6.0)
    assert np.allclose(behind, 0.5 - 2.0 / 6.0, atol=0.03)  # looking away from the goal
    none = pixel_targets(depth, K, forward_camera(0.3), Pose2D(1.0, 5.0, 0.0), g, field_m, 3.0, math.inf)
    assert np.all(none == 0)


def _samples(n: int, rng: np.random.Generator, scene: str) -> list[ViewSample]:
    out = []
    for _ in range(n):
        cues = rng.random((4, 8, 8)).astype(np.float32)
        cues[3] = 0.0
        target = (cues[1] > 0.5).astype(np.float32)  # traversable pixels are the valuable ones
        out.append(ViewSample(scene, cues, target, np.ones((8, 8), dtype=bool)))
    return out


def test_fit_head_learns_the_informative_cue_and_holds_out_scenes() -> None:
    rng = np.random.default_rng(0)
    samples = _samples(6, rng, "a") + _samples(6, rng, "b") + _samples(4, rng, "c")
    head, summary = fit_head(samples, I2VFitConfig(steps=300, lr=0.1, holdout=0.34))
    w = head.cue_weights().detach().numpy()
    assert w[1] == w.max()  # traversability explains the target
    assert len(summary["scenes_heldout"]) == 1 and summary["bce_fit"] < summary["bce_init"]
    assert summary["corr_heldout"] > 0.6
    with pytest.raises(RobotNavError, match="no views"):
        fit_head([], I2VFitConfig())


def test_path_poses_and_relative_motions() -> None:
    from robot_nav.value.train import _path_pose, _relative_motion

    ref = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    cum = np.array([0.0, 2.0, 4.0])
    p = _path_pose(ref, cum, 1.0, 0.0)
    assert (p.x, p.y, p.yaw) == (1.0, 0.0, 0.0)
    q = _path_pose(ref, cum, 3.0, 0.1)
    assert np.allclose((q.x, q.y, q.yaw), (2.0, 1.0, math.pi / 2 + 0.1))
    assert np.allclose(
        _relative_motion(Pose2D(1, 1, math.pi / 2), Pose2D(1, 2, math.pi)), (1.0, 0.0, math.pi / 2)
    )


def test_inputs_resolution(tmp_path) -> None:
    from robot_nav.errors import CheckpointError
    from robot_nav.value.train import resolve_inputs

    missing = str(tmp_path / "wm.pt")
    assert resolve_inputs(I2VFitConfig(wm_weights=missing))[0] == "true_frames"
    with pytest.raises(CheckpointError, match="wm"):
        resolve_inputs(I2VFitConfig(inputs="imagined", wm_weights=missing))
    (tmp_path / "wm.pt").write_bytes(b"x")
    assert resolve_inputs(I2VFitConfig(wm_weights=missing))[0] == "imagined"
    with pytest.raises(ConfigError, match="inputs"):
        I2VFitConfig(inputs="dreams")
