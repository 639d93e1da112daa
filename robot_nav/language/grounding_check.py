"""Goal-grounding check on held-out scenes: does the stop signal fire near a visible goal, and not otherwise?

For each of the first `--scenes` val_unseen scenes and each goal category present, the robot is put at a
navigable cell 0.9-1.5 m from the object's centre, facing it and facing away, takes one observation, and
the reasoner's `GoalGrounding` is read after that single frame. Reported: the fraction of poses whose
grounding passes the stop rule's test (confidence >= --threshold and distance <= --distance).

    python -m robot_nav.language.grounding_check --scenes 12 --threshold 0.6 --distance 1.5
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class SingleView:
    """One held-out observation near a goal instance, for single-frame grounding checks."""

    goal: str  # goal category
    facing: bool  # True: the camera faces the instance; False: facing away
    text: str  # instruction naming the goal
    obs: Any  # robot_nav.robot.types.Observation
    map_state: Any  # robot_nav.mapping.MapState after this one frame


@contextmanager
def scene_robot(name: str, robot_spec: Any) -> Iterator[tuple[Any, np.ndarray, Any]]:
    """(scene spec, (N, 2) world xy of its navigable cells for `robot_spec`'s footprint, a SimRobot in the
    built scene) for one named scene; the robot is closed on exit."""
    from robot_nav.scenes.build import build_scene
    from robot_nav.scenes.navgrid import build_navgrid
    from robot_nav.scenes.registry import load_named_spec
    from robot_nav.sim.sim_robot import SimRobot

    spec = load_named_spec(name)
    nav = build_navgrid(spec, robot_spec.footprint_radius)
    xy = nav.cell_to_world(np.argwhere(nav.free)[:, ::-1])
    robot = SimRobot(robot_spec, build_scene(spec))
    try:
        yield spec, xy, robot
    finally:
        robot.close()


def single_views(scene_names: list[str], goals: tuple[str, ...]) -> Iterator[SingleView]:
    """For each scene and goal category present: one observation at a navigable cell 0.9-1.5 m from the
    first instance's centre, facing it and facing away (robot and scene built once per scene)."""
    from robot_nav.mapping.mapper import Mapper
    from robot_nav.robot.spec import load_robot_spec
    from robot_nav.robot.types import Pose2D

    rs = load_robot_spec()
    for name in scene_names:
        with scene_robot(name, rs) as (spec, xy, robot):
            for goal in goals:
                objs = [o for o in spec.objects if o.category == goal]
                if not objs:
                    continue
                o = objs[0]
                d = np.hypot(xy[:, 0] - o.position[0], xy[:, 1] - o.position[1])
                k = np.where((d > 0.9) & (d < 1.5))[0]
                if not len(k):
                    continue
                p = xy[k[len(k) // 2]]
                yaw = math.atan2(o.position[1] - p[1], o.position[0] - p[0])
                text = f"walk down the hallway and stop next to the {goal.replace('_', ' ')}"
                for face in (0.0, math.pi):
                    obs = robot.reset(Pose2D(float(p[0]), float(p[1]), yaw + face))
                    yield SingleView(goal, face == 0.0, text, obs, Mapper().update(obs))


def run(
    scenes: int, threshold: float, distance: float, goals: tuple[str, ...]
) -> dict[str, tuple[int, int, int, int]]:
    """Per goal: (facing passes, facing poses, away passes, away poses)."""
    from robot_nav.language.prior import LanguageReasoner
    from robot_nav.scenes.registry import list_scenes

    reasoner = LanguageReasoner.from_weights()
    out = {g: [0, 0, 0, 0] for g in goals}
    names = [info.name for info in list_scenes("val_unseen")[:scenes]]
    for view in single_views(names, goals):
        reasoner.reset(view.text)
        sig = reasoner.goal_confidence(view.text, view.obs, view.map_state)
        j = 0 if view.facing else 1
        out[view.goal][2 * j] += int(sig.confidence >= threshold and sig.distance <= distance)
        out[view.goal][2 * j + 1] += 1
    return {g: tuple(v) for g, v in out.items()}  # type: ignore[misc]


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=12)
    ap.add_argument("--threshold", type=float, default=0.6)
    ap.add_argument("--distance", type=float, default=1.5)
    ap.add_argument("--goals", default="bed,sofa,toilet,fridge")
    a = ap.parse_args(argv)
    res = run(a.scenes, a.threshold, a.distance, tuple(a.goals.split(",")))
    print("| goal | grounded when facing it | grounded when facing away |")
    print("|---|---|---|")
    tot = [0, 0, 0, 0]
    for g, (fh, fn, ah, an) in res.items():
        print(f"| {g} | {fh}/{fn} | {ah}/{an} |")
        tot = [t + v for t, v in zip(tot, (fh, fn, ah, an), strict=True)]
    print(f"| all | {tot[0]}/{tot[1]} | {tot[2]}/{tot[3]} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
