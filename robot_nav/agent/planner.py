"""Frontier planner: frontiers (and goal targets) -> collision-free grid paths -> H feasible actions each,
re-ranked by an n-layer beam search whose scores are `S_base` plus pluggable extra terms.

Pipeline of `Planner.plan(map_state, pose, ...)`:

1. one Dijkstra from the robot's cell over the 8-connected navigable grid (`scipy.sparse.csgraph`) plus
   the "squeeze" cells (explored free cells with clearance >= `squeeze_clearance`, which opens gaps the
   mapper's inflation closes; the clearance cost keeps paths off them where there is room), with
   edge cost = length * (1 + clearance_weight * p), p = max(0, 1 - clearance / clearance_distance), so
   paths keep away from walls; a robot standing inside the inflated zone is snapped to the nearest
   navigable cell (<= `max_start_snap`);
2. seeds: per frontier the reachable member cell nearest its centroid, or, when no member cell is
   reachable (a frontier inside the inflated zone: door gaps, rays ending beside furniture), the reachable
   cell nearest the frontier within `frontier_approach` over explored free cells (so it can see it);
   per `GoalTarget` the reachable cell within its radius nearest its centre; the `max_seeds` best seeds
   by a path-cost/gain preview;
3. each seed is rolled out for H steps by a pure-pursuit unicycle controller along its path (one rollout
   per heading offset in `branch_offsets`), giving actions `Action(dx, dy, dtheta, kappa)` in the robot
   frame — each is a constant-curvature arc with v <= v_max, |omega| <= omega_max over kappa*control_dt,
   (dx, dy) its chord, so `hypot(dx, dy) <= v_max*kappa*dt` and `|dtheta| <= omega_max*kappa*dt` — and
   the odom poses x_tau predicted after each step. With `a_max` / `alpha_max` the commanded speeds change
   by at most a_max*T / alpha_max*T per step, start from the measured (odom_v, odom_omega), follow
   braking curves, and the predicted poses use the mean of the previous and commanded speeds (the
   limiter ramps between them), so x_tau is where the robot will be, not where an ideal one would;
4. beam: score all rollouts (S_base + `score_fn`), keep the top `beam_width` (K), extend each by another
   H steps per heading offset, rescore, ... for `beam_layers` (n) layers; the best final candidate wins
   and only its first action is executed (receding horizon).

S_base (higher is better), every term in metres / square metres / radians:

    S_base = w_gain * gain                        frontier: unexplored area [m^2] near the target
                                                  goal target: goal_gain * value
           - w_distance * (travelled + remaining) rollout arc length + path length left from x_end [m]
           - w_turn * sum |dtheta|                heading change of the rollout [rad]
           - w_clearance * mean_tau p(x_tau)      proximity to obstacles, p as above
           - w_offset * sum |heading offsets|     the beam's deviations from path following [rad]
           + w_persist * [target within persist_radius of the previous target]   (hysteresis)

Rollouts whose poses come closer than `robot_radius` + `clearance_margin` to an obstacle cell are dropped
(collision), except poses on the map's trail (`MapState.trail`, the odometry path already driven) while
`trail_exempt`; a robot already closer may move but not get closer (with `start_support`, "closer"
than the least clearance of the 2 x 2 cells around its position: the grid's cells are 5 cm apart, and a
robot standing near a cell boundary would otherwise count its first 2 cm of motion into the next cell as
getting closer, dropping every rollout); when that drops every rollout of a layer, the limit falls to
`collide_fallback`. With `slow_clearance` the planned forward speed also falls
with the map clearance (the limiter follows the planned speeds, so its command stream slows too).

    python -c "from robot_nav.agent.planner import PlannerConfig; print(PlannerConfig())"
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from robot_nav.errors import ConfigError
from robot_nav.mapping.mapper import MapState
from robot_nav.robot.types import Action, Pose2D

ScoreFn = Callable[[Sequence["Candidate"]], np.ndarray]  # candidates -> (K,) extra scores, added to S_base


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def _arc(v: float, w: float, T: float) -> tuple[float, float, float]:
    """(dx, dy, dtheta) in the start frame of a constant-twist (v, w) arc of duration T."""
    dth = w * T
    if abs(dth) > 1e-9:
        rad = v / w
        return rad * math.sin(dth), rad * (1.0 - math.cos(dth)), dth
    return v * T, 0.0, dth


@dataclass(frozen=True)
class PlannerLimits:
    """The robot limits the planner needs; build with `from_spec(robot_spec)` (duck-typed on RobotSpec)."""

    v_max: float  # [m/s] forward speed limit
    omega_max: float  # [rad/s] yaw-rate limit
    control_dt: float = 0.1  # [s] one control period
    a_max: float | None = None  # [m/s^2] if set, planned forward speed ramps at most this fast
    alpha_max: float | None = None  # [rad/s^2] if set, planned yaw rate ramps at most this fast
    robot_radius: float | None = None  # [m] footprint radius; overrides the mapper/planner default if set

    def __post_init__(self) -> None:
        for name in ("v_max", "omega_max", "control_dt"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"PlannerLimits.{name} must be finite and > 0, got {value!r}")
        for name in ("a_max", "alpha_max", "robot_radius"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ConfigError(f"PlannerLimits.{name} must be None or finite and > 0, got {value!r}")

    @classmethod
    def from_spec(cls, spec: object, control_dt: float = 0.1) -> PlannerLimits:
        """From any object with v_max/omega_max (optionally a_max, alpha_max, footprint_radius): RobotSpec."""
        try:
            v_max, omega_max = float(spec.v_max), float(spec.omega_max)  # type: ignore[attr-defined]
        except AttributeError as exc:
            raise ConfigError(f"robot spec {type(spec).__name__} lacks v_max/omega_max") from exc
        a_max = getattr(spec, "a_max", None)
        alpha_max = getattr(spec, "alpha_max", None)
        radius = getattr(spec, "footprint_radius", None)
        return cls(
            v_max=v_max,
            omega_max=omega_max,
            control_dt=control_dt,
            a_max=float(a_max) if a_max is not None else None,
            alpha_max=float(alpha_max) if alpha_max is not None else None,
            robot_radius=float(radius) if radius is not None else None,
        )


@dataclass(frozen=True)
class PlannerConfig:
    horizon: int = 4  # H [steps] per beam layer
    kappa: float = 2.0  # [-] duration of each planned step in control periods
    beam_width: int = 8  # K [candidates] kept after each layer
    beam_layers: int = 2  # n [layers] of expansion (total rollout n*H steps)
    branch_offsets: tuple[float, ...] = (0.0, -0.4, 0.4)  # [rad] heading offsets tried per expansion
    max_seeds: int = 12  # [targets] frontiers/goals rolled out (best by preview score)
    lookahead: float = 0.35  # [m] pure-pursuit lookahead along the path
    turn_in_place: float = 0.7  # [rad] heading error above which the robot turns on the spot
    reach_tolerance: float = 0.10  # [m] a path end closer than this counts as reached
    brake_margin: float = 0.5  # [-] fraction of a_max / alpha_max the braking curves assume
    robot_radius: float = 0.18  # [m] collision radius for rollouts (PlannerLimits.robot_radius overrides)
    clearance_distance: float = 0.45  # [m] distance to obstacles below which cost rises
    clearance_weight: float = 3.0  # [-] path-cost multiplier at zero clearance
    max_start_snap: float = 0.6  # [m] farthest the start may be snapped onto the navigable grid
    collide_fallback: float = 0.0  # [m] if every rollout comes closer than robot_radius to obstacle cells,
    #                                 those keeping this clearance are used (0: none, the robot searches)
    squeeze_clearance: float = 0.20  # [m] explored free cells this far from obstacles are traversable too
    #                                  (gaps narrower than 2 x (robot_radius + inflation)); inf: off
    squeeze_margin: float | None = 0.02  # [m] squeeze cells also need clearance >= robot_radius + this
    #                                      (a fixed 0.20 m below a 0.265 m footprint routes paths where the
    #                                      body touches door jambs); None = the fixed clearance only;
    #                                      0.02 measured on val_seen
    #                                      (benchmarks/results/closed_loop/planner_squeeze/README.md)
    clearance_margin: float = 0.04  # [m] hard margin: rollout poses closer than robot_radius + this to an
    #                                 obstacle cell are collisions (a robot starting closer may not get
    #                                 closer); 0 = the footprint radius alone
    start_support: bool = False  # True: the start clearance is the least of the 2 x 2 cells around the
    #                              position (False: its own cell). Opt-in: it halves the decisions without
    #                              a candidate but lost 3 of 6 successes on 24 val_seen R2R episodes
    #                              (benchmarks/results/no_frontier/README.md)
    trail_exempt: bool = False  # True: poses on the driven trail (MapState.trail) are never collisions (the
    #                             trail also runs past walls the body hit); False: tested like any cell
    slow_clearance: float = 0.3  # [m] if > 0, planned forward speed <= v_max * (clearance - robot_radius) /
    #                              this (at least slow_min_scale * v_max): slower where the map is tight;
    #                              0 = off. These three defaults: benchmarks/results/collisions/README.md
    slow_min_scale: float = 0.3  # [-] smallest speed fraction of the clearance slowdown
    w_gain: float = 1.0  # [1/m^2] weight of frontier exploration gain
    goal_gain: float = 6.0  # [m^2] gain of a goal target of value 1
    w_distance: float = 0.5  # [1/m] weight of travelled + remaining path length
    w_turn: float = 0.1  # [1/rad] weight of summed heading change
    w_clearance: float = 1.0  # [-] weight of mean obstacle proximity along the rollout
    w_persist: float = 1.0  # [-] bonus for keeping the previous target
    w_offset: float = 0.3  # [1/rad] cost of the beam's heading offsets (sum of |offset| over layers)
    persist_radius: float = 0.5  # [m] targets this close to the previous one count as the same
    blocked_radius: float = 0.6  # [m] targets this close to a blocked point are skipped
    frontier_approach: float = 0.75  # [m] a frontier with no reachable cell is approached from a reachable
    #                                  cell this close to it (frontiers may lie in the inflated zone)

    def __post_init__(self) -> None:
        for name in ("horizon", "beam_width", "beam_layers", "max_seeds"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ConfigError(f"PlannerConfig.{name} must be an int >= 1, got {value!r}")
        for name in (
            "kappa",
            "lookahead",
            "turn_in_place",
            "reach_tolerance",
            "clearance_distance",
            "brake_margin",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"PlannerConfig.{name} must be finite and > 0, got {value!r}")
        for name in (
            "robot_radius",
            "clearance_weight",
            "max_start_snap",
            "collide_fallback",
            "w_gain",
            "goal_gain",
            "w_distance",
            "w_turn",
            "w_clearance",
            "w_persist",
            "w_offset",
            "persist_radius",
            "blocked_radius",
            "frontier_approach",
            "clearance_margin",
            "slow_clearance",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"PlannerConfig.{name} must be finite and >= 0, got {value!r}")
        if self.squeeze_margin is not None and not (
            math.isfinite(self.squeeze_margin) and self.squeeze_margin >= 0
        ):
            raise ConfigError(
                f"PlannerConfig.squeeze_margin must be None or finite >= 0, got {self.squeeze_margin!r}"
            )
        if not (0.0 <= self.slow_min_scale <= 1.0):
            raise ConfigError(f"PlannerConfig.slow_min_scale must be in [0, 1], got {self.slow_min_scale!r}")
        if not (self.squeeze_clearance >= 0):  # inf allowed (off); NaN fails
            raise ConfigError(f"PlannerConfig.squeeze_clearance must be >= 0, got {self.squeeze_clearance!r}")
        if not self.branch_offsets or not all(math.isfinite(o) for o in self.branch_offsets):
            raise ConfigError(
                f"PlannerConfig.branch_offsets must be non-empty and finite, got {self.branch_offsets}"
            )


@dataclass(frozen=True)
class GoalTarget:
    """A goal estimate the planner should also plan to (e.g. a grounded landmark or a value peak)."""

    xy: tuple[float, float]  # [m] odom
    value: float = 1.0  # [-] in [0, 1]; scales the goal's gain
    radius: float = 0.5  # [m] any navigable cell this close to xy counts as the goal region


@dataclass(frozen=True, eq=False)
class Candidate:
    """One candidate motion: n*H actions, the poses they reach, and the grid path they follow."""

    actions: tuple[Action, ...]  # n*H actions in the robot frame at the time of each step
    poses: np.ndarray  # (n*H, 3) odom (x, y, yaw) after each action (x_tau)
    path: np.ndarray  # (P, 2) odom (x, y) grid path from the robot to the target
    target: tuple[float, float]  # [m] odom path end
    S_base: float  # planner-native score (see module docstring)
    frontier_id: int | None  # MapState.frontiers index, None for goal targets
    is_goal: bool = False  # True when the target is a GoalTarget
    offsets: tuple[float, ...] = ()  # [rad] heading offset used in each beam layer

    @property
    def first_action(self) -> Action:
        return self.actions[0]


@dataclass(frozen=True, eq=False)
class PlanResult:
    candidates: tuple[Candidate, ...]  # final-layer candidates, best first
    base_scores: np.ndarray  # (K,) S_base
    extra_scores: np.ndarray  # (K,) score_fn output (zeros without a hook)
    total_scores: np.ndarray  # (K,) S_base + extra, descending
    n_seeds: int  # reachable targets rolled out
    n_scored: int  # candidates scored over all layers

    @property
    def best(self) -> Candidate | None:
        return self.candidates[0] if self.candidates else None


@dataclass(frozen=True, eq=False)
class _Seed:
    path: np.ndarray  # (P, 2)
    cum: np.ndarray  # (P,) arc length along path
    face: tuple[float, float]  # point to face once the path end is reached
    gain: float  # [m^2]
    frontier_id: int | None
    is_goal: bool
    persist: bool


@dataclass(frozen=True, eq=False)
class _Rollout:
    seed: _Seed
    actions: tuple[Action, ...]
    poses: np.ndarray  # (T, 3)
    v_end: float  # [m/s]
    w_end: float  # [rad/s]
    travelled: float  # [m]
    turn: float  # [rad]
    offsets: tuple[float, ...]
    progress: int  # index of the nearest path point after the last step
    collided: bool = False
    prox: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (T,) obstacle proximity


_NEIGHBOURS = ((0, 1), (1, 0), (1, 1), (1, -1))  # each undirected 8-neighbour edge once


def support_min(state: MapState, grid: np.ndarray, xy: np.ndarray, fill: float = 0.0) -> float:
    """Least value of `grid` over the 2 x 2 cells whose centres surround the odom point `xy` (the cells a
    bilinear lookup would blend; `fill` for cells outside the map)."""
    fx = (float(xy[0]) - state.origin[0]) / state.resolution - 0.5
    fy = (float(xy[1]) - state.origin[1]) / state.resolution - 0.5
    ix, iy = math.floor(fx), math.floor(fy)
    h, w = grid.shape[:2]
    vals = [
        float(grid[y, x]) if 0 <= y < h and 0 <= x < w else fill for y in (iy, iy + 1) for x in (ix, ix + 1)
    ]
    return min(vals)


class Planner:
    def __init__(self, config: PlannerConfig | None = None, limits: PlannerLimits | None = None) -> None:
        self.config = config or PlannerConfig()
        self.limits = limits or PlannerLimits(v_max=0.5, omega_max=1.5)
        self.robot_radius = (
            self.limits.robot_radius if self.limits.robot_radius is not None else self.config.robot_radius
        )

    # ---------------------------------------------------------------------------------------- search
    def shortest_paths(
        self, state: MapState, start_xy: tuple[float, float]
    ) -> tuple[np.ndarray, np.ndarray, tuple[int, int, int, int], int] | None:
        """Dijkstra from the (snapped) start cell over the navigable grid, cropped to its bounding box.

        Returns (dist (h, w) [m-equivalent], predecessors (h*w,), crop (y0, y1, x0, x1), start index),
        or None when no navigable cell is within `max_start_snap` of the start.
        """
        cfg = self.config
        nav = state.navigable
        if math.isfinite(cfg.squeeze_clearance):
            squeeze = cfg.squeeze_clearance
            if cfg.squeeze_margin is not None:
                squeeze = max(squeeze, self.robot_radius + cfg.squeeze_margin)
            nav = nav | (state.explored & ~state.obstacle & (state.clearance >= squeeze - 1e-6))
        ys, xs = np.nonzero(nav)
        if len(ys) == 0:
            return None
        y0, y1 = int(ys.min()), int(ys.max()) + 1
        x0, x1 = int(xs.min()), int(xs.max()) + 1
        sub = nav[y0:y1, x0:x1]
        h, w = sub.shape
        start_cell = state.world_to_cell(np.array(start_xy))
        sy, sx = int(start_cell[0]) - y0, int(start_cell[1]) - x0
        if not (0 <= sy < h and 0 <= sx < w and sub[sy, sx]):
            d2 = (ys - y0 - sy) ** 2 + (xs - x0 - sx) ** 2
            k = int(np.argmin(d2))
            if math.sqrt(d2[k]) * state.resolution > cfg.max_start_snap:
                return None
            sy, sx = int(ys[k]) - y0, int(xs[k]) - x0
        clear = state.clearance[y0:y1, x0:x1].astype(np.float64)
        pen = 1.0 + cfg.clearance_weight * np.clip(1.0 - clear / cfg.clearance_distance, 0.0, 1.0)
        idx = np.arange(h * w).reshape(h, w)
        rows, cols, wts = [], [], []
        for dy, dx in _NEIGHBOURS:
            ya, yb = 0, h - dy
            xa, xb = max(0, -dx), w - max(0, dx)
            a = (slice(ya, yb), slice(xa, xb))
            b = (slice(ya + dy, yb + dy), slice(xa + dx, xb + dx))
            both = sub[a] & sub[b]
            length = state.resolution * math.hypot(dx, dy)
            rows.append(idx[a][both])
            cols.append(idx[b][both])
            wts.append(length * 0.5 * (pen[a][both] + pen[b][both]))
        graph = coo_matrix(
            (np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))), shape=(h * w, h * w)
        ).tocsr()
        start = sy * w + sx
        dist, pred = dijkstra(graph, directed=False, indices=start, return_predecessors=True)
        return dist.reshape(h, w), pred, (y0, y1, x0, x1), start

    @staticmethod
    def _trace(pred: np.ndarray, end: int, start: int) -> list[int]:
        out = [end]
        while out[-1] != start:
            p = int(pred[out[-1]])
            if p < 0:
                break
            out.append(p)
        return out[::-1]

    def _approach_cell(
        self, state: MapState, cells: np.ndarray, dist: np.ndarray, y0: int, x0: int
    ) -> tuple[int, int] | None:
        """The reachable cell (finite `dist`, whose crop starts at map cell (y0, x0)) nearest the frontier
        `cells` (N, 2) [iy, ix] of the map, walking at most `frontier_approach` over explored free cells
        (4-connected, so neither walls nor 8-connected wall lines are crossed: the robot must see the
        frontier from there); ties go to the shorter path. Returns crop indices, or None."""
        r = math.ceil(self.config.frontier_approach / state.resolution)
        H, W = state.shape
        ya, yb = max(int(cells[:, 0].min()) - r, 0), min(int(cells[:, 0].max()) + r + 1, H)
        xa, xb = max(int(cells[:, 1].min()) - r, 0), min(int(cells[:, 1].max()) + r + 1, W)
        # the path costs of the map window [ya:yb, xa:xb] (inf outside the search crop)
        h, w = dist.shape
        win = np.full((yb - ya, xb - xa), np.inf)
        cy0, cy1 = max(ya, y0), min(yb, y0 + h)
        cx0, cx1 = max(xa, x0), min(xb, x0 + w)
        if cy0 >= cy1 or cx0 >= cx1:
            return None
        win[cy0 - ya : cy1 - ya, cx0 - xa : cx1 - xa] = dist[cy0 - y0 : cy1 - y0, cx0 - x0 : cx1 - x0]
        reach = np.isfinite(win)
        if not reach.any():
            return None
        sl = (slice(ya, yb), slice(xa, xb))
        free = (state.explored[sl] & ~state.obstacle[sl]).astype(np.uint8)
        cur = np.zeros(win.shape, np.uint8)
        cur[cells[:, 0] - ya, cells[:, 1] - xa] = 1
        cross = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
        for _ in range(r + 1):
            hit = cur.astype(bool) & reach
            if hit.any():
                k = int(np.argmin(np.where(hit, win, np.inf)))
                return ya + k // win.shape[1] - y0, xa + k % win.shape[1] - x0
            grown = cv2.dilate(cur, cross) & free
            if np.array_equal(grown, cur):
                return None
            cur = grown
        return None

    def _seeds(
        self,
        state: MapState,
        pose: Pose2D,
        goals: Sequence[GoalTarget],
        previous_target: tuple[float, float] | None,
        blocked: Sequence[tuple[float, float]] = (),
    ) -> list[_Seed]:
        cfg = self.config
        found = self.shortest_paths(state, (pose.x, pose.y))
        if found is None:
            return []
        dist, pred, (y0, _y1, x0, _x1), start = found
        h, w = dist.shape
        raw: list[tuple[float, int, tuple[float, float], float, int | None, bool]] = []
        for f in state.frontiers:
            cy, cx = f.cells[:, 0] - y0, f.cells[:, 1] - x0
            inside = (cy >= 0) & (cy < h) & (cx >= 0) & (cx < w)
            cy, cx = cy[inside], cx[inside]
            d = dist[cy, cx] if len(cy) else np.zeros(0)
            ok = np.isfinite(d)
            if not ok.any():
                approach = self._approach_cell(state, f.cells, dist, y0, x0)
                if approach is not None:
                    ay, ax = approach
                    raw.append((float(dist[ay, ax]), int(ay * w + ax), f.centroid, f.gain, f.id, False))
                continue
            cy, cx, d = cy[ok], cx[ok], d[ok]
            fy = (f.centroid[1] - state.origin[1]) / state.resolution - 0.5 - y0
            fx = (f.centroid[0] - state.origin[0]) / state.resolution - 0.5 - x0
            k = int(np.argmin((cy - fy) ** 2 + (cx - fx) ** 2))
            raw.append((float(d[k]), int(cy[k] * w + cx[k]), f.centroid, f.gain, f.id, False))
        for g in goals:
            gc = state.world_to_cell(np.array(g.xy))
            rad = max(math.ceil(g.radius / state.resolution), 0)
            ya, yb = max(int(gc[0]) - rad - y0, 0), min(int(gc[0]) + rad + 1 - y0, h)
            xa, xb = max(int(gc[1]) - rad - x0, 0), min(int(gc[1]) + rad + 1 - x0, w)
            if ya >= yb or xa >= xb:
                continue
            win = dist[ya:yb, xa:xb]
            gy, gx = np.mgrid[ya:yb, xa:xb]
            near = ((gy - (int(gc[0]) - y0)) ** 2 + (gx - (int(gc[1]) - x0)) ** 2) <= rad * rad
            cand = np.where(near & np.isfinite(win), win, np.inf)
            if not np.isfinite(cand).any():
                continue
            k = int(np.argmin(cand))
            raw.append(
                (
                    float(cand.flat[k]),
                    int(gy.flat[k] * w + gx.flat[k]),
                    g.xy,
                    cfg.goal_gain * g.value,
                    None,
                    True,
                )
            )
        if blocked and raw:
            ends = np.array([[e // w + y0, e % w + x0] for _, e, _, _, _, _ in raw])
            end_xy = state.cell_to_world(ends)  # (N, 2)
            bl = np.asarray(blocked, dtype=np.float64).reshape(-1, 2)
            d_bl = np.hypot(end_xy[:, None, 0] - bl[None, :, 0], end_xy[:, None, 1] - bl[None, :, 1])
            keep = d_bl.min(axis=1) > cfg.blocked_radius
            raw = [r for r, k in zip(raw, keep, strict=True) if k]
        if not raw:
            return []
        preview = [cfg.w_gain * gain - cfg.w_distance * d for d, _, _, gain, _, _ in raw]
        order = np.argsort(preview)[::-1][: cfg.max_seeds]
        seeds: list[_Seed] = []
        for i in order:
            _, end, face, gain, fid, is_goal = raw[int(i)]
            cells = np.array(self._trace(pred, end, start))
            iy, ix = cells // w + y0, cells % w + x0
            path = state.cell_to_world(np.stack([iy, ix], axis=-1))
            path = np.vstack([[pose.x, pose.y], path])
            cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
            persist = (
                previous_target is not None and math.dist(path[-1], previous_target) <= cfg.persist_radius
            )
            seeds.append(_Seed(path, cum, face, gain, fid, is_goal, persist))
        return seeds

    # --------------------------------------------------------------------------------------- rollout
    def _rollout(
        self,
        seed: _Seed,
        start: np.ndarray,
        v0: float,
        w0: float,
        progress: int,
        offset: float,
        steps: int,
        state: MapState | None = None,
    ) -> tuple[list[Action], np.ndarray, float, float, float, float, int]:
        """Pure pursuit from `start` with speed (v0, w0); returns actions, poses, v_end, w_end, length, turn,
        path progress index. Speeds ramp by at most a_max*T / alpha_max*T per step (when the limits give
        them) and follow braking curves v <= sqrt(2 b a_max d), |w| <= sqrt(2 b alpha_max |err|)
        (b = brake_margin), so the commanded motion is one the limiter can actually follow. With
        `slow_clearance` > 0 and a `state`, the forward speed is also capped by the map clearance at the
        pose the step starts from."""
        cfg, lim = self.config, self.limits
        slow = cfg.slow_clearance > 0 and state is not None
        T = cfg.kappa * lim.control_dt
        x, y, yaw = float(start[0]), float(start[1]), float(start[2])
        v_prev, w_prev = v0, w0
        actions: list[Action] = []
        poses = np.zeros((steps, 3))
        travelled = turn = 0.0
        path, cum = seed.path, seed.cum
        for k in range(steps):
            # closest path point at or after the current progress (monotone)
            window = path[progress : progress + 40]
            progress += int(np.argmin(np.hypot(window[:, 0] - x, window[:, 1] - y)))
            remaining = cum[-1] - cum[progress] + math.hypot(path[progress, 0] - x, path[progress, 1] - y)
            if remaining > cfg.reach_tolerance:
                s_goal = cum[progress] + cfg.lookahead
                j = min(int(np.searchsorted(cum, s_goal)), len(path) - 1)
                tx, ty = path[j]
                desired = math.atan2(ty - y, tx - x) + offset
                err = _wrap(desired - yaw)
                v = 0.0 if abs(err) > cfg.turn_in_place else lim.v_max * math.cos(err)
                v = min(v, remaining / T)
                if slow:
                    assert state is not None
                    c = float(state.sample(state.clearance, np.array([x, y]), fill=1e6))
                    frac = (c - self.robot_radius) / cfg.slow_clearance
                    v = min(v, lim.v_max * min(1.0, max(cfg.slow_min_scale, frac)))
                if lim.a_max is not None:  # brake for the distance left after this step's ramp
                    left = max(remaining - 0.5 * v_prev * T, 0.0)
                    v = min(v, math.sqrt(2.0 * cfg.brake_margin * lim.a_max * left))
            else:  # at the target: face the frontier / goal
                desired = math.atan2(seed.face[1] - y, seed.face[0] - x) + offset
                err = _wrap(desired - yaw) if math.dist(seed.face, (x, y)) > 1e-6 else 0.0
                v = 0.0
            if lim.alpha_max is not None:  # heading error left after this step's ramp, then a braking curve
                err = err - 0.5 * w_prev * T
                w = min(
                    lim.omega_max, abs(err) / T, math.sqrt(2.0 * cfg.brake_margin * lim.alpha_max * abs(err))
                )
            else:
                w = min(lim.omega_max, abs(err) / T)
            w = math.copysign(w, err)
            if lim.a_max is not None:
                v = min(max(v, v_prev - lim.a_max * T), v_prev + lim.a_max * T)
            if lim.alpha_max is not None:
                w = min(max(w, w_prev - lim.alpha_max * T), w_prev + lim.alpha_max * T)
            v = min(max(v, 0.0), lim.v_max)
            w = min(max(w, -lim.omega_max), lim.omega_max)
            actions.append(Action(*_arc(v, w, T), cfg.kappa))
            # predicted motion: with acceleration limits the limiter ramps from the previous speeds to the
            # commanded ones over the step (modelled as the mean); without them the command is executed
            v_m = 0.5 * (v_prev + v) if lim.a_max is not None else v
            w_m = 0.5 * (w_prev + w) if lim.alpha_max is not None else w
            dxl, dyl, dth = _arc(v_m, w_m, T)
            c, s = math.cos(yaw), math.sin(yaw)
            x, y = x + c * dxl - s * dyl, y + s * dxl + c * dyl
            yaw = _wrap(yaw + dth)
            poses[k] = (x, y, yaw)
            travelled += v_m * T
            turn += abs(dth)
            v_prev, w_prev = v, w
        return actions, poses, v_prev, w_prev, travelled, turn, progress

    def _expand(
        self,
        state: MapState,
        parent: _Rollout | None,
        seed: _Seed,
        start: np.ndarray,
        v0: float,
        w0: float,
        offset: float,
        collide_below: float,
    ) -> _Rollout:
        steps = self.config.horizon
        if parent is None:
            acts, poses, v_end, w_end, trav, turn, prog = self._rollout(
                seed, start, v0, w0, 0, offset, steps, state
            )
            base = (tuple(acts), poses, trav, turn, (offset,))
        else:
            acts, poses, v_end, w_end, trav, turn, prog = self._rollout(
                seed, parent.poses[-1], parent.v_end, parent.w_end, parent.progress, offset, steps, state
            )
            base = (
                parent.actions + tuple(acts),
                np.vstack([parent.poses, poses]),
                parent.travelled + trav,
                parent.turn + turn,
                (*parent.offsets, offset),
            )
        all_poses = base[1]
        clear = state.sample(state.clearance, all_poses[:, :2], fill=1e6)
        # colliding = inside the footprint of an obstacle cell, unless already there and not getting closer
        too_close = clear < collide_below
        if (
            self.config.trail_exempt and state.trail is not None and too_close.any()
        ):  # driven path: no collision
            too_close &= state.sample(state.trail, all_poses[:, :2], fill=0.0) < 0.5
        collided = bool(np.any(too_close))
        prox = np.clip(1.0 - clear / self.config.clearance_distance, 0.0, 1.0)
        return _Rollout(
            seed, base[0], all_poses, v_end, w_end, base[2], base[3], base[4], prog, collided, prox
        )

    def _score_base(self, r: _Rollout) -> float:
        cfg = self.config
        seed = r.seed
        x, y = r.poses[-1, 0], r.poses[-1, 1]
        p = seed.path[r.progress]
        remaining = seed.cum[-1] - seed.cum[r.progress] + math.hypot(p[0] - x, p[1] - y)
        return float(
            cfg.w_gain * seed.gain
            - cfg.w_distance * (r.travelled + remaining)
            - cfg.w_turn * r.turn
            - cfg.w_clearance * float(r.prox.mean())
            - cfg.w_offset * float(np.abs(r.offsets).sum())
            + (cfg.w_persist if seed.persist else 0.0)
        )

    @staticmethod
    def _candidate(r: _Rollout, s_base: float) -> Candidate:
        return Candidate(
            actions=r.actions,
            poses=r.poses,
            path=r.seed.path,
            target=(float(r.seed.path[-1, 0]), float(r.seed.path[-1, 1])),
            S_base=s_base,
            frontier_id=r.seed.frontier_id,
            is_goal=r.seed.is_goal,
            offsets=r.offsets,
        )

    def extend(self, candidate: Candidate, steps: int) -> Candidate:
        """`candidate` continued by `steps` more pure-pursuit actions along its own grid path (heading
        offset 0, from its last pose and last commanded speeds; no collision check, S_base unchanged): what
        the next beam layer's offset-0 child would do. The imagination term uses it to imagine a first-layer
        candidate as far as the final layer reaches."""
        if steps < 1 or len(candidate.poses) == 0 or len(candidate.path) == 0:
            return candidate
        T = self.config.kappa * self.limits.control_dt
        last = candidate.actions[-1]
        chord, dth = math.hypot(last.dx, last.dy), last.dtheta
        arc = chord * (0.5 * dth / math.sin(0.5 * dth)) if abs(dth) > 1e-6 else chord
        path = np.asarray(candidate.path, dtype=np.float64).reshape(-1, 2)
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
        start = np.asarray(candidate.poses[-1], dtype=np.float64)
        progress = int(np.argmin(np.hypot(path[:, 0] - start[0], path[:, 1] - start[1])))
        seed = _Seed(path, cum, candidate.target, 0.0, candidate.frontier_id, candidate.is_goal, False)
        acts, poses, *_ = self._rollout(seed, start, arc / T, dth / T, progress, 0.0, steps)
        return dataclasses.replace(
            candidate,
            actions=candidate.actions + tuple(acts),
            poses=np.vstack([candidate.poses, poses]),
            offsets=(*candidate.offsets, 0.0),
        )

    # ------------------------------------------------------------------------------------------ plan
    def plan(
        self,
        state: MapState,
        pose: Pose2D | None = None,
        goals: Sequence[GoalTarget] = (),
        score_fn: ScoreFn | None = None,
        previous_target: tuple[float, float] | None = None,
        v0: float = 0.0,
        blocked: Sequence[tuple[float, float]] = (),
        w0: float = 0.0,
    ) -> PlanResult:
        """Beam search over candidate motions; `pose` defaults to the snapshot's odom pose.

        `goals`: extra targets (grounded goal, value peaks); `score_fn`: the fusion hook (extra scores added
        to S_base); `previous_target`: the last chosen target (hysteresis bonus); `v0` [m/s], `w0`
        [rad/s]: current forward speed and yaw rate (start of the ramps); `blocked`: odom points whose
        targets within `blocked_radius` are skipped (the agent's give-up list).
        """
        cfg = self.config
        pose = pose or state.pose
        seeds = self._seeds(state, pose, goals, previous_target, blocked)
        start = np.array([pose.x, pose.y, pose.yaw])
        beam: list[tuple[_Rollout, float, float]] = []
        # colliding = closer to an obstacle cell than the footprint radius; a robot already that close may
        # move but not get closer
        start_clear = float(state.sample(state.clearance, start[None, :2], fill=1e6)[0])
        if cfg.start_support:
            start_clear = min(start_clear, support_min(state, state.clearance, start[:2], fill=1e6))
        collide_below = min(self.robot_radius + cfg.clearance_margin, start_clear - 1e-6)
        n_scored = 0
        empty = np.zeros(0)
        # when every rollout of a layer comes too close (a robot squeezing through a gap whose walls are
        # smeared by drift), those keeping `collide_fallback` are used rather than none
        fallback = min(cfg.collide_fallback, collide_below)
        for layer in range(cfg.beam_layers):
            expanded: list[_Rollout] = []
            parents: list[_Rollout | None] = [None] if layer == 0 else [b[0] for b in beam]
            use_fallback = 0.0 < cfg.collide_fallback and fallback < collide_below
            for limit in (collide_below, fallback) if use_fallback else (collide_below,):
                for parent in parents:
                    for seed in seeds if parent is None else [parent.seed]:
                        for off in cfg.branch_offsets:
                            r = self._expand(state, parent, seed, start, max(v0, 0.0), w0, off, limit)
                            if not r.collided:
                                expanded.append(r)
                if expanded:
                    collide_below = limit
                    break
            if not expanded:
                beam = []
                break
            base = np.array([self._score_base(r) for r in expanded])
            cands = [self._candidate(r, s) for r, s in zip(expanded, base, strict=True)]
            extra = np.zeros(len(cands))
            if score_fn is not None:
                extra = np.asarray(score_fn(cands), dtype=np.float64).reshape(-1)
                if extra.shape != (len(cands),) or not np.all(np.isfinite(extra)):
                    raise ValueError(
                        f"score_fn must return {len(cands)} finite scores, got shape {extra.shape}"
                    )
            n_scored += len(cands)
            total = base + extra
            order = np.argsort(-total, kind="stable")[: cfg.beam_width]
            beam = [(expanded[i], float(base[i]), float(extra[i])) for i in order]
            last_cands = [cands[i] for i in order]
        if not beam:
            return PlanResult((), empty, empty, empty, len(seeds), n_scored)
        base_s = np.array([b[1] for b in beam])
        extra_s = np.array([b[2] for b in beam])
        return PlanResult(tuple(last_cands), base_s, extra_s, base_s + extra_s, len(seeds), n_scored)
