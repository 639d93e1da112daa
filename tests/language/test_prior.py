from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from robot_nav.errors import ConfigError
from robot_nav.language.prior import (
    GridGeometry,
    LanguageReasoner,
    PriorConfig,
    PriorMap,
    _rewindow,
    backproject,
    fuse,
    pixel_confidence,
    splat_frame,
)
from robot_nav.robot.types import CameraIntrinsics, Observation, Pose2D

INTR = CameraIntrinsics.from_hfov(64, 64, 79.0)
# optical frame (x right, y down, z forward) in base_link (x forward, y left, z up), 0.1 m ahead, 0.3 m up
T_BC = np.array([[0, 0, 1, 0.1], [-1, 0, 0, 0], [0, -1, 0, 0.3], [0, 0, 0, 1]], dtype=np.float64)
GEO = GridGeometry(0.05, (-5.0, -5.0), (200, 200))


def _cell_xy(geo, iy, ix):
    return geo.origin[0] + (ix + 0.5) * geo.resolution, geo.origin[1] + (iy + 0.5) * geo.resolution


def test_backproject_known_pixel():
    depth = np.zeros((64, 64), np.float32)
    depth[32, 40] = 2.0
    pts, _, _, cam = backproject(depth, INTR, T_BC, Pose2D(1.0, 2.0, math.pi / 2))
    assert len(pts) == 1
    lateral = (40 - INTR.cx) / INTR.fx * 2.0  # right of the optical axis
    # robot faces +y: forward 2.1 m -> +y, right -> +x
    np.testing.assert_allclose(pts[0, :2], [1.0 + lateral, 2.0 + 2.1], atol=1e-9)
    np.testing.assert_allclose(cam, [1.0, 2.1], atol=1e-9)


def test_splat_puts_high_alignment_pixel_on_the_right_cell():
    depth = np.full((64, 64), 3.0, np.float32)
    s = np.zeros((64, 64), np.float32)
    s[20:24, 50:54] = 1.0  # a small high-alignment blob right of centre
    pose = Pose2D(0.5, -0.5, 0.3)
    cfg = PriorConfig(pixel_stride=1, ray_weight=0.0)
    v, c = splat_frame(s, depth, INTR, T_BC, pose, GEO, cfg, rays=False)
    iy, ix = np.unravel_index(np.argmax(v * c), v.shape)
    # expected odom point of the blob's centre pixel
    pts, _, _, _ = backproject(np.where(s > 0, depth, 0), INTR, T_BC, pose)
    expect = pts[:, :2].mean(axis=0)
    got = _cell_xy(GEO, iy, ix)
    assert math.dist(got, expect) < 0.12
    assert v[iy, ix] > 0.8
    # cells far from the blob (but seen) are low
    far = backproject(np.where(np.arange(64)[None, :] < 10, depth, 0), INTR, T_BC, pose)[0][:, :2].mean(
        axis=0
    )
    fy = int((far[1] - GEO.origin[1]) / GEO.resolution)
    fx = int((far[0] - GEO.origin[0]) / GEO.resolution)
    assert c[fy, fx] > 0 and v[fy, fx] < 0.1


def test_rays_fill_free_space_towards_the_landmark():
    depth = np.full((64, 64), 3.0, np.float32)
    s = np.ones((64, 64), np.float32)
    v, c = splat_frame(s, depth, INTR, T_BC, Pose2D(0, 0, 0), GEO, PriorConfig(), rays=True)
    iy, ix = int((0 - GEO.origin[1]) / 0.05), int((1.5 - GEO.origin[0]) / 0.05)  # 1.5 m ahead, free space
    assert c[iy, ix] > 0 and v[iy, ix] > 0.9
    _, c2 = splat_frame(s, depth, INTR, T_BC, Pose2D(0, 0, 0), GEO, PriorConfig(), rays=False)
    assert c2[iy, ix] == 0


def test_confidence_falls_off_from_optical_axis():
    u = np.array([INTR.cx, INTR.cx + 10, INTR.width - 1])
    conf = pixel_confidence(INTR, u)
    assert conf[0] == pytest.approx(1.0) and conf[0] > conf[1] > conf[2] >= 0


