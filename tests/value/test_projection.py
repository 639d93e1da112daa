"""Egocentric splatting: geometry of the back-projection, bilinear weights, FOV masking, lookups."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_nav.errors import ConfigError
from robot_nav.mapping.synthetic import forward_camera
from robot_nav.robot.kinematics import relative_poses
from robot_nav.robot.types import CameraIntrinsics, Pose2D
from robot_nav.value.projection import (
    EgoGridConfig,
    points_in_base,
    sample_ego,
    scale_intrinsics,
    splat,
)

K64 = CameraIntrinsics.from_hfov(64, 64, 79.0)
CAM = forward_camera(0.3)
GRID = EgoGridConfig()


def wall_depth(distance: float, k: CameraIntrinsics = K64) -> np.ndarray:
    """z-depth of a fronto-parallel wall `distance` [m] in front of a level camera: constant."""
    return np.full((k.height, k.width), distance, dtype=np.float64)


def floor_depth(k: CameraIntrinsics, height: float) -> np.ndarray:
    """z-depth of the floor plane seen by a level camera at `height`; 0 above the horizon."""
    v = np.arange(k.height, dtype=np.float64)[:, None].repeat(k.width, 1)
    dy = (v - k.cy) / k.fy  # ray's downward slope per unit forward
    with np.errstate(divide="ignore"):
        d = np.where(dy > 1e-3, height / dy, 0.0)
    return np.where(d < 20.0, d, 0.0)


def test_grid_matches_the_paper_and_validates() -> None:
    assert GRID.cells == 80 and GRID.size == 12.0 and math.isclose(GRID.resolution, 0.15)
    c = GRID.cell_centres()
    assert c.shape == (80, 80, 2) and math.isclose(c[0, 0, 0], -5.925) and math.isclose(c[0, 1, 0], -5.775)
    with pytest.raises(ConfigError, match="cells"):
        EgoGridConfig(cells=1)
    with pytest.raises(ConfigError, match="size"):
        EgoGridConfig(size=float("nan"))


def test_scale_intrinsics_keeps_the_field_of_view() -> None:
    k128 = CameraIntrinsics.from_hfov(128, 128, 79.0)
    k = scale_intrinsics(k128, 64, 64)
    assert math.isclose(k.hfov, k128.hfov, rel_tol=1e-9) and math.isclose(k.cx, K64.cx)


def test_points_in_base_of_a_wall_follow_rep103() -> None:
    pts = points_in_base(wall_depth(2.0)[None], K64, CAM)[0]  # (H, W, 3)
    assert np.allclose(pts[..., 0], 2.0)  # x forward
    assert pts[32, 0, 1] > 0 > pts[32, -1, 1]  # left image column -> +y (left)
    assert pts[0, 32, 2] > 0.3 > pts[-1, 32, 2]  # top row above the camera, z up


def test_relative_poses_inverts_the_ego_pose() -> None:
    ego = Pose2D(1.0, 2.0, math.pi / 2)
    p = relative_poses(np.array([[1.0, 3.0, math.pi / 2], [0.0, 2.0, 0.0]]), ego)
    assert np.allclose(p[0], [1.0, 0.0, 0.0])  # 1 m ahead
    assert np.allclose(p[1], [0.0, 1.0, -math.pi / 2])  # 1 m to the left


def test_splat_of_a_wall_lands_at_its_distance_inside_the_fov() -> None:
    values = np.full((1, 64, 64), 0.7)
    v, seen = splat(values, wall_depth(2.0)[None], np.zeros((1, 3)), K64, CAM, GRID)
    ys, xs = np.nonzero(seen[0])
    centres = GRID.cell_centres()[ys, xs]
    assert abs(centres[:, 0].mean() - 2.0) < 0.2  # the wall's cells are ~2 m ahead
    assert np.all(centres[:, 0] > 1.5)  # nothing behind or beside the robot is observed
    half = 2.0 * math.tan(K64.hfov / 2)
    assert np.all(np.abs(centres[:, 1]) <= half + 0.4)  # inside the horizontal field of view
    assert np.allclose(v[0][seen[0]], 0.7, atol=1e-5)  # a constant value stays constant (normalised)
    assert np.all(v[0][~seen[0]] == 0)


def test_splat_uses_the_imagined_pose() -> None:
    values = np.ones((2, 64, 64))
    depth = np.stack([wall_depth(2.0), wall_depth(2.0)])
    poses = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, math.pi / 2]])  # second: 1 m ahead, facing left
    _, seen = splat(values, depth, poses, K64, CAM, GRID)
    c0 = GRID.cell_centres()[seen[0]]
    c1 = GRID.cell_centres()[seen[1]]
    assert abs(c0[:, 0].mean() - 2.0) < 0.2
    assert abs(c1[:, 0].mean() - 1.0) < 0.2 and abs(c1[:, 1].mean() - 2.0) < 0.2


def test_splat_of_the_floor_and_invalid_pixels() -> None:
    d = floor_depth(K64, 0.3)
    values = np.ones((1, 64, 64))
    valid = np.zeros((1, 64, 64), dtype=bool)
    _, seen_none = splat(values, d[None], np.zeros((1, 3)), K64, CAM, GRID, valid=valid)
    assert not seen_none.any()  # masked pixels are not splatted
    _, seen = splat(values, d[None], np.zeros((1, 3)), K64, CAM, GRID)
    centres = GRID.cell_centres()[seen[0]]
    assert seen[0].sum() > 20 and centres[:, 0].min() > 0.2  # floor ahead, beyond the blind zone
    assert centres[:, 0].max() <= GRID.max_range + GRID.resolution * 3


def test_bilinear_weights_mix_two_values() -> None:
    # two walls of different values whose pixels split between neighbouring cells give a mixed cell
    g = EgoGridConfig(footprint_radius=0.0)
    depth = wall_depth(2.0)[None]
    values = np.zeros((1, 64, 64))
    values[:, :, :32] = 1.0  # left half of the image (+y) has value 1
    v, seen = splat(values, depth, np.zeros((1, 3)), K64, CAM, g)
    c = g.cell_centres()
    left = seen[0] & (c[..., 1] > 0.3)
    right = seen[0] & (c[..., 1] < -0.3)
    assert np.all(v[0][left] > 0.9) and np.all(v[0][right] < 0.1)
    assert np.any((v[0] > 0.05) & (v[0] < 0.95) & seen[0])  # the seam cells are bilinear mixtures


def test_sample_ego_is_bilinear_and_zero_outside() -> None:
    g = EgoGridConfig(cells=4, size=4.0)  # 1 m cells, centres at -1.5, -0.5, 0.5, 1.5
    grid = np.zeros((4, 4))
    grid[2, 2] = 1.0  # centre (0.5, 0.5)
    seen = np.ones((4, 4), dtype=bool)
    out = sample_ego(grid, seen, np.array([[0.5, 0.5], [1.0, 0.5], [10.0, 0.0]]), g)
    assert np.allclose(out, [1.0, 0.5, 0.0])
    seen[2, 2] = False
    assert sample_ego(grid, seen, np.array([[0.5, 0.5]]), g)[0] == 0.0  # unobserved counts 0


def test_splat_rejects_mismatched_shapes() -> None:
    with pytest.raises(ValueError, match="must both be"):
        splat(np.ones((1, 64, 64)), np.ones((1, 32, 32)), np.zeros((1, 3)), K64, CAM, GRID)


def _floor_z_depth(k: CameraIntrinsics, T: np.ndarray) -> np.ndarray:
    """z-depth of an exact flat floor (z = 0 in base_link) for any camera pose; 0 where the ray misses it."""
    from robot_nav.value.projection import pixel_rays

    rays = pixel_rays(k) @ np.asarray(T)[:3, :3].T  # (H, W, 3) in base_link, optical z = 1
    h = float(T[2, 3])
    with np.errstate(divide="ignore"):
        d = np.where(rays[..., 2] < -1e-9, -h / rays[..., 2], 0.0)
    return np.where(d < 50.0, d, 0.0)


def test_floor_view_of_the_shipped_camera_and_any_other() -> None:
    """The blind zone follows height, pitch and field of view: h / tan(pitch + vfov / 2)."""
    from robot_nav.value.projection import floor_view

    k128 = CameraIntrinsics.from_hfov(128, 128, 79.0)
    shipped = floor_view(k128, forward_camera(0.9, x=0.045))  # rn_diffbot: 0.90 m up, level, 79 deg
    assert math.isclose(shipped.height, 0.9) and abs(shipped.pitch_down) < 1e-12
    assert math.isclose(math.degrees(shipped.vfov), 79.0, abs_tol=1e-6)
    assert math.isclose(shipped.blind, 0.9 / math.tan(math.radians(39.5)), rel_tol=1e-9)  # 1.092 m
    assert 1.09 < shipped.blind < 1.095 and math.isclose(shipped.blind_from_base, shipped.blind + 0.045)
    assert shipped.far == math.inf  # a level camera sees the floor up to the horizon
    # the same at the term's 64 px (scaled intrinsics keep the field of view)
    assert math.isclose(floor_view(scale_intrinsics(k128, 64, 64), forward_camera(0.9)).blind, shipped.blind)
    pitched = floor_view(k128, forward_camera(0.9, pitch=math.radians(20.0)))
    assert math.isclose(pitched.pitch_down, math.radians(20.0), abs_tol=1e-9)
    assert math.isclose(pitched.blind, 0.9 / math.tan(math.radians(59.5)), rel_tol=1e-9)
    assert pitched.far == math.inf  # its top edge still looks 19.5 deg above the horizon
    steep = floor_view(k128, forward_camera(0.9, pitch=math.radians(45.0)))
    assert math.isclose(steep.far, 0.9 / math.tan(math.radians(5.5)), rel_tol=1e-9)
    low = floor_view(k128, forward_camera(0.3))
    assert math.isclose(low.blind, shipped.blind / 3.0, rel_tol=1e-9)
    down = floor_view(k128, forward_camera(0.9, pitch=math.radians(60.0)))
    assert down.blind == 0.0  # the lowest ray points past the vertical: the floor under the camera is seen
    # the geometry agrees with the splat: the nearest floor cell any pixel reaches is ~blind ahead
    k = K64
    T = forward_camera(0.9)
    depth = _floor_z_depth(k, T)
    pts = points_in_base(depth[None], k, T)[0]
    assert math.isclose(float(pts[..., 0][depth > 0].min()), floor_view(k, T).blind, rel_tol=0.02)
