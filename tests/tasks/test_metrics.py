"""Metrics against the habitat-lab / VLN-CE definitions on hand-made trajectories (hand-computed numbers)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_nav.errors import ConfigError, EpisodeError
from robot_nav.tasks.metrics import (
    BootstrapConfig,
    EpisodeMetrics,
    MetricsConfig,
    Trajectory,
    aggregate,
    compare_paired,
    compute_episode_metrics,
    dtw_distance,
    goal_distance_fn,
    ndtw,
    path_length,
    spl,
)

GOAL = np.array([10.0, 0.0])


def euclid_to(goals: np.ndarray):
    """Open floor: geodesic == euclidean; min over goals."""
    goals = np.atleast_2d(goals)

    def f(xy: np.ndarray) -> np.ndarray:
        return np.min(np.linalg.norm(xy[:, None, :2] - goals[None], axis=2), axis=1)

    return f


STRAIGHT_REF = np.array([[x, 0.0, 0.0] for x in range(11)], dtype=float)  # 11 points, 1 m apart


def run(positions, stop=True, radius=3.0, ref=STRAIGHT_REF, goals=GOAL, **kw) -> EpisodeMetrics:
    return compute_episode_metrics(
        episode_id="e",
        task="r2r",
        trajectory=Trajectory(np.asarray(positions, dtype=float), stop_called=stop, **kw),
        distance_to_goal=euclid_to(goals),
        radius=radius,
        reference_path=ref,
        config=MetricsConfig(exact_dtw=True),
    )


def test_perfect_straight_path():
    m = run(STRAIGHT_REF, collisions=2, steps=11)
    assert m.success == 1.0 and m.osr == 1.0 and m.success_1m == 1.0
    assert m.ne == pytest.approx(0.0)
    assert m.tl == pytest.approx(10.0)
    assert m.geodesic_start == pytest.approx(10.0)
    assert m.spl == pytest.approx(1.0)
    assert m.ndtw == pytest.approx(1.0)
    assert m.sdtw == pytest.approx(1.0)
    assert (m.collisions, m.steps) == (2, 11)


def test_stop_short_inside_radius_spl_uses_max_of_l_and_p():
    # Stops at x = 8: NE = 2 < 3 -> success; p = 8 < l = 10 -> SPL = 10 / max(10, 8) = 1.
    m = run(STRAIGHT_REF[:9])
    assert m.success == 1.0 and m.ne == pytest.approx(2.0) and m.tl == pytest.approx(8.0)
    assert m.spl == pytest.approx(1.0)
    assert m.success_1m == 0.0 and m.spl_1m == 0.0 and m.osr_1m == 0.0
    # DTW: points 0..8 match themselves (0), ref points 9 and 10 match x=8 (1 + 2) -> 3.
    assert m.ndtw == pytest.approx(math.exp(-3.0 / (11 * 3.0)))


def test_detour_halves_spl():
    path = [[0, 0], [0, 5], [10, 5], [10, 0]]  # p = 5 + 10 + 5 = 20, l = 10
    m = run(path)
    assert m.tl == pytest.approx(20.0)
    assert m.spl == pytest.approx(0.5)
    assert m.spl_1m == pytest.approx(0.5)


def test_no_stop_is_failure_but_oracle_success():
    m = run(STRAIGHT_REF, stop=False)
    assert m.success == 0.0 and m.spl == 0.0 and m.sdtw == 0.0
    assert m.osr == 1.0 and m.ndtw == pytest.approx(1.0)


def test_overshoot_oracle_success_only():
    path = [[x, 0.0] for x in range(15)]  # ends at x = 14, NE = 4; passed the goal
    m = run(path)
    assert m.ne == pytest.approx(4.0)
    assert m.success == 0.0 and m.osr == 1.0 and m.osr_1m == 1.0


def test_radius_is_strict_as_in_habitat():
    m = run([[0, 0], [7, 0]])  # NE = 3.0 exactly
    assert m.ne == pytest.approx(3.0)
    assert m.success == 0.0 and m.osr == 0.0


def test_ndtw_shifted_line_hand_computed():
    ref = [[0, 0], [1, 0], [2, 0], [3, 0]]
    path = [[0, 1], [1, 1], [2, 1], [3, 1]]  # every point 1 m off: DTW = 4 * 1
    assert dtw_distance(path, ref, exact=True) == pytest.approx(4.0)
    assert ndtw(path, ref, exact=True) == pytest.approx(math.exp(-4.0 / (4 * 3.0)))
    assert ndtw(path, ref) == pytest.approx(math.exp(-1.0 / 3.0))  # fastdtw finds the same alignment


def test_ndtw_sparse_path_hand_computed():
    # P = (0,0),(3,0) vs R = 0..3: best warp (0,0)-(0,0)=0, (0,0)-(1,0)=1, (3,0)-(2,0)=1, (3,0)-(3,0)=0.
    ref = [[0, 0], [1, 0], [2, 0], [3, 0]]
    assert dtw_distance([[0, 0], [3, 0]], ref, exact=True) == pytest.approx(2.0)
    assert ndtw([[0, 0], [3, 0]], ref, exact=True) == pytest.approx(math.exp(-2.0 / 12.0))


def test_ndtw_drops_repeated_positions_like_vlnce():
    ref = [[0, 0], [1, 0], [2, 0], [3, 0]]
    stuck = [[0, 1], [0, 1], [0, 1], [1, 1], [2, 1], [3, 1]]  # robot stood still for two steps
    assert ndtw(stuck, ref, exact=True) == pytest.approx(math.exp(-1.0 / 3.0))
    assert dtw_distance(stuck, ref, exact=True) == pytest.approx(6.0)  # without dedup it would cost more


def test_fastdtw_close_to_exact_on_wiggly_paths():
    rng = np.random.default_rng(0)
    ref = np.stack([np.linspace(0, 10, 41), np.zeros(41)], axis=1)
    for _ in range(5):
        path = ref[::2] + rng.normal(0, 0.3, size=(21, 2))
        exact = ndtw(path, ref, exact=True)
        fast = ndtw(path, ref)
        assert fast <= exact + 1e-12  # fastdtw's cost is an upper bound of the exact DTW cost
        assert fast == pytest.approx(exact, abs=0.02)


def test_object_goal_nearest_instance():
    goals = np.array([[5.0, 0.0], [0.0, 8.0]])  # two instances; nearest from start is 5 m away
    m = compute_episode_metrics(
        episode_id="o",
        task="objectnav",
        trajectory=Trajectory(np.array([[0, 0], [2, 0], [4.5, 0]]), stop_called=True),
        distance_to_goal=euclid_to(goals),
        radius=1.0,
        reference_path=None,
    )
    assert m.geodesic_start == pytest.approx(5.0)
    assert m.ne == pytest.approx(0.5) and m.success == 1.0
    assert m.tl == pytest.approx(4.5) and m.spl == pytest.approx(5.0 / max(5.0, 4.5))
    assert m.ndtw is None and m.sdtw is None


def test_unreachable_start_and_bad_trajectory_raise():
    with pytest.raises(EpisodeError, match="unreachable"):
        compute_episode_metrics(
            episode_id="u",
            task="r2r",
            trajectory=Trajectory(np.zeros((2, 2)), stop_called=True),
            distance_to_goal=lambda xy: np.full(len(xy), np.inf),
            radius=3.0,
            reference_path=None,
        )
    with pytest.raises(EpisodeError, match="NaN"):
        Trajectory(np.array([[0.0, np.nan]]), stop_called=True)
    with pytest.raises(EpisodeError, match="shape"):
        Trajectory(np.zeros((3, 4)), stop_called=True)
    with pytest.raises(ConfigError, match="ndtw_threshold"):
        MetricsConfig(ndtw_threshold=0.0)


def test_building_blocks():
    assert path_length([[0, 0], [3, 4], [3, 5]]) == pytest.approx(6.0)
    assert path_length([[1, 1]]) == 0.0
    assert spl(1.0, 10.0, 12.5) == pytest.approx(0.8)
    assert spl(0.0, 10.0, 10.0) == 0.0


def _metrics(eid: str, success: float, spl_v: float) -> EpisodeMetrics:
    return EpisodeMetrics(
        episode_id=eid, task="r2r", success=success, spl=spl_v, ne=1.0, tl=10.0, osr=success,
        ndtw=0.5, sdtw=0.5 * success, success_1m=0.0, spl_1m=0.0, osr_1m=0.0, geodesic_start=9.0,
        collisions=0, steps=10,
    )  # fmt: skip


def test_aggregate_mean_and_ci():
    rng = np.random.default_rng(1)
    ms = [_metrics(f"e{i}", float(s), float(s) * 0.8) for i, s in enumerate(rng.random(400) < 0.5)]
    summary = aggregate(ms, BootstrapConfig(n_resamples=2000, seed=3))
    sr = summary.get("success")
    assert sr.n == 400
    assert sr.mean == pytest.approx(np.mean([m.success for m in ms]))
    assert sr.ci_low < sr.mean < sr.ci_high
    half = (sr.ci_high - sr.ci_low) / 2  # normal approx: 1.96 * sqrt(.25 / 400) = 0.049
    assert 0.04 < half < 0.06
    assert summary.get("ne").ci_low == summary.get("ne").ci_high == 1.0  # constant column
    assert aggregate(ms, BootstrapConfig(seed=3)) == aggregate(ms, BootstrapConfig(seed=3))
    assert "success" in summary.to_dict()["metrics"]


def test_aggregate_skips_undefined_ndtw():
    a = _metrics("a", 1.0, 1.0)
    b = EpisodeMetrics(**{**a.__dict__, "episode_id": "b", "task": "objectnav", "ndtw": None, "sdtw": None})
    s = aggregate([a, b])
    assert s.get("ndtw").n == 1 and s.get("success").n == 2


def test_compare_paired():
    rng = np.random.default_rng(2)
    base = rng.random(200)
    a = [_metrics(f"e{i}", 0.0, float(v)) for i, v in enumerate(base)]
    b = [_metrics(f"e{i}", 1.0, float(v) + 0.1) for i, v in enumerate(base)]
    diffs = {d.name: d for d in compare_paired(a, b[::-1])}  # order does not matter, ids do
    assert diffs["spl"].mean_diff == pytest.approx(0.1)
    assert diffs["spl"].ci_low == pytest.approx(0.1) and diffs["spl"].ci_high == pytest.approx(0.1)
    assert diffs["success"].mean_diff == pytest.approx(1.0)
    # Noisy paired difference: CI contains the mean and is much narrower than an unpaired one would be.
    c = [_metrics(f"e{i}", 0.0, float(v) + 0.05 + 0.01 * rng.normal()) for i, v in enumerate(base)]
    d = {x.name: x for x in compare_paired(a, c)}["spl"]
    assert d.ci_low < d.mean_diff < d.ci_high and d.ci_high - d.ci_low < 0.01
    with pytest.raises(EpisodeError, match="different episodes"):
        compare_paired(a, b[:-1])


def test_goal_distance_on_a_navgrid_goes_around_walls(apartment):
    """Geodesic, not euclidean: from the bedroom to the kitchen the path goes through two doors."""
    from robot_nav.scenes.navgrid import build_navgrid

    grid = build_navgrid(apartment, 0.18)
    f = goal_distance_fn(grid, [(8.9, 4.5)])
    d = f(np.array([[1.5, 1.0], [8.9, 4.5], [3.0, 3.5]]))
    assert d[1] < 0.06
    assert d[0] == pytest.approx(grid.geodesic_distance((1.5, 1.0), (8.9, 4.5)), abs=0.1)
    assert d[0] > math.dist((1.5, 1.0), (8.9, 4.5)) + 0.3
    # inside the bed's footprint (not free): snapped only within the snap radius; the middle of the bed is not
    assert not np.isfinite(f(np.array([[1.2, 2.9]])))[0]
    two = goal_distance_fn(grid, [(8.9, 4.5), (5.0, 1.0)])(np.array([[1.5, 1.0]]))
    assert two[0] == pytest.approx(grid.geodesic_distance((1.5, 1.0), (5.0, 1.0)), abs=0.1)


def test_oracle_stop_is_the_closest_point_of_the_path():
    # out to x = 9 (1 m from the goal), then back to x = 4 (NE 6): stopping at x = 9 would have succeeded
    path = [[float(x), 0.0] for x in range(10)] + [[float(x), 0.0] for x in range(8, 3, -1)]
    m = run(path)
    assert m.success == 0.0 and m.osr == 1.0
    assert m.oracle_ne == pytest.approx(1.0)
    assert m.oracle_spl == pytest.approx(10.0 / max(10.0, 9.0))  # path up to x = 9 is 9 m < l = 10 m
    detour = run([[0, 0], [0, 5], [10, 5], [10, 1], [10, 4]], stop=False)  # closest at (10, 1): 19 m
    assert detour.oracle_ne == pytest.approx(1.0) and detour.oracle_spl == pytest.approx(10.0 / 19.0)
    never = run([[0, 0], [2, 0], [1, 0]])  # never within 3 m: the oracle stop fails too
    assert never.osr == 0.0 and never.oracle_spl == 0.0 and never.oracle_ne == pytest.approx(8.0)
    # records written before the oracle fields existed still load (None)
    old = {k: v for k, v in m.__dict__.items() if k not in ("oracle_ne", "oracle_spl")}
    assert EpisodeMetrics(**old).oracle_spl is None
