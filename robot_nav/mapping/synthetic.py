"""Analytic depth rendering of a planar world of vertical walls and boxes, for tests and benchmarks.

The world is a floor (z = 0) plus vertical extruded segments (walls, box faces) of given heights; a depth
image is computed by intersecting every pixel ray with the floor and every segment in closed form
(vectorised over pixels x segments). It exists so that the mapper and planner can be checked against
exact geometry without a physics engine; it is not used by the agent at run time.

    python -c "from robot_nav.mapping.synthetic import *; w = SegmentWorld.box_room(4, 3); print(w)"
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from robot_nav.robot.types import CameraIntrinsics, Observation, Pose2D


@dataclass(frozen=True, eq=False)
class SegmentWorld:
    segments: np.ndarray  # (S, 4) [m] x1, y1, x2, y2 of each vertical face in the world frame
    heights: np.ndarray  # (S,) [m] top of each face above the floor

    def __post_init__(self) -> None:
        seg = np.asarray(self.segments, dtype=np.float64).reshape(-1, 4)
        hts = np.asarray(self.heights, dtype=np.float64).reshape(-1)
        if len(seg) != len(hts):
            raise ValueError(f"{len(seg)} segments but {len(hts)} heights")
        object.__setattr__(self, "segments", seg)
        object.__setattr__(self, "heights", hts)

    @classmethod
    def from_polylines(cls, polylines: list[list[tuple[float, float]]], height: float = 2.5) -> SegmentWorld:
        segs = [(*a, *b) for line in polylines for a, b in itertools.pairwise(line)]
        return cls(np.array(segs, dtype=np.float64), np.full(len(segs), height))

    @classmethod
    def box_room(cls, x_max: float, y_max: float, x_min: float = 0.0, y_min: float = 0.0) -> SegmentWorld:
        ring = [(x_min, y_min), (x_max, y_min), (x_max, y_max), (x_min, y_max), (x_min, y_min)]
        return cls.from_polylines([ring])

    def with_box(self, cx: float, cy: float, sx: float, sy: float, height: float) -> SegmentWorld:
        """A copy with an axis-aligned box (centre, size [m], height [m]) added."""
        x1, x2, y1, y2 = cx - sx / 2, cx + sx / 2, cy - sy / 2, cy + sy / 2
        faces = np.array([[x1, y1, x2, y1], [x2, y1, x2, y2], [x2, y2, x1, y2], [x1, y2, x1, y1]])
        return SegmentWorld(
            np.vstack([self.segments, faces]), np.concatenate([self.heights, np.full(4, height)])
        )


def forward_camera(height: float = 0.3, pitch: float = 0.0, x: float = 0.0) -> np.ndarray:
    """(4, 4) T_base_camera: forward-looking optical frame at `height` [m], pitched down by `pitch` [rad]."""
    # Optical axes expressed in base_link: x_opt = -y_base, y_opt = -z_base, z_opt = +x_base (level camera).
    R_level = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    cp, sp = math.cos(pitch), math.sin(pitch)
    R_pitch = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])  # about base y: +pitch looks down
    T = np.eye(4)
    T[:3, :3] = R_pitch @ R_level
    T[:3, 3] = (x, 0.0, height)
    return T


def render_depth(
    world: SegmentWorld, pose: Pose2D, intrinsics: CameraIntrinsics, T_base_camera: np.ndarray
) -> np.ndarray:
    """(H, W) float32 metric z-depth seen from base_link at world `pose`; no return -> intrinsics.far."""
    u = np.arange(intrinsics.width, dtype=np.float64)
    v = np.arange(intrinsics.height, dtype=np.float64)
    uu, vv = np.meshgrid(u, v)
    a = (uu - intrinsics.cx) / intrinsics.fx
    b = (vv - intrinsics.cy) / intrinsics.fy
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    R_wb = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    R = R_wb @ T_base_camera[:3, :3]
    o = R_wb @ T_base_camera[:3, 3] + np.array([pose.x, pose.y, 0.0])
    d = np.stack([a, b, np.ones_like(a)], axis=-1) @ R.T  # (H, W, 3) ray per unit z-depth
    t_best = np.full(a.shape, np.inf)
    # Floor.
    with np.errstate(divide="ignore", invalid="ignore"):
        t_floor = np.where(d[..., 2] < -1e-12, -o[2] / d[..., 2], np.inf)
    t_best = np.minimum(t_best, np.where(t_floor > 0, t_floor, np.inf))
    # Vertical segments: solve o_xy + t d_xy = p1 + w (p2 - p1), 0 <= w <= 1, t > 0.
    seg = world.segments
    if len(seg):
        p1 = seg[:, :2]
        e = seg[:, 2:] - p1  # (S, 2)
        dx, dy = d[..., 0][..., None], d[..., 1][..., None]  # (H, W, 1)
        denom = dx * (-e[:, 1]) - dy * (-e[:, 0])  # det([d, -e])
        rx, ry = p1[:, 0] - o[0], p1[:, 1] - o[1]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (rx * (-e[:, 1]) - ry * (-e[:, 0])) / denom
            w = (dx * ry - dy * rx) / denom
        z = o[2] + t * d[..., 2][..., None]
        ok = (np.abs(denom) > 1e-12) & (t > 1e-9) & (w >= 0) & (w <= 1) & (z >= 0) & (z <= world.heights)
        t_seg = np.where(ok, t, np.inf).min(axis=-1)
        t_best = np.minimum(t_best, t_seg)
    depth = np.where(np.isfinite(t_best), t_best, intrinsics.far)
    depth = np.where(depth > intrinsics.far, intrinsics.far, depth)
    return depth.astype(np.float32)


def synthetic_observation(
    world: SegmentWorld,
    true_pose: Pose2D,
    intrinsics: CameraIntrinsics,
    T_base_camera: np.ndarray,
    odom: Pose2D | None = None,
    stamp: float = 0.0,
    odom_v: float = 0.0,
    odom_omega: float = 0.0,
) -> Observation:
    """An Observation rendered at `true_pose`, reporting `odom` (default: the true pose) as odometry."""
    depth = render_depth(world, true_pose, intrinsics, T_base_camera)
    rgb = np.zeros((intrinsics.height, intrinsics.width, 3), dtype=np.uint8)
    return Observation(
        stamp=stamp,
        rgb=rgb,
        depth=depth,
        odom=odom if odom is not None else true_pose,
        odom_v=odom_v,
        odom_omega=odom_omega,
        intrinsics=intrinsics,
        T_base_camera=np.asarray(T_base_camera, dtype=np.float64),
    )


class SegmentWorldRobot:
    """A kinematic unicycle in a `SegmentWorld` with analytic depth and drifting odometry (tests, benchmarks).

    `apply(action)` executes the action's arc exactly (v = arc length / T, omega = dtheta / T, T = kappa *
    control_dt) unless the footprint would intersect a segment, in which case the robot stays put and
    `collisions` counts it. Odometry integrates the same motion with a per-step relative scale error and
    a yaw drift per metre (seeded), so the odom frame drifts away from the world frame like a real one.
    It implements the `robot_nav.robot.interface.Robot` methods by duck typing.
    """

    def __init__(
        self,
        world: SegmentWorld,
        intrinsics: CameraIntrinsics,
        T_base_camera: np.ndarray,
        start: Pose2D,
        radius: float = 0.18,
        control_dt: float = 0.1,
        odom_scale_std: float = 0.0,
        odom_yaw_drift: float = 0.0,
        seed: int = 0,
    ) -> None:
        self.world, self.intrinsics, self.T = world, intrinsics, np.asarray(T_base_camera, dtype=np.float64)
        self.start, self.radius, self.control_dt = start, radius, control_dt
        self.odom_scale_std, self.odom_yaw_drift = odom_scale_std, odom_yaw_drift
        self.seed = seed
        self.reset()

    @property
    def is_connected(self) -> bool:
        return True

    def connect(self) -> None:
        return None

    def close(self) -> None:
        return None

    def reset(self, pose: Pose2D | None = None, seed: int | None = None) -> Observation:
        self.pose = pose or self.start
        self.odom = Pose2D(0.0, 0.0, 0.0)
        self.rng = np.random.default_rng(self.seed if seed is None else seed)
        self.collisions = 0
        self.time = 0.0
        self.path_length = 0.0
        self.v = self.omega = 0.0  # [m/s], [rad/s] of the last executed step
        return self.observe()

    def observe(self) -> Observation:
        return synthetic_observation(
            self.world, self.pose, self.intrinsics, self.T, self.odom, self.time, self.v, self.omega
        )

    def _clearance(self, x: float, y: float) -> float:
        seg = self.world.segments
        p1, e = seg[:, :2], seg[:, 2:] - seg[:, :2]
        q = np.array([x, y]) - p1
        w = np.clip((q * e).sum(1) / np.maximum((e * e).sum(1), 1e-12), 0.0, 1.0)
        return float(np.min(np.hypot(*(q - w[:, None] * e).T)))

    def apply(self, action) -> None:
        T = action.kappa * self.control_dt
        self.time += T
        if action.stop:
            self.v = self.omega = 0.0
            return None
        dth = action.dtheta
        chord = math.hypot(action.dx, action.dy)
        arc = chord * (dth / 2) / math.sin(dth / 2) if abs(dth) > 1e-9 else chord
        delta = Pose2D(action.dx, action.dy, dth)
        new = self.pose.compose(delta)
        n = max(math.ceil(arc / 0.02), 1)
        ok = all(
            self._clearance(
                *(self.pose.compose(Pose2D(action.dx * f, action.dy * f, dth * f)).as_array()[:2])
            )
            >= self.radius
            for f in np.linspace(1.0 / n, 1.0, n)
        )
        if not ok:
            self.collisions += 1
            self.v = self.omega = 0.0
            return None
        self.v, self.omega = arc / T, dth / T
        self.pose = new
        self.path_length += arc
        scale = 1.0 + self.odom_scale_std * float(self.rng.standard_normal())
        odelta = Pose2D(action.dx * scale, action.dy * scale, dth + self.odom_yaw_drift * arc)
        self.odom = self.odom.compose(odelta)
        return None
