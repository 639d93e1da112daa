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

import numpy as np


def run(
    scenes: int, threshold: float, distance: float, goals: tuple[str, ...]
) -> dict[str, tuple[int, int, int, int]]:
    """Per goal: (facing passes, facing poses, away passes, away poses)."""
    from robot_nav.language.prior import LanguageReasoner
    from robot_nav.mapping.mapper import Mapper
    from robot_nav.robot.spec import load_robot_spec
    from robot_nav.robot.types import Pose2D
    from robot_nav.scenes.build import build_scene
    from robot_nav.scenes.navgrid import build_navgrid
    from robot_nav.scenes.registry import list_scenes, load_named_spec
    from robot_nav.sim.sim_robot import SimRobot

    reasoner = LanguageReasoner.from_weights()
    rs = load_robot_spec()
    out = {g: [0, 0, 0, 0] for g in goals}
    for info in list_scenes("val_unseen")[:scenes]:
        spec = load_named_spec(info.name)
        nav = build_navgrid(spec, rs.footprint_radius)
        free = np.argwhere(nav.free)
        xy = np.asarray(nav.origin) + (free[:, ::-1] + 0.5) * nav.resolution
        robot = SimRobot(rs, build_scene(spec))
        try:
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
                for j, face in enumerate((0.0, math.pi)):
                    obs = robot.reset(Pose2D(float(p[0]), float(p[1]), yaw + face))
                    state = Mapper().update(obs)
                    reasoner.reset(text)
                    sig = reasoner.goal_confidence(text, obs, state)
                    out[goal][2 * j] += int(sig.confidence >= threshold and sig.distance <= distance)
                    out[goal][2 * j + 1] += 1
        finally:
            robot.close()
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
