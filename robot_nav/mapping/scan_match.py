"""Drift correction of wheel odometry by correlative scan matching of depth against the agent's own map.

Wheel odometry slips: in contact with furniture the wheels turn while the body does not (or the other way
round), and the odometry heading jumps by 1-3 rad within a few decisions (docs/agent.md, "Early no_frontier
stops"). Every later depth frame is then mapped at the wrong heading, walls appear twice, and the reachable
map collapses. `ScanMatcher` keeps a corrected pose instead (Olson's real-time correlative scan matching,
"Real-Time Correlative Scan Matching", ICRA 2009; the same search as Cartographer's
`RealTimeCorrelativeScanMatcher2D`):

1. predict: corrected pose of the previous frame (+) the odometry increment since then;
2. scan: obstacle-band points of the depth image (the mapper's height band), in base_link, one per
   `resolution` cell, at most `max_points`;
3. score every pose of a window around the prediction (`search_yaw` x `search_xy`, coarse: whole cells,
   `yaw_step`) by the mean of a likelihood field, exp(-d^2 / 2 sigma^2) with d the distance from a scan
   point to the nearest obstacle of the map so far (`MapState.clearance`), times a small prior cost on the
   distance from the prediction; refine around the best with bilinear lookups at a quarter of the steps;
4. accept the best pose when enough scan points fall on already-explored map, they fit it well
   (`min_score`), and the best pose beats the prediction by `min_gain`; otherwise keep the prediction.
   The windows grow with the odometry increment (wheels that slip report motion the body did not make);
   a frame that fits no pose (`poor_fit`) is not mapped (`ScanMatcher.trusted`), so a lost pose does not
   corrupt the map it must be found again in.

The map is then built in the corrected frame, which starts equal to `odom` at reset; the agent hands the
corrected pose to everything downstream (mapper, reasoner, planner) in place of `Observation.odom`. It is
local: anchored to the map of this episode, not a SLAM back end (no loop closure), so errors made while
the robot sees only new geometry stay.

    python -c "from robot_nav.mapping.scan_match import ScanMatchConfig; print(ScanMatchConfig())"
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from robot_nav.errors import ConfigError
from robot_nav.mapping.mapper import MapperConfig, MapState
from robot_nav.robot.types import CameraIntrinsics, Observation, Pose2D


@dataclass(frozen=True)
class ScanMatchConfig:
    search_xy: float = 0.15  # [m] half-width of the translation window around the odometry prediction
    search_yaw: float = 0.20  # [rad] half-width of the heading window around the prediction
    # slipping wheels report motion the body did not make: the windows grow by this much of the odometry
    # increment since the last frame (1 = "maybe it did not move at all" is inside the window)
    increment_factor: float = 1.0  # [-]
    max_search_xy: float = 0.40  # [m] cap of the grown translation window
    max_search_yaw: float = 0.60  # [rad] cap of the grown heading window
    yaw_step: float = 0.01  # [rad] coarse heading step (wider windows: at most `max_yaw_steps` steps a side)
    max_yaw_steps: int = 24  # [-] coarse heading steps on each side of the prediction
    sigma: float = 0.06  # [m] std of the likelihood field around mapped obstacle cells
    pixel_stride: int = 2  # [px] every n-th depth row and column is back-projected
    max_points: int = 400  # [-] scan points used (one per map cell, evenly thinned beyond this)
    min_points: int = 40  # [-] fewer scan points on explored map -> no correction this frame
    min_map_obstacles: int = 150  # [cells] a map with fewer obstacle cells is too young to match against
    min_score: float = 0.35  # [-] mean likelihood the best pose must reach (the scan fits the map)
    min_gain: float = 0.01  # [-] ... and by which it must beat the prediction's score
    # prior on the correction: score *= exp(-cost_t (|dt| / window_xy)^2 - cost_r (dyaw / window_yaw)^2)
    translation_cost: float = 0.05  # [-] at the edge of the (grown) translation window
    rotation_cost: float = 0.05  # [-] at the edge of the (grown) heading window
    # a frame that fits no pose of the window (`poor_fit`) is not mapped (`ScanMatcher.trusted` is False):
    # mapping it at a wrong pose would corrupt the map the next frames are matched against; after this many
    # poor fits in a row the frames are mapped again at the prediction (better a drifted map than none)
    max_unmapped: int = 10  # [frames]

    def __post_init__(self) -> None:
        for name in ("search_xy", "search_yaw", "max_search_xy", "max_search_yaw", "yaw_step", "sigma"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"ScanMatchConfig.{name} must be finite and > 0, got {value!r}")
        for name in ("min_score", "min_gain"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= 1.0):
                raise ConfigError(f"ScanMatchConfig.{name} must be in [0, 1], got {value!r}")
        for name in ("translation_cost", "rotation_cost", "increment_factor"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ConfigError(f"ScanMatchConfig.{name} must be finite and >= 0, got {value!r}")
        for name in ("pixel_stride", "max_points", "min_points", "min_map_obstacles", "max_yaw_steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"ScanMatchConfig.{name} must be an int >= 1, got {value!r}")
        if (
            isinstance(self.max_unmapped, bool)
            or not isinstance(self.max_unmapped, int)
            or self.max_unmapped < 0
        ):
            raise ConfigError(f"ScanMatchConfig.max_unmapped must be an int >= 0, got {self.max_unmapped!r}")
        if self.max_search_xy < self.search_xy or self.max_search_yaw < self.search_yaw:
            raise ConfigError(
                f"ScanMatchConfig.max_search_xy/yaw ({self.max_search_xy}, {self.max_search_yaw}) must be >= "
                f"search_xy/yaw ({self.search_xy}, {self.search_yaw})"
            )
        if self.min_points > self.max_points:
            raise ConfigError(
                f"ScanMatchConfig.min_points ({self.min_points}) exceeds max_points ({self.max_points})"
            )


@dataclass(frozen=True)
class MatchResult:
    """What one `ScanMatcher.correct` call did."""

    predicted: Pose2D  # odometry-propagated pose [m, rad]
    pose: Pose2D  # pose handed on (the match when accepted, else the prediction)
    accepted: bool
    reason: str  # "matched" | "first" | "frame_dropped" | "young_map" | "few_points" | "poor_fit" | "no_gain"
    n_points: int  # [-] scan points scored (on explored map)
    score: float  # [-] mean likelihood of the best pose (0 when not scored)
    predicted_score: float  # [-] mean likelihood of the prediction


def scan_points(
    depth: np.ndarray,
    intr: CameraIntrinsics,
    T_base_camera: np.ndarray,
    mapper: MapperConfig,
    stride: int = 1,
) -> np.ndarray:
    """(N, 2) base_link (x, y) [m] of depth returns inside the mapper's obstacle height band and range."""
    d = np.asarray(depth, dtype=np.float64)[::stride, ::stride]
    u = np.arange(0, intr.width, stride, dtype=np.float64)
    v = np.arange(0, intr.height, stride, dtype=np.float64)
    uu, vv = np.meshgrid(u, v)  # (h, w)
    finite = np.isfinite(d)
    t = np.where(finite, d, 0.0)
    valid = finite & (t > max(mapper.min_depth, 1e-6)) & (t < intr.far * 0.999)
    t = t[valid]
    p_cam = np.stack([(uu[valid] - intr.cx) / intr.fx * t, (vv[valid] - intr.cy) / intr.fy * t, t], -1)
    T = np.asarray(T_base_camera, dtype=np.float64)
    p = p_cam @ T[:3, :3].T + T[:3, 3]  # (N, 3) base_link
    z = p[:, 2] - mapper.floor_z
    r = np.hypot(p[:, 0], p[:, 1])
    keep = (z >= mapper.obstacle_z_min) & (z <= mapper.obstacle_z_max) & (r <= mapper.max_range)
    return p[keep, :2]


