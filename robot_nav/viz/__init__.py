"""Rerun logging of runs (optional dependency, imported lazily by `RunRecorder`).

- `RunRecorder(path, config=...)`: streams a run to an .rrd file (images, poses, trajectories, control
  series, scene meshes, events, resolved config, default blueprint).
- `AgentRecorder(path, ...)`, `agent_blueprint()`: the agent's view of a closed-loop run (agent_view.py).
- `default_blueprint()`, `import_rerun()`, `to_jsonable(obj)`.
"""

from robot_nav.viz.agent_view import AgentRecorder, agent_blueprint
from robot_nav.viz.jsonable import to_jsonable
from robot_nav.viz.recorder import RunRecorder, category_color, default_blueprint, import_rerun

__all__ = [
    "AgentRecorder",
    "RunRecorder",
    "agent_blueprint",
    "category_color",
    "default_blueprint",
    "import_rerun",
    "to_jsonable",
]
