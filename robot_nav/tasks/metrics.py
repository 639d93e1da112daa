"""Navigation metrics as habitat-lab and VLN-CE define them, per episode and aggregated with bootstrap CIs.

Definitions (habitat-lab `habitat/tasks/nav/nav.py`, VLN-CE `habitat_extensions/measures.py`):

- `ne` (DistanceToGoal at the end): geodesic distance [m] from the final position to the nearest goal.
- `success`: 1 if the agent called STOP and `ne < radius` (strict, as in habitat-lab's Success).
  `radius` is the episode's goal radius (3 m for R2R as VLN-CE's SUCCESS_DISTANCE, 1 m for object goals).
- `spl` = success * l / max(l, p), l = geodesic start -> nearest goal measured from the first recorded
  position (habitat-lab's `_start_end_episode_distance`), p = `tl`.
- `tl` (PathLength): sum of euclidean distances between consecutive recorded positions [m].
- `osr` (OracleSuccess): 1 if the geodesic distance to the goal was `< radius` at any recorded position.
- `ndtw` = exp(-DTW(P, R) / (|R| * d_th)), d_th = 3 m; DTW over euclidean point distances between the
  agent's positions P (consecutive duplicates dropped, as VLN-CE's NDTW.update_metric does) and the
  reference path R. VLN-CE's default config uses `fastdtw` (radius 1, `TASK.NDTW.FDTW = True`); we call
  the same library (`fastdtw.fastdtw`, or its exact `fastdtw.dtw` with `MetricsConfig.exact_dtw=True`).
- `sdtw` = success * ndtw.
- `success_1m`, `spl_1m`, `osr_1m`: the same at a 1 m radius (reported alongside R2R's 3 m).
- Oracle stop (the ceiling of a perfect stop decision on the path driven): had the agent stopped at the
  recorded position closest to the goal (geodesic; the first one if several), `oracle_ne` is that distance,
  its success is `oracle_ne < radius` (= `osr`) and `oracle_spl` = osr * l / max(l, p_closest), p_closest
  the path length up to that position.
- `collisions`, `steps`: counted by the runner and passed through.

Object-goal episodes (RoboTHOR-style) have one goal per instance of the category, each a navigable point
next to the instance with radius 1 m; "distance to goal" is the minimum over those goals, so success means
STOP within 1 m (geodesic) of any instance's approach point and SPL uses the shortest geodesic to any
instance (SWPL / RoboTHOR SPL). nDTW/SDTW are not defined for them (`None`).

Aggregation: `aggregate` gives means with percentile-bootstrap 95% CIs (scipy.stats.bootstrap, seeded);
`compare_paired` gives the mean per-episode difference of two variants on the same episodes with a paired
bootstrap CI (episodes resampled jointly).

    python -c "from robot_nav.tasks.metrics import ndtw; print(ndtw([[0, 1], [1, 1]], [[0, 0], [1, 0]]))"
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from functools import lru_cache
from typing import TYPE_CHECKING, Protocol

import numpy as np
from fastdtw import dtw as _exact_dtw
from fastdtw import fastdtw as _fastdtw
from scipy.stats import bootstrap

from robot_nav.errors import ConfigError, EpisodeError
from robot_nav.scenes.navgrid import NavGrid, build_navgrid
from robot_nav.scenes.registry import resolve_spec
from robot_nav.tasks.generate import GenerationConfig

if TYPE_CHECKING:
    from robot_nav.tasks.episodes import Episode

# (N, 2) xy [m] -> (N,) geodesic distance [m] to the nearest goal (inf where unreachable).
DistanceToGoal = Callable[[np.ndarray], np.ndarray]

NDTW_THRESHOLD_M = 3.0  # [m] d_th of nDTW in VLN-CE (SUCCESS_DISTANCE)


class NavGridLike(Protocol):
    """What metrics need of `robot_nav.scenes.navgrid.NavGrid`."""

    def geodesic_field(self, goal_xy: tuple[float, float]) -> np.ndarray: ...  # (H, W) [m], inf unreachable

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray: ...  # (..., 2) [m] -> (..., 2) int (ix, iy)

    def nearest_free_cell(self, xy: np.ndarray) -> tuple[int, int] | None: ...  # (ix, iy) within snap radius


@dataclass(frozen=True)
class MetricsConfig:
    secondary_radius: float = 1.0  # [m] radius of success_1m / spl_1m / osr_1m
    ndtw_threshold: float = NDTW_THRESHOLD_M  # [m] d_th normaliser of nDTW
    exact_dtw: bool = False  # False: fastdtw radius 1 (VLN-CE default FDTW=True); True: exact DTW
    fastdtw_radius: int = 1  # [-] fastdtw search radius (VLN-CE uses the library default, 1)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.secondary_radius) and self.secondary_radius > 0):
            raise ConfigError(f"secondary_radius must be > 0 [m], got {self.secondary_radius!r}")
        if not (math.isfinite(self.ndtw_threshold) and self.ndtw_threshold > 0):
            raise ConfigError(f"ndtw_threshold must be > 0 [m], got {self.ndtw_threshold!r}")
        if self.fastdtw_radius < 1:
            raise ConfigError(f"fastdtw_radius must be >= 1, got {self.fastdtw_radius!r}")


@dataclass(frozen=True, eq=False)
class Trajectory:
    """What a runner recorded for one episode (ground-truth positions, map frame)."""

    positions: np.ndarray  # (N, 2) or (N, 3) [m]: position at reset, then after every step
    stop_called: bool  # the agent ended the episode with STOP (not by running out of steps)
    collisions: int = 0  # [-] collision events counted by the simulator
    steps: int = 0  # [-] actions taken, STOP included

    def __post_init__(self) -> None:
        p = np.asarray(self.positions, dtype=float)
        if p.ndim != 2 or p.shape[0] < 1 or p.shape[1] not in (2, 3):
            raise EpisodeError(f"trajectory.positions: must be an (N>=1, 2|3) array, got shape {p.shape}")
        if not np.all(np.isfinite(p)):
            raise EpisodeError("trajectory.positions: contains NaN or inf")
        if self.collisions < 0 or self.steps < 0:
            raise EpisodeError(
                f"trajectory: collisions/steps must be >= 0, got {self.collisions}/{self.steps}"
            )
        object.__setattr__(self, "positions", p)


@dataclass(frozen=True)
class EpisodeMetrics:
    episode_id: str
    task: str  # "r2r" | "objectnav"
    success: float  # [0/1] STOP within the goal radius
    spl: float  # [0, 1]
    ne: float  # [m] navigation error: final geodesic distance to the goal
    tl: float  # [m] trajectory length
    osr: float  # [0/1] oracle success
    ndtw: float | None  # [0, 1]; None for object-goal episodes
    sdtw: float | None  # [0, 1]; None for object-goal episodes
    success_1m: float  # [0/1] success at the secondary radius (1 m)
    spl_1m: float  # [0, 1]
    osr_1m: float  # [0/1]
    geodesic_start: float  # [m] l: geodesic start -> goal
    collisions: int  # [-]
    steps: int  # [-]
    oracle_ne: float | None = (
        None  # [m] geodesic distance at the closest recorded position (None: older records)
    )
    oracle_spl: float | None = None  # [0, 1] SPL had the agent stopped there (success there = osr)


METRIC_NAMES: tuple[str, ...] = tuple(
    f.name for f in fields(EpisodeMetrics) if f.name not in ("episode_id", "task")
)


# ----------------------------------------------------------------------------------------------------------
# Building blocks (each a definition from the papers / habitat-lab).


def _xy(points: Sequence[Sequence[float]] | np.ndarray) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise EpisodeError(f"points: must be an (N, 2|3) array, got shape {p.shape}")
    return p[:, :2]


def path_length(points: Sequence[Sequence[float]] | np.ndarray) -> float:
    """Sum of euclidean distances [m] between consecutive points (habitat-lab PathLength)."""
    p = np.asarray(points, dtype=float)
    if len(p) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def spl(success: float, shortest: float, length: float) -> float:
    """SPL of one episode (Anderson et al. 2018): S * l / max(l, p); 1 if S and l = p = 0."""
    denom = max(shortest, length)
    if denom <= 0.0:
        return float(success)
    return float(success) * shortest / denom


def dedup_consecutive(points: np.ndarray) -> np.ndarray:
    """Drop points equal to their predecessor (VLN-CE NDTW only appends a position when it changed)."""
    p = np.asarray(points, dtype=float)
    if len(p) < 2:
        return p
    keep = np.ones(len(p), dtype=bool)
    keep[1:] = np.any(p[1:] != p[:-1], axis=1)
    return p[keep]


def dtw_distance(
    path: Sequence[Sequence[float]] | np.ndarray,
    reference: Sequence[Sequence[float]] | np.ndarray,
    *,
    exact: bool = False,
    radius: int = 1,
) -> float:
    """DTW cost [m] between two point sequences with euclidean point distance (fastdtw's, as VLN-CE)."""
    p = np.asarray(path, dtype=float)
    r = np.asarray(reference, dtype=float)
    if len(p) == 0 or len(r) == 0:
        raise EpisodeError("dtw: both paths need at least one point")
    if exact:
        d, _ = _exact_dtw(p, r, dist=2)
    else:
        d, _ = _fastdtw(p, r, radius=radius, dist=2)
    return float(d)


def ndtw(
    path: Sequence[Sequence[float]] | np.ndarray,
    reference: Sequence[Sequence[float]] | np.ndarray,
    *,
    threshold: float = NDTW_THRESHOLD_M,
    exact: bool = False,
    radius: int = 1,
) -> float:
    """nDTW (Ilharco et al. 2019) = exp(-DTW(P, R) / (|R| * d_th)); P deduplicated as in VLN-CE."""
    p = dedup_consecutive(_xy(path))
    r = _xy(reference)
    return math.exp(-dtw_distance(p, r, exact=exact, radius=radius) / (len(r) * threshold))


# ----------------------------------------------------------------------------------------------------------
# One episode.


def compute_episode_metrics(
    *,
    episode_id: str,
    task: str,
    trajectory: Trajectory,
    distance_to_goal: DistanceToGoal,
    radius: float,
    reference_path: np.ndarray | None,
    config: MetricsConfig | None = None,
) -> EpisodeMetrics:
    """Metrics of one episode from the recorded positions and a geodesic distance-to-goal function.

    `distance_to_goal` maps (N, 2) positions to geodesic distances to the nearest goal; `radius` is the
    episode's success radius [m]; `reference_path` (M, 2|3) gives nDTW/SDTW (None: not defined).
    """
    cfg = config or MetricsConfig()
    if not (math.isfinite(radius) and radius > 0):
        raise EpisodeError(f"radius: must be > 0 [m], got {radius!r}")
    pos = trajectory.positions
    xy = pos[:, :2]
    d = np.asarray(distance_to_goal(xy), dtype=float).reshape(-1)
    if d.shape != (len(xy),):
        raise EpisodeError(f"distance_to_goal returned shape {d.shape}, expected ({len(xy)},)")
    l_start = float(d[0])
    if not math.isfinite(l_start):
        raise EpisodeError(f"episode {episode_id}: goal unreachable from the start position {xy[0].tolist()}")
    ne = float(d[-1])
    tl = path_length(pos)
    stop = bool(trajectory.stop_called)
    success = float(stop and ne < radius)
    success_1m = float(stop and ne < cfg.secondary_radius)
    osr = float(np.any(d < radius))
    osr_1m = float(np.any(d < cfg.secondary_radius))
    closest = int(np.argmin(np.where(np.isfinite(d), d, np.inf)))
    oracle_ne = float(d[closest])
    oracle_spl = spl(float(oracle_ne < radius), l_start, path_length(pos[: closest + 1]))
    nd: float | None = None
    sd: float | None = None
    if reference_path is not None and len(reference_path) > 0:
        nd = ndtw(
            pos, reference_path, threshold=cfg.ndtw_threshold, exact=cfg.exact_dtw, radius=cfg.fastdtw_radius
        )
        sd = success * nd
    return EpisodeMetrics(
        episode_id=str(episode_id),
        task=task,
        success=success,
        spl=spl(success, l_start, tl),
        ne=ne,
        tl=tl,
        osr=osr,
        ndtw=nd,
        sdtw=sd,
        success_1m=success_1m,
        spl_1m=spl(success_1m, l_start, tl),
        osr_1m=osr_1m,
        geodesic_start=l_start,
        collisions=int(trajectory.collisions),
        steps=int(trajectory.steps),
        oracle_ne=oracle_ne,
        oracle_spl=oracle_spl,
    )


def evaluate_episode(
    episode: Episode,
    trajectory: Trajectory,
    distance_to_goal: DistanceToGoal,
    config: MetricsConfig | None = None,
) -> EpisodeMetrics:
    """Metrics of `trajectory` on `episode` (radius from the episode's goals; nDTW only for R2R)."""
    ref = episode.reference_path_array() if episode.task == "r2r" else None
    return compute_episode_metrics(
        episode_id=episode.episode_id,
        task=episode.task,
        trajectory=trajectory,
        distance_to_goal=distance_to_goal,
        radius=episode.success_radius,
        reference_path=ref,
        config=config,
    )


def goal_distance_fn(
    navgrid: NavGridLike, goals_xy: Sequence[Sequence[float]] | np.ndarray
) -> DistanceToGoal:
    """A DistanceToGoal over a navigable grid: min over goals of the geodesic field at each position's cell.

    The fields are computed once (one `geodesic_field` per goal), so evaluating a trajectory is cheap. A
    position in a non-free cell (e.g. pressed against furniture after a collision) is snapped to the nearest
    free cell within the grid's snap radius, as habitat-lab snaps positions to the navmesh.
    """
    goals = np.asarray(goals_xy, dtype=float).reshape(-1, 2) if len(goals_xy) else np.zeros((0, 2))
    if len(goals) == 0:
        raise EpisodeError("goals: an episode needs at least one goal")
    field = np.minimum.reduce(
        [np.asarray(navgrid.geodesic_field((float(x), float(y))), float) for x, y in goals]
    )
    h, w = field.shape

    def distance(xy: np.ndarray) -> np.ndarray:
        pts = np.atleast_2d(np.asarray(xy, dtype=float))[:, :2]
        cells = np.asarray(navgrid.world_to_cell(pts)).reshape(-1, 2)  # (N, 2) (ix, iy)
        ix, iy = cells[:, 0], cells[:, 1]
        inside = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
        out = np.full(len(pts), math.inf)
        out[inside] = field[iy[inside], ix[inside]]
        for i in np.nonzero(~np.isfinite(out))[0]:
            snapped = navgrid.nearest_free_cell(pts[i])
            if snapped is not None:
                out[i] = field[snapped[1], snapped[0]]
        return out

    return distance


# ----------------------------------------------------------------------------------------------------------
# Aggregation with bootstrap confidence intervals.


def episode_bootstrap_ci(
    episodes: Sequence[np.ndarray], rng: np.random.Generator, n: int = 2000
) -> tuple[np.ndarray, np.ndarray]:
    """95 % percentile-bootstrap CI of the pooled mean of per-decision rows, resampling whole episodes.

    episodes: one (n_i, C) array per episode (decisions within an episode are not independent); returns
    (low, high), each (C,). Draws `n` resamples of len(episodes) episode indices from `rng`."""
    boots = []
    for _ in range(n):
        pick = rng.integers(0, len(episodes), len(episodes))
        boots.append(np.concatenate([episodes[i] for i in pick]).mean(axis=0))
    lo, hi = np.percentile(np.asarray(boots), [2.5, 97.5], axis=0)
    return lo, hi


@dataclass(frozen=True)
class BootstrapConfig:
    n_resamples: int = 2000  # [-] bootstrap resamples
    confidence: float = 0.95  # [-] two-sided confidence level
    seed: int = 0  # [-] RNG seed (results are reproducible)

    def __post_init__(self) -> None:
        if self.n_resamples < 10:
            raise ConfigError(f"n_resamples must be >= 10, got {self.n_resamples!r}")
        if not 0.0 < self.confidence < 1.0:
            raise ConfigError(f"confidence must be in (0, 1), got {self.confidence!r}")


@dataclass(frozen=True)
class MetricStat:
    name: str
    mean: float
    ci_low: float  # lower bound of the bootstrap CI of the mean
    ci_high: float  # upper bound
    n: int  # [-] episodes where the metric is defined


@dataclass(frozen=True)
class MetricsSummary:
    n_episodes: int
    confidence: float
    stats: tuple[MetricStat, ...]

    def get(self, name: str) -> MetricStat:
        for s in self.stats:
            if s.name == name:
                return s
        raise KeyError(f"no metric {name!r}; have {[s.name for s in self.stats]}")

    def to_dict(self) -> dict[str, object]:
        return {
            "n_episodes": self.n_episodes,
            "confidence": self.confidence,
            "metrics": {
                s.name: {"mean": s.mean, "ci_low": s.ci_low, "ci_high": s.ci_high, "n": s.n}
                for s in self.stats
            },
        }


@dataclass(frozen=True)
class PairedDifference:
    name: str
    mean_a: float
    mean_b: float
    mean_diff: float  # mean over episodes of (b - a)
    ci_low: float  # paired bootstrap CI of mean_diff
    ci_high: float
    n: int  # [-] episodes where the metric is defined for both


def _mean_ci(values: np.ndarray, cfg: BootstrapConfig, salt: int) -> tuple[float, float, float]:
    mean = float(values.mean())
    if len(values) < 2 or np.all(values == values[0]):
        return mean, mean, mean  # a constant sample: every resample has the same mean
    res = bootstrap(
        (values,),
        np.mean,
        n_resamples=cfg.n_resamples,
        confidence_level=cfg.confidence,
        method="percentile",
        vectorized=True,
        rng=np.random.default_rng([cfg.seed, salt]),
    )
    return mean, float(res.confidence_interval.low), float(res.confidence_interval.high)


def _column(metrics: Sequence[EpisodeMetrics], name: str) -> np.ndarray:
    return np.array([np.nan if getattr(m, name) is None else float(getattr(m, name)) for m in metrics])


def aggregate(metrics: Sequence[EpisodeMetrics], config: BootstrapConfig | None = None) -> MetricsSummary:
    """Mean of every metric with a percentile-bootstrap CI; metrics undefined for an episode are skipped."""
    cfg = config or BootstrapConfig()
    if not metrics:
        raise EpisodeError("aggregate: no episodes")
    stats = []
    for k, name in enumerate(METRIC_NAMES):
        col = _column(metrics, name)
        col = col[~np.isnan(col)]
        if len(col) == 0:
            stats.append(MetricStat(name, math.nan, math.nan, math.nan, 0))
            continue
        mean, lo, hi = _mean_ci(col, cfg, k)
        stats.append(MetricStat(name, mean, lo, hi, len(col)))
    return MetricsSummary(n_episodes=len(metrics), confidence=cfg.confidence, stats=tuple(stats))


def compare_paired(
    a: Sequence[EpisodeMetrics],
    b: Sequence[EpisodeMetrics],
    config: BootstrapConfig | None = None,
    names: Sequence[str] = METRIC_NAMES,
) -> tuple[PairedDifference, ...]:
    """Paired comparison of variants A and B on the same episodes: mean of (b - a) with a paired bootstrap CI.

    Episodes are matched by `episode_id`; both runs must cover exactly the same episodes.
    """
    cfg = config or BootstrapConfig()
    ia = {m.episode_id: m for m in a}
    ib = {m.episode_id: m for m in b}
    if len(ia) != len(a) or len(ib) != len(b):
        raise EpisodeError("compare_paired: duplicate episode_id in a run")
    if set(ia) != set(ib):
        only_a = sorted(set(ia) - set(ib))[:3]
        only_b = sorted(set(ib) - set(ia))[:3]
        raise EpisodeError(
            f"compare_paired: runs cover different episodes (only in a: {only_a}, only in b: {only_b})"
        )
    if not ia:
        raise EpisodeError("compare_paired: no episodes")
    ids = sorted(ia)
    ma = [ia[i] for i in ids]
    mb = [ib[i] for i in ids]
    out = []
    for k, name in enumerate(names):
        if name not in METRIC_NAMES:
            raise ConfigError(f"unknown metric {name!r}; expected one of {list(METRIC_NAMES)}")
        ca, cb = _column(ma, name), _column(mb, name)
        ok = ~(np.isnan(ca) | np.isnan(cb))
        if not ok.any():
            out.append(PairedDifference(name, math.nan, math.nan, math.nan, math.nan, math.nan, 0))
            continue
        diff = cb[ok] - ca[ok]
        mean, lo, hi = _mean_ci(diff, cfg, 1000 + k)
        out.append(
            PairedDifference(name, float(ca[ok].mean()), float(cb[ok].mean()), mean, lo, hi, int(ok.sum()))
        )
    return tuple(out)


# ---------------------------------------------------------------------------------------------- episodes
@lru_cache(maxsize=8)
def metric_grid(scene: str) -> NavGrid:
    """The navigable grid the episodes' geodesics were generated on (same radius and resolution)."""
    gen = GenerationConfig()
    return build_navgrid(resolve_spec(scene), gen.robot_radius, gen.grid_resolution)


def episode_metrics(
    episode: Episode, positions: np.ndarray, stopped: bool, collisions: int, steps: int
) -> EpisodeMetrics:
    """habitat-lab / VLN-CE metrics of ground-truth positions (N, 2) [m] on `episode`."""
    dist = goal_distance_fn(metric_grid(episode.scene_id), episode.goals_xy())
    traj = Trajectory(positions=positions, stop_called=stopped, collisions=collisions, steps=steps)
    return evaluate_episode(episode, traj, dist)
