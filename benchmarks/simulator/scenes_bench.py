"""Scene pipeline costs on one core: procedural generation, R2V import, NavGrid build, geodesic field,
shortest path, mesh build (cold and cached). CPU time per call (`time.process_time`), JSON on stdout.

    python benchmarks/simulator/scenes_bench.py --seeds 10 --floorplans 20
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402


def _t(fn):
    t = time.process_time()
    out = fn()
    return out, time.process_time() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--floorplans", type=int, default=20)
    args = ap.parse_args()
    try:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    except (AttributeError, OSError):
        pass
    os.environ["ROBOT_NAV_CACHE"] = tempfile.mkdtemp(prefix="scenes_bench_")
    import numpy as np

    from robot_nav.scenes.build import build_scene
    from robot_nav.scenes.floorplan import FloorplanSkip, import_floorplan
    from robot_nav.scenes.navgrid import build_navgrid
    from robot_nav.scenes.procedural import generate_apartment
    from robot_nav.scenes.registry import floorplan_dir

    gen, grid, field, path, build, cached = [], [], [], [], [], []
    for seed in range(args.seeds):
        spec, dt = _t(lambda s=seed: generate_apartment(10_000 + s))
        gen.append(dt)
        g, dt = _t(lambda s=spec: build_navgrid(s, 0.2))  # a new spec: not cached
        grid.append(dt)
        ys, xs = np.nonzero(g.largest_component())
        pts = g.cell_to_world(np.stack([xs, ys], 1))
        a, b = pts[0], pts[-1]
        _, dt = _t(lambda g=g, b=b: g.geodesic_field(b))
        field.append(dt)
        _, dt = _t(lambda g=g, a=a, b=b: g.shortest_path(a, b))
        path.append(dt)
        _, dt = _t(lambda s=spec: build_scene(s))
        build.append(dt)
        _, dt = _t(lambda s=spec: build_scene(s))
        cached.append(dt)
    imp, ok = [], 0
    files = sorted(floorplan_dir().glob("*.txt"))[: args.floorplans] if floorplan_dir().is_dir() else []
    for f in files:
        t = time.process_time()
        try:
            import_floorplan(f)
            ok += 1
        except FloorplanSkip:
            pass
        imp.append(time.process_time() - t)

    def ms(v: list[float]) -> float | None:
        return round(1000 * statistics.median(v), 2) if v else None

    print(
        json.dumps(
            {
                "command": "python " + " ".join(sys.argv),
                "procedural_generate_ms_median": ms(gen),
                "navgrid_build_ms_median": ms(grid),
                "geodesic_field_ms_median": ms(field),
                "shortest_path_ms_median": ms(path),
                "build_scene_cold_ms_median": ms(build),
                "build_scene_cached_ms_median": ms(cached),
                "floorplan_import_ms_median": ms(imp),
                "floorplans_tried": len(files),
                "floorplans_imported": ok,
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
