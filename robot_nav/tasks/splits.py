"""The committed episode splits under `scenes/episodes/`, filtered to the scenes available here.

Floor-plan scenes need ../shared (robot_nav.paths.shared_dir()); without it `load_split` keeps only the
episodes of procedural scenes, so the quick start works from the repository alone.

    python -c "from robot_nav.tasks.splits import load_split; print(len(load_split('val_unseen').episodes))"
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from robot_nav.errors import ConfigError, EpisodeError, SceneError
from robot_nav.paths import scenes_dir
from robot_nav.scenes.spec import SPLITS
from robot_nav.tasks.episodes import Episode, EpisodeSet, load_episodes

# (R2R-style, object-goal) episodes per scene of the committed files: hundreds of episodes in val_unseen and
# test (CIs of a few points), fewer per scene in the many train scenes to keep the files small (< 2 MB).
SPLIT_EPISODES_PER_SCENE: dict[str, tuple[int, int]] = {
    "train": (2, 1),
    "val_seen": (1, 1),
    "val_unseen": (5, 2),
    "test": (5, 2),
}
SPLIT_SEED = 0  # [-] seed of the committed files
DEFAULT_SPLIT = "val_unseen"  # [-] split of `run --episode` and `eval` unless --split is given


def episodes_dir() -> Path:
    return scenes_dir() / "episodes"


def episode_file(split: str) -> Path:
    """`scenes/episodes/<split>.json.gz`."""
    if split not in SPLITS:
        raise ConfigError(f"split must be one of {list(SPLITS)}, got {split!r}")
    return episodes_dir() / f"{split}.json.gz"


def available_scene_names() -> set[str]:
    """Names of registered scenes whose specs can be loaded here (floor plans need ../shared)."""
    from robot_nav.scenes.registry import list_scenes

    return {s.name for s in list_scenes(None) if s.available}


def filter_available(episodes: EpisodeSet, available: set[str] | None = None) -> EpisodeSet:
    """Only the episodes whose scene is available (default: per the scene registry)."""
    names = available_scene_names() if available is None else available
    kept = tuple(e for e in episodes.episodes if e.scene_id in names)
    ids = {e.scene_id for e in kept}
    hashes = tuple(p for p in episodes.scene_hashes if p[0] in ids)
    return EpisodeSet(split=episodes.split, episodes=kept, scene_hashes=hashes)


def load_split(split: str, *, available_only: bool = True, path: str | Path | None = None) -> EpisodeSet:
    """Episodes of `split` (default `scenes/episodes/<split>.json.gz`), optionally of available scenes."""
    p = Path(path) if path is not None else episode_file(split)
    if not p.is_file():
        raise EpisodeError(
            f"{p}: no episode file for split {split!r}; generate it with "
            f"`robot-nav episodes generate --split {split} --out {p}`"
        )
    eps = load_episodes(p)
    if eps.split is not None and eps.split != split:
        raise EpisodeError(f"{p}: holds split {eps.split!r}, not {split!r}")
    if not available_only:
        return eps
    try:
        return filter_available(eps)
    except SceneError as exc:
        raise EpisodeError(f"cannot tell which scenes are available: {exc}") from exc


def stale_scenes(episodes: EpisodeSet, names: list[str] | None = None) -> list[str]:
    """Scenes (of `names`, default all with a recorded hash) whose current spec differs from the one the
    episodes were generated in; their episodes must be regenerated. Unavailable scenes are not checked."""
    from robot_nav.scenes.registry import load_named_spec

    recorded = dict(episodes.scene_hashes)
    available = available_scene_names()
    out = []
    for name in names if names is not None else sorted(recorded):
        if name not in available or name not in recorded:
            continue
        if load_named_spec(name).spec_hash != recorded[name]:
            out.append(name)
    return out


# ---------------------------------------------------------------------------------------------- lookup
@lru_cache(maxsize=4)
def _split_set(split: str) -> EpisodeSet:
    return load_split(split)


def split_episodes(split: str) -> tuple[Episode, ...]:
    """Episodes of a committed split whose scenes are available here (cached per process)."""
    return _split_set(split).episodes


def split_scene_hash(split: str, scene_id: str) -> str | None:
    """The spec hash the split's episodes on `scene_id` were generated in (None: not recorded)."""
    return _split_set(split).scene_hash(scene_id)


@lru_cache(maxsize=1)
def _scene_sources() -> dict[str, str]:
    from robot_nav.scenes.registry import list_scenes

    return {s.name: s.source for s in list_scenes(None)}


def scene_source(scene_id: str) -> str | None:
    """ "procedural" / "floorplan" / ... of a registered scene (None: not registered)."""
    return _scene_sources().get(scene_id)


def default_episode(split: str, scene: str | None = None) -> Episode:
    """The first R2R-style episode of `split` on a procedural scene (works without ../shared); with `scene`,
    the first episode on that scene."""
    episodes = split_episodes(split)
    if scene is not None:
        for e in episodes:
            if e.scene_id == scene:
                return e
        raise EpisodeError(
            f"split {split!r} has no episode on scene {scene!r}; give --instruction TEXT for a free run"
        )
    for task in ("r2r", "objectnav"):
        for e in episodes:
            if e.task == task and scene_source(e.scene_id) == "procedural":
                return e
    raise EpisodeError(f"split {split!r} has no episode on a procedural scene")


def find_episode(split: str, episode_id: str) -> Episode:
    """Episode `episode_id` of `split` (EpisodeError naming why it is not available)."""
    for e in split_episodes(split):
        if e.episode_id == episode_id:
            return e
    if any(e.episode_id == episode_id for e in load_split(split, available_only=False).episodes):
        raise EpisodeError(
            f"episode {episode_id!r} of split {split!r} needs a scene that is not available here"
        )
    raise EpisodeError(f"no episode {episode_id!r} in split {split!r} (see `robot-nav episodes show`)")
