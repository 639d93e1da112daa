"""R2R-style instructions generated from a path through a SceneSpec, and their statistics next to R2R's.

`describe_path` turns a path into what a person would mention, in order of arc length: the first turn from
the start heading, turns at the path's corners (heading changes after Douglas-Peucker simplification),
room changes (room polygons along the path), landmarks passed (objects whose footprint comes within
`landmark_max_dist` of the path, with the side they are on), and the stop landmark (object nearest the
goal). `render_instruction` phrases that description with a seeded choice among many templates and
synonyms, several sentence structures ("turn left at the sofa", "once you enter the kitchen, take a
right", "walk to the bed and wait there"), sentence splits, optional colours and sides, and a sampled
target length (R2R: mean 26 words, 2.4 sentences). No R2R text is used by the generator.

`instruction_stats` measures a set of instructions against reference ones (R2R val_unseen in ../shared):
mean words, vocabulary overlap by type and by token, distinct-n.

    python -m robot_nav.tasks.instructions   # stats of instructions generated on the procedural scenes
"""

from __future__ import annotations

import colorsys
import json
import math
import re
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robot_nav.errors import ConfigError, EpisodeError
from robot_nav.scenes.spec import Room, SceneObject, SceneSpec
from robot_nav.tasks.geometry import (
    cumulative_length,
    distance_to_polyline,
    footprint_distance,
    point_in_polygon,
    resample_polyline,
    segment_headings,
    simplify_polyline,
    wrap_angle,
)

R2R_MEAN_WORDS = 26.1  # [words] R2R val_unseen (2,349 instructions), tokenised by `tokenize`


