"""Scene registry and splits: `scenes/manifest.json` names every scene; specs are built on demand.

Splits: train / val_seen / val_unseen / test. val_seen *is* the train scene set (new episodes on seen
scenes); train, val_unseen and test are disjoint. Procedural scenes are regenerated from their seed;
floor-plan scenes are imported from `robot_nav.paths.shared_dir()/floorplans/r2v/<file>` and are listed
as unavailable when shared/ is absent. A few procedural specs are committed under `scenes/specs/` (the
quick start's default scene `apt_demo` among them) and are read from there first.

    robot-nav scenes list --split val_unseen --json
    python -m robot_nav.scenes.registry --write-manifest   # regenerate scenes/manifest.json (~1 min)
"""

from __future__ import annotations

import argparse
import hashlib
import json
from dataclasses import asdict, dataclass, replace
from functools import lru_cache
from pathlib import Path

from robot_nav.errors import SceneError
from robot_nav.paths import cache_dir, scenes_dir, shared_dir
from robot_nav.scenes.spec import SPLITS, SceneSpec, load_scene_spec, save_scene_spec
from robot_nav.scenes.types import BuiltScene

MANIFEST_VERSION = 1
PROCEDURAL_SPLITS: tuple[tuple[str, range], ...] = (
    ("train", range(0, 200)),
    ("val_unseen", range(200, 250)),
    ("test", range(250, 300)),
)
FLOORPLAN_SPLIT_PERCENT: tuple[tuple[str, int], ...] = (("train", 70), ("val_unseen", 85), ("test", 100))


@dataclass(frozen=True)
class SceneInfo:
    name: str
    source: str  # "procedural" | "floorplan"
    split: str  # "train" | "val_unseen" | "test" (val_seen lists the train scenes)
    seed: int | None = None  # procedural seed
    floorplan: str | None = None  # R2V file name (under shared/floorplans/r2v)
    area_m2: float = 0.0  # [m^2] floor area
    rooms: int = 0
    objects: int = 0
    available: bool = True  # False: a floor-plan scene while shared/ is absent

    def to_dict(self) -> dict:
        return asdict(self)


def manifest_path() -> Path:
    return scenes_dir() / "manifest.json"


def floorplan_dir() -> Path:
    return shared_dir() / "floorplans" / "r2v"


def committed_spec_path(name: str) -> Path:
    return scenes_dir() / "specs" / f"{name}.json"


@lru_cache(maxsize=4)
def _read_manifest(path: str, mtime: float) -> tuple[SceneInfo, ...]:
    del mtime
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise SceneError(f"{path}: cannot read scene manifest ({exc})") from exc
    if data.get("version") != MANIFEST_VERSION:
        raise SceneError(f"{path}: version: expected {MANIFEST_VERSION}, got {data.get('version')!r}")
    out = []
    for i, e in enumerate(data.get("scenes", [])):
        try:
            out.append(SceneInfo(**{k: e[k] for k in e if k != "available"}))
        except TypeError as exc:
            raise SceneError(f"{path}: scenes[{i}]: {exc}") from exc
    return tuple(out)


def _manifest() -> tuple[SceneInfo, ...]:
    p = manifest_path()
    if not p.is_file():
        raise SceneError(
            f"{p}: scene manifest missing (regenerate: python -m robot_nav.scenes.registry --write-manifest)"
        )
    return _read_manifest(str(p), p.stat().st_mtime)


def _available(s: SceneInfo, fp_dir: Path, have_fp: bool) -> SceneInfo:
    avail = True if s.source != "floorplan" else have_fp and (fp_dir / str(s.floorplan)).is_file()
    return replace(s, available=avail)


def list_scenes(split: str | None = None) -> list[SceneInfo]:
    """Scenes of `split` (None: all). Floor-plan scenes carry available=False when shared/ is absent."""
    if split is not None and split not in SPLITS:
        raise SceneError(f"--split: must be one of {list(SPLITS)}, got {split!r}")
    fp_dir = floorplan_dir()  # once per call: resolving shared/ costs a few stat calls
    have_fp = fp_dir.is_dir()
    want = "train" if split == "val_seen" else split
    return [_available(s, fp_dir, have_fp) for s in _manifest() if want is None or s.split == want]


def scene_info(name: str) -> SceneInfo:
    for s in _manifest():
        if s.name == name:
            fp_dir = floorplan_dir()
            return _available(s, fp_dir, fp_dir.is_dir())
    raise SceneError(f"unknown scene {name!r} (see `robot-nav scenes list`)")


