"""Episode generation on a hand-made and a procedural apartment: reachable goals, ranges, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_nav.errors import ConfigError, EpisodeError
from robot_nav.scenes.navgrid import build_navgrid
from robot_nav.tasks.episodes import EpisodeSet, load_episodes, save_episodes
from robot_nav.tasks.generate import GenerationConfig, check_episode, generate_scene_episodes, generate_split
from robot_nav.tasks.metrics import Trajectory, evaluate_episode, goal_distance_fn

CFG = GenerationConfig(episodes_per_scene=6, objectnav_per_scene=3, seed=7)


@pytest.fixture(scope="module")
def episodes(apartment):
    return generate_scene_episodes(apartment, "val_unseen", CFG)


def test_r2r_episodes_in_range_and_reachable(apartment, episodes):
    r2r = [e for e in episodes if e.task == "r2r"]
    assert len(r2r) == 6
    grid = build_navgrid(apartment, CFG.robot_radius, CFG.grid_resolution)
    for e in r2r:
        assert CFG.min_geodesic <= e.info.geodesic_distance <= CFG.max_geodesic
        assert e.goals[0].radius == 3.0 and len(e.goals) == 1
        assert check_episode(e, apartment, CFG) == pytest.approx(e.info.geodesic_distance, abs=0.05)
        ref = e.reference_path_array()
        assert np.allclose(ref[0, :2], e.start_position[:2]) and np.allclose(
            ref[-1, :2], e.goals[0].position[:2]
        )
        steps = np.linalg.norm(np.diff(ref, axis=0), axis=1)
        # 0.25 m of arc between samples (a chord across a corner is shorter; coordinates rounded to 0.1 mm)
        assert steps.max() <= CFG.path_step + 1e-3 and steps[:-1].min() >= 0.7 * CFG.path_step
        # the reference path stays on the free grid (string pulling may cut a corner by under a cell)
        assert all(grid.nearest_free_cell(p, grid.resolution) is not None for p in ref[:, :2])
        assert np.mean(grid.is_navigable(ref[:, :2])) > 0.9
        # the shortest path is about as long as the geodesic distance
        assert steps.sum() == pytest.approx(e.info.geodesic_distance, rel=0.08)
        assert len(e.instruction.instruction_text.split()) >= 5
        assert e.start_position[2] == 0.0


def test_objectnav_goals_at_every_instance(apartment, episodes):
    obj = [e for e in episodes if e.task == "objectnav"]
    assert len(obj) == 3
    by_id = {o.id: o for o in apartment.objects}
    for e in obj:
        assert e.instruction.instruction_text.startswith("find the ")
        instances = [o for o in apartment.objects if o.category == e.object_category]
        assert {g.object_id for g in e.goals} == {o.id for o in instances}
        for g in e.goals:
            assert g.radius == 1.0
            o = by_id[g.object_id]
            assert o.category == e.object_category
            assert (
                math.dist(g.position[:2], o.position[:2]) < max(o.size[:2]) / 2 + CFG.approach_max_dist + 0.1
            )
        assert e.info.geodesic_distance >= CFG.objectnav_min_geodesic
        check_episode(e, apartment, CFG)


def test_deterministic_and_seed_dependent(apartment, episodes):
    again = generate_scene_episodes(apartment, "val_unseen", CFG)
    assert again == episodes
    other = generate_scene_episodes(apartment, "val_unseen", GenerationConfig(episodes_per_scene=6, seed=8))
    assert [e.start_position for e in other] != [e.start_position for e in episodes]
    seen = generate_scene_episodes(apartment, "val_seen", CFG)  # same scene, new episodes
    assert {e.start_position for e in seen}.isdisjoint(
        {e.start_position for e in episodes if e.task == "r2r"}
    )


def test_perfect_agent_scores_one(apartment, episodes):
    grid = build_navgrid(apartment, CFG.robot_radius, CFG.grid_resolution)
    for e in episodes:
        ref = e.reference_path_array()
        m = evaluate_episode(e, Trajectory(ref, stop_called=True), goal_distance_fn(grid, e.goals_xy()))
        assert m.success == 1.0 and m.spl == pytest.approx(1.0, abs=0.08) and m.ne < 0.1
        assert m.geodesic_start == pytest.approx(e.info.geodesic_distance, abs=0.1)
        if e.task == "r2r":
            assert m.ndtw == pytest.approx(1.0)


def test_split_round_trip_and_small_scene(tmp_path, apartment):
    eps, skipped = generate_split(
        "test", [apartment], GenerationConfig(episodes_per_scene=2, objectnav_per_scene=1)
    )
    assert skipped == () and len(eps.episodes) == 3
    assert load_episodes(save_episodes(eps, tmp_path / "t.json.gz")) == eps
    # a scene too small for the geodesic range yields no r2r episode, and is reported
    none, skipped = generate_split(
        "test",
        [apartment],
        GenerationConfig(
            episodes_per_scene=2, objectnav_per_scene=0, min_geodesic=30.0, max_geodesic=40.0, max_tries=3
        ),
    )
    assert none.episodes == () and skipped and "no episode" in skipped[0]
    assert isinstance(none, EpisodeSet)


def test_config_errors(apartment):
    with pytest.raises(ConfigError, match="min_geodesic"):
        GenerationConfig(min_geodesic=10.0, max_geodesic=5.0)
    with pytest.raises(ConfigError, match="split"):
        generate_scene_episodes(apartment, "validation", CFG)
    with pytest.raises(ConfigError, match="robot_radius"):
        GenerationConfig(robot_radius=float("nan"))


def test_check_episode_detects_unreachable_goal(apartment, episodes):
    from dataclasses import replace

    from robot_nav.tasks.episodes import Goal

    e = episodes[0]
    bad = replace(e, goals=(Goal((30.0, 30.0, 0.0), 3.0),))  # far outside the apartment
    with pytest.raises(EpisodeError, match="unreachable"):
        check_episode(bad, apartment, CFG)


def test_procedural_apartment():
    from robot_nav.scenes.procedural import generate_apartment

    spec = generate_apartment(11)
    eps = generate_scene_episodes(
        spec, "train", GenerationConfig(episodes_per_scene=4, objectnav_per_scene=2)
    )
    assert sum(e.task == "r2r" for e in eps) == 4 and sum(e.task == "objectnav" for e in eps) == 2
    for e in eps:
        check_episode(e, spec)


def test_episode_grid_covers_the_robot_footprint():
    """Reference paths must be drivable by our robot: the grid's dilation is at least its footprint."""
    from robot_nav.robot.spec import load_robot_spec
    from robot_nav.tasks.generate import EPISODE_ROBOT_RADIUS_M

    assert load_robot_spec().footprint_radius <= EPISODE_ROBOT_RADIUS_M
    assert GenerationConfig().robot_radius == EPISODE_ROBOT_RADIUS_M