@dataclass(frozen=True)
class InstructionConfig:
    target_words_mean: float = 19.0  # [words] mean of the sampled target (mandatory clauses add; R2R: 26.1)
    target_words_std: float = 10.0  # [words] spread of the target (R2R: std 11.6, 5-95 %: 12-47)
    min_words: int = 8  # [words] lower clip of the target
    max_words: int = 50  # [words] upper clip of the target
    landmark_max_dist: float = 1.2  # [m] footprint-to-path distance under which an object counts as passed
    stop_landmark_max_dist: float = 2.0  # [m] footprint-to-goal distance for the stop landmark
    turn_min_deg: float = 30.0  # [deg] heading changes below this are "straight"
    slight_max_deg: float = 55.0  # [deg] turns below this are slight ("bear left")
    around_min_deg: float = 140.0  # [deg] turns above this are "turn around"
    simplify_eps: float = 0.3  # [m] Douglas-Peucker tolerance before finding corners
    merge_corner_dist: float = 0.9  # [m] corners closer than this merge into one turn
    min_room_run: float = 0.6  # [m] shorter stays in a room (door crossings) are ignored
    near_event_dist: float = 1.5  # [m] a landmark/room change this close to a turn is phrased with it
    color_prob: float = 0.2  # [-] probability of naming an object's colour
    sample_step: float = 0.1  # [m] resampling step used for room and landmark tests

    def __post_init__(self) -> None:
        for name in ("landmark_max_dist", "stop_landmark_max_dist", "simplify_eps", "sample_step"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be > 0, got {v!r}")
        if not 0 < self.turn_min_deg < self.slight_max_deg < self.around_min_deg < 180:
            raise ConfigError(
                "need 0 < turn_min_deg < slight_max_deg < around_min_deg < 180, got "
                f"{self.turn_min_deg}, {self.slight_max_deg}, {self.around_min_deg}"
            )
        if not 1 <= self.min_words <= self.max_words:
            raise ConfigError(f"need 1 <= min_words <= max_words, got {self.min_words}, {self.max_words}")
        if not 0.0 <= self.color_prob <= 1.0:
            raise ConfigError(f"color_prob must be in [0, 1], got {self.color_prob!r}")


# ----------------------------------------------------------------------------------------------------------
# What the path passes (no randomness).


@dataclass(frozen=True)
class Turn:
    s: float  # [m] arc length of the corner
    direction: str  # "left" | "right"
    degrees: float  # [deg] absolute heading change
    kind: str  # "slight" | "turn" | "around"


@dataclass(frozen=True)
class RoomChange:
    s: float  # [m] arc length where the path enters `to_room`
    from_room: Room | None
    to_room: Room


@dataclass(frozen=True)
class LandmarkPass:
    s: float  # [m] arc length of the closest approach
    obj: SceneObject
    side: str  # "left" | "right" | "ahead"
    distance: float  # [m] footprint edge to path


@dataclass(frozen=True)
class PathDescription:
    length: float  # [m]
    initial_turn: Turn | None  # from the start heading to the first segment
    turns: tuple[Turn, ...]
    room_changes: tuple[RoomChange, ...]
    landmarks: tuple[LandmarkPass, ...]
    start_room: Room | None
    goal_room: Room | None
    stop_landmark: SceneObject | None
    stop_relation: str  # "next_to" | "in_front_of" | "room" (no landmark)
    final_heading: float  # [rad]
    stop_second: SceneObject | None = None  # a second object on the far side of the goal ("between")
    salient: tuple[tuple[str, SceneObject], ...] = ()  # (room name, its largest named furniture item)


def _classify_turn(angle: float, cfg: InstructionConfig, s: float) -> Turn | None:
    deg = abs(math.degrees(angle))
    if deg < cfg.turn_min_deg:
        return None
    kind = "slight" if deg < cfg.slight_max_deg else ("around" if deg >= cfg.around_min_deg else "turn")
    return Turn(s=s, direction="left" if angle > 0 else "right", degrees=deg, kind=kind)


def room_at(spec: SceneSpec, xy: np.ndarray) -> Room | None:
    """The room of `spec` whose polygon contains `xy` [m] (None: in none)."""
    for r in spec.rooms:
        if point_in_polygon(xy, r.polygon):
            return r
    return None


def describe_path(
    path_xy: Sequence[Sequence[float]] | np.ndarray,
    spec: SceneSpec,
    start_yaw: float | None = None,
    config: InstructionConfig | None = None,
) -> PathDescription:
    """Turns, room changes, landmarks and the stop landmark along `path_xy` (N, 2) [m] through `spec`."""
    cfg = config or InstructionConfig()
    path = np.asarray(path_xy, dtype=float)
    if path.ndim != 2 or len(path) < 2 or path.shape[1] < 2:
        raise EpisodeError(f"path: need at least 2 points of (x, y), got shape {path.shape}")
    path = path[:, :2]
    length = float(cumulative_length(path)[-1])
    if length < 1e-6:
        raise EpisodeError("path: has zero length")

    # Turns at the corners of the simplified path, close corners merged.
    simple = simplify_polyline(path, cfg.simplify_eps)
    keep = np.ones(len(simple), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(simple, axis=0), axis=1) > 1e-6
    simple = simple[keep]
    if len(simple) < 2:
        simple = path[[0, -1]]
    heads = segment_headings(simple)
    s_vert = cumulative_length(simple)
    turns: list[Turn] = []
    pending_angle, pending_s = 0.0, None
    for k in range(1, len(simple) - 1):
        a = wrap_angle(heads[k] - heads[k - 1])
        if pending_s is not None and s_vert[k] - pending_s < cfg.merge_corner_dist:
            pending_angle = wrap_angle(pending_angle + a)
            continue
        if pending_s is not None:
            t = _classify_turn(pending_angle, cfg, pending_s)
            if t:
                turns.append(t)
        pending_angle, pending_s = a, float(s_vert[k])
    if pending_s is not None:
        t = _classify_turn(pending_angle, cfg, pending_s)
        if t:
            turns.append(t)
    initial = None
    if start_yaw is not None:
        # Corners right at the start are part of the first turn ("turn right", not "turn right, bear left").
        a0 = wrap_angle(heads[0] - start_yaw)
        while turns and turns[0].s < 1.5 * cfg.merge_corner_dist:
            t0 = turns.pop(0)
            a0 = wrap_angle(a0 + math.radians(t0.degrees if t0.direction == "left" else -t0.degrees))
        initial = _classify_turn(a0, cfg, 0.0)

    # Rooms along the densely resampled path; short stays (door frames) dropped.
    dense = resample_polyline(path, cfg.sample_step)
    s_dense = cumulative_length(dense)
    rooms_at = [room_at(spec, p) for p in dense]
    runs: list[tuple[Room | None, float, float]] = []  # (room, s_start, s_end)
    for r, s in zip(rooms_at, s_dense, strict=True):
        if runs and runs[-1][0] is r:
            runs[-1] = (r, runs[-1][1], float(s))
        else:
            runs.append((r, float(s), float(s)))
    solid = [
        run
        for i, run in enumerate(runs)
        if run[0] is not None and (run[2] - run[1] >= cfg.min_room_run or i in (0, len(runs) - 1))
    ]
    merged: list[tuple[Room, float, float]] = []
    for r, s0, s1 in solid:
        if merged and merged[-1][0] is r:
            merged[-1] = (r, merged[-1][1], s1)
        else:
            merged.append((r, s0, s1))  # type: ignore[arg-type]
    changes = tuple(
        RoomChange(s=merged[i][1], from_room=merged[i - 1][0], to_room=merged[i][0])
        for i in range(1, len(merged))
    )
    start_room = rooms_at[0] or (merged[0][0] if merged else None)
    goal_room = rooms_at[-1] or (merged[-1][0] if merged else None)

    # Landmarks: objects whose footprint comes close to the path, with the side they are on.
    goal = path[-1]
    final_heading = float(heads[-1])
    stop_obj, stop_d = None, math.inf
    for o in spec.objects:
        d_goal = footprint_distance(o, goal)
        same_room = goal_room is None or o.room is None or o.room == goal_room.name
        if d_goal <= cfg.stop_landmark_max_dist and same_room and d_goal < stop_d:
            stop_obj, stop_d = o, d_goal
    passes: list[LandmarkPass] = []
    visited = {r.name for r in rooms_at if r is not None}
    for o in spec.objects:
        if o is stop_obj:
            continue
        centre = np.array(o.position[:2])
        d_c, s_c, k = distance_to_polyline(centre, dense)
        edge = footprint_distance(o, dense[min(k, len(dense) - 1)])
        d = min(edge, d_c)
        if d > cfg.landmark_max_dist or s_c > length - 0.5:
            continue  # far from the path, or only at the very goal (the stop landmark covers that)
        here = rooms_at[min(k, len(rooms_at) - 1)]
        if o.room is not None and here is not None and o.room != here.name:
            continue  # behind a wall: in another room than the one the path is in there
        if o.room is not None and o.room not in visited:
            continue
        kk = min(k, len(dense) - 2)
        t = dense[kk + 1] - dense[kk]
        v = centre - dense[kk]
        along = float(np.dot(t, v)) / (np.linalg.norm(t) + 1e-12)
        cross = float(t[0] * v[1] - t[1] * v[0])
        if s_c < 1e-6 and along < 0:
            continue  # behind the start
        side = (
            "ahead"
            if abs(cross) / (np.linalg.norm(t) + 1e-12) < 0.3 and along > 0
            else ("left" if cross > 0 else "right")
        )
        passes.append(LandmarkPass(s=s_c, obj=o, side=side, distance=d))
    passes.sort(key=lambda p: (p.s, p.obj.id))
    second = None
    if stop_obj is not None:  # another object across the goal from the stop landmark: "stop between A and B"
        a = np.array(stop_obj.position[:2]) - goal
        for o in spec.objects:
            if o is stop_obj or o.category == stop_obj.category or footprint_distance(o, goal) > 1.0:
                continue
            b = np.array(o.position[:2]) - goal
            cos = float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b) + 1e-12))
            if cos < -0.6 and (o.room is None or goal_room is None or o.room == goal_room.name):
                second = o
                break
    relation = "room"
    if stop_obj is not None:
        rel = np.array(stop_obj.position[:2]) - goal
        bearing = wrap_angle(math.atan2(rel[1], rel[0]) - final_heading)
        relation = (
            "in_front_of" if abs(bearing) < math.radians(35) and np.linalg.norm(rel) > 0.3 else "next_to"
        )
    return PathDescription(
        length=length,
        initial_turn=initial,
        turns=tuple(turns),
        room_changes=changes,
        landmarks=tuple(passes),
        start_room=start_room,
        goal_room=goal_room,
        stop_landmark=stop_obj,
        stop_relation=relation,
        final_heading=final_heading,
        stop_second=second,
        salient=_salient_objects(spec, [r for r in (start_room, *(c.to_room for c in changes)) if r]),
    )


