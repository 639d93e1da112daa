"""The committed episode splits under `scenes/episodes/`, filtered to the scenes available here.

Floor-plan scenes need ../shared (robot_nav.paths.shared_dir()); without it `load_split` keeps only the
episodes of procedural scenes, so the quick start works from the repository alone.

    python -c "from robot_nav.tasks.splits import load_split; print(len(load_split('val_unseen').episodes))"
"""

from __future__ import annotations

from pathlib import Path

from robot_nav.errors import ConfigError, EpisodeError, SceneError
from robot_nav.paths import scenes_dir
from robot_nav.scenes.spec import SPLITS
from robot_nav.tasks.episodes import EpisodeSet, load_episodes

# (R2R-style, object-goal) episodes per scene of the committed files: hundreds of episodes in val_unseen and
# test (CIs of a few points), fewer per scene in the many train scenes to keep the files small (< 2 MB).
SPLIT_EPISODES_PER_SCENE: dict[str, tuple[int, int]] = {
    "train": (2, 1),
    "val_seen": (1, 1),
    "val_unseen": (5, 2),
    "test": (5, 2),
}
SPLIT_SEED = 0  # [-] seed of the committed files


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