def _thin(points: np.ndarray, cell: float, max_points: int) -> np.ndarray:
    """One point per `cell` square (the first in scan order), then evenly thinned to `max_points`."""
    if len(points) == 0:
        return points
    q = np.floor(points / cell).astype(np.int64)
    q -= q.min(axis=0)
    _, first = np.unique(q[:, 0] * (int(q[:, 1].max()) + 1) + q[:, 1], return_index=True)
    points = points[np.sort(first)]
    if len(points) > max_points:
        points = points[np.linspace(0, len(points) - 1, max_points).round().astype(np.int64)]
    return points


class ScanMatcher:
    """Corrects the odometry pose frame by frame against the map built so far. Call `reset()` per episode."""

    def __init__(self, config: ScanMatchConfig | None = None, mapper: MapperConfig | None = None) -> None:
        self.config = config or ScanMatchConfig()
        self.mapper_config = mapper or MapperConfig()
        self.reset()

    def reset(self) -> None:
        self._last_odom: Pose2D | None = None
        self._last_pose: Pose2D | None = None
        self.accepted = 0  # [-] frames corrected this episode
        self.unmapped = 0  # [-] frames not mapped this episode (poor fit)
        self._poor_run = 0  # [-] poor fits in a row
        self.frames = 0  # [-] frames seen this episode
        self.last: MatchResult | None = None

    @property
    def correction(self) -> Pose2D | None:
        """T_corrected_odom after the latest frame: corrected pose = correction (+) odometry pose."""
        if self._last_pose is None or self._last_odom is None:
            return None
        return self._last_pose.compose(Pose2D(0.0, 0.0, 0.0).relative_to(self._last_odom))

    @property
    def trusted(self) -> bool:
        """False when the latest frame fit no pose of the window (and not yet `max_unmapped` in a row):
        the caller should not map it."""
        return not (0 < self._poor_run <= self.config.max_unmapped)

    def correct(self, obs: Observation, state: MapState | None) -> Observation:
        """`obs` with its odometry pose replaced by the drift-corrected one (matched against `state`)."""
        result = self.match(obs, state)
        return dataclasses.replace(obs, odom=result.pose)

    def match(self, obs: Observation, state: MapState | None) -> MatchResult:
        odom = obs.odom
        if not all(math.isfinite(v) for v in (odom.x, odom.y, odom.yaw)):
            raise ValueError(f"odometry pose must be finite, got {odom}")
        self.frames += 1
        if self._last_odom is None or self._last_pose is None:
            result = MatchResult(odom, odom, False, "first", 0, 0.0, 0.0)
        else:
            increment = odom.relative_to(self._last_odom)
            predicted = self._last_pose.compose(increment)
            result = self._match(obs, state, predicted, increment)
        self._last_odom, self._last_pose = odom, result.pose
        self.accepted += int(result.accepted)
        self._poor_run = self._poor_run + 1 if result.reason == "poor_fit" else 0
        self.unmapped += int(not self.trusted)
        self.last = result
        return result

    # ------------------------------------------------------------------------------------------ search
    def _match(
        self, obs: Observation, state: MapState | None, predicted: Pose2D, increment: Pose2D
    ) -> MatchResult:
        cfg = self.config

        def keep(reason: str, n: int = 0, score: float = 0.0, pred_score: float = 0.0) -> MatchResult:
            return MatchResult(predicted, predicted, False, reason, n, score, pred_score)

        if not obs.frame_ok:
            return keep("frame_dropped")
        if state is None or int(state.obstacle.sum()) < cfg.min_map_obstacles:
            return keep("young_map")
        res = state.resolution
        pts = _thin(
            scan_points(obs.depth, obs.intrinsics, obs.T_base_camera, self.mapper_config, cfg.pixel_stride),
            res,
            cfg.max_points,
        )
        # only points that land on explored map (at the prediction) carry evidence
        if len(pts):
            world = _transform(pts, predicted.x, predicted.y, np.array([predicted.yaw]))[0]  # (N, 2)
            cells = state.world_to_cell(world)
            inside = state.in_bounds(cells)
            on_map = np.zeros(len(pts), dtype=bool)
            on_map[inside] = state.explored[cells[inside, 0], cells[inside, 1]]
            pts = pts[on_map]
        if len(pts) < cfg.min_points:
            return keep("few_points", len(pts))
        res_f = np.float32(res)
        # the windows grow with the odometry increment: slipping wheels report motion the body did not make
        grow = cfg.increment_factor
        search_xy = min(cfg.search_xy + grow * math.hypot(increment.x, increment.y), cfg.max_search_xy)
        search_yaw = min(cfg.search_yaw + grow * abs(increment.yaw), cfg.max_search_yaw)
        k = max(1, math.ceil(search_xy / res))
        # likelihood field, zero-padded by the search margin so that shifted lookups need no bounds checks
        pad = k + 2
        field = np.pad(
            np.exp(-(state.clearance.astype(np.float32) ** 2) / np.float32(2.0 * cfg.sigma**2)), pad
        )  # (H + 2 pad, W + 2 pad)
        h, w = field.shape
        flat = field.reshape(-1)
        ox, oy = state.origin[0] - pad * res, state.origin[1] - pad * res  # odom (x, y) of padded cell (0, 0)
        pts32 = pts.astype(np.float32)

        # coarse: heading steps x whole-cell shifts, nearest-cell lookups
        yaw_step = max(cfg.yaw_step, search_yaw / cfg.max_yaw_steps)
        n_yaw = max(1, math.ceil(search_yaw / yaw_step - 1e-9))
        dyaw = np.arange(-n_yaw, n_yaw + 1) * yaw_step  # (A,)
        shifts = np.arange(-k, k + 1)
        sy, sx = np.meshgrid(shifts, shifts, indexing="ij")
        sx, sy = sx.reshape(-1), sy.reshape(-1)  # (S,)
        world = _transform(pts32, predicted.x, predicted.y, predicted.yaw + dyaw)  # (A, N, 2)
        ix = np.floor((world[..., 0] - ox) / res_f).astype(np.int64)  # (A, N)
        iy = np.floor((world[..., 1] - oy) / res_f).astype(np.int64)
        base = np.clip(iy, k, h - 1 - k) * w + np.clip(ix, k, w - 1 - k)  # (A, N) clipped onto the padding
        offset = sy * w + sx  # (S,)
        score = flat[base[:, None, :] + offset[None, :, None]].mean(axis=-1)  # (A, S)
        ct, cr = cfg.translation_cost / search_xy**2, cfg.rotation_cost / search_yaw**2
        prior = np.exp(-ct * ((sx * res) ** 2 + (sy * res) ** 2)[None, :] - cr * dyaw[:, None] ** 2)
        a, s = np.unravel_index(int(np.argmax(score * prior)), score.shape)
        # fine: a quarter of the steps around the coarse best, bilinear lookups
        fyaw = dyaw[a] + np.arange(-4, 5) * (yaw_step / 4.0)  # (9,) covers +- one coarse step
        fs = np.arange(-3, 4) * (res / 4.0)
        fy, fx = np.meshgrid(fs + sy[s] * res, fs + sx[s] * res, indexing="ij")
        fx, fy = fx.reshape(-1), fy.reshape(-1)  # (49,)
        world = _transform(pts32, predicted.x, predicted.y, predicted.yaw + fyaw)  # (9, N, 2)
        gx = (world[..., 0][:, None, :] + (fx[None, :, None] - ox)) / res - 0.5  # (9, 49, N) cell coordinates
        gy = (world[..., 1][:, None, :] + (fy[None, :, None] - oy)) / res - 0.5
        fine = _bilinear(field, gx, gy).mean(axis=-1)  # (9, 49)
        fprior = np.exp(-ct * (fx**2 + fy**2)[None, :] - cr * fyaw[:, None] ** 2)
        b, t = np.unravel_index(int(np.argmax(fine * fprior)), fine.shape)
        best = float(fine[b, t])
        w0 = _transform(pts32, predicted.x, predicted.y, np.array([predicted.yaw]))[0]
        pred_score = float(_bilinear(field, (w0[:, 0] - ox) / res - 0.5, (w0[:, 1] - oy) / res - 0.5).mean())
        if best < cfg.min_score:
            return keep("poor_fit", len(pts), best, pred_score)
        if best < pred_score + cfg.min_gain:
            return keep("no_gain", len(pts), best, pred_score)
        pose = Pose2D(
            predicted.x + float(fx[t]),
            predicted.y + float(fy[t]),
            math.atan2(math.sin(predicted.yaw + fyaw[b]), math.cos(predicted.yaw + fyaw[b])),
        )
        return MatchResult(predicted, pose, True, "matched", len(pts), best, pred_score)