def _salient_objects(spec: SceneSpec, rooms: Sequence[Room]) -> tuple[tuple[str, SceneObject], ...]:
    """For each room, the largest furniture item people name a room by (bed, sofa, table...), if any."""
    out = []
    for room in {r.name: r for r in rooms}.values():
        best, area = None, 0.0
        for o in spec.objects:
            if o.room == room.name and o.category in SALIENT_CATEGORIES and o.size[0] * o.size[1] > area:
                best, area = o, o.size[0] * o.size[1]
        if best is not None:
            out.append((room.name, best))
    return tuple(out)


# ----------------------------------------------------------------------------------------------------------
# Words.

# Category -> ways people name it (first is the plain name). Unknown categories: underscores -> spaces.
CATEGORY_NAMES: dict[str, tuple[str, ...]] = {
    "sofa": ("couch", "sofa"),
    "tv": ("tv", "television"),
    "fridge": ("fridge", "refrigerator"),
    "bookshelf": ("bookshelf", "bookcase", "shelves"),
    "plant": ("plant", "potted plant"),
    "wardrobe": ("wardrobe", "closet"),
    "bathtub": ("bathtub", "tub"),
    "rug": ("rug", "carpet"),
    "painting": ("painting", "picture"),
    "oven": ("oven", "stove"),
    "washing_machine": ("washing machine", "washer"),
    "cooking_counter": ("counter", "kitchen counter"),
    "counter": ("counter",),
    "washing_basin": ("sink", "wash basin"),
    "closet": ("closet", "wardrobe"),
    "stairs": ("stairs", "staircase", "steps"),
    "dining_table": ("dining table", "table"),
    "coffee_table": ("coffee table", "table"),
    "armchair": ("armchair", "chair"),
    "nightstand": ("nightstand", "bedside table"),
    "desk": ("desk",),
    "lamp": ("lamp", "floor lamp"),
    "chair": ("chair",),
    "table": ("table", "coffee table", "side table"),
    "office_chair": ("office chair", "desk chair", "chair"),
    "bed": ("bed",),
    "toilet": ("toilet",),
    "sink": ("sink",),
    "shower": ("shower",),
    "cabinet": ("cabinet", "cupboard"),
    "dresser": ("dresser", "chest of drawers"),
    "piano": ("piano",),
    "fireplace": ("fireplace",),
    "mirror": ("mirror",),
    "door_mat": ("door mat", "mat"),
    "kitchen_island": ("kitchen island", "island"),
}

