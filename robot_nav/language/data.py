"""Training data for the patch encoder: renders of scenes with ground-truth labels per patch.

`render_views(spec, built, ...)` puts the SIM engineer's `SimRobot` at random navigable poses (the
SCENES engineer's `build_navgrid`) and keeps, per view, the RGB image, the object category of each pixel
(instance segmentation -> `GroundTruth.instance_categories`) and the room type of each pixel: the
pixel is back-projected with its depth and the ground-truth camera pose, moved 5 cm back along its ray
(so wall pixels fall in the room the camera looks into) and looked up in the spec's room polygons
(rasterised with OpenCV), and the colour word of each object pixel (`tasks.instructions.color_name` of the
spec object's colour, the word an instruction would use; None for walls/floors and dull colours). Patch
labels are majority votes (`vision.patch_labels`).

`synthetic_dataset(...)` makes a procedural stand-in with the same layout (coloured rectangles) for unit
tests of the model and loss only; it is never used for the shipped weights.

    python -m robot_nav.language.data --split train --scenes 2 --views 8
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import torch

from robot_nav.errors import ConfigError, RobotNavError
from robot_nav.language.vision import patch_labels
from robot_nav.robot.types import Pose2D

DATA_VERSION = 2  # bump when rendering or labelling changes (invalidates the dataset cache); 2: colours


@dataclass(frozen=True, eq=False)
class PatchDataset:
    """Images with per-patch class indices. Index -1 = no label (ignored by the loss)."""

    images: np.ndarray  # (N, H, W, 3) uint8
    object_labels: np.ndarray  # (N, g, g) int16 index into object_classes
    room_labels: np.ndarray  # (N, g, g) int16 index into room_classes
    object_classes: tuple[str, ...]
    room_classes: tuple[str, ...]
    scene_names: tuple[str, ...] = ()  # scene of each view (for reports)
    color_labels: np.ndarray | None = None  # (N, g, g) int16 index into vocab.COLOR_WORDS, -1 none/dull

    def __post_init__(self) -> None:
        n = len(self.images)
        if self.images.ndim != 4 or self.images.shape[-1] != 3 or self.images.dtype != np.uint8:
            raise ConfigError(
                f"PatchDataset.images must be (N, H, W, 3) uint8, got {self.images.dtype} {self.images.shape}"
            )
        if self.object_labels.shape[0] != n or self.room_labels.shape != self.object_labels.shape:
            raise ConfigError("PatchDataset: label arrays must be (N, g, g) and agree with the images")
        if self.color_labels is not None and self.color_labels.shape != self.object_labels.shape:
            raise ConfigError(
                f"PatchDataset.color_labels must be {self.object_labels.shape}, got {self.color_labels.shape}"
            )

    def __len__(self) -> int:
        return len(self.images)

    def remap(self, object_classes: tuple[str, ...], room_classes: tuple[str, ...]) -> PatchDataset:
        """Re-index labels onto other class lists (classes missing there become -1)."""

        def lut(src: tuple[str, ...], dst: tuple[str, ...]) -> np.ndarray:
            t = np.full(len(src) + 1, -1, dtype=np.int16)
            for i, name in enumerate(src):
                if name in dst:
                    t[i] = dst.index(name)
            return t

        lo, lr = lut(self.object_classes, object_classes), lut(self.room_classes, room_classes)
        return PatchDataset(
            self.images,
            lo[self.object_labels],
            lr[self.room_labels],
            object_classes,
            room_classes,
            self.scene_names,
            self.color_labels,
        )

    @staticmethod
    def concat(parts: Sequence[PatchDataset]) -> PatchDataset:
        if not parts:
            raise ConfigError("PatchDataset.concat needs at least one part")
        objs = tuple(sorted({c for p in parts for c in p.object_classes}))
        rooms = tuple(sorted({c for p in parts for c in p.room_classes}))
        re = [p.remap(objs, rooms) for p in parts]
        colors = [p.color_labels for p in re]
        return PatchDataset(
            np.concatenate([p.images for p in re]),
            np.concatenate([p.object_labels for p in re]),
            np.concatenate([p.room_labels for p in re]),
            objs,
            rooms,
            tuple(s for p in re for s in p.scene_names),
            None if any(c is None for c in colors) else np.concatenate(colors),  # all parts or none
        )


# --------------------------------------------------------------------------------------------------------
# Rendering
# --------------------------------------------------------------------------------------------------------


def room_index_grid(rooms, resolution: float, bounds: tuple[float, float, float, float]):
    """Rasterise room polygons -> (grid (H, W) int16 room-type index or -1, origin, types)."""
    types = tuple(sorted({r.type for r in rooms}))
    x0, y0, x1, y1 = bounds
    w = max(1, math.ceil((x1 - x0) / resolution) + 1)
    h = max(1, math.ceil((y1 - y0) / resolution) + 1)
    grid = np.full((h, w), -1, dtype=np.int16)
    for r in sorted(rooms, key=lambda r: -r.area):  # small rooms last: they win overlaps
        pts = np.array(
            [[(x - x0) / resolution, (y - y0) / resolution] for x, y in r.polygon], dtype=np.float64
        )
        cv2.fillPoly(grid, [np.round(pts).astype(np.int32)], int(types.index(r.type)))
    return grid, (x0, y0), types


def pixel_rooms(
    depth: np.ndarray,
    intrinsics,
    T_map_camera: np.ndarray,
    grid: np.ndarray,
    origin,
    resolution: float,
    back_off: float = 0.05,
) -> np.ndarray:
    """Room-type index (H, W) int16 per pixel (its hit point moved `back_off` metres back along the ray)."""
    h, w = depth.shape
    vv, uu = np.mgrid[0:h, 0:w]
    z = depth.astype(np.float64)
    ok = np.isfinite(z) & (z > 0)
    z = np.where(ok, z, 0.0)  # invalid pixels stay out (`inside` needs ok); no NaN reaches the int cast
    ray = np.stack(
        [(uu - intrinsics.cx) / intrinsics.fx, (vv - intrinsics.cy) / intrinsics.fy, np.ones_like(z)], -1
    )
    norm = np.linalg.norm(ray, axis=-1)
    dist = np.maximum(z * norm - back_off, 0.0)  # along the ray
    pc = ray / norm[..., None] * dist[..., None]  # (H, W, 3) camera
    pm = pc @ T_map_camera[:3, :3].T + T_map_camera[:3, 3]
    ix = np.floor((pm[..., 0] - origin[0]) / resolution).astype(np.int64)
    iy = np.floor((pm[..., 1] - origin[1]) / resolution).astype(np.int64)
    inside = ok & (ix >= 0) & (iy >= 0) & (ix < grid.shape[1]) & (iy < grid.shape[0])
    out = np.full((h, w), -1, dtype=np.int16)
    out[inside] = grid[iy[inside], ix[inside]]
    return out


def color_patch_labels(
    obj_px: torch.Tensor,
    col_px: torch.Tensor,
    obj_patch: np.ndarray,
    n_colors: int,
    min_fraction: float = 0.4,
) -> np.ndarray:
    """Per-patch colour index consistent with the patch's object label.

    obj_px, col_px (N, H, W) long pixel labels (-1 none); obj_patch (N, g, g) the patches' object labels
    (`patch_labels` of obj_px). The majority is taken over (object, colour) pairs, so a patch half red
    chair, half dull rug is not a "red rug": -1 where the winning pair's object is not the patch's."""
    pair = torch.where((obj_px >= 0) & (col_px >= 0), obj_px * n_colors + col_px, -1)
    n_pairs = (max(int(obj_px.max()), 0) + 1) * n_colors  # object indices run from 0 to obj_px.max()
    best = patch_labels(pair, obj_patch.shape[1], n_pairs, min_fraction).numpy()
    ok = (best >= 0) & (best // n_colors == obj_patch)
    return np.where(ok, best % n_colors, -1).astype(np.int16)


def render_views(
    spec,
    built,
    views: int,
    seed: int = 0,
    robot_spec=None,
    grid_size: int = 8,
    min_fraction: float = 0.4,
) -> PatchDataset:
    """Render `views` labelled frames of one scene from random navigable poses (uniform yaw)."""
    from robot_nav.language.vocab import COLOR_WORDS
    from robot_nav.robot.spec import load_robot_spec
    from robot_nav.scenes.navgrid import build_navgrid
    from robot_nav.sim.config import SimConfig
    from robot_nav.sim.sim_robot import SimRobot
    from robot_nav.tasks.instructions import color_name

    robot_spec = robot_spec or load_robot_spec()
    nav = build_navgrid(spec, robot_radius=robot_spec.footprint_radius)
    free = np.argwhere(nav.free)  # (M, 2) [iy, ix]
    if len(free) == 0:
        raise RobotNavError(f"scene {spec.name!r} has no navigable cell to render from")
    rng = np.random.default_rng(seed)
    xs = [p for r in spec.rooms for p in r.polygon]
    bounds = (
        built.bounds
        if not xs
        else (min(p[0] for p in xs), min(p[1] for p in xs), max(p[0] for p in xs), max(p[1] for p in xs))
    )
    rgrid, rorigin, room_types = room_index_grid(spec.rooms, 0.05, bounds)
    # spec object id (= its body's name) -> index of its colour word (-1: too dull to name)
    color_of = {
        o.id: COLOR_WORDS.index(w) if (w := color_name(o.color)) in COLOR_WORDS else -1 for o in spec.objects
    }
    images, obj_px, room_px, col_px = [], [], [], []
    cats: list[str] = []
    robot = SimRobot(robot_spec, built, SimConfig(render_segmentation=True, seed=seed))
    try:
        robot.connect()
        for _ in range(views):
            iy, ix = free[rng.integers(len(free))]
            x = nav.origin[0] + (ix + rng.random()) * nav.resolution
            y = nav.origin[1] + (iy + rng.random()) * nav.resolution
            obs = robot.reset(Pose2D(float(x), float(y), float(rng.uniform(-math.pi, math.pi))))
            gt = robot.ground_truth()
            seg = gt.segmentation
            lab = np.full(seg.shape, -1, dtype=np.int64)
            col = np.full(seg.shape, -1, dtype=np.int64)
            for inst in np.unique(seg):
                if inst < 0:
                    continue
                cat = gt.instance_categories.get(int(inst))
                if cat is None:
                    continue
                if cat not in cats:
                    cats.append(cat)
                lab[seg == inst] = cats.index(cat)
                col[seg == inst] = color_of.get(robot.loaded_scene.instance_names.get(int(inst), ""), -1)
            images.append(obs.rgb)
            obj_px.append(lab)
            col_px.append(col)
            room_px.append(
                pixel_rooms(obs.depth, obs.intrinsics, robot.camera_pose(), rgrid, rorigin, 0.05).astype(
                    np.int64
                )
            )
    finally:
        robot.close()
    objs = tuple(cats)
    obj_t = torch.from_numpy(np.stack(obj_px))
    room_t = torch.from_numpy(np.stack(room_px))
    ol = patch_labels(obj_t, grid_size, max(len(objs), 1), min_fraction).numpy().astype(np.int16)
    rl = patch_labels(room_t, grid_size, max(len(room_types), 1), min_fraction).numpy().astype(np.int16)
    cl = color_patch_labels(obj_t, torch.from_numpy(np.stack(col_px)), ol, len(COLOR_WORDS), min_fraction)
    ds = PatchDataset(np.stack(images), ol, rl, objs, room_types, (spec.name,) * views, cl)
    return ds.remap(tuple(sorted(objs)), tuple(sorted(room_types)))


def _registry():
    """The SCENES room's registry functions (list_scenes, load_named_spec, build_scene)."""
    import importlib

    found = {}
    for mod in ("robot_nav.scenes", "robot_nav.scenes.registry", "robot_nav.scenes.build"):
        try:
            m = importlib.import_module(mod)
        except ModuleNotFoundError:
            continue
        for name in ("list_scenes", "load_named_spec", "build_scene"):
            if name not in found and hasattr(m, name):
                found[name] = getattr(m, name)
    missing = [n for n in ("list_scenes", "load_named_spec", "build_scene") if n not in found]
    if missing:
        raise RobotNavError(
            f"the scene registry is not available yet (missing: {', '.join(missing)} in robot_nav.scenes)"
        )
    return found["list_scenes"], found["load_named_spec"], found["build_scene"]


