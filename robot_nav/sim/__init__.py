"""PyBullet simulator of a differential-drive robot: the `Robot` interface's simulated implementation.

Public surface:

- `SimRobot(spec, scene, config)`: connect / reset / observe / apply / ground_truth / close.
- `SimConfig`: physics rate, control period, odometry noise model, rendering, contacts (units in fields).
- `load_scene(client_id, scene) -> LoadedScene`: the one function that loads a `BuiltScene` into PyBullet.
- `build_test_room() -> BuiltScene`: the built-in furnished test room.
- `WheelOdometry`: the encoder odometry model (used by SimRobot; reusable by a replay driver).
"""

from robot_nav.robot.pybullet_setup import import_pybullet

import_pybullet()  # before anything imports pybullet: no build banner on stderr

from robot_nav.scenes.test_room import build_test_room  # noqa: E402
from robot_nav.sim.config import SimConfig  # noqa: E402
from robot_nav.sim.odometry import WheelOdometry  # noqa: E402
from robot_nav.sim.scene_loader import LoadedScene, load_scene  # noqa: E402
from robot_nav.sim.sim_robot import SimRobot, linearize_depth, projection_from_intrinsics  # noqa: E402

__all__ = [
    "LoadedScene",
    "SimConfig",
    "SimRobot",
    "WheelOdometry",
    "build_test_room",
    "linearize_depth",
    "load_scene",
    "projection_from_intrinsics",
]