ROOM_NAMES: dict[str, tuple[str, ...]] = {
    "living_room": ("living room", "lounge"),
    "dining_room": ("dining room", "dining area"),
    "corridor": ("hallway", "hall", "corridor"),
    "hallway": ("hallway", "hall", "corridor"),
    "hall": ("hallway", "hall"),
    "entrance": ("entryway", "entrance", "foyer"),
    "office": ("office", "study"),
    "study": ("study", "office"),
    "laundry": ("laundry room",),
    "laundry_room": ("laundry room",),
    "washing_room": ("laundry room", "washroom"),
    "bathroom": ("bathroom",),
    "bedroom": ("bedroom",),
    "kitchen": ("kitchen",),
    "closet": ("closet", "walk-in closet"),
    "balcony": ("balcony",),
    "storage": ("storage room",),
}
CORRIDOR_TYPES = frozenset({"corridor", "hallway", "hall", "entrance"})
SALIENT_CATEGORIES = frozenset(
    {"bed", "sofa", "tv", "dining_table", "bathtub", "desk", "piano", "bookshelf", "fridge", "wardrobe"}
    | {"stairs"}
)
OUTDOOR_TYPES = frozenset({"balcony", "terrace", "patio", "porch"})  # "on the balcony", not "in"


def category_phrase(category: str) -> str:
    """The plain English name of an object category ("washing_machine" -> "washing machine")."""
    return CATEGORY_NAMES.get(category, (category.replace("_", " "),))[0]


def room_phrase(room_type: str) -> str:
    return ROOM_NAMES.get(room_type, (room_type.replace("_", " "),))[0]


# Every word `color_name` can return, in a fixed order (indices into it are stored by the language room's
# colour labels: append, never reorder). "dark" is its word for dull dark colours.
COLOR_NAMES: tuple[str, ...] = (
    "black", "white", "gray", "red", "brown", "orange", "yellow", "green", "blue", "purple", "pink", "dark",
)  # fmt: skip


def color_name(rgb: Sequence[float]) -> str:
    """A basic colour word (one of `COLOR_NAMES`) for an rgb in [0, 1]."""
    h, s, v = colorsys.rgb_to_hsv(*(float(c) for c in rgb[:3]))
    if v < 0.18:
        return "black"
    if s < 0.15:
        return "white" if v > 0.82 else ("gray" if v > 0.35 else "dark")
    deg = h * 360.0
    if deg < 15 or deg >= 340:
        return "red" if v > 0.35 else "brown"
    if deg < 45:
        return "brown" if v < 0.65 or s < 0.45 else "orange"
    if deg < 70:
        return "yellow" if v > 0.6 else "brown"
    if deg < 165:
        return "green"
    if deg < 255:
        return "blue"
    if deg < 290:
        return "purple"
    return "pink"


def tokenize(text: str) -> list[str]:
    """Lower-case word tokens (letters, with inner apostrophes); the tokeniser of every word statistic."""
    return re.findall(r"[a-z]+(?:'[a-z]+)?", text.lower())


# ----------------------------------------------------------------------------------------------------------
# Rendering (seeded).


@dataclass(frozen=True)
class GeneratedInstruction:
    text: str
    description: PathDescription
    stop_phrase: str | None  # the words naming the stop landmark (e.g. "bed", "red chair"), if any


class _Clause:
    """A phrase for one or more path events, in a short and a long wording."""

    __slots__ = ("lead", "priority", "s", "variants")

    def __init__(self, s: float, variants: list[str], priority: int, lead: str | None = None) -> None:
        self.s = s
        self.variants = variants  # [short, long] wordings; the length fitter picks one
        self.priority = priority  # 0: always kept; higher: dropped first to meet the length target
        self.lead = lead  # "when ..." form usable before a following turn


# Priorities of clauses (higher = dropped first when the sampled length target is short).
_KEEP, _TURN, _LANDMARK, _EXTRA = 0, 1, 2, 3
_MOVE = ("walk", "go", "head", "move", "continue", "proceed")
_STOP_VERBS = ("stop", "wait", "stand", "stop and wait")