def _render_scene(split: str, name: str, k: int, views_per_scene: int, seed: int, grid_size: int):
    """Render one registry scene (the k-th of its split's list): (name, PatchDataset or error text)."""
    _, load_named_spec, build_scene = _registry()
    try:
        spec = load_named_spec(name)
        if spec.split is not None and spec.split != split:
            raise RobotNavError(
                f"scene {name!r} is listed in split {split!r} but its spec says {spec.split!r}"
            )
        return name, render_views(
            spec, build_scene(spec), views_per_scene, seed=seed * 100_003 + k, grid_size=grid_size
        )
    except RobotNavError as exc:  # one broken scene must not end the run; it is reported
        return name, str(exc)


def render_split(
    split: str,
    views_per_scene: int,
    max_scenes: int = 0,
    seed: int = 0,
    grid_size: int = 8,
    log=print,
    workers: int = 1,
) -> PatchDataset:
    """Render the scenes of a registry split (`max_scenes` > 0: that many, evenly spread over the list so
    procedural and floor-plan scenes both appear). Cached under `cache_dir()/language/`. `workers` > 1
    renders scenes in that many processes; the result is the same (per-scene seeds, list order).
    """
    if workers < 1:
        raise ConfigError(f"render_split: workers must be >= 1, got {workers}")
    list_scenes, _, _ = _registry()
    infos = [i for i in list_scenes(split) if getattr(i, "available", True)]
    if not infos:
        raise RobotNavError(f"the scene registry has no available scenes in split {split!r}")
    if max_scenes and max_scenes < len(infos):
        pick = np.linspace(0, len(infos) - 1, max_scenes).round().astype(int)
        infos = [infos[i] for i in sorted(set(pick.tolist()))]
    names = [getattr(i, "name", i) for i in infos]
    cached = _cache_path(split, names, views_per_scene, seed, grid_size)
    if cached.is_file():
        try:
            ds = load_dataset(cached)
            log(f"  loaded {len(ds)} cached views of split {split!r} from {cached}")
            return ds
        except (OSError, ValueError, KeyError) as exc:
            log(f"  ignoring unreadable dataset cache {cached}: {exc}")
    args = [(split, name, k, views_per_scene, seed, grid_size) for k, name in enumerate(names)]
    if workers > 1 and len(names) > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        pool = ProcessPoolExecutor(min(workers, len(names)), mp_context=mp.get_context("spawn"))
        results = pool.map(_render_scene, *zip(*args, strict=True), chunksize=4)
    else:
        pool = None
        results = (_render_scene(*a) for a in args)
    parts = []
    skipped: list[str] = []
    try:
        for k, (name, out) in enumerate(results):
            if isinstance(out, str):
                skipped.append(name)
                log(f"  skipped scene {name!r}: {out}")
            else:
                parts.append(out)
            if (k + 1) % 10 == 0 or k + 1 == len(names):
                n = len(names)
                log(f"  rendered {k + 1}/{n} scenes of split {split!r} ({views_per_scene} views each)")
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    if not parts:
        raise RobotNavError(f"no scene of split {split!r} could be rendered")
    ds = PatchDataset.concat(parts)
    if skipped:
        log(f"  {len(skipped)} of {len(names)} scenes skipped; the dataset is not cached")
    else:
        save_dataset(ds, cached)
    return ds


