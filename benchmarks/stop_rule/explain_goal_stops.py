"""What the shared stop rule stopped at: classify every goal-grounded stop on no-stop traces by what lies
at the grounded point in the scene (ground truth), to tell look-alikes from confusions.

For each trace (``benchmarks/stop_rule/diagnose_stops.py --no-stop --out F.jsonl``) the default
`StopConfig` is replayed (`robot_nav.agent.stop.first_stop`, as `benchmarks/stop_rule/tune_stop.py` does);
at its goal stop the grounded goal point (odom frame) is mapped to the scene frame with the episode's start
pose (the odometry origin) and compared with the scene's objects and rooms:

- ``true``: the stop is within the success radius (geodesic);
- ``right_object_far``: the grounded point is at the instruction's stop landmark (the object the episode's
  instruction was generated from), but the robot stopped outside the radius;
- ``same_category``: another instance of the stop landmark's category (a look-alike);
- ``other_category``: an object of another category (a confusion; the category is printed);
- ``background``: no object footprint within ``--near`` of the grounded point (walls, floor);

and, for R2R episodes, whether the goal phrase the reasoner grounded (`grounding_goal(parse_instruction)`)
names the stop landmark's category at all.

    python benchmarks/stop_rule/explain_goal_stops.py /tmp/stoptrace/frontier.jsonl \
        /tmp/stoptrace/vlfm.jsonl --json benchmarks/results/stop_rule/explain_val_seen.json
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
from tune_stop import load_traces  # tune_stop.py beside this script (its folder is on sys.path)

from robot_nav.agent.stop import StopConfig, first_stop


def _phrase_names(phrase: str, category: str) -> bool:
    """Does the grounded phrase name this category (its words, or one of its hand-written phrasings)?"""
    from robot_nav.language.vocab import category_text, phrases_for

    p = phrase.lower()
    names = {category_text(category)}
    names.update(
        " ".join(x.split()[1:]) if x.split()[0] in ("a", "an", "the") else x for x in phrases_for(category)
    )
    return any(n and (n in p or p in n) for n in names)


def explain(paths: list[Path], near: float = 0.6) -> dict:
    from robot_nav.agent.agent import variant_config
    from robot_nav.language.text import grounding_goal, parse_instruction
    from robot_nav.robot.types import Pose2D
    from robot_nav.scenes.registry import load_named_spec
    from robot_nav.tasks.geometry import footprint_distance
    from robot_nav.tasks.instructions import describe_path
    from robot_nav.tasks.splits import split_episodes

    traces = load_traces(paths)
    split = json.loads(paths[0].read_text().splitlines()[0])["split"]
    episodes = {ep.episode_id: ep for ep in split_episodes(split)}
    rows = []
    for t in traces:
        ep = episodes[t.episode]
        cfg = variant_config(t.variant).stop if t.variant else StopConfig()
        k, reason = first_stop(cfg, t.inputs, t.clauses)
        if reason.value != "goal_grounded":
            continue
        spec = load_named_spec(ep.scene_id)
        origin = Pose2D(ep.start_position[0], ep.start_position[1], ep.start_yaw)  # the odometry origin
        g = origin.compose(Pose2D(*t.inputs[k].goal.xy, 0.0))
        world = np.array([g.x, g.y])
        dists = [(footprint_distance(o, world), o) for o in spec.objects]
        dists.sort(key=lambda p: p[0])
        nearest = dists[0] if dists and dists[0][0] <= near else None
        if ep.task == "objectnav":
            target_cat = ep.object_category
            target_ids = {g.object_id for g in ep.goals}
            phrase = f"find the {target_cat}"
        else:
            desc = describe_path(ep.reference_path_array()[:, :2], spec, ep.start_yaw)
            target = desc.stop_landmark
            target_cat = None if target is None else target.category
            target_ids = set() if target is None else {target.id}
            gl = grounding_goal(parse_instruction(ep.instruction.instruction_text))
            phrase = "" if gl is None else gl.phrase
        ne = float(t.goal_distance[k])
        if ne < t.radius:
            kind = "true"
        elif nearest is None:
            kind = "background"
        elif nearest[1].id in target_ids:
            kind = "right_object_far"
        elif target_cat is not None and nearest[1].category == target_cat:
            kind = "same_category"
        else:
            kind = "other_category"
        rows.append(
            {
                "variant": t.variant,
                "episode": t.episode,
                "task": ep.task,
                "step": k,
                "ne": round(ne, 2),
                "kind": kind,
                "goal_phrase": phrase,
                "stop_landmark_category": target_cat,
                "phrase_names_landmark": None if target_cat is None else _phrase_names(phrase, target_cat),
                "grounded_at": None if nearest is None else nearest[1].category,
                "instances_of_landmark_category": sum(o.category == target_cat for o in spec.objects),
                "confidence": round(float(t.inputs[k].goal.confidence), 3),
            }
        )
    by_variant: dict[str, Counter] = defaultdict(Counter)
    for r in rows:
        by_variant[r["variant"]][r["kind"]] += 1
    return {
        "traces": [str(p) for p in paths],
        "n_traces": {v: sum(t.variant == v for t in traces) for v in sorted({t.variant for t in traces})},
        "near_m": near,
        "counts": {v: dict(c) for v, c in sorted(by_variant.items())},
        "confusions": dict(
            Counter(
                f"{r['stop_landmark_category']} <- {r['grounded_at']}"
                for r in rows
                if r["kind"] == "other_category"
            )
        ),
        "stops": rows,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("traces", type=Path, nargs="+", help="JSONL from diagnose_stops.py --no-stop --out")
    ap.add_argument("--near", type=float, default=0.6, help="[m] grounded point to object footprint")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    out = explain(args.traces, args.near)
    for r in out["stops"]:
        print(
            f"{r['variant']:8s} {r['episode'][-32:]:32s} {r['kind']:16s} NE {r['ne']:5.2f} "
            f"phrase {r['goal_phrase']!r:22s} landmark {r['stop_landmark_category']} "
            f"(x{r['instances_of_landmark_category']}, named {r['phrase_names_landmark']}) "
            f"at {r['grounded_at']}"
        )
    print("counts:", json.dumps(out["counts"]))
    print("confusions:", json.dumps(out["confusions"]))
    if args.json is not None:
        args.json.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