def test_confidence_weighting_across_two_views():
    """A cell seen on-axis (value 1) and at the image edge (value 0) fuses closer to the on-axis value."""
    cfg = PriorConfig(pixel_stride=1, ray_weight=0.0, splat_sigma=0.0)
    target = (2.1, 0.0)
    depth = np.full((64, 64), 2.0, np.float32)
    v1, c1 = splat_frame(
        np.ones((64, 64), np.float32), depth, INTR, T_BC, Pose2D(0, 0, 0), GEO, cfg, rays=False
    )
    # second view: rotated so the target is near the edge of the image, and it says 0
    yaw = math.radians(33.0)
    pose2 = Pose2D(0.0, 0.0, yaw)
    d2 = np.full((64, 64), 2.0 * math.cos(yaw), np.float32)  # a plane: depth along the optical axis
    v2, c2 = splat_frame(np.zeros((64, 64), np.float32), d2, INTR, T_BC, pose2, GEO, cfg, rays=False)
    iy, ix = int((target[1] - GEO.origin[1]) / 0.05), int((target[0] - GEO.origin[0]) / 0.05)
    assert c1[iy, ix] > 0.9 and 0 < c2[iy, ix] < 0.5
    v, c = fuse(np.zeros_like(v1), np.zeros_like(c1), v1, c1)
    v, c = fuse(v, c, v2, c2)
    expect = c1[iy, ix] / (c1[iy, ix] + c2[iy, ix])
    assert v[iy, ix] == pytest.approx(expect, rel=1e-5) and v[iy, ix] > 0.6
    # VLFM confidence update
    assert c[iy, ix] == pytest.approx(
        (c1[iy, ix] ** 2 + c2[iy, ix] ** 2) / (c1[iy, ix] + c2[iy, ix]), rel=1e-5
    )


def test_fuse_keeps_unseen_cells():
    v = np.full((3, 3), 0.7, np.float32)
    c = np.full((3, 3), 0.5, np.float32)
    v2, c2 = fuse(v, c, np.zeros((3, 3), np.float32), np.zeros((3, 3), np.float32))
    np.testing.assert_array_equal(v2, v)
    np.testing.assert_array_equal(c2, c)


def test_rewindow_same_resolution_and_resample():
    old = GridGeometry(0.1, (0.0, 0.0), (10, 10))
    g = np.zeros((10, 10), np.float32)
    g[2, 3] = 1.0  # cell centre (0.35, 0.25)
    new = GridGeometry(0.1, (-1.0, -0.5), (20, 20))
    out = _rewindow(g, old, new)
    assert out[7, 13] == 1.0 and out.sum() == 1.0
    fine = _rewindow(g, old, GridGeometry(0.05, (0.0, 0.0), (20, 20)))
    assert fine[4:6, 6:8].sum() == 4.0


def test_prior_config_validation():
    with pytest.raises(ConfigError, match="pixel_stride"):
        PriorConfig(pixel_stride=0)
    with pytest.raises(ConfigError, match="ray_weight"):
        PriorConfig(ray_weight=2.0)
    with pytest.raises(ConfigError, match="grid geometry"):
        GridGeometry.of(object())