def _cache_path(split: str, names: list[str], views: int, seed: int, grid: int):
    import hashlib

    from robot_nav.paths import cache_dir

    key = hashlib.sha256(json.dumps([split, names, views, seed, grid, DATA_VERSION]).encode()).hexdigest()[
        :16
    ]
    return cache_dir() / "language" / f"{split}-{key}.npz"


def save_dataset(ds: PatchDataset, path) -> None:
    from pathlib import Path

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(
        tmp,
        images=ds.images,
        object_labels=ds.object_labels,
        room_labels=ds.room_labels,
        meta=np.array(json.dumps([ds.object_classes, ds.room_classes, ds.scene_names])),
        **({} if ds.color_labels is None else {"color_labels": ds.color_labels}),
    )
    tmp.replace(path)


def load_dataset(path) -> PatchDataset:
    with np.load(path, allow_pickle=False) as z:
        objs, rooms, scenes = json.loads(str(z["meta"]))
        colors = z["color_labels"] if "color_labels" in z.files else None
        return PatchDataset(
            z["images"],
            z["object_labels"],
            z["room_labels"],
            tuple(objs),
            tuple(rooms),
            tuple(scenes),
            colors,
        )


# --------------------------------------------------------------------------------------------------------
# Synthetic stand-in (unit tests only)
# --------------------------------------------------------------------------------------------------------


