"""Episodes in the VLN-CE schema (positions in our z-up map frame), and JSON / JSON.gz episode sets.

One record (as VLN-CE's R2R_VLNCE files, plus `task` and `object_category`)::

    {"episode_id": "val_unseen_00012", "scene_id": "proc_val_unseen_003", "task": "r2r",
     "start_position": [x, y, z], "start_rotation": [qx, qy, qz, qw],       # quaternion about z only
     "goals": [{"position": [x, y, z], "radius": 3.0, "object_id": null}],
     "instruction": {"instruction_text": "...", "instruction_tokens": null},
     "reference_path": [[x, y, z], ...],                                    # geodesic shortest path
     "info": {"geodesic_distance": 9.4},
     "object_category": null}                                               # "bed" for objectnav

A file is `{"version": 1, "split": "val_unseen", "scene_hashes": {scene_id: spec_hash}, "episodes": [...]}`;
`.gz` paths are gzip-compressed
(written with mtime 0 so the bytes are reproducible). Differences to VLN-CE: `episode_id` is a string,
z is up (habitat: y up), `instruction_tokens` is optional (no vocabulary is shipped).

    python -c "from robot_nav.tasks.episodes import load_episodes as l; \
print(len(l('scenes/episodes/val_unseen.json.gz').episodes))"
"""

from __future__ import annotations

import gzip
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from robot_nav.errors import EpisodeError

EPISODE_FILE_VERSION = 1
TASKS: tuple[str, ...] = ("r2r", "objectnav")
R2R_GOAL_RADIUS_M = 3.0  # [m] R2R / VLN-CE success distance
OBJECTNAV_GOAL_RADIUS_M = 1.0  # [m] RoboTHOR-style object-goal success distance

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


