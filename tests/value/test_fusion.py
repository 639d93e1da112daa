"""LSE aggregation over tau, the sigma_A gate, the fusion sum along candidate poses, concentration."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_nav.errors import ConfigError
from robot_nav.value.fusion import (
    FusionConfig,
    apply_gate,
    fusion_scores,
    gate,
    lse_aggregate,
    value_concentration,
)
from robot_nav.value.projection import EgoGridConfig


def test_lse_between_mean_and_max_and_masked() -> None:
    pi = np.array([[[0.2]], [[0.8]]])  # (T=2, 1, 1)
    seen = np.ones((2, 1, 1), dtype=bool)
    taus = np.array([1, 2])
    v0, _ = lse_aggregate(pi, seen, taus, beta=0.0, gamma=1.0)
    v_mid, _ = lse_aggregate(pi, seen, taus, beta=4.0, gamma=1.0)
    v_max, _ = lse_aggregate(pi, seen, taus, beta=500.0, gamma=1.0)
    assert np.isclose(v0[0, 0], 0.5, atol=1e-6)
    assert 0.5 < v_mid[0, 0] < 0.8 and np.isclose(v_max[0, 0], 0.8, atol=2e-3)
    # the discount gamma^tau: the later frame's value shrinks
    v_disc, _ = lse_aggregate(pi, seen, taus, beta=500.0, gamma=0.5)
    assert np.isclose(v_disc[0, 0], max(0.5 * 0.2, 0.25 * 0.8), atol=2e-3)
    # a frame that did not see the cell does not pull it down; no frame -> masked 0
    seen2 = np.array([[[False]], [[True]]])
    v, obs = lse_aggregate(pi, seen2, taus, beta=4.0, gamma=1.0)
    assert np.isclose(v[0, 0], 0.8, atol=1e-6) and obs[0, 0]
    v, obs = lse_aggregate(pi, np.zeros_like(seen), taus, beta=4.0, gamma=1.0)
    assert v[0, 0] == 0 and not obs[0, 0]


def test_lse_batched_over_candidates() -> None:
    rng = np.random.default_rng(0)
    pi = rng.random((3, 2, 5, 5))
    seen = rng.random((3, 2, 5, 5)) > 0.3
    v, obs = lse_aggregate(pi, seen, np.array([2, 4]), beta=8.0, gamma=0.9)
    assert v.shape == (3, 5, 5) and obs.shape == (3, 5, 5)
    assert v.min() >= 0 and v.max() <= 1
    one, _ = lse_aggregate(pi[1], seen[1], np.array([2, 4]), beta=8.0, gamma=0.9)
    assert np.allclose(one, v[1])


def test_gate_at_the_theta_percentile() -> None:
    sigma = np.arange(1.0, 11.0)  # 1..10
    keep, thr = gate(sigma, 0.6)
    assert np.isclose(thr, np.quantile(sigma, 0.6)) and keep.sum() == 6 and keep[:6].all()
    keep, thr = gate(sigma, 1.0)
    assert keep.all() and thr == np.inf
    keep, _ = gate(sigma, 0.0)
    assert keep.sum() == 1 and keep[0]
    keep, _ = gate(np.full(4, 0.3), 0.6)
    assert keep.all()  # equal uncertainty: nobody is singled out
    with pytest.raises(ValueError, match="finite"):
        gate(np.array([1.0, np.nan]), 0.6)


def test_apply_gate_drops_and_centres() -> None:
    raw = np.array([1.0, 2.0, 3.0, 10.0])
    keep = np.array([True, True, True, False])
    out = apply_gate(raw, keep, l1=2.0, center=True)
    assert out[3] == 0 and np.isclose(out[:3].mean(), 0) and np.allclose(np.diff(out[:3]), 2.0)
    assert np.allclose(apply_gate(raw, keep, l1=2.0, center=False), [2, 4, 6, 0])
    assert np.all(apply_gate(raw, np.zeros(4, dtype=bool), 1.0, True) == 0)


def test_fusion_scores_prefers_the_candidate_through_value() -> None:
    g = EgoGridConfig(cells=20, size=4.0)  # 0.2 m cells
    v = np.zeros((2, 20, 20))
    c = g.cell_centres()
    v[:, c[..., 1] > 0.3] = 1.0  # value on the left (+y)
    seen = np.ones_like(v, dtype=bool)
    t = np.linspace(0.2, 1.6, 8)
    left = np.stack([t * 0.5, t, np.zeros(8)], -1)
    right = np.stack([t * 0.5, -t, np.zeros(8)], -1)
    s = fusion_scores(v, seen, np.stack([left, right]), g, gamma=0.9)
    assert s[0] > 3.0 and s[1] == 0.0
    s_flat = fusion_scores(np.ones_like(v), seen, np.stack([left, left]), g, gamma=0.5)
    assert np.allclose(s_flat, sum(0.5**k for k in range(1, 9)))


def test_value_concentration() -> None:
    g = EgoGridConfig(cells=20, size=4.0)
    v = np.zeros((20, 20))
    seen = np.ones_like(v, dtype=bool)
    assert value_concentration(v, seen, g, 1.0) == 0.0
    v[10, 10] = 1.0  # next to the robot
    assert value_concentration(v, seen, g, 1.0) == 1.0
    v[0, 0] = 1.0  # a far corner
    assert np.isclose(value_concentration(v, seen, g, 1.0), 0.5)


def test_fusion_config_validation() -> None:
    assert FusionConfig().theta == 0.6
    with pytest.raises(ConfigError, match="theta"):
        FusionConfig(theta=1.5)
    with pytest.raises(ConfigError, match="gamma"):
        FusionConfig(gamma=0.0)
    with pytest.raises(ConfigError, match="l1"):
        FusionConfig(l1=float("inf"))


def test_path_points_start_at_the_end_pose_and_stop_at_the_lookahead() -> None:
    from robot_nav.value.fusion import path_points, path_scores

    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 3.0]])
    pts = path_points(path, np.array([0.9, 0.05]), lookahead=1.5, spacing=0.5)
    assert np.allclose(pts, [[1.0, 0.0], [1.0, 0.5], [1.0, 1.0], [1.0, 1.5]])
    assert len(path_points(path, np.array([1.0, 3.0]), 1.5, 0.5)) == 1  # already at the end
    g = EgoGridConfig(cells=40, size=8.0)
    v = np.zeros((2, 40, 40))
    v[0] = 1.0
    seen = np.ones_like(v, dtype=bool)
    assert np.allclose(path_scores(v, seen, [pts, pts], g), [1.0, 0.0])
    assert path_scores(v, seen, [np.zeros((0, 2)), pts], g)[0] == 0.0


def test_route_region_is_a_corridor_with_arc_length() -> None:
    from robot_nav.value.fusion import route_region

    grid = EgoGridConfig()
    region, s = route_region(np.array([[0.0, 0.0], [3.0, 0.0]]), grid, corridor=0.45)
    c = grid.cell_centres()
    inside = (c[..., 0] >= -0.45) & (c[..., 0] <= 3.45) & (np.abs(c[..., 1]) <= 0.45)
    assert region[inside & (c[..., 0] > 0.1) & (c[..., 0] < 2.9)].all()
    assert not region[np.abs(c[..., 1]) > 0.5].any()
    i = np.argmin(np.abs(c[0, :, 0] - 2.025))  # a cell centred ~2 m along the route
    j = np.argmin(np.abs(c[:, 0, 1] - 0.075))
    assert region[j, i] and 1.5 < s[j, i] < 2.1  # reached ~0.45 m before its centre
    empty, s0 = route_region(np.zeros((0, 2)), grid, 0.45)
    assert not empty.any() and np.isinf(s0).all()


def test_route_polyline_follows_poses_path_and_beyond() -> None:
    from robot_nav.value.fusion import route_polyline

    poses = np.array([[0.0, 0.0], [0.5, 0.0]])
    path = np.array([[0.0, 0.0], [0.25, 0.0], [0.5, 0.0], [1.0, 0.0], [2.0, 0.0]])
    r = route_polyline(poses, path, None, beyond=1.0)
    assert np.allclose(r[:2], poses) and np.allclose(r[-2], [2.0, 0.0]) and np.allclose(r[-1], [3.0, 0.0])
    assert np.allclose(route_polyline(poses, path, None, beyond=0.0)[-1], [2.0, 0.0])


def test_on_a_flat_floor_the_pose_reading_is_zero_and_the_route_reading_is_not() -> None:
    """Issue 20's geometry: a 0.90 m level camera with a 79 deg field of view first sees the floor 1.09 m
    ahead; a candidate's 8 poses reach 0.7 m. V_img summed at x_tau is exactly 0, the path part counts the
    unobserved path as 0 (it measures the field of view), the route reading returns the value of what the
    frames saw."""
    from robot_nav.mapping.synthetic import forward_camera
    from robot_nav.robot.kinematics import relative_poses
    from robot_nav.robot.types import CameraIntrinsics, Pose2D
    from robot_nav.value.fusion import path_points, path_scores, route_scores
    from robot_nav.value.projection import pixel_rays, splat

    k = CameraIntrinsics.from_hfov(64, 64, 79.0)
    T = forward_camera(0.9, x=0.045)
    rays = pixel_rays(k) @ T[:3, :3].T
    depth = np.where(rays[..., 2] < -1e-9, -0.9 / np.minimum(rays[..., 2], -1e-9), 0.0)
    grid = EgoGridConfig()
    ego = Pose2D(0.0, 0.0, 0.0)

    def reading(yaw_rate: float, value: float = 0.8) -> tuple[float, float, float]:
        poses = np.zeros((8, 3))
        x = y = th = 0.0
        for i in range(8):  # 0.0875 m per action, turning yaw_rate per action
            th += yaw_rate
            x, y = x + 0.0875 * math.cos(th), y + 0.0875 * math.sin(th)
            poses[i] = (x, y, th)
        c_tau = poses[[3, 7]]  # decoded model steps tau = 2, 4 of frame stride 2
        pi = np.full((2, 64, 64), value)
        proj, seen = splat(pi, np.stack([depth, depth]), relative_poses(c_tau, ego), k, T, grid)
        v_img, observed = lse_aggregate(proj[None], seen[None], np.array([2, 4]), beta=8.0, gamma=1.0)
        pose_sum = fusion_scores(v_img, observed, poses[None], grid, gamma=0.9)[0]
        path = np.vstack([[0.0, 0.0], poses[:, :2], [[3.0, 0.0]]])  # on to a target 3 m ahead
        pts = path_points(path, poses[-1, :2], 1.5, grid.resolution)
        path_part = path_scores(v_img, observed, [pts], grid)[0]
        route = np.vstack([[0.0, 0.0], poses[:, :2], [[3.0, 0.0]]])
        raw, cells, region = route_scores(v_img, observed, [route], grid, corridor=0.45, min_cells=3)
        assert region.any() and cells[0] >= 3
        return float(pose_sum), float(path_part), float(raw[0])

    pose_sum, path_part, route = reading(0.0)
    assert pose_sum == 0.0  # x_tau lie in every imagined frame's blind zone
    assert 0.0 < path_part < 0.8 - 0.2  # diluted by the path points no frame saw
    assert math.isclose(route, 0.8, abs_tol=1e-3)  # the value of the floor the frames saw
    # a candidate that turns away: the path part drops with the field of view, the route reading does not
    _, path_turn, route_turn = reading(0.12)
    assert path_turn < path_part and math.isclose(route_turn, 0.8, abs_tol=1e-3)


def test_route_scores_count_observed_cells_only_and_need_min_cells() -> None:
    from robot_nav.value.fusion import route_scores

    grid = EgoGridConfig()
    v = np.zeros((1, 80, 80), np.float32)
    obs = np.zeros((1, 80, 80), bool)
    c = grid.cell_centres()
    near = (np.abs(c[..., 1]) < 0.3) & (c[..., 0] > 1.0) & (c[..., 0] < 2.0)
    far = (np.abs(c[..., 1]) < 0.3) & (c[..., 0] > 2.0) & (c[..., 0] < 3.0)
    v[0][near], obs[0][near] = 1.0, True
    v[0][far], obs[0][far] = 0.2, True
    route = [np.array([[0.0, 0.0], [4.0, 0.0]])]
    raw, cells, _ = route_scores(v, obs, route, grid, corridor=0.3)
    assert math.isclose(raw[0], 0.6, abs_tol=0.06) and cells[0] == int((near | far).sum())
    raw_d, _, _ = route_scores(v, obs, route, grid, corridor=0.3, gamma=0.5)
    assert raw_d[0] > raw[0]  # the discount weights the nearer (higher) cells more
    raw_n, cells_n, _ = route_scores(v, np.zeros_like(obs), route, grid, corridor=0.3, min_cells=3)
    assert np.isnan(raw_n[0]) and cells_n[0] == 0  # nothing seen: no term


def test_scale_to_gap_spreads_the_term_over_the_target_gap() -> None:
    from robot_nav.value.fusion import scale_to_gap

    raw = np.array([0.2, 0.5, 0.4])
    keep = np.array([True, True, True])
    out = scale_to_gap(raw, keep, 1.0, True, gap=2.0, floor=0.05)
    assert math.isclose(out.max() - out.min(), 2.0) and math.isclose(out.mean(), 0.0, abs_tol=1e-12)
    half = scale_to_gap(raw, keep, 0.5, True, gap=2.0, floor=0.05)
    assert np.allclose(half, 0.5 * out)
    tiny = scale_to_gap(np.array([0.30, 0.31]), keep[:2], 1.0, True, gap=2.0, floor=0.05)
    assert math.isclose(tiny.max() - tiny.min(), 2.0 * 0.01 / 0.05)  # a spread below the floor stays small
    assert np.all(scale_to_gap(raw, keep, 1.0, True, gap=float("nan"), floor=0.05) == 0)  # one target
    gated = scale_to_gap(raw, np.array([True, False, False]), 1.0, True, gap=2.0, floor=0.05)
    assert np.all(gated == 0)


def test_fusion_config_validates_the_new_fields() -> None:
    for bad in ({"reading": "x"}, {"target_scale": "y"}, {"min_cells": 0}, {"corridor": 0.0},
                {"route_gamma": 0.0}, {"route_beyond": -1.0}):  # fmt: skip
        with pytest.raises(ConfigError):
            FusionConfig(**bad)
