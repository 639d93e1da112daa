"""Progress on stderr while a command works: the episode bar of `eval` / `robustness` (`progress_bar`,
`tick`), the decision bar of `run` (`RunProgress`, a `RunHooks.on_step`) and the action bar of `drive`.

Every bar is a tqdm bar on stderr (count, rate, elapsed and ETA to its total); stdout keeps the command's
summary only. The ETA of `run` is to the step limit: an episode that stops earlier ends sooner.
"""

from __future__ import annotations

import math
import sys
from typing import Any

import numpy as np


def progress_bar(total: int, enabled: bool, unit: str = "ep", desc: str | None = None) -> Any:
    """A tqdm bar on stderr (disabled: a bar that prints nothing)."""
    try:
        from tqdm import tqdm

        return tqdm(
            total=total, file=sys.stderr, disable=not enabled, unit=unit, desc=desc, dynamic_ncols=True
        )
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return SimpleBar(total, enabled)


class SimpleBar:
    """`progress_bar` without tqdm: `[n/total]` rewritten in place."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.total, self.n, self.enabled = total, 0, enabled

    def update(self, k: int = 1) -> None:
        self.n += k
        if self.enabled:
            print(f"\r[{self.n}/{self.total}]", end="", file=sys.stderr, flush=True)

    def set_postfix_str(self, text: str, refresh: bool = True) -> None:
        pass

    def close(self) -> None:
        if self.enabled:
            print(file=sys.stderr)


def tick(bar: Any, rec: dict[str, Any]) -> None:
    """Advance an eval bar by one finished (episode, variant) record and show what it was."""
    bar.update(1)
    m = rec.get("metrics") or {}
    status = "ERR " + rec["error"]["type"] if rec.get("status") != "ok" else f"S={m.get('success', 0):.0f}"
    bar.set_postfix_str(f"{rec['variant']} {rec['episode_id']} {status}")


def distance_to_goal(xy: tuple[float, float], goals_xy: np.ndarray | None) -> float:
    """[m] straight-line distance from `xy` to the nearest goal (nan without goals)."""
    if goals_xy is None or len(goals_xy) == 0:
        return math.nan
    return float(np.min(np.hypot(goals_xy[:, 0] - xy[0], goals_xy[:, 1] - xy[1])))


class RunProgress:
    """The decision bar of `robot-nav run`: decisions so far of the step limit, the robot's straight-line
    distance to the nearest goal (ground truth; episodes only) and the ETA to the step limit.

    Use as `RunHooks(on_start=progress.on_start, on_step=progress.on_step)`, then `close()`. The bar appears
    once the run has started (after the episode, scene and robot resolved), so bad input prints only its
    error."""

    def __init__(self, max_steps: int, enabled: bool = True) -> None:
        self.max_steps, self.enabled = max_steps, enabled
        self.bar: Any = None

    def on_start(self, context: Any) -> None:
        self.bar = progress_bar(self.max_steps, self.enabled, unit="dec", desc="run")

    def on_step(self, context: Any, info: Any) -> None:
        if self.bar is None:
            self.on_start(context)
        self.bar.update(1)
        episode = context.episode
        if episode is not None and context.sim is not None:  # a driver may have no ground truth
            pose = context.sim.ground_truth_pose()
            d = distance_to_goal((pose.x, pose.y), episode.goals_xy())
            self.bar.set_postfix_str(f"to goal {d:.1f} m, {context.sim.collisions} collisions")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


__all__ = ["RunProgress", "SimpleBar", "distance_to_goal", "progress_bar", "tick"]