def _num(v: Any, where: str, *, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise EpisodeError(f"{where}: must be a finite number, got {_short(v)}")
    try:
        finite = math.isfinite(float(v))
    except OverflowError:  # a JSON integer literal beyond float range
        finite = False
    if not finite:
        raise EpisodeError(f"{where}: must be a finite number, got {_short(v)}")
    if positive and v <= 0:
        raise EpisodeError(f"{where}: must be > 0, got {v!r}")
    if nonneg and v < 0:
        raise EpisodeError(f"{where}: must be >= 0, got {v!r}")
    return float(v)


def _vec(v: Any, n: int, where: str) -> tuple[float, ...]:
    if isinstance(v, (str, bytes, dict)) or not isinstance(v, Sequence) or len(v) != n:
        raise EpisodeError(f"{where}: must be a list of {n} numbers, got {_short(v)}")
    return tuple(_num(x, f"{where}[{i}]") for i, x in enumerate(v))


def _short(v: Any) -> str:
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def yaw_to_quaternion(yaw: float) -> Quat:
    """[x, y, z, w] of a rotation by `yaw` [rad] about +z."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def quaternion_to_yaw(q: Sequence[float]) -> float:
    """Yaw [rad] in (-pi, pi] of a rotation about z given as [x, y, z, w]."""
    return math.atan2(2.0 * (q[3] * q[2] + q[0] * q[1]), 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]))


MAX_INSTRUCTION_WORDS = 400  # [words] R2R's longest is ~200; beyond this an instruction is refused
MAX_INSTRUCTION_CHARS = 4000  # [chars]


def instruction_length_problem(text: str) -> str | None:
    """Why `text` is too long to be an instruction (None: it is not)."""
    words = len(text.split())
    if words > MAX_INSTRUCTION_WORDS:
        return f"instruction has {words} words, at most {MAX_INSTRUCTION_WORDS} are accepted"
    if len(text) > MAX_INSTRUCTION_CHARS:
        return f"instruction has {len(text)} characters, at most {MAX_INSTRUCTION_CHARS} are accepted"
    return None


@dataclass(frozen=True)
class Goal:
    position: Vec3  # [m] map frame; for object goals a navigable point next to the instance
    radius: float  # [m] success distance (geodesic)
    object_id: str | None = None  # the SceneObject id of the instance (object goals)

    def __post_init__(self) -> None:
        _vec(self.position, 3, "position")
        _num(self.radius, "radius", positive=True)


@dataclass(frozen=True)
class Instruction:
    instruction_text: str  # at most MAX_INSTRUCTION_WORDS words and MAX_INSTRUCTION_CHARS characters
    instruction_tokens: tuple[int, ...] | None = None  # token ids, when a vocabulary is used

    def __post_init__(self) -> None:
        if not isinstance(self.instruction_text, str) or not self.instruction_text.strip():
            raise EpisodeError(f"instruction_text: must be a non-empty string, got {self.instruction_text!r}")
        problem = instruction_length_problem(self.instruction_text)
        if problem is not None:
            raise EpisodeError(f"instruction_text: {problem}")


@dataclass(frozen=True)
class EpisodeInfo:
    geodesic_distance: float  # [m] start -> (nearest) goal along the navigable grid

    def __post_init__(self) -> None:
        _num(self.geodesic_distance, "geodesic_distance", nonneg=True)


@dataclass(frozen=True)
class Episode:
    episode_id: str
    scene_id: str  # scene registry name (robot_nav.scenes)
    start_position: Vec3  # [m] map frame, z up
    start_rotation: Quat  # [x, y, z, w], a rotation about z
    goals: tuple[Goal, ...]
    instruction: Instruction
    reference_path: tuple[Vec3, ...]  # [m] geodesic shortest path, start -> goal (nearest goal)
    info: EpisodeInfo
    task: str = "r2r"  # "r2r" | "objectnav"
    object_category: str | None = None  # target category of an objectnav episode

    def __post_init__(self) -> None:
        validate_episode(self)

    @property
    def start_yaw(self) -> float:
        """[rad] CCW about z."""
        return quaternion_to_yaw(self.start_rotation)

    @property
    def success_radius(self) -> float:
        """[m] the goals' radius (all goals of an episode share it)."""
        return self.goals[0].radius

    def goals_xy(self) -> np.ndarray:
        """(G, 2) [m] goal positions."""
        return np.array([g.position[:2] for g in self.goals], dtype=float)

    def reference_path_array(self) -> np.ndarray:
        """(M, 3) [m]."""
        return np.array(self.reference_path, dtype=float).reshape(-1, 3)

    def to_dict(self) -> dict[str, Any]:
        return {
            "episode_id": self.episode_id,
            "scene_id": self.scene_id,
            "task": self.task,
            "start_position": [_r(x) for x in self.start_position],
            "start_rotation": [_r(x) for x in self.start_rotation],
            "goals": [
                {"position": [_r(x) for x in g.position], "radius": g.radius, "object_id": g.object_id}
                for g in self.goals
            ],
            "instruction": {
                "instruction_text": self.instruction.instruction_text,
                "instruction_tokens": None
                if self.instruction.instruction_tokens is None
                else list(self.instruction.instruction_tokens),
            },
            "reference_path": [[_r(x) for x in p] for p in self.reference_path],
            "info": {"geodesic_distance": _r(self.info.geodesic_distance)},
            "object_category": self.object_category,
        }


def _r(x: float) -> float:
    return float(x)  # values are stored as given (the generator rounds positions to 0.1 mm)


def validate_episode(ep: Episode) -> None:
    """Raise EpisodeError naming the first bad field (prefixed with the episode id)."""
    eid = ep.episode_id if isinstance(ep.episode_id, str) else repr(ep.episode_id)

    def err(msg: str) -> EpisodeError:
        return EpisodeError(f"episode {eid}: {msg}")

    if not isinstance(ep.episode_id, str) or not ep.episode_id:
        raise err(f"episode_id: must be a non-empty string, got {ep.episode_id!r}")
    if not isinstance(ep.scene_id, str) or not ep.scene_id:
        raise err(f"scene_id: must be a non-empty string, got {ep.scene_id!r}")
    if ep.task not in TASKS:
        raise err(f"task: must be one of {list(TASKS)}, got {ep.task!r}")
    try:
        _vec(ep.start_position, 3, "start_position")
        q = _vec(ep.start_rotation, 4, "start_rotation")
    except EpisodeError as exc:
        raise err(str(exc)) from exc
    if abs(math.sqrt(sum(c * c for c in q)) - 1.0) > 1e-3:
        raise err(f"start_rotation: must be a unit quaternion [x, y, z, w], got {list(q)}")
    if abs(q[0]) > 1e-6 or abs(q[1]) > 1e-6:
        raise err(f"start_rotation: must be a rotation about z (x = y = 0), got {list(q)}")
    if not ep.goals:
        raise err("goals: at least one goal is required")
    for i, g in enumerate(ep.goals):
        if not isinstance(g, Goal):
            raise err(f"goals[{i}]: must be a Goal, got {type(g).__name__}")
    if len({g.radius for g in ep.goals}) != 1:
        raise err("goals: all goals of an episode must share one radius")
    if not isinstance(ep.instruction, Instruction):
        raise err(f"instruction: must be an Instruction, got {type(ep.instruction).__name__}")
    if not isinstance(ep.info, EpisodeInfo):
        raise err(f"info: must be an EpisodeInfo, got {type(ep.info).__name__}")
    for i, p in enumerate(ep.reference_path):
        try:
            _vec(p, 3, f"reference_path[{i}]")
        except EpisodeError as exc:
            raise err(str(exc)) from exc
    if ep.task == "r2r":
        if len(ep.reference_path) < 2:
            raise err("reference_path: an r2r episode needs at least 2 points")
        if ep.object_category is not None:
            raise err(f"object_category: must be null for an r2r episode, got {ep.object_category!r}")
    if ep.task == "objectnav" and (not isinstance(ep.object_category, str) or not ep.object_category):
        raise err(f"object_category: an objectnav episode needs a category, got {ep.object_category!r}")


# ----------------------------------------------------------------------------------------------------------
# Parsing.


def _obj(d: Any, where: str) -> dict[str, Any]:
    if not isinstance(d, dict):
        raise EpisodeError(f"{where}: must be an object, got {_short(d)}")
    return d


def _req(d: dict[str, Any], key: str, where: str) -> Any:
    if key not in d:
        raise EpisodeError(f"{where}{key}: missing")
    return d[key]


def episode_from_dict(data: Any, where: str = "episode") -> Episode:
    """Parse one VLN-CE-style record; EpisodeError names the field (e.g. `episodes[3].goals[0].radius`)."""
    d = _obj(data, where)
    eid = _req(d, "episode_id", f"{where}.")
    if isinstance(eid, bool) or not isinstance(eid, (str, int)):
        raise EpisodeError(f"{where}.episode_id: must be a string or integer, got {eid!r}")
    p = f"{where}."
    goals_raw = _req(d, "goals", p)
    if not isinstance(goals_raw, list) or not goals_raw:
        raise EpisodeError(f"{p}goals: must be a non-empty list, got {_short(goals_raw)}")
    goals = []
    for i, gd in enumerate(goals_raw):
        gw = f"{p}goals[{i}]"
        gd = _obj(gd, gw)
        oid = gd.get("object_id")
        if oid is not None and not isinstance(oid, str):
            raise EpisodeError(f"{gw}.object_id: must be a string or null, got {oid!r}")
        goals.append(
            Goal(
                position=_vec(_req(gd, "position", f"{gw}."), 3, f"{gw}.position"),  # type: ignore[arg-type]
                radius=_num(_req(gd, "radius", f"{gw}."), f"{gw}.radius", positive=True),
                object_id=oid,
            )
        )
    ins = _obj(_req(d, "instruction", p), f"{p}instruction")
    text = _req(ins, "instruction_text", f"{p}instruction.")
    if not isinstance(text, str) or not text.strip():
        raise EpisodeError(f"{p}instruction.instruction_text: must be a non-empty string, got {text!r}")
    toks = ins.get("instruction_tokens")
    if toks is not None:
        if not isinstance(toks, list) or any(isinstance(t, bool) or not isinstance(t, int) for t in toks):
            raise EpisodeError(f"{p}instruction.instruction_tokens: must be a list of integers or null")
        toks = tuple(toks)
    ref = _req(d, "reference_path", p)
    if not isinstance(ref, list):
        raise EpisodeError(f"{p}reference_path: must be a list of [x, y, z], got {_short(ref)}")
    ref_t = tuple(_vec(q, 3, f"{p}reference_path[{i}]") for i, q in enumerate(ref))
    info = _obj(_req(d, "info", p), f"{p}info")
    geo = _num(_req(info, "geodesic_distance", f"{p}info."), f"{p}info.geodesic_distance", nonneg=True)
    cat = d.get("object_category")
    if cat is not None and not isinstance(cat, str):
        raise EpisodeError(f"{p}object_category: must be a string or null, got {cat!r}")
    scene = _req(d, "scene_id", p)
    try:
        return Episode(
            episode_id=str(eid),
            scene_id=scene,
            start_position=_vec(_req(d, "start_position", p), 3, f"{p}start_position"),  # type: ignore[arg-type]
            start_rotation=_vec(_req(d, "start_rotation", p), 4, f"{p}start_rotation"),  # type: ignore[arg-type]
            goals=tuple(goals),
            instruction=Instruction(text, toks),
            reference_path=ref_t,  # type: ignore[arg-type]
            info=EpisodeInfo(geo),
            task=d.get("task", "r2r"),
            object_category=cat,
        )
    except EpisodeError as exc:
        raise EpisodeError(f"{where}: {exc}") from exc


@dataclass(frozen=True)
class EpisodeSet:
    split: str | None
    episodes: tuple[Episode, ...]
    # (scene_id, SceneSpec.spec_hash) of the scenes the episodes were generated in; lets a reader detect
    # that a scene changed since (then the episodes must be regenerated). Empty: unknown.
    scene_hashes: tuple[tuple[str, str], ...] = ()

    def __post_init__(self) -> None:
        for i, pair in enumerate(self.scene_hashes):
            if not (isinstance(pair, tuple) and len(pair) == 2 and all(isinstance(x, str) for x in pair)):
                raise EpisodeError(
                    f"scene_hashes[{i}]: must be a (scene_id, hash) pair of strings, got {pair!r}"
                )
        seen: set[str] = set()
        for i, e in enumerate(self.episodes):
            if not isinstance(e, Episode):
                raise EpisodeError(f"episodes[{i}]: must be an Episode, got {type(e).__name__}")
            if e.episode_id in seen:
                raise EpisodeError(f"episodes[{i}].episode_id: duplicate id {e.episode_id!r}")
            seen.add(e.episode_id)

    def by_id(self, episode_id: str) -> Episode:
        for e in self.episodes:
            if e.episode_id == episode_id:
                return e
        raise EpisodeError(f"no episode {episode_id!r} in split {self.split!r}")

    @property
    def scene_ids(self) -> tuple[str, ...]:
        return tuple(sorted({e.scene_id for e in self.episodes}))

    def scene_hash(self, scene_id: str) -> str | None:
        return dict(self.scene_hashes).get(scene_id)

    def to_dict(self) -> dict[str, Any]:
        return {
            "version": EPISODE_FILE_VERSION,
            "split": self.split,
            "scene_hashes": dict(self.scene_hashes),
            "episodes": [e.to_dict() for e in self.episodes],
        }


def episode_set_from_dict(data: Any) -> EpisodeSet:
    d = _obj(data, "<root>")
    version = d.get("version", EPISODE_FILE_VERSION)
    if version != EPISODE_FILE_VERSION:
        raise EpisodeError(
            f"version: unsupported episode file version {version!r} (expected {EPISODE_FILE_VERSION})"
        )
    eps = _req(d, "episodes", "")
    if not isinstance(eps, list):
        raise EpisodeError(f"episodes: must be a list, got {_short(eps)}")
    split = d.get("split")
    if split is not None and not isinstance(split, str):
        raise EpisodeError(f"split: must be a string or null, got {split!r}")
    hashes = d.get("scene_hashes", {})
    if not isinstance(hashes, dict) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in hashes.items()
    ):
        raise EpisodeError(
            f"scene_hashes: must be an object of scene_id -> hash strings, got {_short(hashes)}"
        )
    return EpisodeSet(
        split=split,
        episodes=tuple(episode_from_dict(e, f"episodes[{i}]") for i, e in enumerate(eps)),
        scene_hashes=tuple(sorted(hashes.items())),
    )


