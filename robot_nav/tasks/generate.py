"""Episode generation: R2R-style and object-goal episodes per scene, and whole splits from the scene registry.

R2R-style: the goal is a navigable cell of the scene's largest free component; the start is a cell whose
geodesic distance to it is near a target drawn from R2R's path-length distribution (log-normal fitted to
R2R val_unseen: median 9.2 m, mean 9.5 m), clipped to [min_geodesic, max_geodesic] = [5, 20] m; the start
heading is uniform. The reference path is the geodesic shortest path (NavGrid.shortest_path) resampled
every `path_step` = 0.25 m (VLN-CE's ground-truth locations are 0.25 m steps); the instruction is generated
from it (robot_nav.tasks.instructions). Goal radius 3 m.

Object-goal (RoboTHOR-style): a category present in the scene; one goal per instance at the navigable cell
nearest to the instance's footprint (within `approach_max_dist`), radius 1 m; the instruction is "find the
<category>"; the start's geodesic distance to the nearest instance is in [objectnav_min_geodesic,
max_geodesic]. Every goal of every episode is reachable from its start (asserted on the grid).

Determinism: each scene's episodes come from `np.random.default_rng([seed, split, crc32(scene name)])`, so a
scene's episodes do not depend on which other scenes are in the split. val_seen uses the train scenes with
a different stream than train.

    robot-nav episodes generate --split val_unseen --per-scene 10 --out /tmp/val_unseen.json.gz
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from robot_nav.errors import ConfigError, EpisodeError, SceneError
from robot_nav.scenes.navgrid import NavGrid, build_navgrid
from robot_nav.scenes.spec import SPLITS, SceneObject, SceneSpec
from robot_nav.tasks.episodes import (
    OBJECTNAV_GOAL_RADIUS_M,
    R2R_GOAL_RADIUS_M,
    Episode,
    EpisodeInfo,
    EpisodeSet,
    Goal,
    Instruction,
    yaw_to_quaternion,
)
from robot_nav.tasks.geometry import cumulative_length, footprint_distance, resample_polyline
from robot_nav.tasks.instructions import InstructionConfig, generate_instruction, objectnav_instruction

# log-normal fit of R2R val_unseen path lengths: mean(log d) = 2.214, std(log d) = 0.274
R2R_LOG_DISTANCE_MEAN = 2.214
R2R_LOG_DISTANCE_STD = 0.274
_SPLIT_CODE = {s: i for i, s in enumerate(SPLITS)}
# [m] footprint radius the episodes are generated (and should be scored) for: covers rn_diffbot (0.265 m,
# robot_nav.robot.load_robot_spec().footprint_radius) and TurtleBot3 (smaller); tested.
EPISODE_ROBOT_RADIUS_M = 0.27
GOAL_DRAWS = 6  # [-] goals tried per R2R-style episode for one whose start can match the target distance
# Categories that make poor object goals (flat, hung on walls, or structural).
OBJECTNAV_EXCLUDED: frozenset[str] = frozenset(
    {"rug", "painting", "door_mat", "mirror", "curtain", "counter"}
)


@dataclass(frozen=True)
class GenerationConfig:
    episodes_per_scene: int = 10  # [-] R2R-style episodes per scene
    objectnav_per_scene: int = 3  # [-] object-goal episodes per scene
    seed: int = 0  # [-] base seed of the split
    min_geodesic: float = 5.0  # [m] R2R-style start-goal geodesic range (R2R: 5-20 m)
    max_geodesic: float = 20.0  # [m]
    objectnav_min_geodesic: float = 3.0  # [m] minimum start -> nearest instance geodesic
    goal_radius: float = R2R_GOAL_RADIUS_M  # [m] R2R success radius
    objectnav_radius: float = OBJECTNAV_GOAL_RADIUS_M  # [m] object-goal success radius
    path_step: float = 0.25  # [m] reference path resampling step
    robot_radius: float = EPISODE_ROBOT_RADIUS_M  # [m] navigable-grid dilation (robot footprint radius)
    grid_resolution: float = 0.05  # [m/cell]
    approach_max_dist: float = 0.8  # [m] an instance's goal cell must be this close to its footprint
    max_tries: int = 60  # [-] goal draws per episode before the scene is given up for that episode
    instruction: InstructionConfig = field(default_factory=InstructionConfig)

    def __post_init__(self) -> None:
        if self.episodes_per_scene < 0 or self.objectnav_per_scene < 0:
            raise ConfigError(
                f"episodes_per_scene/objectnav_per_scene must be >= 0, got "
                f"{self.episodes_per_scene}/{self.objectnav_per_scene}"
            )
        if not 0 < self.min_geodesic < self.max_geodesic:
            raise ConfigError(
                f"need 0 < min_geodesic < max_geodesic, got {self.min_geodesic}, {self.max_geodesic}"
            )
        if not 0 < self.objectnav_min_geodesic < self.max_geodesic:
            raise ConfigError(
                f"objectnav_min_geodesic must be in (0, max_geodesic), got {self.objectnav_min_geodesic}"
            )
        for name in ("goal_radius", "objectnav_radius", "path_step", "grid_resolution", "approach_max_dist"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be > 0, got {v!r}")
        if not (math.isfinite(self.robot_radius) and self.robot_radius >= 0):
            raise ConfigError(f"robot_radius must be >= 0 [m], got {self.robot_radius!r}")
        if self.max_tries < 1:
            raise ConfigError(f"max_tries must be >= 1, got {self.max_tries}")


def scene_rng(seed: int, split: str, scene_name: str) -> np.random.Generator:
    """The RNG of one scene's episodes in one split (independent of the other scenes)."""
    return np.random.default_rng([int(seed), _SPLIT_CODE.get(split, 99), zlib.crc32(scene_name.encode())])


