"""Fitting the I2V head: the geodesic-progress target, the approach field and the fit itself."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_nav.errors import ConfigError, RobotNavError
from robot_nav.mapping.synthetic import forward_camera
from robot_nav.robot.types import CameraIntrinsics, Pose2D
from robot_nav.value.head import CUE_NAMES, LEGACY_CUES, head_init, parse_cues
from robot_nav.value.train import (
    I2VFitConfig,
    ViewSample,
    approach_field,
    auc,
    fit_head,
    head_metrics,
    load_views,
    pixel_targets,
    region_targets,
    save_views,
)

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
    head, summary = fit_head(samples, I2VFitConfig(steps=300, lr=0.1, holdout=0.34, head_cues=LEGACY_CUES))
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


def _goal_samples(n: int, rng: np.random.Generator, scene: str) -> list[ViewSample]:
    """Seven-cue views whose goal-region pixels are marked by the goal cue (floor is everywhere)."""
    out = []
    for _ in range(n):
        cues = np.zeros((len(CUE_NAMES), 8, 8), dtype=np.float32)
        region = (rng.random((8, 8)) < 0.3).astype(np.float32)
        cues[CUE_NAMES.index("goal")] = np.clip(0.7 * region + 0.3 * rng.random((8, 8)), 0, 1)
        cues[CUE_NAMES.index("traversability")] = rng.random((8, 8))
        cues[CUE_NAMES.index("alignment")] = rng.random((8, 8))
        progress = rng.random((8, 8)).astype(np.float32)
        out.append(ViewSample(scene, cues, region, np.ones((8, 8), dtype=bool), progress, region))
    return out


def test_goal_region_fit_puts_its_weight_on_the_goal_cue() -> None:
    rng = np.random.default_rng(1)
    samples = _goal_samples(8, rng, "a") + _goal_samples(8, rng, "b") + _goal_samples(8, rng, "c")
    head, _ = fit_head(samples, I2VFitConfig(steps=300, lr=0.1, holdout=0.34))
    w = dict(zip(head.cue_names, head.cue_weights().detach().numpy(), strict=True))
    assert max(w, key=w.get) == "goal" and w["goal"] > 0.5
    m = head_metrics(head, _goal_samples(6, rng, "d"))
    assert m["auc_region"] > 0.9 and abs(m["corr_progress"]) < 0.2


def test_cue_ablation_drops_the_cue_from_the_fitted_head() -> None:
    rng = np.random.default_rng(2)
    samples = _goal_samples(6, rng, "a") + _goal_samples(6, rng, "b")
    cues = parse_cues("all,-goal")
    head, summary = fit_head(samples, I2VFitConfig(steps=100, lr=0.1, head_cues=cues))
    assert "goal" not in head.cue_names and summary["cues"] == list(cues) and len(cues) == 6
    assert head_metrics(head, _goal_samples(6, rng, "c"))["auc_region"] < 0.75  # the goal cue is gone
    with pytest.raises(ConfigError, match="head_cues"):
        I2VFitConfig(head_cues=("goal", "goal"))
    with pytest.raises(ConfigError, match=r"init\.cues"):
        I2VFitConfig(head_cues=("goal",), init=head_init(("room",)))
    with pytest.raises(ConfigError, match="target"):
        I2VFitConfig(target="distance")


def test_parse_cues_flags() -> None:
    assert parse_cues("all") == CUE_NAMES
    assert parse_cues("legacy") == LEGACY_CUES
    assert parse_cues("all,-room,-landmarks") == tuple(c for c in CUE_NAMES if c not in ("room", "landmarks"))
    assert parse_cues("traversability,goal") == ("goal", "traversability")  # CUE_NAMES order
    with pytest.raises(ConfigError, match="unknown cue"):
        parse_cues("all,-smell")
    with pytest.raises(ConfigError, match="leaves no cue"):
        parse_cues("goal,-goal")


def test_auc_matches_its_definition() -> None:
    assert auc(np.array([0.1, 0.4, 0.35, 0.8]), np.array([0, 0, 1, 1])) == 0.75
    assert auc(np.array([1.0, 1.0]), np.array([0, 1])) == 0.5  # ties count half
    assert math.isnan(auc(np.array([0.2, 0.3]), np.array([1, 1])))


def test_region_label_is_higher_facing_the_goal_than_facing_away() -> None:
    # goal at (4, 5) m; a wall 2 m ahead of the camera; the robot at (2, 5)
    g = Grid()
    yy, xx = np.mgrid[0:100, 0:100]
    field_m = np.hypot((xx + 0.5) * 0.1 - 4.0, (yy + 0.5) * 0.1 - 5.0)
    depth = np.full((16, 16), 2.0)
    facing = region_targets(depth, K, forward_camera(0.3), Pose2D(2.0, 5.0, 0.0), g, field_m, 1.0)
    away = region_targets(depth, K, forward_camera(0.3), Pose2D(2.0, 5.0, math.pi), g, field_m, 1.0)
    assert facing.mean() > 0.5 and away.mean() == 0.0
    assert set(np.unique(facing)) <= {0.0, 1.0}


def test_view_cache_roundtrip(tmp_path) -> None:
    rng = np.random.default_rng(3)
    samples = _goal_samples(3, rng, "a")
    save_views(samples, tmp_path / "v.npz", "true_frames")
    back, inputs = load_views(tmp_path / "v.npz", target="progress")
    assert inputs == "true_frames" and len(back) == 3 and back[0].group == -1
    assert np.allclose(back[1].target, samples[1].progress, atol=1e-3)  # target chosen at load
    assert np.allclose(back[1].cues, samples[1].cues, atol=1e-3)
    blend, _ = load_views(tmp_path / "v.npz", target="blend")
    assert np.allclose(blend[0].target, 0.5 * (samples[0].progress + samples[0].region), atol=1e-3)
    with pytest.raises(RobotNavError, match="cannot be read"):
        load_views(tmp_path / "missing.npz")