class _Renderer:
    def __init__(self, desc: PathDescription, rng: np.random.Generator, cfg: InstructionConfig) -> None:
        self.d = desc
        self.rng = rng
        self.cfg = cfg
        self._names: dict[str, str] = {}
        self._last_first = ""

    def pick(self, options: Sequence[str]) -> str:
        """A random option, avoiding one that starts with the same word as the previous pick."""
        fresh = [o for o in options if o.split(" ", 1)[0] != self._last_first] or list(options)
        out = fresh[int(self.rng.integers(len(fresh)))]
        self._last_first = out.split(" ", 1)[0]
        return out

    def move(self) -> str:
        return _MOVE[int(self.rng.integers(len(_MOVE)))]

    def obj(self, o: SceneObject) -> str:
        if o.id not in self._names:
            names = CATEGORY_NAMES.get(o.category, (o.category.replace("_", " "),))
            name = names[int(self.rng.integers(len(names)))]
            col = color_name(o.color)
            if col and col != "dark" and self.rng.random() < self.cfg.color_prob:
                name = f"{col} {name}"
            self._names[o.id] = name
        return self._names[o.id]

    def room(self, r: Room) -> str:
        key = "room:" + r.name
        if key not in self._names:
            names = ROOM_NAMES.get(r.type, (r.type.replace("_", " "),))
            self._names[key] = names[int(self.rng.integers(len(names)))]
        return self._names[key]

    # -- single events -------------------------------------------------------------------------------
    def turn_words(self, t: Turn) -> list[str]:
        d = t.direction
        if t.kind == "around":  # a hairpin in the middle of a path
            return [
                f"make a sharp {d}",
                f"turn sharply {d}",
                f"take a sharp {d}",
                f"turn sharply to the {d}",
                f"make a hard {d}",
                f"turn {d} and head back",
            ]
        if t.kind == "slight":
            return [
                f"bear {d}",
                f"veer {d}",
                f"turn slightly {d}",
                f"make a slight {d}",
                f"go slightly {d}",
                f"take a slight {d}",
                f"veer slightly to the {d}",
                f"turn slightly to your {d}",
            ]
        return [
            f"turn {d}",
            f"take a {d}",
            f"make a {d}",
            f"turn to your {d}",
            f"take a {d} turn",
            f"go {d}",
            f"make a {d} turn",
            f"turn to the {d}",
            f"hang a {d}",
        ]

    def initial_turn_words(self, t: Turn) -> list[str]:
        d = t.direction
        if t.kind == "around":
            return [
                "turn around",
                "turn all the way around",
                "turn to face the other way",
                "turn to face the opposite direction",
                "turn around completely",
                "turn back",
            ]
        if t.kind == "slight":
            return [
                f"turn slightly {d}",
                f"face slightly to your {d}",
                f"turn a bit to the {d}",
                f"turn slightly to your {d}",
                f"veer {d}",
            ]
        return [
            f"turn {d}",
            f"turn to your {d}",
            f"face {d}",
            f"turn to the {d}",
            f"turn to face {d}",
            f"start by turning {d}",
        ]

    def room_change_clause(self, rc: RoomChange) -> _Clause:
        to = self.room(rc.to_room)
        fr = self.room(rc.from_room) if rc.from_room is not None else None
        v = self.move()
        short = [
            f"enter the {to}",
            f"{v} into the {to}",
            f"step into the {to}",
            f"make your way into the {to}",
        ]
        long = [
            f"{v} through the doorway into the {to}",
            f"{v} through the door into the {to}",
            f"{v} through the open door to the {to}",
        ]
        if rc.to_room.type in CORRIDOR_TYPES:
            short += [f"{v} out into the {to}", f"step out into the {to}"]
        salient = self._salient(rc.to_room)
        if salient is not None:
            n = self.obj(salient)
            long += [f"enter the {to} with the {n}", f"{v} into the {to} with the {n}"]
        leaving_start = rc.from_room is not None and rc.from_room is self.d.start_room
        if fr is not None and rc.from_room.type not in CORRIDOR_TYPES and leaving_start:
            short += [f"exit the {fr}", f"leave the {fr}", f"{v} out of the {fr}", f"get out of the {fr}"]
            long += [
                f"exit the {fr} and enter the {to}",
                f"{v} out of the {fr} into the {to}",
                f"leave the {fr} through the door",
                f"exit the {fr} into the {to}",
                f"leave the {fr} and {v} into the {to}",
            ]
        elif fr is not None and rc.from_room.type not in CORRIDOR_TYPES:
            long += [f"{v} through the {fr} into the {to}", f"{v} across the {fr} and into the {to}"]
        elif fr is not None:
            long += [
                f"{v} down the {fr} into the {to}",
                f"{v} down the {fr} and enter the {to}",
                f"{v} to the end of the {fr} and into the {to}",
                f"{v} along the {fr} into the {to}",
                f"{v} straight until you reach the {to}",
            ]
        lead = self.pick(
            [
                f"once you enter the {to}",
                f"when you get to the {to}",
                f"once inside the {to}",
                f"when you are in the {to}",
                f"as you enter the {to}",
                f"as soon as you enter the {to}",
                f"after entering the {to}",
                f"once you are in the {to}",
            ]
        )
        return _Clause(rc.s, [self.pick(short), self.pick(long)], _KEEP, lead=lead)

    def landmark_clause(self, lp: LandmarkPass, priority: int) -> _Clause:
        n = self.obj(lp.obj)
        v = self.move()
        if lp.side == "ahead":
            short = [f"{v} towards the {n}", f"{v} toward the {n}", f"{v} to the {n}", f"{v} up to the {n}"]
            long = [
                f"{v} straight towards the {n}",
                f"{v} straight ahead toward the {n}",
                f"{v} forward until you reach the {n}",
                f"{v} in the direction of the {n}",
                f"{v} straight until you get to the {n}",
            ]
            lead = self.pick(
                [
                    f"when you reach the {n}",
                    f"at the {n}",
                    f"once you get to the {n}",
                    f"when you get to the {n}",
                    f"once you reach the {n}",
                ]
            )
        else:
            side = lp.side
            short = [f"{v} past the {n}", f"pass the {n}", f"{v} by the {n}", f"{v} straight past the {n}"]
            long = [
                f"{v} past the {n} on your {side}",
                f"keep the {n} on your {side}",
                f"pass the {n} on your {side}",
                f"{v} forward, passing the {n} on your {side}",
                f"{v} with the {n} on your {side}",
                f"{v} past the {n} to your {side}",
                f"{v} straight, keeping the {n} to your {side}",
            ]
            lead = self.pick(
                [
                    f"when you reach the {n}",
                    f"after passing the {n}",
                    f"once you pass the {n}",
                    f"at the {n}",
                    f"just past the {n}",
                    f"after you pass the {n}",
                    f"when you get to the {n}",
                ]
            )
        return _Clause(lp.s, [self.pick(short), self.pick(long)], priority, lead=lead)

    def straight_clause(self, s: float, room: Room | None) -> _Clause:
        v = self.move()
        short = [
            f"{v} straight",
            f"{v} forward",
            f"{v} straight ahead",
            "keep going straight",
            "keep walking",
        ]
        long = [
            f"{v} straight ahead for a few steps",
            "keep walking straight ahead",
            f"{v} forward a few steps",
        ]
        if room is not None:
            r = self.room(room)
            if room.type in CORRIDOR_TYPES:
                long += [f"{v} down the {r}", f"{v} along the {r}", f"{v} straight down the {r}"]
            else:
                long += [f"{v} across the {r}", f"{v} through the {r}", f"{v} straight through the {r}"]
        return _Clause(s, [self.pick(short), self.pick(long)], _TURN)

    def stop_clause(self) -> _Clause:
        d = self.d
        s = d.length
        sv = _STOP_VERBS[int(self.rng.integers(len(_STOP_VERBS)))]
        v = self.move()
        r = self.room(d.goal_room) if d.goal_room is not None else None
        if d.stop_landmark is not None:
            n = self.obj(d.stop_landmark)
            if d.stop_relation == "in_front_of":
                rels = ("in front of", "at", "just before", "facing", "in front of")
            else:
                rels = ("next to", "by", "beside", "near", "right next to", "next to", "by")
            rel = rels[int(self.rng.integers(len(rels)))]
            short = [
                f"{sv} {rel} the {n}",
                f"stop when you reach the {n}",
                f"stop once you get to the {n}",
                f"{v} to the {n} and stop",
                f"{v} to the {n} and wait there",
                f"{sv} {rel} the {n}",
                f"stop as soon as you reach the {n}",
                f"wait once you are {rel} the {n}",
            ]
            if d.stop_second is not None:
                n2 = self.obj(d.stop_second)
                short += [f"{sv} between the {n} and the {n2}", f"stop between the {n} and the {n2}"]
            long = [f"{sv} {rel} the {n}"]
            if r is not None:
                long = [
                    f"{sv} {rel} the {n} in the {r}",
                    f"{sv} in the {r} {rel} the {n}",
                    f"stop in the {r} once you reach the {n}",
                    f"{v} to the {n} in the {r} and stop there",
                ]
            return _Clause(s, [self.pick(short), self.pick(long)], _KEEP)
        entered = any(rc.to_room is d.goal_room for rc in d.room_changes)
        if r is not None and entered:  # the instruction already takes the robot into the goal room
            short = ["stop there", "wait there", f"{sv} just inside", "stop after a few steps", "stop"]
            long = [f"stop in the middle of the {r}", f"{v} a few steps into the {r} and stop"]
            return _Clause(s, [self.pick(short), self.pick(long)], _KEEP)
        if r is not None:
            short = [
                f"{sv} in the {r}",
                f"stop once you are in the {r}",
                f"stop inside the {r}",
                f"wait just inside the {r}",
                f"stop once inside the {r}",
            ]
            long = [
                f"stop in the middle of the {r}",
                f"wait once you are inside the {r}",
                f"{v} into the {r} and stop there",
                f"{sv} when you are inside the {r}",
            ]
            return _Clause(s, [self.pick(short), self.pick(long)], _KEEP)
        return _Clause(s, ["stop", "wait there", "stop there"], _KEEP)

    # -- the whole instruction -----------------------------------------------------------------------
    def clauses(self) -> list[_Clause]:
        d, cfg = self.d, self.cfg
        out: list[_Clause] = []
        if d.initial_turn is not None:
            w = self.pick(self.initial_turn_words(d.initial_turn))
            out.append(_Clause(0.0, [w, w], _KEEP))
        events: list[tuple[float, int, object]] = []
        events += [(t.s, 1, t) for t in d.turns]
        events += [(rc.s, 0, rc) for rc in d.room_changes]
        events += [(lp.s, 2, lp) for lp in d.landmarks]
        events.sort(key=lambda e: (e[0], e[1]))
        consumed: set[int] = set()
        pending: _Clause | None = None  # previous landmark/room clause, may become the turn's lead
        last_s, landmarks_in_stretch = 0.0, 0
        for i, (s, kind, ev) in enumerate(events):
            if id(ev) in consumed:
                continue
            if kind == 1:
                assert isinstance(ev, Turn)
                landmarks_in_stretch = 0
                if s - last_s > 3.0:  # a long stretch before this turn
                    out.append(self.straight_clause((last_s + s) / 2, self._room_before(s)))
                words = self.pick(self.turn_words(ev))
                nxt = events[i + 1] if i + 1 < len(events) else None
                if pending is not None and s - pending.s < cfg.near_event_dist and self.rng.random() < 0.45:
                    out.remove(pending)
                    text = f"{pending.lead}, {words}"
                    out.append(_Clause(s, [text, text], _KEEP))
                elif (
                    nxt is not None
                    and nxt[1] == 0
                    and nxt[0] - s < cfg.near_event_dist
                    and self.rng.random() < 0.5
                ):
                    rc = nxt[2]
                    assert isinstance(rc, RoomChange)
                    consumed.add(id(rc))
                    to = self.room(rc.to_room)
                    text = self.pick(
                        [
                            f"{words} into the {to}",
                            f"{words} and enter the {to}",
                            f"{words} and {self.move()} into the {to}",
                        ]
                    )
                    out.append(_Clause(s, [text, text], _KEEP))
                else:
                    lm = self._landmark_near(s, events, consumed)
                    variants = [words]
                    if lm is not None:
                        consumed.add(id(lm))
                        n = self.obj(lm.obj)
                        rel = "before" if lm.s > s else self.pick(("at", "after", "just past", "by"))
                        variants.append(f"{words} {rel} the {n}")
                    else:
                        variants.append(
                            self.pick(
                                [
                                    f"{words} and {self.move()} straight",
                                    f"{words} and go forward",
                                    f"{words} and continue",
                                    f"{words} and keep going",
                                ]
                            )
                        )
                    out.append(_Clause(s, variants, _LANDMARK if ev.kind == "slight" else _TURN))
                pending = None
            elif kind == 0:
                assert isinstance(ev, RoomChange)
                landmarks_in_stretch = 0
                pending = self.room_change_clause(ev)
                out.append(pending)
            else:
                assert isinstance(ev, LandmarkPass)
                landmarks_in_stretch += 1
                c = self.landmark_clause(ev, _LANDMARK if landmarks_in_stretch == 1 else _EXTRA)
                out.append(c)
                pending = c
            last_s = s
        if not out or (len(out) == 1 and d.initial_turn is not None):
            out.append(self.straight_clause(d.length / 2, d.start_room))
        out.append(self.stop_clause())
        return out

    def _salient(self, room: Room) -> SceneObject | None:
        return dict(self.d.salient).get(room.name)

    def _room_before(self, s: float) -> Room | None:
        room = self.d.start_room
        for rc in self.d.room_changes:
            if rc.s <= s:
                room = rc.to_room
        return room

    def _landmark_near(self, s: float, events: list[tuple[float, int, object]], consumed: set[int]):
        for e in events:
            if e[1] == 2 and abs(e[0] - s) < 1.0 and id(e[2]) not in consumed:
                return e[2]
        return None

    def fit(self, clauses: list[_Clause], target: int) -> list[str]:
        """Choose a wording per clause and drop low-priority ones so the word count approaches `target`."""
        choice = [int(self.rng.integers(len(c.variants))) for c in clauses]
        alive = [True] * len(clauses)

        def words() -> int:
            return sum(
                len(tokenize(c.variants[k])) + 1 for c, k, a in zip(clauses, choice, alive, strict=True) if a
            )

        order = [int(i) for i in self.rng.permutation(len(clauses))]

        def drop(prio: int) -> None:
            for i in order:
                if words() <= target + 2:
                    return
                if clauses[i].priority == prio:
                    alive[i] = False

        drop(_EXTRA)  # too long: drop extra landmarks, use shorter wordings, then drop landmarks/slight turns
        for i in order:
            if words() <= target:
                break
            choice[i] = min(range(len(clauses[i].variants)), key=lambda k: len(clauses[i].variants[k]))
        drop(_LANDMARK)
        if target <= 20:  # a terse instruction ("go into the kitchen and stop by the sink") skips turns
            drop(_TURN)
        for i in order:  # too short: longer wordings
            if words() >= target:
                break
            choice[i] = max(range(len(clauses[i].variants)), key=lambda k: len(clauses[i].variants[k]))
        return [c.variants[k] for c, k, a in zip(clauses, choice, alive, strict=True) if a]

    def join(self, phrases: list[str]) -> str:
        n = len(phrases)
        # number of sentences: ~ one per 1.3-2.5 phrases (R2R: 2.4 sentences per instruction)
        k = int(np.clip(round(n / self.rng.uniform(1.3, 2.5)), 1, n))
        cuts = (
            sorted(int(c) for c in self.rng.choice(np.arange(1, n), size=k - 1, replace=False))
            if k > 1
            else []
        )
        groups, prev = [], 0
        for c in [*cuts, n]:
            groups.append(phrases[prev:c])
            prev = c
        sentences = []
        for si, g in enumerate(groups):
            text = g[0]
            if si > 0 and self.rng.random() < 0.2:
                text = self.pick(["then ", "next, ", "from there, ", "after that, ", "now "]) + text
            for j, p in enumerate(g[1:]):
                last = j == len(g) - 2
                conns = (
                    [" and ", ", then ", " then ", ", and ", " and then "]
                    if last
                    else [", ", " and ", ", then "]
                )
                text += conns[int(self.rng.integers(len(conns)))] + p
            sentences.append(text[0].upper() + text[1:] + ".")
        return self._outdoor(" ".join(sentences))

    def _outdoor(self, text: str) -> str:
        """Prepositions of outdoor rooms: on/onto the balcony rather than in/into it."""
        names = {self._names["room:" + r.name] for r in self._rooms() if r.type in OUTDOOR_TYPES}
        for n in names:
            text = re.sub(rf"\b(?:just )?inside the {n}\b", f"on the {n}", text)
            text = re.sub(rf"\binto the {n}\b", f"onto the {n}", text)
            text = re.sub(rf"\bout of the {n}\b", f"off the {n}", text)
            text = re.sub(rf"\bin the {n}\b", f"on the {n}", text)
        return text

    def _rooms(self) -> list[Room]:
        rooms = [self.d.start_room, self.d.goal_room, *(rc.to_room for rc in self.d.room_changes)]
        return [r for r in rooms if r is not None and "room:" + r.name in self._names]