def synthetic_dataset(
    n: int,
    classes: int = 4,
    rooms: int = 2,
    size: int = 64,
    grid: int = 8,
    seed: int = 0,
    colors: int = 0,
) -> PatchDataset:
    """Coloured rectangles on a room-coloured background: object label = rectangle colour class.

    `colors` > 0: each rectangle also gets one of that many colour labels (indices into
    `vocab.COLOR_WORDS`), drawn independently of its class, as a tint (half the rectangle's rgb) and a
    stripe pattern of the class (so class and colour are both visible)."""
    rng = np.random.default_rng(seed)
    palette = rng.uniform(0.1, 0.9, (classes, 3))
    room_pal = rng.uniform(0.2, 0.8, (rooms, 3))
    tints = rng.uniform(0.0, 1.0, (max(colors, 1), 3))
    imgs = np.zeros((n, size, size, 3), np.float32)
    obj = np.zeros((n, size, size), np.int64)  # class 0 = background ("wall")
    room = np.zeros((n, size, size), np.int64)
    col = np.full((n, size, size), -1, np.int64)
    for i in range(n):
        r = int(rng.integers(rooms))
        imgs[i] = room_pal[r]
        obj[i] = 0
        room[i] = r
        for _ in range(2):
            c = int(rng.integers(1, classes))
            x0, y0 = rng.integers(0, size // 2, 2)
            x1, y1 = x0 + rng.integers(size // 4, size // 2), y0 + rng.integers(size // 4, size // 2)
            imgs[i, y0:y1, x0:x1] = palette[c]
            obj[i, y0:y1, x0:x1] = c
            if colors:
                k = int(rng.integers(colors))
                imgs[i, y0:y1, x0:x1] = 0.5 * tints[k]
                imgs[i, y0:y1:2, x0:x1] += 0.5 * palette[c]  # every other row shows the class
                col[i, y0:y1, x0:x1] = k
    imgs = np.clip(imgs + rng.normal(0, 0.03, imgs.shape), 0, 1)
    ol = patch_labels(torch.from_numpy(obj), grid, classes).numpy().astype(np.int16)
    rl = patch_labels(torch.from_numpy(room), grid, rooms).numpy().astype(np.int16)
    names = tuple(f"class_{k}" for k in range(classes))
    rnames = tuple(f"room_{k}" for k in range(rooms))
    cl = color_patch_labels(torch.from_numpy(obj), torch.from_numpy(col), ol, colors) if colors else None
    return PatchDataset((imgs * 255).astype(np.uint8), ol, rl, names, rnames, (), cl)


def _main(argv: list[str]) -> int:
    import argparse

    ap = argparse.ArgumentParser(description="Render labelled views of a split and print label statistics.")
    ap.add_argument("--split", default="train")
    ap.add_argument("--scenes", type=int, default=1)
    ap.add_argument("--views", type=int, default=4)
    a = ap.parse_args(argv)
    ds = render_split(a.split, a.views, a.scenes)
    print(len(ds), "views; objects:", ds.object_classes, "rooms:", ds.room_classes)
    print(
        "labelled object patches:",
        float((ds.object_labels >= 0).mean()),
        "room:",
        float((ds.room_labels >= 0).mean()),
    )
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