def load_episodes(path: str | Path) -> EpisodeSet:
    """Read an episode set from `.json` or `.json.gz`; EpisodeError names the file and the bad field."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise EpisodeError(f"{p}: cannot read episode file ({exc.strerror or exc})") from exc
    try:
        if raw[:2] == b"\x1f\x8b":
            raw = gzip.decompress(raw)
        data = json.loads(raw.decode("utf-8"))
    except (OSError, EOFError, UnicodeDecodeError) as exc:
        raise EpisodeError(f"{p}: not a readable (gzip) JSON file ({exc})") from exc
    except json.JSONDecodeError as exc:
        raise EpisodeError(f"{p}: not valid JSON (line {exc.lineno}: {exc.msg})") from exc
    try:
        return episode_set_from_dict(data)
    except EpisodeError as exc:
        raise EpisodeError(f"{p}: {exc}") from exc


def save_episodes(episodes: EpisodeSet, path: str | Path) -> Path:
    """Write as JSON, gzip-compressed if the name ends in `.gz` (reproducible bytes); returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(episodes.to_dict(), separators=(",", ":"), allow_nan=False).encode("utf-8")
    if p.suffix == ".gz":
        with open(p, "wb") as fh, gzip.GzipFile(filename="", mode="wb", fileobj=fh, mtime=0) as gz:
            gz.write(text)
    else:
        p.write_bytes(text + b"\n")
    return p