def render_instruction(
    desc: PathDescription, seed: int | np.random.Generator, config: InstructionConfig | None = None
) -> GeneratedInstruction:
    """Phrase `desc` as an R2R-style instruction; the same seed gives the same text."""
    cfg = config or InstructionConfig()
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    r = _Renderer(desc, rng, cfg)
    target = int(
        np.clip(round(rng.normal(cfg.target_words_mean, cfg.target_words_std)), cfg.min_words, cfg.max_words)
    )
    clauses = r.clauses()
    text = r.join(r.fit(clauses, target))
    stop = r.obj(desc.stop_landmark) if desc.stop_landmark is not None else None
    return GeneratedInstruction(text=text, description=desc, stop_phrase=stop)


def generate_instruction(
    path_xy: Sequence[Sequence[float]] | np.ndarray,
    spec: SceneSpec,
    start_yaw: float | None,
    seed: int | np.random.Generator,
    config: InstructionConfig | None = None,
) -> GeneratedInstruction:
    """R2R-style instruction for following `path_xy` (N, 2) [m] through `spec` from heading `start_yaw`."""
    return render_instruction(describe_path(path_xy, spec, start_yaw, config), seed, config)


def objectnav_instruction(category: str) -> str:
    """RoboTHOR-style object-goal instruction: "find the <category>"."""
    return f"find the {category_phrase(category)}"


