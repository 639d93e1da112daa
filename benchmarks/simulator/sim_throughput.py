"""Simulator throughput on one core: render (RGB-D + segmentation) frames/s, step + render frames/s, and the
real-time factor of physics, at 128x128 and 224x224, in the test room and a procedural furnished apartment.

    python benchmarks/simulator/sim_throughput.py                       # JSON on stdout
    python benchmarks/simulator/sim_throughput.py --frames 100 --apartment-seed 3 --json out.json

The process pins itself to one CPU core (os.sched_setaffinity) and sets BLAS/OpenMP threads to 1; PyBullet's
TinyRenderer is single-threaded anyway. Definitions:

- render_fps_rgbd_seg: frames/s of `observe()` + `ground_truth()` (one TinyRenderer pass with the
  segmentation mask) at a new pose each frame;
- render_fps_rgbd: the same with `SimConfig.render_segmentation=False`;
- step_fps: frames/s of a full control step, `apply(action)` (limiter + 24 physics steps at 240 Hz) plus
  the RGB-D + segmentation render;
- physics_rtf: sim seconds per second of `apply()` alone (no rendering).

Rates are per second of this process's CPU time (`time.process_time`: the cost on one core, robust to other
jobs sharing the machine); the `*_wall` twins use wall-clock time.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402


def _pin_one_core() -> int | None:
    try:
        core = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {core})
        return core
    except (AttributeError, OSError):
        return None


def _scenes(apartment_seed: int | None):
    from robot_nav.scenes.test_room import build_test_room

    out = [("test_room", build_test_room())]
    if apartment_seed is not None:
        try:
            from robot_nav.scenes.build import build_scene
            from robot_nav.scenes.procedural import generate_apartment
        except ImportError as exc:
            print(f"# apartment scene unavailable: {exc}", file=sys.stderr)
        else:
            out.append((f"apartment_seed{apartment_seed}", build_scene(generate_apartment(apartment_seed))))
    return out


def _free_start(robot, scene):
    from robot_nav.robot.types import Pose2D

    if scene.start_hint is not None:
        return Pose2D(*scene.start_hint)
    x0, y0, x1, y1 = scene.bounds
    return Pose2D((x0 + x1) / 2, (y0 + y1) / 2, 0.0)


class _Clock:
    """Accumulates wall time and this process's CPU time (the latter is what one core costs, even when
    other processes share the machine)."""

    def __init__(self) -> None:
        self.wall = 0.0
        self.cpu = 0.0

    def __enter__(self) -> _Clock:
        self._w, self._c = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc: object) -> None:
        self.wall += time.perf_counter() - self._w
        self.cpu += time.process_time() - self._c


def bench(scene_name, scene, size: int, frames: int) -> dict:
    from robot_nav.robot.spec import RobotConfig, load_robot_spec
    from robot_nav.robot.types import Action
    from robot_nav.sim import SimConfig, SimRobot

    spec = load_robot_spec(None, RobotConfig(image_width=size, image_height=size))
    turn = Action(0.0, 0.0, 0.5 * spec.omega_max * 0.1)  # turn in place: new view every frame, no collisions
    result: dict = {"scene": scene_name, "bodies": len(scene.bodies), "resolution": f"{size}x{size}"}
    for seg in (True, False):
        with SimRobot(spec, scene, SimConfig(render_segmentation=seg)) as robot:
            robot.reset(_free_start(robot, scene))
            for _ in range(3):  # warm-up
                robot.apply(turn)
                robot.observe()
            render, step = _Clock(), _Clock()
            for _ in range(frames):
                with step:
                    robot.apply(turn)
                    with render:
                        robot.observe()
                        if seg:
                            robot.ground_truth()
            key = "rgbd_seg" if seg else "rgbd"
            result[f"render_fps_{key}"] = round(frames / render.cpu, 1)
            result[f"render_fps_{key}_wall"] = round(frames / render.wall, 1)
            if seg:
                result["render_ms_rgbd_seg"] = round(1000 * render.cpu / frames, 2)
                result["step_fps"] = round(frames / step.cpu, 1)
                result["step_fps_wall"] = round(frames / step.wall, 1)
                physics = _Clock()
                sim0 = robot.sim_time
                with physics:
                    for _ in range(4 * frames):
                        robot.apply(turn)
                result["physics_rtf"] = round((robot.sim_time - sim0) / physics.cpu, 1)
                result["physics_rtf_wall"] = round((robot.sim_time - sim0) / physics.wall, 1)
                result["apply_ms"] = round(1000 * physics.cpu / (4 * frames), 3)
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=100, help="frames per measurement")
    parser.add_argument("--sizes", default="128,224", help="square image sizes [px], comma separated")
    parser.add_argument("--apartment-seed", type=int, default=0, help="procedural apartment seed (-1: skip)")
    parser.add_argument("--json", type=Path, default=None, help="also write the JSON here")
    args = parser.parse_args(argv)
    core = _pin_one_core()
    import pybullet

    scenes = _scenes(None if args.apartment_seed < 0 else args.apartment_seed)
    results = [
        bench(name, scene, int(s), args.frames) for name, scene in scenes for s in args.sizes.split(",")
    ]
    report = {
        "benchmark": "sim_throughput",
        "command": "python benchmarks/simulator/sim_throughput.py "
        + " ".join(argv if argv is not None else sys.argv[1:]),
        "pinned_core": core,
        "cpu": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "pybullet_api": pybullet.getAPIVersion(),
        "numpy": np.__version__,
        "results": results,
    }
    text = json.dumps(report, indent=2)
    print(text)
    if args.json is not None:
        args.json.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
