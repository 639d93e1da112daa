"""`robot-nav episodes ...`: generate episode splits, print their statistics next to R2R's, show one episode.

    robot-nav episodes generate --split val_unseen --per-scene 10 --seed 0 --out /tmp/val_unseen.json.gz
    robot-nav episodes stats --split val_unseen --json
    robot-nav episodes show val_unseen_proc_00012_r2r_003

Episode files default to `scenes/episodes/<split>.json.gz` (see docs/tasks.md for what is committed).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from robot_nav.errors import ConfigError, EpisodeError, SceneError
from robot_nav.scenes.spec import SPLITS, SceneSpec
from robot_nav.tasks.episodes import Episode, EpisodeSet, load_episodes, save_episodes
from robot_nav.tasks.generate import GenerationConfig, generate_split
from robot_nav.tasks.instructions import (
    instruction_stats,
    load_r2r_instructions,
    r2r_instructions_path,
    tokenize,
    vocabulary_overlap,
)
from robot_nav.tasks.splits import SPLIT_EPISODES_PER_SCENE, SPLIT_SEED, episode_file, episodes_dir

SOURCES = ("all", "procedural", "floorplan")
R2R_MEAN_PATH_M = 9.5  # [m] R2R val_unseen mean path length (../shared/instructions/README.md)


def default_episode_file(split: str) -> Path:
    return episode_file(split)


def _check_split(split: str) -> None:
    if split not in SPLITS:
        raise ConfigError(f"--split must be one of {list(SPLITS)}, got {split!r}")


# ----------------------------------------------------------------------------------------------------------
# Scene source: the SCENES room's registry (val_seen episodes are drawn in the train scenes).


def split_scene_specs(split: str, source: str = "all", max_scenes: int | None = None) -> list[SceneSpec]:
    """Scene specs of `split` from the scene registry (floor-plan scenes only when ../shared is present)."""
    try:
        from robot_nav.scenes.registry import list_scenes, load_named_spec
    except ModuleNotFoundError as exc:  # pragma: no cover - only before the registry exists
        raise SceneError("the scene registry robot_nav.scenes.registry is not available") from exc
    infos = [i for i in list_scenes(split) if source == "all" or i.source == source]  # val_seen: train scenes
    missing = [i.name for i in infos if not i.available]
    if missing:
        print(
            f"robot-nav episodes: {len(missing)} floor-plan scenes of {split} are unavailable "
            "(../shared absent); generating without them",
            file=sys.stderr,
        )
    infos = [i for i in infos if i.available]
    if max_scenes is not None:
        infos = infos[:max_scenes]
    specs = []
    for info in infos:
        try:
            specs.append(load_named_spec(info.name))
        except SceneError as exc:
            print(f"robot-nav episodes: skipping scene {info.name}: {exc}", file=sys.stderr)
    return specs


# ----------------------------------------------------------------------------------------------------------
# generate


@dataclass(frozen=True)
class GenerateCommandConfig:
    split: str
    out: Path
    per_scene: int | None = None  # [-] R2R-style episodes per scene; None: the committed files' count
    objectnav_per_scene: int | None = None  # [-] object-goal episodes per scene; None: as committed
    seed: int = SPLIT_SEED  # [-]
    source: str = "all"  # "all" | "procedural" | "floorplan"
    max_scenes: int | None = None  # [-] first N scenes of the split only

    def __post_init__(self) -> None:
        _check_split(self.split)
        if self.source not in SOURCES:
            raise ConfigError(f"--source must be one of {list(SOURCES)}, got {self.source!r}")
        for name in ("per_scene", "objectnav_per_scene"):
            v = getattr(self, name)
            if v is not None and v < 0:
                raise ConfigError(f"--{name.replace('_', '-')} must be >= 0, got {v}")
        if self.max_scenes is not None and self.max_scenes < 1:
            raise ConfigError(f"--max-scenes must be >= 1, got {self.max_scenes}")
        if not (str(self.out).endswith(".json") or str(self.out).endswith(".json.gz")):
            raise ConfigError(f"--out must end in .json or .json.gz, got {self.out}")


@dataclass(frozen=True)
class GenerateResult:
    out: Path
    episodes: int
    scenes: int
    skipped: tuple[str, ...]


def run_generate(config: GenerateCommandConfig) -> GenerateResult:
    n_r2r, n_obj = SPLIT_EPISODES_PER_SCENE[config.split]
    gen = GenerationConfig(
        episodes_per_scene=n_r2r if config.per_scene is None else config.per_scene,
        objectnav_per_scene=n_obj if config.objectnav_per_scene is None else config.objectnav_per_scene,
        seed=config.seed,
    )
    specs = split_scene_specs(config.split, config.source, config.max_scenes)
    if not specs:
        raise SceneError(f"no scenes in split {config.split!r} (source {config.source})")
    eps, skipped = generate_split(config.split, specs, gen)
    if not eps.episodes:
        raise EpisodeError(f"no episode could be generated in split {config.split!r}")
    save_episodes(eps, config.out)
    return GenerateResult(
        out=config.out, episodes=len(eps.episodes), scenes=len(eps.scene_ids), skipped=skipped
    )


# ----------------------------------------------------------------------------------------------------------
# stats


@dataclass(frozen=True)
class StatsCommandConfig:
    split: str
    file: Path | None = None  # default: scenes/episodes/<split>.json.gz

    def __post_init__(self) -> None:
        _check_split(self.split)


def _mean(xs: list[float]) -> float | None:
    return float(np.mean(xs)) if xs else None


def episode_set_stats(eps: EpisodeSet, r2r: list[str] | None) -> dict[str, Any]:
    """Statistics of an episode set; the R2R comparison fields are None when ../shared is absent."""
    r2r_eps = [e for e in eps.episodes if e.task == "r2r"]
    obj_eps = [e for e in eps.episodes if e.task == "objectnav"]
    texts = [e.instruction.instruction_text for e in r2r_eps]
    out: dict[str, Any] = {
        "split": eps.split,
        "episodes": len(eps.episodes),
        "scenes": len(eps.scene_ids),
        "r2r_episodes": len(r2r_eps),
        "object_goal_episodes": len(obj_eps),
        "object_goal_categories": len({e.object_category for e in obj_eps}),
        "mean_instruction_words": _mean([len(tokenize(t)) for t in texts]),
        "mean_geodesic_m": _mean([e.info.geodesic_distance for e in r2r_eps]),
        "min_geodesic_m": min((e.info.geodesic_distance for e in r2r_eps), default=None),
        "max_geodesic_m": max((e.info.geodesic_distance for e in r2r_eps), default=None),
        "mean_object_goal_geodesic_m": _mean([e.info.geodesic_distance for e in obj_eps]),
        "scene_sources": _sources(eps),
        "r2r_mean_instruction_words": None,
        "r2r_mean_path_m": R2R_MEAN_PATH_M,
        "vocab_type_overlap": None,
        "vocab_token_coverage": None,
    }
    if texts:
        st = instruction_stats(texts)
        out.update(
            mean_sentences=st.mean_sentences,
            vocab_size=st.vocab_size,
            distinct_1=st.distinct_1,
            distinct_2=st.distinct_2,
            distinct_3=st.distinct_3,
        )
    if r2r and texts:
        ref = instruction_stats(r2r)
        ov = vocabulary_overlap(texts, r2r)
        # distinct-n depends on corpus size: compare on equally many instructions
        n = min(len(texts), len(r2r))
        rng = np.random.default_rng(0)
        r2r_n = [r2r[int(i)] for i in rng.choice(len(r2r), n, replace=False)]
        gen_n = [texts[int(i)] for i in rng.choice(len(texts), n, replace=False)]
        ref_n, gen_st = instruction_stats(r2r_n), instruction_stats(gen_n)
        out.update(
            r2r_mean_instruction_words=ref.mean_words,
            r2r_mean_sentences=ref.mean_sentences,
            r2r_vocab_size=ref.vocab_size,
            vocab_type_overlap=ov.type_overlap,
            vocab_token_coverage=ov.token_coverage,
            r2r_vocab_used=ov.reference_type_coverage,
            oov_types=list(ov.oov_types[:20]),
            distinct_n_sample=n,
            distinct_2_same_n=gen_st.distinct_2,
            r2r_distinct_2_same_n=ref_n.distinct_2,
            distinct_3_same_n=gen_st.distinct_3,
            r2r_distinct_3_same_n=ref_n.distinct_3,
        )
    return out


def _sources(eps: EpisodeSet) -> dict[str, int]:
    """Scenes per source, read from the scene name convention of the registry when it can be loaded."""
    try:
        from robot_nav.scenes.registry import list_scenes
    except ModuleNotFoundError:  # pragma: no cover
        return {}
    try:
        by_name = {i.name: i.source for i in list_scenes(None)}
    except SceneError:  # no manifest
        return {}
    out: dict[str, int] = {}
    for sid in eps.scene_ids:
        src = by_name.get(sid, "unknown")
        out[src] = out.get(src, 0) + 1
    return out


def run_stats(config: StatsCommandConfig) -> dict[str, Any]:
    path = config.file or default_episode_file(config.split)
    if not path.is_file():
        raise EpisodeError(
            f"{path}: no episode file for split {config.split!r}; create it with "
            f"`robot-nav episodes generate --split {config.split} --out {path}`"
        )
    eps = load_episodes(path)
    stats = episode_set_stats(eps, load_r2r_instructions())
    stats["file"] = str(path)
    stats["r2r_file"] = str(r2r_instructions_path()) if stats["vocab_type_overlap"] is not None else None
    return stats


# ----------------------------------------------------------------------------------------------------------
# show


@dataclass(frozen=True)
class ShowCommandConfig:
    episode_id: str
    split: str | None = None  # search only this split's default file
    file: Path | None = None  # search only this file

    def __post_init__(self) -> None:
        if self.split is not None:
            _check_split(self.split)


def run_show(config: ShowCommandConfig) -> Episode:
    if config.file is not None:
        files = [config.file]
    elif config.split is not None:
        files = [default_episode_file(config.split)]
    else:
        files = sorted(episodes_dir().glob("*.json*"))
    for f in files:
        if not f.is_file():
            continue
        for e in load_episodes(f).episodes:
            if e.episode_id == config.episode_id:
                return e
    raise EpisodeError(f"episode {config.episode_id!r} not found in {[str(f) for f in files]}")


# ----------------------------------------------------------------------------------------------------------
# argparse


def _json_default(o: Any) -> Any:
    if isinstance(o, Path):
        return str(o)
    if isinstance(o, float) and not math.isfinite(o):
        return None
    raise TypeError(type(o).__name__)


def _cmd_generate(args: argparse.Namespace) -> int:
    cfg = GenerateCommandConfig(
        split=args.split,
        out=Path(args.out),
        per_scene=args.per_scene,
        objectnav_per_scene=args.objectnav_per_scene,
        seed=args.seed,
        source=args.source,
        max_scenes=args.max_scenes,
    )
    res = run_generate(cfg)
    for s in res.skipped:
        print(f"skipped {s}", file=sys.stderr)
    print(f"wrote {res.episodes} episodes in {res.scenes} scenes to {res.out}")
    return 0


def _cmd_stats(args: argparse.Namespace) -> int:
    stats = run_stats(StatsCommandConfig(split=args.split, file=Path(args.file) if args.file else None))
    if args.json:
        print(json.dumps(stats, indent=1, default=_json_default))
    else:
        for k, v in stats.items():
            print(f"{k}: {round(v, 3) if isinstance(v, float) else v}")
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    ep = run_show(
        ShowCommandConfig(episode_id=args.id, split=args.split, file=Path(args.file) if args.file else None)
    )
    print(json.dumps(ep.to_dict(), indent=1))
    return 0


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("episodes", help="generate, inspect and summarise navigation episodes")
    sub = p.add_subparsers(dest="episodes_command", metavar="ACTION", parser_class=type(p))
    sub.required = True
    g = sub.add_parser("generate", help="generate the episodes of a split from the scene registry")
    g.add_argument("--split", required=True, choices=SPLITS)
    g.add_argument("--per-scene", type=int, default=None, help="R2R-style episodes per scene")
    g.add_argument("--objectnav-per-scene", type=int, default=None, help="object-goal episodes per scene")
    g.add_argument("--seed", type=int, default=GenerateCommandConfig.seed)
    g.add_argument("--source", choices=SOURCES, default="all")
    g.add_argument("--max-scenes", type=int, default=None)
    g.add_argument("--out", required=True, help="output .json or .json.gz")
    g.set_defaults(func=_cmd_generate, output_kinds={"out": "file"})
    s = sub.add_parser("stats", help="statistics of a split's episodes next to R2R's")
    s.add_argument("--split", required=True, choices=SPLITS)
    s.add_argument("--file", default=None, help="episode file (default scenes/episodes/<split>.json.gz)")
    s.add_argument("--json", action="store_true", help="print JSON")
    s.set_defaults(func=_cmd_stats)
    w = sub.add_parser("show", help="print one episode as JSON")
    w.add_argument("id", help="episode_id")
    w.add_argument("--split", choices=SPLITS, default=None)
    w.add_argument("--file", default=None)
    w.set_defaults(func=_cmd_show)


__all__ = [
    "GenerateCommandConfig",
    "ShowCommandConfig",
    "StatsCommandConfig",
    "register",
    "run_generate",
    "run_show",
    "run_stats",
]
