"""LSE aggregation over tau, the sigma_A gate, the fusion sum along candidate poses, concentration."""

from __future__ import annotations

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