class _SceneSampler:
    """Navigable cells of one scene's largest component, with geodesic fields."""

    def __init__(self, spec: SceneSpec, cfg: GenerationConfig) -> None:
        self.spec = spec
        self.cfg = cfg
        self.grid: NavGrid = build_navgrid(spec, cfg.robot_radius, cfg.grid_resolution)
        mask = self.grid.largest_component()
        self.cells = np.argwhere(mask)  # (K, 2) (iy, ix)
        if len(self.cells) == 0:
            raise SceneError(f"scene {spec.name!r}: no navigable cell for robot radius {cfg.robot_radius} m")
        self.mask = mask

    def xy(self, iy: int, ix: int) -> tuple[float, float]:
        x, y = self.grid.cell_to_world((ix, iy))
        return float(x), float(y)

    def random_cell(self, rng: np.random.Generator) -> tuple[int, int]:
        iy, ix = self.cells[int(rng.integers(len(self.cells)))]
        return int(iy), int(ix)

    def field(self, goal_xy: tuple[float, float]) -> np.ndarray:
        return self.grid.geodesic_field(goal_xy)

    def gap(self, fld: np.ndarray, lo: float, hi: float, target: float) -> float | None:
        """[m] how close the geodesic values in [lo, hi] come to `target` (None: no value in range)."""
        vals = fld[self.cells[:, 0], self.cells[:, 1]]
        ok = np.isfinite(vals) & (vals >= lo) & (vals <= hi)
        return float(np.min(np.abs(vals[ok] - target))) if ok.any() else None

    def pick_start(
        self, fld: np.ndarray, lo: float, hi: float, target: float | None, rng: np.random.Generator
    ) -> tuple[int, int] | None:
        """A cell of the component whose geodesic value is in [lo, hi], near `target` if given."""
        vals = fld[self.cells[:, 0], self.cells[:, 1]]
        ok = np.isfinite(vals) & (vals >= lo) & (vals <= hi)
        if not ok.any():
            return None
        idx = np.nonzero(ok)[0]
        if target is not None:
            near = idx[np.abs(vals[idx] - target) <= 0.5]
            if len(near) == 0:  # target beyond what this goal offers: take the closest available values
                order = np.argsort(np.abs(vals[idx] - target))
                near = idx[order[: max(1, len(order) // 20)]]
            idx = near
        iy, ix = self.cells[int(idx[int(rng.integers(len(idx)))])]
        return int(iy), int(ix)

    def approach_cell(self, obj: SceneObject) -> tuple[float, float] | None:
        """The navigable cell (largest component) nearest to `obj`'s footprint, within approach_max_dist."""
        g = self.grid
        reach = max(obj.size[0], obj.size[1]) / 2 + self.cfg.approach_max_dist
        (x0, y0) = g.world_to_cell((obj.position[0] - reach, obj.position[1] - reach))
        (x1, y1) = g.world_to_cell((obj.position[0] + reach, obj.position[1] + reach))
        h, w = self.mask.shape
        x0, y0, x1, y1 = max(int(x0), 0), max(int(y0), 0), min(int(x1) + 1, w), min(int(y1) + 1, h)
        if x0 >= x1 or y0 >= y1:
            return None
        ys, xs = np.nonzero(self.mask[y0:y1, x0:x1])
        if len(xs) == 0:
            return None
        centres = g.cell_to_world(np.stack([xs + x0, ys + y0], axis=1))
        d = np.array([footprint_distance(obj, c) for c in centres])
        k = int(np.argmin(d))
        if d[k] > self.cfg.approach_max_dist:
            return None
        return float(centres[k, 0]), float(centres[k, 1])


def _reference_path(grid: NavGrid, start: tuple[float, float], goal: tuple[float, float], step: float):
    corners = grid.shortest_path(start, goal)
    if len(corners) < 2:
        return None, None
    return corners, resample_polyline(corners, step)


def _xyz(p: Sequence[float]) -> tuple[float, float, float]:
    return (round(float(p[0]), 4), round(float(p[1]), 4), 0.0)


def generate_scene_episodes(
    spec: SceneSpec, split: str, config: GenerationConfig | None = None, scene_id: str | None = None
) -> list[Episode]:
    """R2R-style and object-goal episodes in one scene (deterministic in config.seed, split and scene name).

    Returns fewer episodes than asked when the scene cannot offer them (too small for the geodesic range,
    no suitable object category); never an episode whose goal is unreachable.
    """
    cfg = config or GenerationConfig()
    if split not in SPLITS:
        raise ConfigError(f"split must be one of {list(SPLITS)}, got {split!r}")
    sid = scene_id or spec.name
    rng = scene_rng(cfg.seed, split, sid)
    sampler = _SceneSampler(spec, cfg)
    grid = sampler.grid
    out: list[Episode] = []
    for k in range(cfg.episodes_per_scene):
        ep = None
        target = float(
            np.clip(
                rng.lognormal(R2R_LOG_DISTANCE_MEAN, R2R_LOG_DISTANCE_STD), cfg.min_geodesic, cfg.max_geodesic
            )
        )
        best: tuple[float, tuple[float, float]] | None = None  # (gap to target [m], goal) over the draws
        for attempt in range(cfg.max_tries):
            if attempt < GOAL_DRAWS:  # look for a goal that offers a start at the target distance
                goal = sampler.xy(*sampler.random_cell(rng))
                gap = sampler.gap(sampler.field(goal), cfg.min_geodesic, cfg.max_geodesic, target)
                if gap is None:
                    continue
                if best is None or gap < best[0]:
                    best = (gap, goal)
                if gap > 0.5 and attempt < GOAL_DRAWS - 1:
                    continue
                goal = best[1]
            else:  # the best goal failed later on (no path): plain random goals
                goal = sampler.xy(*sampler.random_cell(rng))
            fld = sampler.field(goal)
            cell = sampler.pick_start(fld, cfg.min_geodesic, cfg.max_geodesic, target, rng)
            if cell is None:
                continue
            start = sampler.xy(*cell)
            geo = grid.geodesic_distance(start, goal)
            corners, ref = _reference_path(grid, start, goal, cfg.path_step)
            if corners is None or not math.isfinite(geo):
                continue
            yaw = round(float(rng.uniform(-math.pi, math.pi)), 4)
            # own seed: changing the phrasing never changes the sampled geometry of later episodes
            text = generate_instruction(corners, spec, yaw, int(rng.integers(2**62)), cfg.instruction).text
            ep = Episode(
                episode_id=f"{split}_{sid}_r2r_{k:03d}",
                scene_id=sid,
                start_position=_xyz(start),
                start_rotation=yaw_to_quaternion(yaw),
                goals=(Goal(position=_xyz(goal), radius=cfg.goal_radius),),
                instruction=Instruction(text),
                reference_path=tuple(_xyz(p) for p in ref),
                info=EpisodeInfo(geodesic_distance=round(geo, 4)),
                task="r2r",
            )
            break
        if ep is not None:
            out.append(ep)
    out.extend(_objectnav_episodes(sampler, split, sid, cfg, rng))
    return out


def _objectnav_episodes(
    sampler: _SceneSampler, split: str, sid: str, cfg: GenerationConfig, rng: np.random.Generator
) -> list[Episode]:
    if cfg.objectnav_per_scene == 0:
        return []
    by_cat: dict[str, list[tuple[SceneObject, tuple[float, float]]]] = {}
    for o in sampler.spec.objects:
        if o.category in OBJECTNAV_EXCLUDED:
            continue
        a = sampler.approach_cell(o)
        if a is not None:
            by_cat.setdefault(o.category, []).append((o, a))
    cats = sorted(by_cat)
    if not cats:
        return []
    grid = sampler.grid
    out: list[Episode] = []
    order = [cats[int(i)] for i in rng.permutation(len(cats))]
    for k in range(cfg.objectnav_per_scene):
        cat = order[k % len(order)]
        inst = by_cat[cat]
        fields = [sampler.field(a) for _, a in inst]
        fld = np.minimum.reduce(fields)
        ep = None
        for _ in range(cfg.max_tries):
            cell = sampler.pick_start(fld, cfg.objectnav_min_geodesic, cfg.max_geodesic, None, rng)
            if cell is None:
                break
            start = sampler.xy(*cell)
            dists = [grid.geodesic_distance(start, a) for _, a in inst]
            if not all(math.isfinite(d) for d in dists):
                continue  # every instance must be reachable
            j = int(np.argmin(dists))
            corners, ref = _reference_path(grid, start, inst[j][1], cfg.path_step)
            if corners is None:
                continue
            yaw = round(float(rng.uniform(-math.pi, math.pi)), 4)
            ep = Episode(
                episode_id=f"{split}_{sid}_obj_{k:03d}",
                scene_id=sid,
                start_position=_xyz(start),
                start_rotation=yaw_to_quaternion(yaw),
                goals=tuple(
                    Goal(position=_xyz(a), radius=cfg.objectnav_radius, object_id=o.id) for o, a in inst
                ),
                instruction=Instruction(objectnav_instruction(cat)),
                reference_path=tuple(_xyz(p) for p in ref),
                info=EpisodeInfo(geodesic_distance=round(float(dists[j]), 4)),
                task="objectnav",
                object_category=cat,
            )
            break
        if ep is not None:
            out.append(ep)
    return out


def episode_navgrid(spec: SceneSpec, config: GenerationConfig | None = None) -> NavGrid:
    """The navigable grid episodes of `spec` were generated on (use it for their metrics)."""
    cfg = config or GenerationConfig()
    return build_navgrid(spec, cfg.robot_radius, cfg.grid_resolution)


def check_episode(episode: Episode, spec: SceneSpec, config: GenerationConfig | None = None) -> float:
    """Re-check an episode against its scene: every goal reachable from the start; returns the geodesic [m].

    Raises EpisodeError naming the episode and the unreachable goal.
    """
    cfg = config or GenerationConfig()
    grid = build_navgrid(spec, cfg.robot_radius, cfg.grid_resolution)
    s = episode.start_position[:2]
    dists = []
    for i, g in enumerate(episode.goals):
        d = grid.geodesic_distance(s, g.position[:2])
        if not math.isfinite(d):
            raise EpisodeError(f"episode {episode.episode_id}: goals[{i}] is unreachable from the start")
        dists.append(d)
    return float(min(dists))


def generate_split(
    split: str, specs: Iterable[SceneSpec], config: GenerationConfig | None = None
) -> tuple[EpisodeSet, tuple[str, ...]]:
    """Episodes of `split` over `specs`; returns the set and the names of scenes skipped (with reasons)."""
    cfg = config or GenerationConfig()
    eps: list[Episode] = []
    skipped: list[str] = []
    hashes: dict[str, str] = {}
    for spec in specs:
        try:
            got = generate_scene_episodes(spec, split, cfg)
        except SceneError as exc:
            skipped.append(f"{spec.name}: {exc}")
            continue
        if not got:
            skipped.append(f"{spec.name}: no episode in range")
            continue
        hashes[spec.name] = spec.spec_hash
        eps.extend(got)
    return EpisodeSet(split=split, episodes=tuple(eps), scene_hashes=tuple(sorted(hashes.items()))), tuple(
        skipped
    )


def path_length_of(episode: Episode) -> float:
    """[m] length of the stored reference path."""
    return float(cumulative_length(episode.reference_path_array())[-1])