# ----------------------------------------------------------------------------------------------------------
# Statistics against a reference corpus.


@dataclass(frozen=True)
class InstructionStats:
    n: int  # [-] instructions
    mean_words: float
    median_words: float
    std_words: float
    mean_sentences: float
    vocab_size: int  # [-] word types
    distinct_1: float  # distinct unigrams / unigrams
    distinct_2: float
    distinct_3: float


@dataclass(frozen=True)
class VocabularyOverlap:
    type_overlap: float  # fraction of generated word types that occur in the reference vocabulary
    token_coverage: float  # fraction of generated tokens whose type occurs in the reference vocabulary
    reference_type_coverage: float  # fraction of reference word types the generator ever uses
    oov_types: tuple[str, ...]  # generated types missing from the reference, most frequent first


def _distinct(tok_lists: Sequence[list[str]], n: int) -> float:
    grams: Counter[tuple[str, ...]] = Counter()
    for t in tok_lists:
        grams.update(tuple(t[i : i + n]) for i in range(len(t) - n + 1))
    total = sum(grams.values())
    return len(grams) / total if total else 0.0


def instruction_stats(texts: Sequence[str]) -> InstructionStats:
    """Length, sentence and diversity statistics (distinct-n over the whole set, Li et al. 2016)."""
    if not texts:
        raise EpisodeError("instruction_stats: no instructions")
    toks = [tokenize(t) for t in texts]
    lens = np.array([len(t) for t in toks], dtype=float)
    sents = [len([s for s in re.split(r"[.!?]+", t) if tokenize(s)]) for t in texts]
    vocab = {w for t in toks for w in t}
    return InstructionStats(
        n=len(texts),
        mean_words=float(lens.mean()),
        median_words=float(np.median(lens)),
        std_words=float(lens.std()),
        mean_sentences=float(np.mean(sents)),
        vocab_size=len(vocab),
        distinct_1=_distinct(toks, 1),
        distinct_2=_distinct(toks, 2),
        distinct_3=_distinct(toks, 3),
    )


