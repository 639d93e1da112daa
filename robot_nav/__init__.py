"""robot_nav: rehearse language-guided differential-drive navigation (VISTAv2) in PyBullet.

Each sub-package is one responsibility with a small public surface (see ../shared/DESIGN.md):
robot, sim, scenes, tasks, mapping, language, imagination, value, agent, viz.
"""

__version__ = "0.1.0"