def load_named_spec(name: str) -> SceneSpec:
    """SceneSpec of a registered scene (committed JSON first, else regenerated/imported)."""
    p = committed_spec_path(name)
    if p.is_file():
        return load_scene_spec(p)
    info = scene_info(name)
    if info.source == "procedural":
        from robot_nav.scenes.procedural import generate_apartment

        return generate_apartment(int(info.seed or 0), name=name, split=info.split)
    if info.source == "floorplan":
        src = floorplan_dir() / str(info.floorplan)
        if not src.is_file():
            raise SceneError(f"scene {name!r} needs the floor plan {src}, which is not available")
        cached = cache_dir() / "specs" / f"{name}-{_file_digest(src)}.json"
        if cached.is_file():
            try:
                return load_scene_spec(cached)
            except SceneError:
                pass
        from robot_nav.scenes.floorplan import import_floorplan

        spec = import_floorplan(src, name=name, split=info.split)
        save_scene_spec(spec, cached)
        return spec
    raise SceneError(f"scene {name!r}: unknown source {info.source!r}")


def _file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:12]


def resolve_scene(name_or_path: str) -> BuiltScene:
    """BuiltScene of "test_room", a spec JSON path, or a registered scene name."""
    from robot_nav.scenes.build import build_scene

    if name_or_path == "test_room":
        from robot_nav.scenes.test_room import build_test_room

        return build_test_room()
    p = Path(name_or_path)
    if p.suffix == ".json" and p.is_file():
        return build_scene(load_scene_spec(p))
    if p.suffix == ".json":
        raise SceneError(f"scene spec {p} does not exist")
    return build_scene(load_named_spec(name_or_path))


def resolve_scene_and_spec(name: str) -> tuple[BuiltScene, SceneSpec | None]:
    """(BuiltScene, SceneSpec or None for the built-in test room) of a scene name/path; SceneError naming it
    otherwise."""
    from robot_nav.scenes.build import build_scene

    if name == "test_room":
        return resolve_scene(name), None
    try:
        spec = resolve_spec(name)
    except SceneError:
        raise
    except (OSError, ValueError) as exc:
        raise SceneError(f"cannot load scene {name!r}: {exc}") from exc
    return build_scene(spec), spec


def resolve_spec(name_or_path: str) -> SceneSpec:
    """SceneSpec of a spec JSON path or a registered scene name."""
    p = Path(name_or_path)
    if p.suffix == ".json":
        return load_scene_spec(p)
    return load_named_spec(name_or_path)


# ----------------------------------------------------------------------------------------------------------
# Manifest generation.


def floorplan_split(file_name: str) -> str:
    """Deterministic split of a plan from the hash of its file name (70 / 15 / 15 %)."""
    h = int(hashlib.sha256(file_name.encode()).hexdigest(), 16) % 100
    for split, upto in FLOORPLAN_SPLIT_PERCENT:
        if h < upto:
            return split
    return "test"


def write_manifest(path: Path | None = None) -> dict:
    """Regenerate the manifest (all procedural seeds; every shared plan that imports). Returns a report."""
    from collections import Counter

    from robot_nav.scenes.floorplan import FloorplanSkip, import_floorplan
    from robot_nav.scenes.procedural import generate_apartment

    entries: list[SceneInfo] = []
    for split, seeds in PROCEDURAL_SPLITS:
        for seed in seeds:
            s = generate_apartment(seed, split=split)
            entries.append(
                SceneInfo(
                    s.name,
                    "procedural",
                    split,
                    seed=seed,
                    area_m2=round(s.area_m2, 2),
                    rooms=len(s.rooms),
                    objects=len(s.objects),
                )
            )
    skips: Counter[str] = Counter()
    files = sorted(floorplan_dir().glob("*.txt")) if floorplan_dir().is_dir() else []
    for f in files:
        split = floorplan_split(f.name)
        try:
            s = import_floorplan(f, name=f"fp_{f.stem}", split=split)
        except FloorplanSkip as exc:
            skips[exc.reason] += 1
            continue
        entries.append(
            SceneInfo(
                s.name,
                "floorplan",
                split,
                floorplan=f.name,
                area_m2=round(s.area_m2, 2),
                rooms=len(s.rooms),
                objects=len(s.objects),
            )
        )
    data = {
        "version": MANIFEST_VERSION,
        "note": "generated by python -m robot_nav.scenes.registry --write-manifest; val_seen = train scenes",
        "scenes": [{k: v for k, v in e.to_dict().items() if k != "available"} for e in entries],
    }
    out = path or manifest_path()
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(data, indent=0) + "\n")
    per = Counter((e.split, e.source) for e in entries)
    return {
        "floorplans_total": len(files),
        "floorplans_imported": sum(1 for e in entries if e.source == "floorplan"),
        "skip_reasons": dict(skips.most_common()),
        "per_split": {f"{a}/{b}": n for (a, b), n in sorted(per.items())},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--write-manifest", action="store_true")
    args = ap.parse_args()
    if args.write_manifest:
        print(json.dumps(write_manifest(), indent=1))


if __name__ == "__main__":
    main()