def vocabulary_overlap(generated: Sequence[str], reference: Sequence[str]) -> VocabularyOverlap:
    gen = Counter(w for t in generated for w in tokenize(t))
    ref = {w for t in reference for w in tokenize(t)}
    if not gen or not ref:
        raise EpisodeError("vocabulary_overlap: empty corpus")
    inside = [w for w in gen if w in ref]
    return VocabularyOverlap(
        type_overlap=len(inside) / len(gen),
        token_coverage=sum(gen[w] for w in inside) / sum(gen.values()),
        reference_type_coverage=len(inside) / len(ref),
        oov_types=tuple(w for w, _ in gen.most_common() if w not in ref),
    )


def r2r_instructions_path() -> Path:
    from robot_nav.paths import shared_dir

    return shared_dir() / "instructions" / "R2R_val_unseen.json"


def load_r2r_instructions(path: str | Path | None = None) -> list[str] | None:
    """The human R2R val_unseen instructions (list of strings), or None when ../shared is absent."""
    p = Path(path) if path is not None else r2r_instructions_path()
    if not p.is_file():
        return None
    try:
        data = json.loads(p.read_text())
        return [str(i) for e in data for i in e["instructions"]]
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise EpisodeError(f"{p}: not an R2R instruction file ({exc})") from exc