class _Stub:
    """Scorer test double: alignment = 1 on the right half of the image (where the 'goal' is)."""

    class _Q:
        pass

    def query(self, instruction):
        return None

    def align(self, images, instruction):
        from robot_nav.language.vision import Alignment

        b, h, w = images.shape[0], images.shape[1], images.shape[2]
        s = np.zeros((b, h, w), np.float32)
        s[:, :, w // 2 + 8 :] = 1.0
        sp = np.zeros((b, 8, 8), np.float32)
        sp[:, :, 5:] = 1.0
        return Alignment(s, s.copy(), sp, sp.copy())

    def frame_scores(self, images, instruction):
        return np.ones(len(images), np.float32)


def _obs(pose, stamp=0.0):
    return Observation(
        stamp=stamp,
        rgb=np.zeros((64, 64, 3), np.uint8),
        depth=np.full((64, 64), 1.5, np.float32),
        odom=pose,
        odom_v=0.0,
        odom_omega=0.0,
        intrinsics=INTR,
        T_base_camera=T_BC,
    )


def test_reasoner_prior_and_goal_signal_follow_the_map_window():
    r = LanguageReasoner(_Stub())
    r.reset("stop by the fridge")
    geo = GridGeometry(0.05, (-3.0, -3.0), (120, 120))
    obs = _obs(Pose2D(0, 0, 0))
    v = r.prior("stop by the fridge", obs, geo)
    assert v.shape == (120, 120) and v.dtype == np.float32 and 0 <= v.min() and v.max() <= 1
    sig = r.goal_confidence("stop by the fridge", obs, geo)  # same obs: not integrated twice
    assert sig.confidence > 0.8
    assert sig.xy is not None and sig.xy[1] < 0  # right of the robot = -y
    assert 1.0 < sig.distance < 2.2
    # the agent's map grows: the prior follows, keeping what it saw
    grown = GridGeometry(0.05, (-5.0, -3.0), (120, 160))
    v2 = r.prior("stop by the fridge", _obs(Pose2D(0, 0, 0), 1.0), grown)
    assert v2.shape == (120, 160)
    assert r.last.grounding.position == pytest.approx(sig.xy, abs=0.11)
    # a new instruction resets
    r.prior("go to the bed", _obs(Pose2D(0, 0, math.pi), 2.0), grown)
    assert r.last.value[:, 106:].max() == 0.0  # x >= 0.3 m: behind the new heading, not seen yet


def test_reasoner_matches_agent_protocol():
    interfaces = pytest.importorskip("robot_nav.agent.interfaces")
    assert isinstance(LanguageReasoner(_Stub()), interfaces.Reasoner)


def test_prior_map_no_goal():
    m = PriorMap()
    assert m.best_goal(Pose2D(0, 0, 0)) == (0.0, math.inf, None, 0)


def test_goal_distance_is_to_the_grounded_blob_not_any_high_cell():
    m = PriorMap()
    geo = GridGeometry(0.05, (-5.0, -5.0), (200, 200))
    m.ensure(geo)
    m.goal_confidence[:] = 0.5
    m.goal_value[100:104, 160:164] = 0.9  # the grounded blob, x ~ 3.0 m
    m.goal_value[100, 110] = 0.8  # an unconnected speck 0.5 m ahead: >= 0.8 x best, but not the goal
    conf, dist, xy, views = m.best_goal(Pose2D(0, 0, 0))
    assert conf == pytest.approx(0.9)
    assert 2.9 < dist < 3.1 and xy[0] > 2.9
    assert views == 0


def test_goal_views_count_distinct_viewpoints_only():
    cfg = PriorConfig(view_baseline=0.3, view_min_value=0.5)
    m = PriorMap(cfg)
    m.ensure(GEO)
    goal = np.zeros((64, 64), np.float32)
    goal[24:40, 24:40] = 1.0
    depth = np.full((64, 64), 1.5, np.float32)
    s = np.zeros_like(goal)
    for yaw in (0.0, 0.02, -0.02):  # turning in place: one viewpoint
        m.integrate(s, goal, depth, INTR, T_BC, Pose2D(0, 0, yaw))
    assert m.best_goal(Pose2D(0, 0, 0))[3] == 1
    # 0.4 m back, the same wall (z-depth 0.4 m larger) and goal still in view: a second viewpoint
    m.integrate(s, goal, depth + 0.4, INTR, T_BC, Pose2D(-0.4, 0, 0))
    assert m.best_goal(Pose2D(0, 0, 0))[3] >= 2


def test_margin_goal_signal_config():
    assert PriorConfig().goal_signal == "margin"  # "typed" (issue 4) is opt-in until measured closed loop
    with pytest.raises(ConfigError, match="goal_signal"):
        PriorConfig(goal_signal="softmax")
    with pytest.raises(ConfigError, match="view_baseline"):
        PriorConfig(view_baseline=-1.0)


class _FeatureModel:
    """Fixed patch features: `left` embedding on the image's left half, `right` on the right half."""

    def __init__(self, left, right, image_size=64):
        import types

        import torch

        self.config = types.SimpleNamespace(image_size=image_size)
        f = np.zeros((1, len(left), 8, 8), np.float32)
        f[0, :, :, :4] = np.asarray(left)[:, None, None]
        f[0, :, :, 4:] = np.asarray(right)[:, None, None]
        self._f = torch.from_numpy(f)

    def eval(self):
        return self

    def scale(self):
        import torch

        return torch.tensor(50.0)

    def __call__(self, x):
        return self._f.expand(x.shape[0], -1, -1, -1)


def _typed_reasoner(hash_encoder, left: str, right: str):
    from robot_nav.language.vision import LanguageScorer, ReasonerWeightsMeta, VisionConfig

    rooms = ("bedroom", "corridor", "kitchen", "living_room")
    emb = {t: e for t, e in zip([left, right], hash_encoder.encode([left, right]), strict=True)}
    meta = ReasonerWeightsMeta(VisionConfig(), ("bed", "painting", "wall", "floor", "ceiling"), rooms)
    scorer = LanguageScorer(_FeatureModel(emb[left], emb[right]), meta, hash_encoder)
    return LanguageReasoner(scorer, PriorConfig(goal_signal="typed"))


def test_typed_goal_signal_grounds_a_room_against_other_rooms_only(hash_encoder):
    # the right half of the view looks like "a kitchen", the left like "a bedroom"
    r = _typed_reasoner(hash_encoder, "a bedroom", "a kitchen")
    text = "walk down the corridor and stop once you are in the kitchen"
    r.reset(text)
    spec = r._goal_spec
    assert spec is not None and spec.region and spec.phrase == "kitchen"
    goal, patch = r._typed_margin(np.zeros((64, 64, 3), np.uint8), spec)
    assert goal.shape == (64, 64) and patch.shape == (8, 8)
    assert patch[:, 4:].min() > 0.9 and patch[:, :4].max() < 0.1
    sig = r.goal_confidence(text, _obs(Pose2D(0, 0, 0)), GEO)
    assert sig.confidence > 0.8 and math.isfinite(sig.distance)
    assert sig.xy is None  # a room is a region: never a planner target, no point consistency
    assert r.last.grounding.region and r.last.grounding.position is not None
    # the same view, the instruction's room is the other one: not grounded there
    r.reset("stop once you are in the bedroom")
    _, patch = r._typed_margin(np.zeros((64, 64, 3), np.uint8), r._goal_spec)
    assert patch[:, 4:].max() < 0.1


def test_typed_goal_signal_grounds_the_object_of_a_room_locative(hash_encoder):
    r = _typed_reasoner(hash_encoder, "a wall", "picture")
    text = "wait in front of the picture in the corridor"
    r.reset(text)
    spec = r._goal_spec
    assert spec is not None and not spec.region and spec.phrase == "picture"
    _, patch = r._typed_margin(np.zeros((64, 64, 3), np.uint8), spec)
    assert patch[:, 4:].min() > 0.9 and patch[:, :4].max() < 0.1
    sig = r.goal_confidence(text, _obs(Pose2D(0, 0, 0)), GEO)
    assert sig.xy is not None  # an object: a point the planner may drive to
    # an object goal that is already the parser's goal keeps the scorer's own margin
    r.reset("walk into the kitchen and stop by the bed")
    assert r._goal_spec is None


def test_typed_goal_signal_config():
    assert PriorConfig(goal_signal="typed").goal_signal == "typed"
    with pytest.raises(ConfigError, match="room_match_similarity"):
        PriorConfig(room_match_similarity=2.0)


# --- the prior's fast paths equal the plain whole-grid computation, bit for bit -------------------------


def _reference_splat(values, depth, geo, cfg, rays, pose):
    """splat_frame as a plain whole-grid computation (every grid op on the full grid)."""
    import cv2

    depth = np.where(np.isfinite(depth) & (depth >= cfg.min_depth), depth, 0.0)
    pts, uu, vv, cam = backproject(depth, INTR, T_BC, pose, cfg.pixel_stride)
    rng = np.hypot(pts[:, 0] - cam[0], pts[:, 1] - cam[1])
    keep = (rng <= cfg.max_range) & (pts[:, 2] <= cfg.max_height)
    pts, uu, vv = pts[keep], uu[keep], vv[keep]
    val = np.clip(values[vv, uu].astype(np.float64), 0.0, 1.0)
    conf = pixel_confidence(INTR, uu, cfg.conf_power)
    xy, ww, vals = [pts[:, :2]], [conf], [val]
    if rays and len(pts):
        jitter = np.mod(vv * 0.6180339887 + uu * 0.7548776662, 1.0)
        for k in range(cfg.ray_samples):
            t = (k + jitter) / (cfg.ray_samples + 0.5)
            xy.append(cam + t[:, None] * (pts[:, :2] - cam))
            ww.append(conf * cfg.ray_weight)
            vals.append(val)
    xy_a, w_a, v_a = np.concatenate(xy), np.concatenate(ww), np.concatenate(vals)
    ix = np.floor((xy_a[:, 0] - geo.origin[0]) / geo.resolution).astype(np.int64)
    iy = np.floor((xy_a[:, 1] - geo.origin[1]) / geo.resolution).astype(np.int64)
    inside = (ix >= 0) & (iy >= 0) & (ix < geo.shape[1]) & (iy < geo.shape[0])
    flat, n = iy[inside] * geo.shape[1] + ix[inside], geo.shape[0] * geo.shape[1]
    w_in, v_in = w_a[inside], v_a[inside]
    num = np.bincount(flat, weights=w_in * v_in * v_in, minlength=n).reshape(geo.shape).astype(np.float32)
    mid = np.bincount(flat, weights=w_in * v_in, minlength=n).reshape(geo.shape).astype(np.float32)
    den = np.bincount(flat, weights=w_in, minlength=n).reshape(geo.shape).astype(np.float32)
    cnt = np.bincount(flat, minlength=n).reshape(geo.shape).astype(np.float32)
    lehmer = np.where(mid > 1e-12, num / np.maximum(mid, 1e-12), 0.0).astype(np.float32)
    sigma = cfg.splat_sigma / geo.resolution
    k = int(2 * math.ceil(3 * sigma) + 1)

    def blur(g):
        return g if sigma <= 0.3 else cv2.GaussianBlur(g, (k, k), sigma, borderType=cv2.BORDER_CONSTANT)

    vden, den, cnt = blur(lehmer * den), blur(den), blur(cnt)
    support = cnt >= cfg.support_min
    value = np.where(support, vden / np.maximum(den, 1e-12), 0.0).astype(np.float32)
    coverage = np.clip(cnt / cfg.full_coverage, 0.0, 1.0)
    confidence = np.where(support, den / np.maximum(cnt, 1e-12) * coverage, 0.0).astype(np.float32)
    return np.clip(value, 0, 1), np.clip(confidence, 0, 1)


def _random_frame(rng):
    depth = rng.uniform(0.3, 6.0, (64, 64)).astype(np.float32)
    depth[rng.random((64, 64)) < 0.1] = np.nan
    depth[rng.random((64, 64)) < 0.05] = 0.0
    return rng.random((64, 64)).astype(np.float32), rng.random((64, 64)).astype(np.float32), depth


@pytest.mark.parametrize("sigma", [0.0, 0.05, 0.12])
def test_splat_frame_and_pair_equal_the_whole_grid_computation_bitwise(sigma):
    from robot_nav.language.prior import splat_frame_pair

    rng = np.random.default_rng(3)
    cfg = PriorConfig(splat_sigma=sigma)
    for i in range(12):
        s, goal, depth = _random_frame(rng)
        if i == 0:
            depth[:] = 0.2  # a wall just ahead: a few rows of the grid
        if i == 1:
            depth[:] = np.nan  # nothing seen
        pose = Pose2D(float(rng.uniform(-4.5, 4.5)), float(rng.uniform(-4.5, 4.5)), float(rng.uniform(-3, 3)))
        ref_s = _reference_splat(s, depth, GEO, cfg, True, pose)
        ref_g = _reference_splat(goal, depth, GEO, cfg, False, pose)
        got_s = splat_frame(s, depth, INTR, T_BC, pose, GEO, cfg, rays=True)
        pair = splat_frame_pair(s, goal, depth, INTR, T_BC, pose, GEO, cfg)
        for got, ref in ((got_s, ref_s), (pair[0], ref_s), (pair[1], ref_g)):
            for a, b in zip(got, ref, strict=True):
                assert a.dtype == b.dtype == np.float32
                assert a.tobytes() == b.tobytes()


def test_fuse_equals_the_plain_formula_bitwise():
    rng = np.random.default_rng(4)
    v, c, fv, fc = (rng.random((50, 60)).astype(np.float32) for _ in range(4))
    c[:10] = 0.0
    fc[:5] = 0.0
    fc[20:30] = 0.0
    c_sum = c + fc
    seen = c_sum > 1e-9
    safe = np.where(seen, c_sum, 1.0)
    ref_v = np.where(seen, (c * v + fc * fv) / safe, v).astype(np.float32)
    ref_c = np.where(seen, (c**2 + fc**2) / safe, c).astype(np.float32)
    inputs = [a.copy() for a in (v, c, fv, fc)]
    got_v, got_c = fuse(v, c, fv, fc)
    assert got_v.tobytes() == ref_v.tobytes() and got_c.tobytes() == ref_c.tobytes()
    assert all(a.tobytes() == b.tobytes() for a, b in zip(inputs, (v, c, fv, fc), strict=True))


def test_best_goal_blob_on_its_bounding_box_equals_the_whole_grid():
    import cv2

    rng = np.random.default_rng(5)
    m = PriorMap()
    m.ensure(GEO)
    m.goal_confidence[:] = rng.random(GEO.shape).astype(np.float32)
    m.goal_value[:] = 0.0
    m.goal_value[40:60, 30:80] = rng.random((20, 50)).astype(np.float32)
    m.goal_value[150:152, 150:190] = 0.95  # a second blob far away
    m.goal_views[:] = rng.integers(0, 4, GEO.shape).astype(np.float32)
    pose = Pose2D(1.0, -2.0, 0.0)
    ok = m.goal_confidence >= m.config.goal_min_confidence
    score = np.where(ok, m.goal_value * m.goal_confidence, -1.0)
    idx = int(np.argmax(score))
    value = float(m.goal_value.flat[idx])
    mask = (ok & (m.goal_value >= m.config.goal_near_fraction * value)).astype(np.uint8)
    _, labels = cv2.connectedComponents(mask, connectivity=8)
    iy, ix = np.nonzero(labels == labels.flat[idx])
    x, y = _cell_xy(GEO, iy, ix)
    d = np.hypot(x - pose.x, y - pose.y)
    k = int(np.argmin(d))
    ref = (value, float(d[k]), (float(x[k]), float(y[k])), round(float(m.goal_views[iy, ix].max())))
    assert m.best_goal(pose) == ref


def test_reasoner_prior_grids_are_read_only_and_not_rewritten(monkeypatch):
    m = PriorMap()
    m.ensure(GEO)
    s, goal, depth = _random_frame(np.random.default_rng(6))
    m.integrate(s, goal, depth, INTR, T_BC, Pose2D(0, 0, 0))
    held = m.value
    held.setflags(write=False)  # as LanguageReasoner.update hands it out
    before = held.copy()
    m.integrate(s, goal, depth, INTR, T_BC, Pose2D(0.3, 0, 0.2))  # fuse makes new grids
    assert m.value is not held and held.tobytes() == before.tobytes()


def test_landmark_evidence_says_which_phrase_the_frame_shows_and_how_near(hash_encoder):
    # left half of the view shows "sofa", right half "bed"; depth 1.5 m everywhere
    from robot_nav.language.vision import LanguageScorer, ReasonerWeightsMeta, VisionConfig

    emb = hash_encoder.encode(["sofa", "bed"])
    meta = ReasonerWeightsMeta(VisionConfig(), ("sofa", "bed", "wall", "floor"), ("bedroom", "kitchen"))
    scorer = LanguageScorer(_FeatureModel(emb[0], emb[1]), meta, hash_encoder)
    r = LanguageReasoner(scorer)
    text = "walk past the sofa and stop at the bed"
    r.reset(text)
    assert r.landmark_evidence == ()  # nothing seen yet
    a = scorer.align(np.zeros((1, 64, 64, 3), np.uint8), text)
    # the goal's landmark margin is the goal margin
    np.testing.assert_allclose(a.landmark_margin_patch[:, 0], a.goal_margin_patch, atol=1e-6)
    r.goal_confidence(text, _obs(Pose2D(0, 0, 0)), GEO)
    ev = {e.phrase: e for e in r.landmark_evidence}
    assert set(ev) == {"bed", "sofa"}
    for e in ev.values():
        assert e.confidence > 0.9 and 0.4 < e.coverage < 0.6
        assert 1.5 <= e.distance < 2.0  # depth 1.5 m; off-axis pixels are a little farther
    # a dropped frame carries no evidence
    dropped = dataclasses.replace(_obs(Pose2D(0, 0, 0), 1.0), frame_ok=False)
    r.goal_confidence(text, dropped, GEO)
    assert r.landmark_evidence == ()
