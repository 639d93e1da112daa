"""`robot-nav scenes ...`: list, build, show and import scenes.

robot-nav scenes list --split val_unseen --json
robot-nav scenes build proc_00003
robot-nav scenes show apt_demo --png /tmp/apt_demo.png
robot-nav scenes import --floorplan ../shared/floorplans/r2v/00_02_09a30b61b563f93faf6a6466ffab.txt \
        --out /tmp/fp
robot-nav scenes import --floorplans ../shared/floorplans/r2v --out /tmp/fp --json /tmp/fp/report.json
"""

from __future__ import annotations

import json
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from robot_nav.errors import ConfigError, SceneError
from robot_nav.scenes.spec import SPLITS, save_scene_spec


@dataclass(frozen=True)
class ListConfig:
    split: str | None = None  # one of SPLITS or None (all)
    json: bool = False  # print JSON instead of a table

    def __post_init__(self) -> None:
        if self.split is not None and self.split not in SPLITS:
            raise ConfigError(f"--split: must be one of {list(SPLITS)}, got {self.split!r}")


@dataclass(frozen=True)
class BuildConfig:
    name: str  # scene name or spec JSON path
    force: bool = False  # rebuild even if cached


@dataclass(frozen=True)
class ShowConfig:
    name: str  # scene name or spec JSON path
    png: Path | None = None  # top-down PNG output
    rrd: Path | None = None  # Rerun recording output
    px_per_m: float = 50.0  # [px/m] PNG scale
    robot_radius: float = 0.2  # [m] for the navigable overlay

    def __post_init__(self) -> None:
        if self.png is None and self.rrd is None:
            raise ConfigError("scenes show: give --png OUT and/or --rrd OUT")
        if not self.px_per_m > 0:
            raise ConfigError(f"--px-per-m: must be positive, got {self.px_per_m}")
        if not self.robot_radius >= 0:
            raise ConfigError(f"--robot-radius: must be >= 0, got {self.robot_radius}")


@dataclass(frozen=True)
class ImportConfig:
    out: Path  # output folder of spec JSONs
    floorplan: Path | None = None  # one R2V file
    floorplans: Path | None = None  # a folder of R2V files (bulk mode with a report)
    limit: int | None = None  # bulk: first N files only
    json: Path | None = None  # bulk: write the report here
    png: bool = False  # also write a top-down PNG next to each spec

    def __post_init__(self) -> None:
        if (self.floorplan is None) == (self.floorplans is None):
            raise ConfigError("scenes import: give exactly one of --floorplan FILE or --floorplans DIR")
        if self.floorplan is not None and not self.floorplan.is_file():
            raise ConfigError(f"--floorplan: {self.floorplan} is not a file")
        if self.floorplans is not None and not self.floorplans.is_dir():
            raise ConfigError(f"--floorplans: {self.floorplans} is not a folder")
        if self.limit is not None and self.limit <= 0:
            raise ConfigError(f"--limit: must be positive, got {self.limit}")


def run_list(cfg: ListConfig) -> list[dict[str, Any]]:
    from robot_nav.scenes.registry import list_scenes

    rows = [
        {
            k: v
            for k, v in s.to_dict().items()
            if k in ("name", "source", "split", "area_m2", "rooms", "objects", "available")
        }
        for s in list_scenes(cfg.split)
    ]
    if cfg.split == "val_seen":
        for r in rows:
            r["split"] = "val_seen"
    if cfg.json:
        print(json.dumps(rows, indent=1))
    else:
        for r in rows:
            flag = "" if r["available"] else "  (unavailable: shared/ missing)"
            print(
                f"{r['name']:48s} {r['source']:10s} {r['split']:10s} {r['area_m2']:7.1f} m2 "
                f"{r['rooms']:3d} rooms {r['objects']:3d} objects{flag}"
            )
        print(f"{len(rows)} scenes")
    return rows


def run_build(cfg: BuildConfig) -> dict[str, Any]:
    from robot_nav.scenes.build import build_scene
    from robot_nav.scenes.registry import resolve_spec

    spec = resolve_spec(cfg.name)
    t = time.perf_counter()
    scene = build_scene(spec, force=cfg.force)
    dt = time.perf_counter() - t
    folder = Path(scene.bodies[0].mesh_path).parent
    out = {
        "name": spec.name,
        "spec_hash": spec.spec_hash,
        "bodies": len(scene.bodies),
        "folder": str(folder),
        "seconds": round(dt, 3),
    }
    print(json.dumps(out))
    return out


