"""Phrase banks: several English phrasings per object category and room type (the contrastive targets).

Any category name works: known ones get hand-written phrasings, unknown ones ("wine_rack") get generic
ones built from the name ("a wine rack", "the wine rack", ...). Background categories (walls, floor,
ceiling, door frames) are the "background" phrases of the alignment softmax.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot_nav.errors import ConfigError
from robot_nav.tasks.instructions import COLOR_NAMES

# Hand-written phrasings; the first entry is the canonical one.
PHRASES: dict[str, tuple[str, ...]] = {
    "bed": ("a bed", "a double bed", "the bed", "a single bed", "the bed with pillows"),
    "sofa": ("a sofa", "the couch", "a sofa", "a settee", "the living room couch"),
    "armchair": ("an armchair", "the arm chair", "a lounge chair", "an easy chair"),
    "chair": ("a chair", "the chair", "a wooden chair", "a dining chair"),
    "table": ("a table", "the table", "a wooden table", "a small table"),
    "dining_table": ("a dining table", "the dining room table", "a long dining table", "the kitchen table"),
    "coffee_table": ("a coffee table", "the low table", "a coffee table by the sofa"),
    "desk": ("a desk", "the writing desk", "an office desk", "a computer desk"),
    "fridge": ("a fridge", "the refrigerator", "a fridge freezer", "the fridge"),
    "refrigerator": ("a refrigerator", "the fridge", "a fridge freezer"),
    "stove": ("a stove", "the oven", "a cooker", "the stove top"),
    "oven": ("an oven", "the stove", "a cooker"),
    "sink": ("a sink", "the kitchen sink", "a wash basin", "the sink"),
    "counter": ("a counter", "the kitchen counter", "a countertop", "the worktop"),
    "kitchen_counter": ("a kitchen counter", "the countertop", "the worktop"),
    "cabinet": ("a cabinet", "the cupboard", "a storage cabinet", "the cabinets"),
    "toilet": ("a toilet", "the toilet", "a toilet bowl", "the loo"),
    "bathtub": ("a bathtub", "the bath tub", "a bath", "the tub"),
    "shower": ("a shower", "the shower stall", "a shower cabin"),
    "wardrobe": ("a wardrobe", "the closet", "a clothes cabinet", "the armoire"),
    "dresser": ("a dresser", "the chest of drawers", "a bureau"),
    "nightstand": ("a nightstand", "the bedside table", "a night table"),
    "bookshelf": ("a bookshelf", "the bookcase", "a shelf with books", "the shelves"),
    "shelf": ("a shelf", "the shelves", "a shelving unit"),
    "tv": ("a tv", "the television", "a tv screen", "the tv stand"),
    "tv_stand": ("a tv stand", "the television cabinet", "a media console"),
    "plant": ("a plant", "the potted plant", "a houseplant", "a plant in a pot"),
    "lamp": ("a lamp", "the floor lamp", "a standing lamp"),
    "rug": ("a rug", "the carpet", "a floor rug"),
    "painting": ("a painting", "the picture on the wall", "a framed picture", "the artwork"),
    "mirror": ("a mirror", "the wall mirror", "a large mirror"),
    "washing_machine": ("a washing machine", "the washer", "a laundry machine"),
    "piano": ("a piano", "the piano", "an upright piano"),
    "stairs": ("stairs", "the staircase", "the steps", "a flight of stairs"),
    "door": ("a door", "the doorway", "an open door", "the door"),
    "door_frame": ("a door frame", "the doorway", "a door opening"),
    "window": ("a window", "the windows", "a glass window"),
    "curtain": ("a curtain", "the drapes", "window curtains"),
    "door_mat": ("a door mat", "the doormat", "a mat by the door"),
    "wall": ("a wall", "the wall", "a plain wall", "the white wall"),
    "floor": ("the floor", "a wooden floor", "the tiled floor", "the ground"),
    "ceiling": ("the ceiling", "a white ceiling"),
}

ROOM_PHRASES: dict[str, tuple[str, ...]] = {
    "kitchen": ("a kitchen", "the kitchen", "a cooking area", "the kitchen area"),
    "bedroom": ("a bedroom", "the bedroom", "a sleeping room", "the master bedroom"),
    "bathroom": ("a bathroom", "the bathroom", "a washroom", "the restroom"),
    "living_room": ("a living room", "the lounge", "the sitting room", "the family room"),
    "dining_room": ("a dining room", "the dining area", "the dining room"),
    "hallway": ("a hallway", "the corridor", "the hall", "a passage"),
    "corridor": ("a corridor", "the hallway", "the hall"),
    "office": ("an office", "the study", "a home office", "the work room"),
    "closet": ("a closet", "the walk-in closet", "a storage room"),
    "balcony": ("a balcony", "the terrace", "the patio"),
    "laundry": ("a laundry room", "the utility room", "the laundry"),
    "entrance": ("an entrance", "the entryway", "the foyer", "the entrance hall"),
    "storage": ("a storage room", "the storeroom", "a closet"),
}

BACKGROUND_CATEGORIES: tuple[str, ...] = ("wall", "floor", "ceiling")
BACKGROUND_PHRASES: tuple[str, ...] = ("a wall", "the floor", "the ceiling", "a plain wall", "the ground")


def category_text(name: str) -> str:
    """'dining_table' -> 'dining table'."""
    return " ".join(name.replace("_", " ").replace("-", " ").split()).lower()


def phrases_for(name: str, room: bool = False) -> tuple[str, ...]:
    """Phrasings for an object category (room=False) or a room type (room=True); generic if unknown."""
    key = name.lower()
    table = ROOM_PHRASES if room else PHRASES
    if key in table:
        return table[key]
    text = category_text(name)
    if room:
        return (f"a {text}", f"the {text}", f"a {text} room" if "room" not in text else f"the {text} area")
    return (f"a {text}", f"the {text}", f"a {text} in a room")


@dataclass(frozen=True)
class PhraseBank:
    """Classes with several phrasings each and their text embeddings (C, P, 384), padded by repetition."""

    names: tuple[str, ...]  # class names, e.g. ("bed", "sofa", ...)
    phrases: tuple[tuple[str, ...], ...]  # phrasings per class
    embeddings: np.ndarray  # (C, P, 384) float32 unit rows; class c's phrasings repeated to length P

    def __post_init__(self) -> None:
        if len(self.names) != len(self.phrases) or self.embeddings.shape[0] != len(self.names):
            raise ConfigError("PhraseBank: names, phrases and embeddings disagree in length")
        if self.embeddings.ndim != 3:
            raise ConfigError(f"PhraseBank.embeddings must be (C, P, D), got {self.embeddings.shape}")

    @property
    def prototypes(self) -> np.ndarray:
        """(C, D) mean phrasing embedding per class, re-normalised."""
        m = self.embeddings.mean(axis=1)
        return (m / np.maximum(np.linalg.norm(m, axis=1, keepdims=True), 1e-12)).astype(np.float32)

    def index(self, name: str) -> int:
        return self.names.index(name)


def build_phrase_bank(names: tuple[str, ...], encoder, room: bool = False) -> PhraseBank:
    """Encode the phrasings of each class with a `TextEncoder` -> PhraseBank."""
    if not names:
        raise ConfigError("build_phrase_bank needs at least one class name")
    phrases = tuple(phrases_for(n, room) for n in names)
    p_max = max(len(p) for p in phrases)
    flat = [p for ps in phrases for p in ps]
    embs = encoder.encode(flat)
    out = np.zeros((len(names), p_max, embs.shape[1]), dtype=np.float32)
    row = 0
    for c, ps in enumerate(phrases):
        e = embs[row : row + len(ps)]
        row += len(ps)
        reps = np.resize(np.arange(len(ps)), p_max)
        out[c] = e[reps]
    return PhraseBank(tuple(names), phrases, out)


# Colour words of the patch encoder's colour-attributed target: what `tasks.instructions.color_name` says of
# an object's rgb (`COLOR_NAMES`, same order) but "dark", its word for dull dark colours, which is never said
# in an instruction.
COLOR_WORDS: tuple[str, ...] = tuple(w for w in COLOR_NAMES if w != "dark")


def color_phrases(color: str, name: str) -> tuple[str, ...]:
    """Phrasings of an object category with a colour: ('the blue rug', 'a blue rug')."""
    text = category_text(name)
    article = "an" if color[0] in "aeiou" else "a"
    return (f"the {color} {text}", f"{article} {color} {text}")


def build_color_bank(names: tuple[str, ...], encoder, colors: tuple[str, ...] = COLOR_WORDS) -> PhraseBank:
    """Colour x category phrase bank: class index = object index * len(colors) + colour index."""
    if not names or not colors:
        raise ConfigError("build_color_bank needs at least one class name and one colour")
    pairs = [(n, c) for n in names for c in colors]
    phrases = tuple(color_phrases(c, n) for n, c in pairs)
    embs = encoder.encode([p for ps in phrases for p in ps])  # (C * 2, D)
    out = embs.reshape(len(pairs), 2, -1).astype(np.float32)
    return PhraseBank(tuple(f"{c} {n}" for n, c in pairs), phrases, out)