def _transform(pts: np.ndarray, x: float, y: float, yaw: np.ndarray) -> np.ndarray:
    """(N, 2) base points -> (A, N, 2) world points for poses (x, y, yaw[a])."""
    yaw = np.asarray(yaw, dtype=np.float64).reshape(-1, 1)  # (A, 1)
    c, s = np.cos(yaw), np.sin(yaw)
    wx = x + c * pts[None, :, 0] - s * pts[None, :, 1]
    wy = y + s * pts[None, :, 0] + c * pts[None, :, 1]
    return np.stack([wx, wy], axis=-1)


def _bilinear(field: np.ndarray, gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
    """Bilinear lookup of a zero-bordered `field` at cell-centre coordinates (gx, gy) (0 = centre of cell 0);
    coordinates beyond the border read the border (0)."""
    h, w = field.shape
    gx = np.clip(gx, 0.0, w - 1.001)
    gy = np.clip(gy, 0.0, h - 1.001)
    x0 = gx.astype(np.int64)
    y0 = gy.astype(np.int64)
    ax, ay = gx - x0, gy - y0
    flat = field.reshape(-1)
    i = y0 * w + x0
    top = flat[i] * (1.0 - ax) + flat[i + 1] * ax
    bottom = flat[i + w] * (1.0 - ax) + flat[i + w + 1] * ax
    return top * (1.0 - ay) + bottom * ay