def run_show(cfg: ShowConfig) -> None:
    from robot_nav.scenes.registry import resolve_spec
    from robot_nav.scenes.render import render_topdown, write_topdown_png

    spec = resolve_spec(cfg.name)
    if cfg.png is not None:
        write_topdown_png(spec, cfg.png, px_per_m=cfg.px_per_m, robot_radius=cfg.robot_radius or None)
        print(f"wrote {cfg.png}")
    if cfg.rrd is not None:
        from robot_nav.scenes.build import build_scene
        from robot_nav.viz.recorder import RunRecorder, import_rerun

        img = render_topdown(spec, px_per_m=cfg.px_per_m, robot_radius=cfg.robot_radius or None)
        with RunRecorder(cfg.rrd, recording_name=f"scene {spec.name}", config=cfg) as rec:
            rr = import_rerun()
            rec.log_scene(build_scene(spec))
            rec.log("topdown", rr.Image(img), static=True)
            centers = [[o.position[0], o.position[1], o.position[2] + o.size[2] / 2] for o in spec.objects]
            rec.log(
                "world/objects",
                rr.Boxes3D(
                    centers=centers,
                    half_sizes=[[v / 2 for v in o.size] for o in spec.objects],
                    rotation_axis_angles=[
                        rr.RotationAxisAngle(axis=[0, 0, 1], radians=o.yaw) for o in spec.objects
                    ],
                    labels=[o.category for o in spec.objects],
                ),
                static=True,
            )
        print(f"wrote {cfg.rrd}")


def run_import(cfg: ImportConfig) -> dict[str, Any]:
    from robot_nav.scenes.floorplan import FloorplanSkip, import_floorplan
    from robot_nav.scenes.render import write_topdown_png

    files = [cfg.floorplan] if cfg.floorplan is not None else sorted(cfg.floorplans.glob("*.txt"))  # type: ignore[union-attr]
    if cfg.limit:
        files = files[: cfg.limit]
    if not files:
        raise ConfigError(f"--floorplans: no .txt files in {cfg.floorplans}")
    skips: Counter[str] = Counter()
    t = time.perf_counter()
    imported, examples = 0, {}
    for f in files:
        try:
            spec = import_floorplan(f)
        except FloorplanSkip as exc:
            skips[exc.reason] += 1
            examples.setdefault(exc.reason, f"{f.name}: {exc}")
            if cfg.floorplan is not None:
                raise SceneError(f"{f}: skipped: {exc}") from exc
            continue
        save_scene_spec(spec, cfg.out / f"{spec.name}.json")
        if cfg.png:
            write_topdown_png(spec, cfg.out / f"{spec.name}.png")
        imported += 1
    dt = time.perf_counter() - t
    report = {
        "files": len(files),
        "imported": imported,
        "skipped": sum(skips.values()),
        "skip_reasons": dict(skips.most_common()),
        "skip_examples": examples,
        "seconds": round(dt, 1),
        "seconds_per_plan": round(dt / len(files), 4),
    }
    print(json.dumps(report, indent=1))
    if cfg.json is not None:
        cfg.json.parent.mkdir(parents=True, exist_ok=True)
        cfg.json.write_text(json.dumps(report, indent=1) + "\n")
    return report


def register(subparsers: Any) -> None:
    sc = subparsers.add_parser("scenes", help="list, build, show and import scenes")
    sub = sc.add_subparsers(dest="scenes_command", metavar="SUBCOMMAND", parser_class=type(sc))

    p = sub.add_parser("list", help="registered scenes (name, source, split, area, rooms, objects)")
    p.add_argument("--split", choices=SPLITS)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=lambda a: run_list(ListConfig(split=a.split, json=a.json)) and 0)

    p = sub.add_parser("build", help="build (and cache) the meshes of a scene")
    p.add_argument("name", help="scene name or spec JSON path")
    p.add_argument("--force", action="store_true")
    p.set_defaults(func=lambda a: run_build(BuildConfig(a.name, a.force)) and 0)

    p = sub.add_parser("show", help="top-down PNG (and/or Rerun recording) of a scene")
    p.add_argument("name", help="scene name or spec JSON path")
    p.add_argument("--png", type=Path)
    p.add_argument("--rrd", type=Path)
    p.add_argument("--px-per-m", type=float, default=50.0)
    p.add_argument("--robot-radius", type=float, default=0.2)
    p.set_defaults(func=lambda a: run_show(ShowConfig(a.name, a.png, a.rrd, a.px_per_m, a.robot_radius)) or 0)

    p = sub.add_parser("import", help="import R2V floor plans as scene specs")
    p.add_argument("--floorplan", type=Path, help="one R2V .txt file")
    p.add_argument("--floorplans", type=Path, help="a folder of R2V .txt files (bulk, with a report)")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--limit", type=int)
    p.add_argument("--json", type=Path, help="bulk report JSON")
    p.add_argument("--png", action="store_true", help="also write top-down PNGs")
    p.set_defaults(output_kinds={"out": "dir"})
    p.set_defaults(
        func=lambda a: (
            run_import(ImportConfig(a.out, a.floorplan, a.floorplans, a.limit, a.json, a.png)) and 0
        )
    )
    sc.set_defaults(func=lambda a: (sc.print_help(), 2)[1])
