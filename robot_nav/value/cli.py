"""`robot-nav train i2v`: fit the I2V head on training scenes (see robot_nav.value.train).

robot-nav train i2v --out weights/i2v_head.safetensors --inputs imagined --target goal_region
"""

from __future__ import annotations

import argparse

from robot_nav.cli import train_subparsers


def _cmd_train_i2v(a: argparse.Namespace) -> int:
    from robot_nav.value.head import parse_cues
    from robot_nav.value.train import I2VFitConfig, run_fit

    cfg = I2VFitConfig(
        out=a.out,
        split=a.split,
        scenes=a.scenes,
        views=a.views,
        steps=a.steps,
        time_limit=a.time_limit,
        seed=a.seed,
        progress_scale=a.progress_scale,
        inputs=a.inputs,
        wm_weights=a.wm_weights,
        target=a.target,
        region_radius=a.region_radius,
        head_cues=parse_cues(a.cues),
        headings=a.headings,
    )
    run_fit(cfg, views_cache=a.views_cache)
    print(f"wrote {cfg.out}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    tsub = train_subparsers(subparsers)
    p = tsub.add_parser("i2v", help="fit the I2V value head (cue weights, temperature) on training scenes")
    p.add_argument("--out", default="weights/i2v_head.safetensors", help="output safetensors file")
    p.add_argument("--split", default="train", help="training split the views come from")
    p.add_argument("--scenes", type=int, default=24, help="[scenes] distinct training scenes")
    p.add_argument("--views", type=int, default=8, help="[views] per scene")
    p.add_argument("--steps", type=int, default=400, help="Adam steps (full batch)")
    p.add_argument("--time-limit", type=float, default=480.0, help="[s] budget for rendering + fitting")
    p.add_argument("--progress-scale", type=float, default=3.0, help="[m] progress that maps to target 1")
    p.add_argument(
        "--target",
        choices=("goal_region", "progress", "blend"),
        default="goal_region",
        help="per-pixel target: the pixel shows the goal region, geodesic progress toward the goal, "
        "or blend (their mean)",
    )
    p.add_argument(
        "--headings",
        type=int,
        default=1,
        help="true frames: headings rendered per sampled pose (evenly spaced)",
    )
    p.add_argument("--region-radius", type=float, default=1.0, help="[m] geodesic radius of the goal region")
    p.add_argument(
        "--cues",
        default="all",
        help="cues of the head: all (default), legacy (alignment,traversability,obstacle,uncertainty), "
        "a comma list of alignment,goal,landmarks,room,traversability,obstacle,uncertainty, "
        "or all,-NAME to drop one",
    )
    p.add_argument(
        "--views-cache",
        default=None,
        help="npz of rendered views: read when it exists (no rendering), else written after rendering",
    )
    p.add_argument(
        "--inputs",
        choices=("auto", "imagined", "true_frames"),
        default="auto",
        help="frames the head is fitted on (auto: imagined if the world-model weights exist)",
    )
    p.add_argument("--wm-weights", default=None, help="world-model checkpoint (default: the agent's)")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_cmd_train_i2v)
